"""Properties every built FMU must have, for every model, FMI version and interface."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fingersim.catalog import MODELS
from fmi_driver import assert_refused_in_error_state, Driver, ERROR, OK, status_of

CASES = [(m, v) for m in MODELS for v in (2, 3)]
#: models with discrete-time states are Co-Simulation only
CS_ONLY = {m for m, build in MODELS.items() if build().discretes}
KIND_CASES = [(m, v, k) for m, v in CASES for k in ("CS", "ME") if k == "CS" or m not in CS_ONLY]


def _path(fmu_dir, model, version):
    return Path(fmu_dir) / f"fmi{version}" / f"{model}.fmu"


@pytest.mark.parametrize("model,version", CASES)
def test_validates_clean(fmu_dir, model, version):
    path = _path(fmu_dir, model, version)
    assert validate_fmu(str(path)) == []
    fmpy_cli = Path(sys.executable).with_name("fmpy")
    out = subprocess.run([str(fmpy_cli), "validate", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "no problems found" in out.stdout.lower(), out.stdout


@pytest.mark.parametrize("model,version", CASES)
def test_layout_sources_and_both_interfaces(fmu_dir, model, version):
    import zipfile
    path = _path(fmu_dir, model, version)
    md = read_model_description(str(path))
    assert md.coSimulation is not None
    assert (md.modelExchange is None) == (model in CS_ONLY)
    from fingersim.export.fmu.builder import PLATFORMS, available_platforms
    names = zipfile.ZipFile(path).namelist()
    assert f"binaries/{'linux64' if version == 2 else 'x86_64-linux'}/{model}.so" in names
    # `fingersim build` compiles for every platform whose compiler is installed
    for p in map(PLATFORMS.get, available_platforms()):
        if p.supports(version):
            assert f"binaries/{p.folders[version]}/{model}{p.suffix}" in names
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} \
        <= {p.folders[version] for p in PLATFORMS.values() if p.supports(version)}
    for f in ("fm_runtime.c", f"fmi{version}.c", f"{model}_kernels.c", f"{model}_model.c"):
        assert f"sources/{f}" in names
    if version == 3:
        assert "sources/buildDescription.xml" in names
    # FMI 2 <SourceFiles> / FMI 3 buildDescription.xml list every C file shipped
    listed = {f for b in md.buildConfigurations for s in b.sourceFileSets for f in s.sourceFiles}
    shipped = {n.split("/")[-1] for n in names if n.startswith("sources/") and n.endswith(".c")}
    assert listed == shipped
    assert md.defaultExperiment is not None


@pytest.mark.parametrize("model,version", CASES)
def test_sources_compile_standalone(fmu_dir, model, version, tmp_path):
    """An importer can rebuild the binary from the FMU's sources alone."""
    import zipfile
    from fingersim.export.fmu.builder import CFLAGS, fmi_header_dir
    zipfile.ZipFile(_path(fmu_dir, model, version)).extractall(tmp_path)
    src = tmp_path / "sources"
    cfiles = sorted(str(p) for p in src.glob("*.c"))
    so = tmp_path / "rebuilt.so"
    r = subprocess.run(["gcc", *CFLAGS, f"-I{fmi_header_dir()}", f"-I{src}", *cfiles, "-o", str(so), "-lm"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    nm = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True).stdout
    exported = {line.split()[-1] for line in nm.splitlines() if " T " in line}
    header = (fmi_header_dir() / f"fmi{version}Functions.h").read_text()
    import re
    declared = set(re.findall(rf"FMI{version}_Export\s+(fmi{version}\w+)TYPE", header))
    declared = {d for d in declared}
    assert declared, "no declarations parsed"
    missing = declared - exported
    assert not missing, f"not exported: {sorted(missing)}"
    assert exported <= declared, f"extra exported symbols: {sorted(exported - declared)}"


def _float_vars(md, causality):
    return [v for v in md.modelVariables if v.causality == causality and v.type in ("Real", "Float64")]


@pytest.mark.parametrize("model,version,kind", KIND_CASES)
def test_nan_input_and_parameter_rejected_with_message(fmu_dir, model, version, kind):
    path = _path(fmu_dir, model, version)
    md = read_model_description(str(path))
    d = Driver(path, kind)
    try:
        params = _float_vars(md, "parameter")
        assert status_of(lambda: d.set(**{params[0].name: math.nan})) == ERROR
        assert "not finite" in d.last_message() and params[0].name in d.last_message()
        # an Error takes the instance into the error state; Reset leads out of it
        assert status_of(lambda: d.init(0.0)) == ERROR
        d.reset()
        inputs = _float_vars(md, "input")
        if inputs:
            assert status_of(lambda: d.set(**{inputs[0].name: math.inf})) == ERROR
            assert "not finite" in d.last_message()
            d.reset()
        d.init(0.0)
        if inputs:
            assert status_of(lambda: d.set(**{inputs[0].name: math.nan})) == ERROR
            assert "not finite" in d.last_message()
            assert_refused_in_error_state(d)
            d.reset()
            d.init(0.0)
            d.set(**{inputs[0].name: inputs[0].start})
        outs = [v.name for v in md.modelVariables if v.causality == "output"]
        assert all(np.isfinite(d.get(*outs)))
    finally:
        d.free()


@pytest.mark.parametrize("model,version", [c for c in CASES if c[0] in CS_ONLY])
def test_cs_only_model_refuses_model_exchange(fmu_dir, model, version):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model
    path = _path(fmu_dir, model, version)
    md = read_model_description(str(path))
    d = extract(str(path))
    messages = []
    if version == 2:
        from fingersim.fmi import fmi2_callbacks
        fmu = FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier=model, instanceName="me")
        cb = fmi2_callbacks(lambda st, cat, msg: messages.append(msg))
        with pytest.raises(Exception, match="nstantiate"):
            fmu.instantiate(callbacks=cb)
    else:
        fmu = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=model, instanceName="me")
        with pytest.raises(Exception, match="nstantiate"):
            fmu.instantiate(loggingOn=True, logMessage=lambda env, st, cat, msg: messages.append(msg.decode()))
    assert any("Co-Simulation only" in m for m in messages), messages


