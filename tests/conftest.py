"""Shared fixtures: the built FMUs, rebuilt here whenever they are stale.

An FMU is stale when it is missing or when what the generator writes now
differs from what the FMU carries: the generated C (kernels and table), the
C runtime and modelDescription.xml. So a change of a model definition, of
the generator or of the runtime rebuilds exactly the FMUs it affects, and a
plain ``pytest`` never tests an old build.
"""

import datetime as dt
import re
import tempfile
import zipfile
from pathlib import Path

import pytest

from fingersim.catalog import MODELS, build
from fingersim.export.fmu.builder import (PLATFORMS, RUNTIME_API, RUNTIME_COMMON, available_platforms, build_fmus,
                                         runtime_dir)
from fingersim.export.fmu.kernels import generate_c
from fingersim.export.fmu.symbolic import symbolic_system
from fingersim.export.fmu.variables import fmi_variables
from fingersim.export.fmu.xml import model_description

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "fmu"


def _expected_sources(model):
    """The generated C files of ``model``: dict file name -> bytes (one code generation)."""
    system, fvars = symbolic_system(model), fmi_variables(model)
    with tempfile.TemporaryDirectory() as tmp:
        names = generate_c(model, tmp, system, fvars)
        files = {n: (Path(tmp) / n).read_bytes() for n in names}
    return files, system, fvars


def stale_reason(path, model, version, generated, platforms=("linux64",)):
    """Why the FMU at ``path`` does not match the current sources (None if it does).

    ``platforms``: the binaries it must carry.
    """
    if not path.is_file():
        return "missing"
    files, system, fvars = generated
    runtime = RUNTIME_COMMON + [RUNTIME_API[version]]
    c_files = [s for s in runtime + list(files) if s.endswith(".c")]
    want = {f"sources/{n}": b for n, b in files.items()}
    want.update({f"sources/{n}": (runtime_dir() / n).read_bytes() for n in runtime})
    try:
        with zipfile.ZipFile(path) as z:
            # the FMU's own generation time: only what the generator writes from the model counts
            stamp = re.search(rb'generationDateAndTime="([^"]*)"', z.read("modelDescription.xml"))
            when = (dt.datetime.strptime(stamp.group(1).decode(), "%Y-%m-%dT%H:%M:%SZ")
                    .replace(tzinfo=dt.timezone.utc) if stamp else None)
            want["modelDescription.xml"] = model_description(model, version, sources=c_files, system=system,
                                                             fvars=fvars, generated=when).encode()
            have = set(z.namelist())
            for p in platforms:
                if not PLATFORMS[p].supports(version):
                    continue
                binary = f"binaries/{PLATFORMS[p].folders[version]}/{model.name}{PLATFORMS[p].suffix}"
                if binary not in have:
                    return f"no {p} binary"
            if "model.png" not in have:
                return "no model.png"
            for name, data in want.items():
                if name not in have or z.read(name) != data:
                    return f"{name} changed"
    except (zipfile.BadZipFile, KeyError, ValueError):
        return "not a zip file with a modelDescription.xml"
    return None


def ensure_fmus(fmu_dir=FMU_DIR, names=None):
    """Build every catalog FMU (FMI 2 and 3) that is missing or stale; return the rebuilt paths."""
    todo = []
    platforms = available_platforms()
    for name in names or MODELS:
        model = build(name)
        generated = _expected_sources(model)
        for v in (2, 3):
            p = Path(fmu_dir) / f"fmi{v}" / f"{name}.fmu"
            if stale_reason(p, model, v, generated, platforms):
                todo.append((model, v, p))
    # one batch: the runtime and each model's kernels compiled once
    return build_fmus(todo, platforms=platforms) if todo else []


@pytest.fixture(scope="session")
def fmu_dir():
    ensure_fmus(FMU_DIR)
    return FMU_DIR
