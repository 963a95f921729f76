"""Running FMUs and SSP archives in importers other than fmpy, for the tests
(shared by the interoperability tests and the exoskeleton study's tests)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def libcosim(spec, tmp_path, timeout=300):
    """Run ``spec`` (see tests/libcosim_run.py) in a subprocess; (returncode, stderr, results)."""
    sp = tmp_path / "spec.json"
    out = tmp_path / "out.npz"
    sp.write_text(json.dumps(spec))
    proc = subprocess.run([sys.executable, str(HERE / "libcosim_run.py"), str(sp), str(out)],
                          capture_output=True, text=True, timeout=timeout)
    res = dict(np.load(out)) if proc.returncode == 0 and out.is_file() else None
    return proc.returncode, proc.stderr, res


def deviation(a, b):
    """max |a - b| relative to the range of b (floor: 1e-12 of its magnitude, else 1e-300)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    rng = np.ptp(b)
    if rng == 0:
        rng = max(1e-12 * np.max(np.abs(b)), 1e-300)
    return float(np.max(np.abs(a - b)) / rng)


def container(ssp, out_dir, h, bindings):
    """An fmucontainer FMU of an SSP archive. fmu-manipulation-toolbox 2.0 reads
    the components and links of an SSP but none of its ParameterBindings (an
    importer limitation, in the compatibility table); ``bindings`` are given to
    the container as its start values, read from the archive by the project."""
    from fmu_manipulation_toolbox.assembly import Assembly
    out_dir.mkdir(parents=True, exist_ok=True)
    local = out_dir / Path(ssp).name
    local.write_bytes(Path(ssp).read_bytes())
    a = Assembly(local.name, fmu_directory=out_dir, default_step_size=h)
    for inst, values in bindings.items():
        for var, val in values.items():
            a.root.add_start_value(f"{local.stem}.dir/{inst}.fmu", var, repr(val))
    a.make_fmu()
    return out_dir / (local.stem + ".fmu")
