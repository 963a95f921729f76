"""UnderactuatedFinger FMUs: paper tables, agreement with the CasADi model and an
independent reference, bad input, Newton failure inside a step."""


import numpy as np
import pytest

from fingersim.fmurun import INTERFACES, run_fmu
from fingersim.models import linkage
from fingersim.simulate import simulate

from fmi_driver import DISCARD, Driver, ERROR, OK, status_of
from linkage_reference import branches_for, kinematics
from linkage_cases import GEOMETRY_2, omega_dot_fn, omega_fn

POINTS = ("X1", "Y1", "X2", "Y2", "X3", "Y3")
NAME = "UnderactuatedFinger"
STEP = 1e-3
ME_RTOL = 1e-10


@pytest.fixture(scope="module")
def casadi_run():
    grid = np.round(np.arange(0.0, 2.4 + STEP / 2, STEP), 12)
    return simulate(linkage.build(), grid)


@pytest.fixture(scope="module")
def fmu_runs(fmu_dir):
    return {label: run_fmu(fmu_dir / f"fmi{v}" / f"{NAME}.fmu", iface, 2.4, STEP, rtol=ME_RTOL)
            for label, v, iface in INTERFACES}


def _idx(res, times):
    out = []
    for t in times:
        i = int(np.argmin(np.abs(res["time"] - t)))
        assert abs(res["time"][i] - t) < 1e-9
        out.append(i)
    return out


@pytest.mark.parametrize("label", [i[0] for i in INTERFACES])
def test_fmu_reproduces_paper_tables(fmu_runs, label):
    res = fmu_runs[label]
    for number, cols in ((2, POINTS), (3, ("Vx3", "Vy3", "V3")), (4, ("Ax3", "Ay3", "A3"))):
        times, tab = linkage.paper_table(number)
        idx = _idx(res, times)
        for c in cols:
            err = np.max(np.abs(res[c][idx] * 1e3 - tab[c]))
            assert err < 0.02, (label, number, c, err)


@pytest.mark.parametrize("label", [i[0] for i in INTERFACES])
def test_fmu_agrees_with_casadi_model(fmu_runs, casadi_run, label):
    res = fmu_runs[label]
    assert len(res) == len(casadi_run)
    assert np.allclose(res["time"], casadi_run["time"], atol=1e-12)
    # CS at a 1 ms step: the state integrates exactly; ME: the CVode tolerance
    bound = 1e-9 if "CS" in label else 1e-8
    for c in POINTS:
        assert np.max(np.abs(res[c] - casadi_run[c])) < bound, (label, c)
    for c in ("Vx3", "Vy3", "Ax3", "Ay3", "J3x", "J3y"):
        scale = np.max(np.abs(casadi_run[c]))
        assert np.max(np.abs(res[c] - casadi_run[c])) < (1e-9 if "CS" in label else 1e-7) * scale, (label, c)


@pytest.mark.parametrize("version", [2, 3])
def test_second_geometry_and_time_varying_omega_against_independent_reference(fmu_dir, version):
    """CS loop at 10 ms with omega(t), omega_dot(t) set before each step (held over it)."""
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        d.set(**{k: v * 1e-3 for k, v in GEOMETRY_2.items()})
        h, n = 0.01, 240
        t = 0.0
        d.set(omega=omega_fn(0.0), omega_dot=omega_dot_fn(0.0))
        d.init(0.0)
        names = ["alpha"] + list(POINTS) + ["V" + c[0].lower() + c[1] for c in POINTS] + \
                ["A" + c[0].lower() + c[1] for c in POINTS] + ["J3x", "J3y"]
        rows = []
        for k in range(n + 1):
            t = k * h
            d.set(omega=omega_fn(t), omega_dot=omega_dot_fn(t))
            rows.append(d.get(*names))
            if k < n:
                assert status_of(lambda: d.step(t, h)) == OK
        fmu = np.array(rows)
    finally:
        d.free()
    g = {k: v * 1e-3 for k, v in GEOMETRY_2.items()}
    _, t2 = linkage.paper_table(2)
    alpha = linkage.ALPHA0
    br = branches_for(alpha, g, np.array([t2[c][0] for c in POINTS]) * 1e-3)
    ref = []
    for k in range(n + 1):
        t = k * h
        q, v, a, J = kinematics(alpha, omega_fn(t), omega_dot_fn(t), g, br)
        ref.append(np.concatenate([[alpha], q, v, a, J[4:6]]))
        alpha += omega_fn(t) * h
    ref = np.array(ref)
    for j, nm in enumerate(names):
        scale = np.max(np.abs(ref[:, j]))
        assert np.max(np.abs(fmu[:, j] - ref[:, j])) <= 1e-6 * scale, nm


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_geometry_that_cannot_assemble_names_the_constraint(fmu_dir, version, kind):
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", kind)
    try:
        d.set(L2=0.2)
        assert status_of(lambda: d.init(0.0)) == ERROR
        text = " ".join(d.messages())
        assert "residual" in text and "(L" in text, text
    finally:
        d.free()


@pytest.mark.parametrize("version", [2, 3])
def test_non_positive_length(fmu_dir, version):
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        assert status_of(lambda: d.set(L13=-0.01)) == ERROR
        assert "L13" in d.last_message() and "minimum" in d.last_message()
        d.fmu.reset()   # out of the error state
        d.set(L1=0.0)
        assert status_of(lambda: d.init(0.0)) == ERROR
        assert any("L1 must be positive" in m for m in d.messages()), d.messages()
    finally:
        d.free()


@pytest.mark.parametrize("version", [2, 3])
def test_newton_failure_in_a_step_discards_and_instance_recovers(fmu_dir, version):
    """With L2 = 25 mm the linkage assembles at the start but not past alpha ~ 1.3 rad."""
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        d.set(L2=0.025)
        d.init(0.0)
        t, h = 0.0, 0.1
        saved = None
        status = OK
        while t < 2.4 and status == OK:
            if saved is not None:
                d.free_state(saved)
            saved = d.get_state()
            alpha_before = d.get1("alpha")
            status = status_of(lambda: d.step(t, h))
            if status == OK:
                t += h
        assert status == DISCARD, "expected a discarded step"
        assert any("residual" in m for m in d.messages())
        d.set_state(saved)
        assert d.get1("alpha") == alpha_before
        d.set(omega=0.0)
        assert status_of(lambda: d.step(t, h)) == OK
        assert d.get1("alpha") == pytest.approx(alpha_before, abs=1e-15)
        d.free_state(saved)
    finally:
        d.free()
