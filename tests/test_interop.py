"""Interoperability with importers other than fmpy (issue 9, item 5).

- libcosim (PyPI ``libcosimpy``): every FMI 2 Co-Simulation FMU alone
  against fmpy, and systems against the project's master. libcosim runs in a
  subprocess (tests/libcosim_run.py): it refuses FMI 3 and then crashes the
  process, a bug of its own recorded in fmu/README.md.
- fmu-manipulation-toolbox: ``fmutool -check`` on every FMU, and an
  fmucontainer built from an SSP archive of a loop.

The measured deviations are the ones in fmu/README.md's compatibility
table (fingersim.export.fmu.docs.COMPATIBILITY); each test asserts the
issue's bound and prints what it measured.
"""

import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from fingersim import cosim
from fingersim.catalog import MODELS

from importers import container, deviation, libcosim

HERE = Path(__file__).resolve().parent
BUILT = {name: build() for name, build in MODELS.items()}


def _path(fmu_dir, model, version):
    return Path(fmu_dir) / f"fmi{version}" / f"{model}.fmu"


@pytest.mark.parametrize("model", list(MODELS))
def test_libcosim_runs_every_fmi2_cs_fmu_like_fmpy(fmu_dir, model, tmp_path):
    """Each FMU alone over its default experiment, inputs at their start values:
    every output within 1e-9 of its range of fmpy's run (rows t > 0; libcosim's
    observer reports the state after each step)."""
    mod = BUILT[model]
    path = _path(fmu_dir, model, 2)
    md = read_model_description(str(path))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    h = mod.step_size
    stop = mod.stop_time
    rc, err, res = libcosim({"step": h, "stop": stop, "record": [f"m.{o}" for o in outs],
                             "slaves": [{"name": "m", "path": str(path)}]}, tmp_path)
    assert rc == 0, err
    ref = fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=h, output=outs)
    n = len(res["time"])
    assert len(ref) == n and np.allclose(ref["time"], res["time"], rtol=0, atol=1e-12)
    worst = max((deviation(res[f"m.{o}"][1:], ref[o][1:]), o) for o in outs)
    print(f"libcosim vs fmpy, {model}: worst output {worst[1]} at {worst[0]:.1e} of its range")
    assert worst[0] <= 1e-9, worst


def test_libcosim_refuses_fmi3_a_known_importer_bug(fmu_dir, tmp_path):
    """libcosimpy 0.0.6 does not load FMI 3 ("Unsupported FMI version") and then
    crashes: recorded in the compatibility table. If this starts to pass, the
    table is out of date."""
    path = _path(fmu_dir, "DCMotor", 3)
    rc, err, res = libcosim({"step": 1e-3, "stop": 0.01, "record": ["m.current"],
                             "slaves": [{"name": "m", "path": str(path)}]}, tmp_path)
    assert rc != 0 and res is None


#: integrator tolerance of the chain's forward dynamics (see the chain test)
CHAIN_RTOL = 1e-12


def _chain(fmu_dir):
    s = cosim.System()
    tau = {"tau_mcp": -0.02, "tau_pip": -0.01, "tau_dip": -0.005}
    s.add_fmu("fd", _path(fmu_dir, "FingerDynamics", 2), start_values=dict(tau, cs_rtol=CHAIN_RTOL))
    s.add_fmu("inv", _path(fmu_dir, "FingerInverseDynamics", 2))
    conns = []
    for j in ("mcp", "pip", "dip"):
        for q in ("theta", "omega", "domega"):
            conns.append((f"fd.{q}_{j}", f"inv.{q}_{j}"))
            s.connect(*conns[-1])
    return s, tau, conns


def _spec_of(fmu_dir, slaves, conns, record, h, stop):
    return {"step": h, "stop": stop, "record": record, "connections": [list(c) for c in conns],
            "slaves": [{"name": n, "path": str(p), "start": sv} for n, p, sv in slaves]}


