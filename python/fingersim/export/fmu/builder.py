"""Compile and package an FMU from a model definition.

``build_fmu(model, 2, 'fmu/fmi2/X.fmu', platforms=('linux64', 'win64'))``
generates the CasADi kernels and the C table, copies the generic runtime,
compiles one shared library per platform from those sources against the FMI
headers that fmpy ships (natively with gcc for x86_64 Linux, with the
MinGW-w64 cross compiler for 64-bit Windows), writes modelDescription.xml
(and for FMI 3 ``sources/buildDescription.xml``), the HTML documentation,
and zips it all.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import fmpy

from ...model import Model
from .docs import fmu_documentation
from .kernels import generate_c
from .symbolic import symbolic_system
from .variables import fmi_variables
from .xml import build_description, model_description
from ...errors import ComputationError

__all__ = ["build_fmu", "BuildError", "CFLAGS", "WARNING_FLAGS", "Platform", "PLATFORMS",
           "available_platforms", "compiler_version", "fmi_header_dir", "runtime_dir"]

#: the warnings-as-errors policy and optimisation of every binary, on every platform
WARNING_FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")


@dataclass(frozen=True)
class Platform:
    """A target of the FMU binaries: where the library goes and how it is compiled."""
    name: str          #: name on the command line (``--platforms``)
    folders: dict      #: FMI version -> folder under ``binaries/``
    compiler: str      #: C compiler command
    package: str       #: Debian package that installs the compiler
    suffix: str        #: shared-library suffix
    flags: tuple       #: flags besides WARNING_FLAGS (shared library, visibility, linking)
    libs: tuple        #: libraries linked
    system: str        #: the operating system and ABI, for the documentation
    tested: str        #: how the test suite runs this binary, for the documentation
    needs: tuple = ()  #: further files the compiler needs (a cross C library's headers)

    def command(self, sources, include_dirs, output):
        """The compiler command line that builds ``output`` from C ``sources``."""
        return [self.compiler, *WARNING_FLAGS, *self.flags, *(f"-I{d}" for d in include_dirs),
                *map(str, sources), "-o", str(output), *self.libs]

    def flag_list(self):
        """Every compiler and linker flag of this platform's binaries."""
        return [*WARNING_FLAGS, *self.flags, *self.libs]

    def missing(self):
        """What of the tool chain is not installed (empty if nothing)."""
        gone = [] if shutil.which(self.compiler) else [self.compiler]
        return gone + [f for f in self.needs if not Path(f).exists()]

    def available(self):
        return not self.missing()

    def supports(self, fmi_version):
        """Whether the FMI version defines a platform folder for this target."""
        return fmi_version in self.folders


PLATFORMS = {
    "linux64": Platform(
        "linux64", {2: "linux64", 3: "x86_64-linux"}, "gcc", "gcc", ".so",
        ("-shared", "-fPIC", "-fvisibility=hidden"), ("-lm",),
        "x86_64 Linux (ELF, glibc; links libm and libc only)",
        "natively, by fingersim's test suite (fmpy) and its C harness tests/harness/fmu_harness.c"),
    "win64": Platform(
        "win64", {2: "win64", 3: "x86_64-windows"}, "x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64",
        ".dll",
        # libgcc (and winpthread, with a posix-thread MinGW) linked statically: the DLL
        # imports only KERNEL32.dll and msvcrt.dll, present on every Windows; only the
        # FMI functions (FMI2_Export / FMI3_Export = __declspec(dllexport)) are exported
        ("-shared", "-static-libgcc", "-static", "-Wl,--exclude-all-symbols"), ("-lm",),
        "64-bit Windows (PE32+ DLL, MinGW-w64, msvcrt; imports KERNEL32.dll and msvcrt.dll only)",
        "under wine64 (Debian package wine64) by fingersim's test suite: its C harness "
        "tests/harness/fmu_harness.c, cross-compiled the same way, runs the default experiment "
        "(Co-Simulation, and Model Exchange with a fixed-step ROS2 loop of its own) and the results "
        "are compared with the linux64 binary's run by the same harness compiled natively (within "
        "1e-12 of each signal's range; a few 1e-12 in stiff transients, see the fingersim README); "
        "objdump checks that the DLL exports exactly the FMI functions and imports system DLLs only"),
    # FMI 2 defines no platform folder for 64-bit ARM: FMI 3 FMUs only
    "aarch64-linux": Platform(
        "aarch64-linux", {3: "aarch64-linux"}, "aarch64-linux-gnu-gcc",
        "gcc-aarch64-linux-gnu, libc6-dev-arm64-cross", ".so",
        ("-shared", "-fPIC", "-fvisibility=hidden"), ("-lm",),
        "64-bit ARM Linux (ELF, glibc; links libm and libc only; FMI 3 only, FMI 2 has no such platform)",
        "under qemu-aarch64 (Debian package qemu-user) by fingersim's test suite, as the win64 "
        "binary: the C harness cross-compiled for aarch64 runs the default experiment and the "
        "results are compared with the linux64 binary's; nm checks the exported symbols",
        needs=("/usr/aarch64-linux-gnu/include/stdio.h",)),
}

