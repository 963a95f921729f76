"""The prosthetic tip-speed loop composed from the model definitions (fingersim.loops) against a
hand-written monolithic simulation of the same loop (tests/prosthetic_reference.py), and the
plant inside it against the linkage's tip-speed gain and the motor's DC gain."""

import numpy as np
import pytest

from fingersim import designs as presets
from fingersim import loops
from fingersim.errors import UserError
from fingersim.models import linkage, sources
from fingersim.simulate import Simulator

from prosthetic_reference import HandLoop

TS = presets.PROSTHETIC_TS
PROFILE = dict(v_approach=0.040, v_contact=0.015, t_ramp=0.05, t1=0.08, t_transition=0.04)
STOP = 0.25


def _smoothstep(s):
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _profile(t, p=PROFILE):
    if t < p["t1"]:
        return p["v_approach"] * _smoothstep(t / p["t_ramp"])
    return p["v_approach"] + (p["v_contact"] - p["v_approach"]) * _smoothstep((t - p["t1"]) / p["t_transition"])


@pytest.fixture(scope="module", params=["fixed", "scheduled"])
def runs(request):
    d = presets.prosthetic_design("lqr", alphas=[1.2]) if request.param == "fixed" else presets.prosthetic_design()
    m = loops.prosthetic_loop(d, reference=sources.approach_profile(**PROFILE))
    ours = loops.simulate_at_samples(m, STOP)
    hand = HandLoop(TS).run(d, _profile, STOP, linkage.ALPHA0)
    return ours, hand


@pytest.mark.parametrize("ours,hand,scale", [("finger_V3", "V3", 1e-10), ("finger_alpha", "alpha", 1e-11),
                                             ("ctrl_command", "command", 1e-9), ("sign_y", "crank_rate", 1e-10),
                                             ("ref_r", "reference", 0.0)])
def test_composed_loop_equals_the_hand_written_one(runs, ours, hand, scale):
    """Same loop, two programs: the composition (Simulator, CVODES over the whole model with the
    linkage solved inside each step) and the hand-written one (CVODES over the motor, the linkage
    solved at the samples). Measured: 2e-13 m/s in V3, 3e-13 rad in alpha, 8e-12 V."""
    a, b = np.asarray(runs[0][ours]), runs[1][hand]
    assert len(a) == len(b) == int(round(STOP / TS)) + 1
    assert np.max(np.abs(a - b)) <= scale * max(1.0, np.max(np.abs(b))), ours


def test_the_loop_moves():
    """Not a trivial agreement: the finger flexes and the tip follows the reference."""
    d = presets.prosthetic_design("lqr", alphas=[1.2])
    res = loops.simulate_at_samples(loops.prosthetic_loop(d, reference=sources.approach_profile(**PROFILE)), STOP)
    assert res["finger_alpha"][-1] < linkage.ALPHA0 - 0.02
    assert abs(res["finger_V3"][-1] - res["ref_r"][-1]) < 2e-3
    assert np.max(np.abs(res["ctrl_command"])) > 0.1


def test_plant_inside_the_loop_is_the_model():
    """V3 is |J3(alpha)| times the crank rate -omega (the linkage's tip-speed gain)."""
    d = presets.prosthetic_design("lqr", alphas=[1.2])
    m = loops.prosthetic_loop(d)
    sim = Simulator(m)
    names = [v.name for v in m.states]
    x = np.array([v.start for v in m.states])
    x[names.index("finger_alpha")] = 1.2
    x[names.index("motor_omega_motor")] = 200.0
    y, _, _ = sim.evaluate(0.0, x, np.zeros(0))
    out = [v.name for v in m.outputs]
    omega = y[out.index("motor_omega")]
    assert omega > 0 and y[out.index("sign_y")] == -omega
    assert y[out.index("finger_V3")] == pytest.approx(omega * presets.tip_speed_gain(1.2), rel=1e-10)


def test_bad_arguments_are_one_clear_error():
    with pytest.raises(loops.LoopError, match="no sample period"):
        loops.simulate_at_samples(sources.gain(2.0), 1.0)
    d = presets.prosthetic_design("lqr", alphas=[1.2])
    with pytest.raises(loops.LoopError, match="no output 'r'"):
        loops.prosthetic_loop(d, reference=sources.gain(1.0))
    assert issubclass(loops.LoopError, UserError)
