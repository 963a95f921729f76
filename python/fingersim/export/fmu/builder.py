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

import os
import shutil
import subprocess
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import fmpy

from ...model import Model
from .docs import fmu_documentation
from .kernels import generate_c
from .symbolic import symbolic_system
from .variables import fmi_variables
from .icon import model_icon
from .xml import build_description, generation_time, model_description
from ...errors import ComputationError

__all__ = ["build_fmu", "build_fmus", "BuildError", "CFLAGS", "WARNING_FLAGS", "Platform", "PLATFORMS",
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


def build_fmu(model: Model, fmi_version: int, fmu_path: str | os.PathLike, platforms: tuple[str, ...] = ("linux64",)) -> Path:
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

    Notes
    -----
    To build several FMUs, use :func:`build_fmus`: it shares the compiled
    runtime and kernels among them.
    """
    return build_fmus([(model, fmi_version, fmu_path)], platforms=platforms)[0]


def _check_version(fmi_version):
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")


def _run(cmd, what):
    """Run one compiler command; a BuildError with its command line and messages if it fails."""
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{what} failed:\n" + " ".join(map(str, cmd)) + "\n" + proc.stderr[-4000:])
    return cmd[cmd.index("-o") + 1]


class _Session:
    """One build of several FMUs: a pool of compiler jobs and the object files they share.

    The runtime's translation units are compiled once per platform
    (``fm_runtime.c``) and once per platform and FMI version (``fmi2.c``,
    ``fmi3.c``); each model's generated units once per platform, whatever
    the number of FMI versions built from it. Every object is compiled with
    the platform's flags (those of a one-command build, which compiles each
    translation unit on its own just the same) and linked into one shared
    library per FMU and platform.
    """

    def __init__(self, tmp, jobs):
        self.tmp = Path(tmp)
        self.compile = ThreadPoolExecutor(jobs)
        self.link = ThreadPoolExecutor(jobs)   # link jobs wait for compile jobs: a pool of their own
        self.objects = {}                      # key -> Future of the object file's path
        self.runtime_src = self.tmp / "runtime"
        self.runtime_src.mkdir()
        rt = runtime_dir()
        for name in RUNTIME_COMMON + list(RUNTIME_API.values()):
            shutil.copy(rt / name, self.runtime_src / name)

    def close(self):
        self.compile.shutdown(wait=True, cancel_futures=True)
        self.link.shutdown(wait=True, cancel_futures=True)

    def object(self, key, platform, source, include_dirs):
        """The future object file of ``source`` for ``platform`` (compiled once per key)."""
        if key not in self.objects:
            obj = self.tmp / "obj" / platform.name / "_".join(map(str, key[1:]))
            obj.parent.mkdir(parents=True, exist_ok=True)
            cmd = [platform.compiler, *WARNING_FLAGS, *platform.flags, *(f"-I{d}" for d in include_dirs),
                   "-c", str(source), "-o", str(obj.with_suffix(".o"))]
            self.objects[key] = self.compile.submit(_run, cmd, f"compiling {source.name} for {platform.name}")
        return self.objects[key]

    def runtime_objects(self, platform, fmi_version):
        inc = [fmi_header_dir(), self.runtime_src]
        return [self.object((platform.name, "runtime", Path(c).stem), platform, self.runtime_src / c, inc)
                for c in RUNTIME_COMMON + [RUNTIME_API[fmi_version]] if c.endswith(".c")]

    def library(self, platform, objects, output, what):
        """Link the future ``objects`` into the shared library ``output`` (a future)."""
        def link():
            objs = [f.result() for f in objects]
            return _run([platform.compiler, *WARNING_FLAGS, *platform.flags, *objs, "-o", str(output),
                         *platform.libs], f"linking {what} for {platform.name}")
        return self.link.submit(link)


def build_fmus(requests, platforms=("linux64",), jobs=None, progress=None):
    """Build several FMUs, sharing the compiled runtime and each model's kernels.

    Parameters
    ----------
    requests : iterable of (Model, int, path)
        ``(model, fmi_version, fmu_path)`` per FMU; the FMUs of one model
        object (for instance its FMI 2 and FMI 3 FMUs) share its generated
        sources, which are generated and compiled once.
    platforms : sequence of str
        Keys of :data:`PLATFORMS` (installed compilers); a platform that an
        FMI version does not define is left out of that version's FMUs.
    jobs : int, optional
        Compiler jobs run side by side (default: the number of CPUs).
    progress : callable, optional
        Called with ``(fmu_path, platform_names)`` as each FMU is written.

    Returns
    -------
    list of Path
        The written FMUs, in the order of ``requests``.

    Raises
    ------
    BuildError
        A compiler failed or an FMI version defines none of the platforms.

    Notes
    -----
    Models are generated one after another in this thread while the
    compilers of the previous ones run; the FMUs are identical in behaviour
    to ones built one by one (the same sources, flags and compilers).
    """
    requests = [(m, v, Path(path)) for m, v, path in requests]
    targets = _platforms(platforms)
    per_version = {}
    for _, v, _ in requests:
        _check_version(v)
        per_version[v] = [p for p in targets if p.supports(v)]
        if not per_version[v]:
            raise BuildError(f"FMI {v} defines none of the platforms {', '.join(platforms)}")
    jobs = jobs or os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="fingersim_build_") as tmp:
        session = _Session(tmp, jobs)
        try:
            pending, generated = [], {}
            for i, (model, v, fmu_path) in enumerate(requests):
                if id(model) not in generated:
                    generated[id(model)] = _generate(session, model, len(generated), per_version)
                pending.append(_stage(session, model, v, fmu_path, i, generated[id(model)],
                                      per_version[v]))
            written = []
            for fmu_path, made, done in pending:
                written.append(done.result())
                if progress:
                    progress(fmu_path, [p.name for p in made])
            return written
        finally:
            session.close()


@lru_cache(maxsize=None)
def _compiler_version_cached(platform):
    return compiler_version(platform)


def _generate(session, model, index, per_version):
    """Generate a model's sources once and queue their compilation for every platform."""
    gen = session.tmp / f"model{index}"
    gen.mkdir()
    system, fvars = symbolic_system(model), fmi_variables(model)
    files = generate_c(model, gen, system, fvars)
    inc = [fmi_header_dir(), session.runtime_src, gen]
    used = {p.name: p for ps in per_version.values() for p in ps}
    objects = {name: [session.object((name, f"model{index}", Path(c).stem), p, gen / c, inc)
                      for c in files if c.endswith(".c")]
               for name, p in used.items()}
    return {"dir": gen, "files": files, "system": system, "fvars": fvars, "objects": objects}