#: compiler flags of the x86_64 Linux binary
CFLAGS = [*WARNING_FLAGS, *PLATFORMS["linux64"].flags]

RUNTIME_COMMON = ["fm_model.h", "fm_runtime.h", "fm_runtime.c"]
RUNTIME_API = {2: "fmi2.c", 3: "fmi3.c"}


def available_platforms():
    """Names of the platforms whose compiler is installed."""
    return [name for name, p in PLATFORMS.items() if p.available()]


def compiler_version(platform):
    """``<compiler> <version>`` of an installed platform compiler (for the documentation)."""
    p = PLATFORMS[platform]
    out = subprocess.run([p.compiler, "-dumpversion"], capture_output=True, text=True)
    return f"{p.compiler} {out.stdout.strip()}" if out.returncode == 0 else p.compiler


class BuildError(ComputationError, RuntimeError):
    """Compiling or packaging an FMU failed."""


def fmi_header_dir():
    """Directory of the FMI 2 / FMI 3 headers shipped with fmpy."""
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise BuildError(f"fmpy's FMI headers not found in {d}")
    return d


def runtime_dir():
    """Directory of the hand-written C runtime (package data)."""
    return Path(str(resources.files("fingersim.export.fmu").joinpath("runtime")))


def _platforms(names):
    if isinstance(names, str):
        names = [names]
    names = list(dict.fromkeys(names))
    for n in names:
        if n not in PLATFORMS:
            raise BuildError(f"unknown platform {n!r}; known: {', '.join(PLATFORMS)}")
        if not PLATFORMS[n].available():
            p = PLATFORMS[n]
            raise BuildError(f"no compiler for platform {n}: {', '.join(p.missing())} not found "
                             f"(Debian package(s) {p.package})")
    if not names:
        raise BuildError("no platform to build for")
    return [PLATFORMS[n] for n in names]


def build_fmu(model: Model, fmi_version: int, fmu_path, platforms=("linux64",)) -> Path:
    """Build an FMU (Model Exchange and Co-Simulation, binaries plus C sources).

    Parameters
    ----------
    model : Model
        The model definition (e.g. ``fingersim.build("DCMotor")``).
    fmi_version : int
        2 or 3.
    fmu_path : str or path-like
        The ``.fmu`` file to write (folders are created; written atomically).
    platforms : sequence of str
        The binaries to compile (keys of :data:`PLATFORMS`, e.g. ``"linux64"``,
        ``"win64"``, ``"aarch64-linux"``); their compilers must be installed.
        A platform that the FMI version does not define (aarch64-linux in
        FMI 2) is left out. The compilers run side by side.

    Returns
    -------
    pathlib.Path
        The written FMU.

    Raises
    ------
    BuildError
        A compiler failed (the message carries its log).
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    targets = [p for p in _platforms(platforms) if p.supports(fmi_version)]
    if not targets:
        raise BuildError(f"FMI {fmi_version} defines none of the platforms {', '.join(platforms)}")
    fmu_path = Path(fmu_path)
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fingersim_{model.name}_") as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        system, fvars = symbolic_system(model), fmi_variables(model)   # once per FMU
        generated = generate_c(model, src, system, fvars)
        rt = runtime_dir()
        for name in RUNTIME_COMMON + [RUNTIME_API[fmi_version]]:
            shutil.copy(rt / name, src / name)
        sources = RUNTIME_COMMON + [RUNTIME_API[fmi_version]] + generated
        c_files = [s for s in sources if s.endswith(".c")]
        jobs = []
        for p in targets:
            bindir = root / "binaries" / p.folders[fmi_version]
            bindir.mkdir(parents=True)
            cmd = p.command([src / c for c in c_files], [fmi_header_dir(), src],
                            bindir / f"{model.name}{p.suffix}")
            jobs.append((p, cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                  text=True)))
        failures = []
        for p, cmd, proc in jobs:
            _, err = proc.communicate()
            if proc.returncode != 0:
                failures.append(f"compiling {model.name} (FMI {fmi_version}) for {p.name} failed:\n"
                                + " ".join(cmd) + "\n" + err[-4000:])
        if failures:
            raise BuildError("\n".join(failures))
        (root / "modelDescription.xml").write_text(
            model_description(model, fmi_version, sources=c_files, system=system, fvars=fvars))
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(build_description(model, c_files))
        doc = root / "documentation"
        doc.mkdir()
        built = [(p, compiler_version(p.name)) for p in targets]
        (doc / "index.html").write_text(fmu_documentation(model, fmi_version, built, fvars))
        tmp_zip = fmu_path.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(root).as_posix())
        tmp_zip.replace(fmu_path)
    return fmu_path
