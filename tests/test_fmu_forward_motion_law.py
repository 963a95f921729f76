"""The FingerDynamics FMU (Co-Simulation) driven by the inverse-dynamics torques reproduces the motion law.

Issue requirement: the torques of the no-load inverse dynamics along the
motion law ``theta_j = (D_j/2)(cos(w t) - 1)``, fed to the FingerDynamics
FMU, give back theta(t) within 1e-4 rad over one cycle.

The FMU holds each input over a communication step, so the torque fed for
``[t_k, t_k + h]`` is the one at mid-step, ``tau(t_k + h/2)`` (a midpoint
rule). The torques here come from the CasADi inverse model; the FMU is run
by fmpy directly (no project wrapper), from the extended finger at rest,
which is where the law starts.
"""

import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fingersim import noload

JOINTS = ("mcp", "pip", "dip")
D_RAD = np.radians([85.0, 105.0, 70.0])
STEPS = 1000   # communication steps per cycle


def _law(t, w):
    return 0.5 * D_RAD[:, None] * (np.cos(w * np.asarray(t))[None, :] - 1.0)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("reading", ["A", "B"])
def test_fmu_cs_forward_reproduces_motion_law(fmu_dir, version, reading, capsys):
    n = noload.CYCLES_MEN
    # the inverse dynamics on a grid of 2*STEPS samples: the odd ones are the mid-steps
    inv = noload.inverse_dynamics_along_law(n, reading, samples=2 * STEPS)
    T = inv["period"]
    w = 2 * math.pi / T
    assert w == pytest.approx(math.pi * n / 10 * (1 if reading == "A" else 2), rel=1e-14)
    h = T / STEPS
    t = np.arange(STEPS + 1) * h
    sig = np.zeros(STEPS + 1, dtype=[("time", float)] + [("tau_" + j, float) for j in JOINTS])
    sig["time"] = t
    for j in JOINTS:
        mid = inv["tau_" + j][1::2]
        assert len(mid) == STEPS
        sig["tau_" + j][:STEPS] = mid
        sig["tau_" + j][STEPS] = mid[-1]
    path = fmu_dir / f"fmi{version}" / "FingerDynamics.fmu"
    start = {}
    if "cs_method" in {v.name for v in read_model_description(str(path)).modelVariables}:
        start["cs_method"] = 1
    res = simulate_fmu(str(path), fmi_type="CoSimulation", start_time=0.0, stop_time=T, step_size=h,
                       output_interval=h, input=sig, start_values=start,
                       output=[f"theta_{j}" for j in JOINTS] + [f"omega_{j}" for j in JOINTS])
    capsys.readouterr()
    assert len(res) == STEPS + 1
    assert np.max(np.abs(res["time"] - t)) < 1e-12
    law = _law(res["time"], w)
    err = np.array([np.max(np.abs(res[f"theta_{j}"] - law[i])) for i, j in enumerate(JOINTS)])
    assert np.all(err < 1e-4), err
    # back at the extended finger after one cycle, and the fist reached at half the cycle
    assert np.all(np.abs([res[f"theta_{j}"][-1] for j in JOINTS]) < 1e-4)
    half = STEPS // 2
    assert np.allclose([res[f"theta_{j}"][half] for j in JOINTS], -D_RAD, atol=1e-4)
    # the rates follow the law too (first order in h: the torque is a staircase)
    om = -0.5 * D_RAD[:, None] * w * np.sin(w * res["time"])[None, :]
    rate_err = max(np.max(np.abs(res[f"omega_{j}"] - om[i])) for i, j in enumerate(JOINTS))
    assert rate_err < 0.01 * max(D_RAD) * w / 2


def test_zero_torque_does_not_follow_the_law(fmu_dir):
    """Control: without the torques the finger stays near rest (gravity only), far from the law."""
    n = noload.CYCLES_MEN
    T = noload.period(n, "A")
    res = simulate_fmu(str(fmu_dir / "fmi3" / "FingerDynamics.fmu"), fmi_type="CoSimulation", start_time=0.0,
                       stop_time=T / 2, step_size=T / 200, output_interval=T / 200,
                       output=[f"theta_{j}" for j in JOINTS])
    assert max(abs(res[f"theta_{j}"][-1] + D_RAD[i]) for i, j in enumerate(JOINTS)) > 1.0
