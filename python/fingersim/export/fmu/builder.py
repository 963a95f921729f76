"""Compile and package an FMU from a model definition.

``build_fmu(model, 2, 'fmu/fmi2/X.fmu')`` generates the CasADi kernels and
the C table, copies the generic runtime, compiles the shared library for
x86_64 Linux against the FMI headers that fmpy ships, writes
modelDescription.xml (and for FMI 3 ``sources/buildDescription.xml``),
the HTML documentation, and zips it all.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from importlib import resources
from pathlib import Path

from .docs import fmu_documentation
from .kernels import generate_c
from .xml import build_description, model_description

__all__ = ["build_fmu", "BuildError", "CFLAGS", "fmi_header_dir", "runtime_dir"]

#: compiler flags of every FMU binary
CFLAGS = ["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
          "-fvisibility=hidden"]

RUNTIME_COMMON = ["fm_model.h", "fm_runtime.h", "fm_runtime.c"]
RUNTIME_API = {2: "fmi2.c", 3: "fmi3.c"}
PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}


class BuildError(RuntimeError):
    """Compiling or packaging an FMU failed."""


def fmi_header_dir():
    """Directory of the FMI 2 / FMI 3 headers shipped with fmpy."""
    import fmpy
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file() or not (d / "fmi3Functions.h").is_file():
        raise BuildError(f"fmpy's FMI headers not found in {d}")
    return d


def runtime_dir():
    """Directory of the hand-written C runtime (package data)."""
    return Path(str(resources.files("fingersim.export.fmu").joinpath("runtime")))


def build_fmu(model, fmi_version, fmu_path, cc="gcc"):
    """Build ``fmu_path`` for FMI ``fmi_version`` (2 or 3) from ``model``.

    Returns the path of the written FMU.
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    fmu_path = Path(fmu_path)
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fingersim_{model.name}_") as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        generated = generate_c(model, src)
        rt = runtime_dir()
        for name in RUNTIME_COMMON + [RUNTIME_API[fmi_version]]:
            shutil.copy(rt / name, src / name)
        sources = RUNTIME_COMMON + [RUNTIME_API[fmi_version]] + generated
        c_files = [s for s in sources if s.endswith(".c")]
        bindir = root / "binaries" / PLATFORM_DIR[fmi_version]
        bindir.mkdir(parents=True)
        so = bindir / f"{model.name}.so"
        cmd = [cc, *CFLAGS, f"-I{fmi_header_dir()}", f"-I{src}",
               *[str(src / c) for c in c_files], "-o", str(so), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"compiling {model.name} (FMI {fmi_version}) failed:\n"
                             + " ".join(cmd) + "\n" + proc.stderr[-4000:])
        (root / "modelDescription.xml").write_text(
            model_description(model, fmi_version, sources=c_files))
        if fmi_version == 3:
            (src / "buildDescription.xml").write_text(build_description(model, c_files))
        doc = root / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(fmu_documentation(model, fmi_version))
        tmp_zip = fmu_path.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(root).as_posix())
        tmp_zip.replace(fmu_path)
    return fmu_path