def test_libcosim_forward_into_inverse_dynamics_chain_matches_the_master(fmu_dir, tmp_path):
    """Under constant torques (theta_pip leaves its bound 0 at once) the chain
    runs in libcosim as in the master, with libcosim's one step of delay on
    each connection (Jacobi: the inputs at t_k are the outputs at t_(k-1)).
    libcosim passes doStep the step as a
    difference of its integer-nanosecond times (0.48 - 0.479 is not 1e-3), so
    the adaptive integrator takes other internal steps: the states agree to
    the integrator's tolerance (cs_rtol = 1e-12 here: bound 1e-9 of each
    signal's range). The accelerations domega are the stiff right-hand side
    (damping over inertia, c3 / I3 ~ 2e5 1/s, times the state deviation):
    bound 1e-6 of their range. In libcosim's own run the inverse dynamics
    gives back the applied torques to 1e-9 (the chain is consistent)."""
    s, tau, conns = _chain(fmu_dir)
    h, stop = 1e-3, 0.5
    rec = [c for conn in conns for c in conn] + [f"inv.tau_{j}" for j in ("mcp", "pip", "dip")]
    master = s.run(stop, h, record=rec, progress=False)
    rc, err, res = libcosim(_spec_of(fmu_dir, [("fd", _path(fmu_dir, "FingerDynamics", 2),
                                                dict(tau, cs_rtol=CHAIN_RTOL)),
                                               ("inv", _path(fmu_dir, "FingerInverseDynamics", 2), {})],
                                     conns, rec, h, stop), tmp_path)
    assert rc == 0, err
    dev = {a: deviation(res[a][1:], master[a][1:]) for a, _ in conns}
    # libcosim hands a connection's value over after each step (Jacobi): the
    # inverse dynamics' inputs at row k are the forward outputs of row k - 1
    dev.update({b: deviation(res[b][2:], master[b][1:-1]) for _, b in conns})
    states = max(v for k, v in dev.items() if ".domega" not in k)
    accel = max(v for k, v in dev.items() if ".domega" in k)
    torque = max(np.max(np.abs(res[f"inv.tau_{j}"][1:] - tau[f"tau_{j}"])) / abs(tau[f"tau_{j}"])
                 for j in ("mcp", "pip", "dip"))
    print(f"libcosim chain vs master: states {states:.1e}, accelerations {accel:.1e} of their "
          f"range; recovered torques {torque:.1e} relative")
    assert states <= 1e-9 and accel <= 1e-6 and torque <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_fmutool_check_is_clean(fmu_dir, version, tmp_path):
    """fmu-manipulation-toolbox's checker on every FMU (it validates the
    modelDescription against the FMI schema and its own rules)."""
    exe = Path(sys.executable).with_name("fmutool")
    problems = {}
    for model in MODELS:
        path = _path(fmu_dir, model, version)
        proc = subprocess.run([str(exe), "-input", str(path), "-check"], capture_output=True,
                              text=True, timeout=120, cwd=tmp_path)
        text = proc.stdout + proc.stderr
        if proc.returncode != 0 or f"compliant with FMI-{version}.0" not in text \
                or f"No semantic error against the FMI-{version} standard" not in text:
            problems[model] = text[-2000:]
    assert not problems, problems


# ---------------------------------------------------------------- the DCMotor -> finger loop, SSP

LOOP = [("ctrl.command", "motor.voltage"), ("motor.omega", "finger.omega"), ("finger.V3", "ctrl.measurement")]
#: bound start values of the loop: the controller's (unconnected) reference input and a
#: solver parameter of the finger; without them the finger would not move (reference 0)
LOOP_STARTS = {"ctrl": {"reference": 0.03}, "finger": {"cs_rtol": 1e-9}}


def _loop(fmu_dir):
    s = cosim.System()
    s.add_fmu("ctrl", _path(fmu_dir, "VelocityController", 2), start_values=LOOP_STARTS["ctrl"])
    s.add_fmu("motor", _path(fmu_dir, "DCMotor", 2))
    s.add_fmu("finger", _path(fmu_dir, "UnderactuatedFinger", 2), start_values=LOOP_STARTS["finger"])
    for a, b in LOOP:
        s.connect(a, b)
    return s


def _loop_spec(fmu_dir, h, stop, record):
    return _spec_of(fmu_dir, [(n, _path(fmu_dir, m, 2), LOOP_STARTS.get(n, {}))
                              for n, m in (("ctrl", "VelocityController"), ("motor", "DCMotor"),
                                           ("finger", "UnderactuatedFinger"))], LOOP, record, h, stop)