def _stage(session, model, fmi_version, fmu_path, index, gen, targets):
    """Write one FMU's files, queue its libraries; returns (path, platforms, future of the path)."""
    root = session.tmp / f"fmu{index}"
    src = root / "sources"
    src.mkdir(parents=True)
    for name in gen["files"]:
        shutil.copy(gen["dir"] / name, src / name)
    for name in RUNTIME_COMMON + [RUNTIME_API[fmi_version]]:
        shutil.copy(session.runtime_src / name, src / name)
    sources = RUNTIME_COMMON + [RUNTIME_API[fmi_version]] + gen["files"]
    c_files = [s for s in sources if s.endswith(".c")]
    libs = []
    for p in targets:
        bindir = root / "binaries" / p.folders[fmi_version]
        bindir.mkdir(parents=True)
        objs = session.runtime_objects(p, fmi_version) + gen["objects"][p.name]
        libs.append(session.library(p, objs, bindir / f"{model.name}{p.suffix}",
                                    f"{model.name} (FMI {fmi_version})"))
    when = generation_time()
    (root / "modelDescription.xml").write_text(
        model_description(model, fmi_version, sources=c_files, system=gen["system"], fvars=gen["fvars"],
                          generated=when))
    (root / "model.png").write_bytes(model_icon(model, gen["fvars"]))
    if fmi_version == 3:
        (src / "buildDescription.xml").write_text(build_description(model, c_files))
    doc = root / "documentation"
    doc.mkdir()
    built = [(p, _compiler_version_cached(p.name)) for p in targets]
    (doc / "index.html").write_text(fmu_documentation(model, fmi_version, built, gen["fvars"], gen["system"]))

    def package():
        failures = []
        for f in libs:
            try:
                f.result()
            except BuildError as e:
                failures.append(str(e))
        if failures:
            raise BuildError("\n".join(failures))
        fmu_path.parent.mkdir(parents=True, exist_ok=True)
        tmp_zip = fmu_path.with_suffix(".fmu.tmp")
        stamp = when.timetuple()[:6]   # every entry dated like generationDateAndTime
        with zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=stamp)
                    info.external_attr = (0o755 if f.suffix in (".so", ".dll") else 0o644) << 16
                    zf.writestr(info, f.read_bytes(), compress_type=zipfile.ZIP_DEFLATED)
        tmp_zip.replace(fmu_path)
        return fmu_path
    return fmu_path, targets, session.link.submit(package)