@pytest.mark.parametrize("model,version", CASES)
def test_out_of_sequence_and_bad_step(fmu_dir, model, version):
    path = _path(fmu_dir, model, version)
    d = Driver(path, "CS")
    try:
        # doStep before initialization: illegal in state instantiated
        assert status_of(lambda: d.step(0.0, 1e-3)) == ERROR
        assert "called in state instantiated" in d.last_message()
        d.reset()
        d.init(0.0)
        start = d.get_state()
        # each rejected step leaves the instance in the error state (refusing the
        # next step) until an FMU state taken before is restored
        for t, h, what in ((0.0, 0.0, "step"), (0.0, -1e-3, "step"), (0.5, 1e-3, "0.5")):
            assert status_of(lambda: d.step(t, h)) == ERROR
            assert what in d.last_message().lower()
            assert_refused_in_error_state(d)
            d.set_state(start)
        assert status_of(lambda: d.step(0.0, 1e-3)) == OK
        d.free_state(start)
    finally:
        d.free()


@pytest.mark.parametrize("model,version", CASES)
def test_unknown_value_reference(fmu_dir, model, version):
    path = _path(fmu_dir, model, version)
    d = Driver(path, "CS")
    try:
        d.init(0.0)
        bad = max(d.vr.values()) + 100
        call = (lambda: d.fmu.getReal([bad])) if version == 2 else (lambda: d.fmu.getFloat64([bad]))
        assert status_of(call) == ERROR
        assert str(bad) in d.last_message()
    finally:
        d.free()


def _set_states(d, x):
    import ctypes
    x = np.ascontiguousarray(x, dtype=float)
    d.fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(x))