def test_libcosim_runs_the_motor_finger_loop_like_the_master(fmu_dir, tmp_path):
    """VelocityController -> DCMotor -> UnderactuatedFinger -> (V3) controller.
    libcosim couples by Jacobi steps (each input lags its source by a step,
    feedthrough outputs are not re-evaluated), the master in feedthrough
    order: the two differ by the first-order coupling error. Over 1 s the
    crank angle and the tip position agree to 2e-3 of their range at h = 1 ms,
    and halving h halves the difference (ratio 1.6 to 2.4)."""
    rec = ["finger.alpha", "finger.X3"]
    dev = {}
    for h in (1e-3, 5e-4):
        master = _loop(fmu_dir).run(1.0, h, record=rec, progress=False)
        rc, err, res = libcosim(_loop_spec(fmu_dir, h, 1.0, rec), tmp_path)
        assert rc == 0, err
        dev[h] = max(deviation(res[k][1:], master[k][1:]) for k in rec)
    ratio = dev[1e-3] / dev[5e-4]
    print(f"libcosim loop vs master: {dev[1e-3]:.1e} (h = 1 ms), {dev[5e-4]:.1e} (0.5 ms), ratio {ratio:.2f}")
    assert dev[1e-3] <= 2e-3 and 1.6 <= ratio <= 2.4


def test_libcosim_applies_the_component_bindings_of_an_ssp_archive(fmu_dir, tmp_path):
    """The archive from System.to_ssp runs in libcosim exactly as the same
    system given to libcosim through its API with the same start values
    (bitwise), so libcosim applies the archive's component-level bindings;
    and the recorded parameter is the bound one."""
    h, stop = 1e-3, 0.5
    rec = ["finger.alpha", "finger.X3", "finger.cs_rtol", "ctrl.reference"]
    ssp = _loop(fmu_dir).to_ssp(tmp_path / "loop.ssp", stop_time=stop, step=h, record=["finger.X3"])
    assert cosim.ssp.bound_start_values(ssp) == LOOP_STARTS
    rc, err, via_ssp = libcosim({"step": h, "stop": stop, "ssp": str(ssp), "record": rec}, tmp_path)
    assert rc == 0, err
    rc, err, via_api = libcosim(_loop_spec(fmu_dir, h, stop, rec), tmp_path)
    assert rc == 0, err
    for k in rec:
        np.testing.assert_array_equal(via_ssp[k][1:], via_api[k][1:], err_msg=k)
    assert via_ssp["finger.cs_rtol"][-1] == 1e-9 and via_ssp["ctrl.reference"][-1] == 0.03


def test_fmpy_runs_the_same_archive_with_the_bindings(fmu_dir, tmp_path):
    """run_ssp applies the archive's component bindings in fmpy: the finger
    tracks the bound reference (0.03 m/s; the default 0 would leave it still)."""
    ssp = _loop(fmu_dir).to_ssp(tmp_path / "loop.ssp", stop_time=1.0, step=1e-3, record=["finger.alpha"])
    res = cosim.run_ssp(ssp)
    assert abs(res["finger.V3"][-1] - 0.03) < 1e-4
    assert res["finger.alpha"][-1] - res["finger.alpha"][0] > 0.1


def test_fmucontainer_of_the_loop_archive_against_the_master(fmu_dir, tmp_path):
    """The container of the loop archive (its links exposed as locals) with the
    archive's bindings: the tip speed V3 ends at the master's value (1e-3
    relative; the coupling transients differ by O(h)). Built from the archive
    alone, the container ignores the bindings and the finger stays still
    (V3 = 0): the importer limitation recorded in the compatibility table."""
    h, stop = 1e-3, 1.0
    master = _loop(fmu_dir).run(stop, h, progress=False)
    ssp = _loop(fmu_dir).to_ssp(tmp_path / "loop.ssp", stop_time=stop, step=h)
    with_b = container(ssp, tmp_path / "with", h, cosim.ssp.bound_start_values(ssp))
    without = container(ssp, tmp_path / "without", h, {})
    r = fmpy.simulate_fmu(str(with_b), stop_time=stop, step_size=h, output_interval=h,
                          output=["finger.V3", "motor.omega"])
    r0 = fmpy.simulate_fmu(str(without), stop_time=stop, step_size=h, output_interval=h, output=["finger.V3"])
    v_end, v_master = r["finger.V3"][-1], master["finger.V3"][-1]
    print(f"fmucontainer loop: V3 at 1 s {v_end:.9g} (master {v_master:.9g}), "
          f"transient {deviation(r['finger.V3'][2:], master['finger.V3'][2:]):.1e} of range; "
          f"without bindings {r0['finger.V3'][-1]:.3g}")
    assert abs(v_end - v_master) <= 1e-3 * abs(v_master)
    assert abs(r0["finger.V3"][-1]) < 1e-6
