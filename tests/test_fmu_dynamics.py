"""FingerDynamics FMU: energy conservation and dissipation inside the FMU's own
co-simulation integrator, and its bad-input errors."""

import math

import numpy as np
import pytest

from fingersim.models import finger_dynamics as fd

from fmi_driver import Driver, ERROR, OK, status_of

NAME = "FingerDynamics"
JOINTS = ("mcp", "pip", "dip")


def _swing(fmu_dir, version, params, rtol, t_end=1.0, h=1e-3):
    """Kick the finger with a 20 ms torque pulse, then let it swing free; return
    times, energy T+U and dissipated work from the recorded states."""
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        d.set(**params, cs_rtol=rtol)
        d.init(0.0)
        th_names = [f"theta_{j}" for j in JOINTS]
        om_names = [f"omega_{j}" for j in JOINTS]
        rows = []
        n = int(round(t_end / h))
        for k in range(n + 1):
            t = k * h
            kick = t < 0.02
            d.set(tau_mcp=-2e-4 if kick else 0.0, tau_pip=-1e-4 if kick else 0.0,
                  tau_dip=5e-5 if kick else 0.0)
            rows.append([t] + d.get(*th_names, *om_names))
            if k < n:
                assert status_of(lambda: d.step(t, h)) == OK
        data = np.array(rows)
    finally:
        d.free()
    ef = fd.energy_functions(params)
    E = np.array([float(ef(theta=r[1:4], omega=r[4:7])["T"] + ef(theta=r[1:4], omega=r[4:7])["Ug"]
                        + ef(theta=r[1:4], omega=r[4:7])["Uk"]) for r in data])
    return data, E


@pytest.mark.parametrize("version", [2, 3])
def test_free_swing_conserves_energy_in_the_fmu(fmu_dir, version):
    params = {"k1": 0.0, "k2": 0.0, "k3": 0.0, "c1": 0.0, "c2": 0.0, "c3": 0.0, "g": 0.0}
    data, E = _swing(fmu_dir, version, params, rtol=1e-10)
    free = data[:, 0] >= 0.02 + 1e-12
    E_free = E[free]
    assert np.max(np.abs(data[free, 4:7])) > 1.0, "the kick must set the finger moving"
    drift = np.max(np.abs(E_free - E_free[0])) / abs(E_free[0])
    # stated tolerance of the FMU's integrator: cs_rtol = 1e-10 per step; over 1 s
    assert drift < 1e-8, drift


@pytest.mark.parametrize("version", [2, 3])
def test_damped_swing_loses_the_dissipated_work(fmu_dir, version):
    c = 0.0225 * 1e-3
    params = {"k1": 0.0, "k2": 0.0, "k3": 0.0, "c1": c, "c2": c, "c3": c, "g": 0.0}
    data, E = _swing(fmu_dir, version, params, rtol=1e-10, t_end=0.5, h=1e-4)
    free = data[:, 0] >= 0.02 + 1e-12
    t = data[free, 0]
    om = data[free, 4:7]
    power = c * np.sum(om ** 2, axis=1)
    # Simpson's rule on the uniform grid (even number of intervals)
    n = len(t) - 1 if (len(t) - 1) % 2 == 0 else len(t) - 2
    hh = t[1] - t[0]
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4, 2
    dissipated = hh / 3 * np.dot(w, power[:n + 1])
    lost = E[free][0] - E[free][n]
    assert lost > 0
    assert lost == pytest.approx(dissipated, rel=1e-5)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name,value,expect", [
    ("m2", -0.001, "minimum"), ("I3", -1e-8, "minimum"), ("cs_rtol", 0.0, "positive"),
    ("cs_rtol", -1e-6, "positive"), ("tau_pip", math.nan, "not finite")])
def test_bad_inputs_are_errors_with_a_message(fmu_dir, version, name, value, expect):
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        assert status_of(lambda: d.set(**{name: value})) == ERROR
        assert name in d.last_message() and expect in d.last_message(), d.last_message()
    finally:
        d.free()


@pytest.mark.parametrize("version", [2, 3])
def test_zero_mass_fails_initialization(fmu_dir, version):
    d = Driver(fmu_dir / f"fmi{version}" / f"{NAME}.fmu", "CS")
    try:
        d.set(m1=0.0)
        assert status_of(lambda: d.init(0.0)) == ERROR
        assert any("m1 must be positive" in m for m in d.messages()), d.messages()
    finally:
        d.free()