@pytest.mark.parametrize("model,version,kind", KIND_CASES)
def test_directional_derivatives_match_finite_differences(fmu_dir, model, version, kind):
    """d(derivatives, outputs) / d(states, inputs) against central differences.

    ME perturbs states (fmiSetContinuousStates) and inputs; CS perturbs inputs
    (its states are not settable from outside).
    """
    path = _path(fmu_dir, model, version)
    md = read_model_description(str(path))
    states = [v.derivative.name for v in md.modelVariables if v.derivative is not None]
    derivs = [v.name for v in md.modelVariables if v.derivative is not None]
    inputs = [v.name for v in _float_vars(md, "input")]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    knowns = (states if kind == "ME" else []) + inputs
    unknowns = derivs + outputs
    if not knowns:
        pytest.skip("no knowns to perturb")
    d = Driver(path, kind)
    try:
        # inputs strictly inside their bounds (a start value may sit on a bound)
        inner = {}
        for v in _float_vars(md, "input"):
            lo = float(v.min) if v.min is not None else -np.inf
            hi = float(v.max) if v.max is not None else np.inf
            if np.isfinite(lo) and np.isfinite(hi):
                inner[v.name] = lo + 0.37 * (hi - lo)
        if inner:
            d.set(**inner)
        d.init(0.0)
        if kind == "CS":
            d.step(0.0, 0.05)  # away from the start point
        base = np.array(d.get(*knowns))
        rng = np.random.default_rng(1)
        seed = rng.normal(size=len(knowns)) * np.maximum(np.abs(base), 1e-2)
        dd = np.array(d.directional(unknowns, knowns, list(seed)))

        def at(eps):
            vals = base + eps * seed
            if kind == "ME" and states:
                _set_states(d, vals[:len(states)])
            if inputs:
                d.set(**dict(zip(inputs, vals[len(knowns) - len(inputs):])))
            return np.array(d.get(*unknowns))

        # fourth-order central differences: truncation ~h^4, and the Newton
        # tolerance of implicit unknowns (~1e-13) amplified only by 1/h
        h = 1e-4 / np.max(np.abs(seed) / np.maximum(np.abs(base), 1e-2))
        # differences first: an output that does not depend on the knowns gives exactly 0
        # (summing -a + 8a - 8a + a leaves a rounding residue of a nonzero a)
        fd = (8 * (at(h) - at(-h)) - (at(2 * h) - at(-2 * h))) / (12 * h)
        at(0.0)
        scale = np.max(np.abs(fd)) + 1e-300
        rel = np.abs(dd - fd) / np.maximum(np.abs(fd), 1e-3 * scale)
        bad = {u: (a, b) for u, a, b, r in zip(unknowns, dd, fd, rel) if r >= 1e-6}
        assert not bad, bad
        if version == 3:
            # the adjoint is the transpose of the directional derivative: <w, J v> = <J^T w, v>
            w = rng.normal(size=len(unknowns))
            adj = np.array(d.adjoint(unknowns, knowns, list(w)))
            assert np.dot(w, dd) == pytest.approx(np.dot(adj, seed), rel=1e-10, abs=1e-14)
    finally:
        d.free()


@pytest.mark.parametrize("model,version", CASES)
def test_state_get_set_serialize_round_trip_bit_exact(fmu_dir, model, version):
    path = _path(fmu_dir, model, version)
    md = read_model_description(str(path))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    h = float(md.defaultExperiment.stepSize or 1e-3)
    d = Driver(path, "CS")
    try:
        d.init(0.0)
        t = 0.0
        for _ in range(10):
            d.step(t, h)
            t += h
        s = d.get_state()
        blob = d.serialize(s)
        run1 = []
        for k in range(20):
            d.step(t + k * h, h)
            run1.append(d.get(*outs))
        d.set_state(s)
        run2 = []
        for k in range(20):
            d.step(t + k * h, h)
            run2.append(d.get(*outs))
        assert np.array_equal(np.array(run1), np.array(run2))
        s2 = d.deserialize(blob)
        d.set_state(s2)
        run3 = []
        for k in range(20):
            d.step(t + k * h, h)
            run3.append(d.get(*outs))
        assert np.array_equal(np.array(run1), np.array(run3))
        # a corrupted blob is rejected with a message
        bad = b"XXXXXXX" + blob[7:]
        assert status_of(lambda: d.deserialize(bad)) == ERROR
        d.free_state(s)
        d.free_state(s2)
    finally:
        d.free()
