"""fingersim.compose: connections in any order, loops through a sample-and-hold or a state,
algebraic loops refused with the loop named, and the composition against the closed form."""

import math

import numpy as np
import pytest

from fingersim.compose import CompositionError, compose
from fingersim.model import Model
from fingersim.models import sources
from fingersim.simulate import simulate

TS = 0.01


def _integrator():
    m = Model("Integrator", "x' = u")
    u = m.add_input("u", 0.0, "1", "rate")
    m.add_state("x", 1.0, "1", "integrated signal", output=True)
    m.set_derivative("x", u)
    return m.validate()


def _loop(order):
    """x' = -k * held(x): a sampled proportional loop, x(t_k+1) = (1 - k Ts) x(t_k)."""
    parts = {"plant": _integrator(), "gain": sources.gain(-5.0, "Gain", "1", "rate command"),
             "hold": sources.sample_delay(TS, "Hold", "1", "held rate")}
    conn = {"gain.u": "plant.x", "hold.u": "gain.y", "plant.u": "hold.y"}
    return compose("SampledLoop", [(k, parts[k]) for k in order], conn, "sampled P loop", interval=TS)


@pytest.mark.parametrize("order", [("plant", "gain", "hold"), ("hold", "gain", "plant"), ("gain", "plant", "hold")])
def test_a_loop_through_a_sample_and_hold_in_any_order(order):
    grid = TS * np.arange(21)
    res = simulate(_loop(order), grid)
    # the hold samples u_k = -5 x_k at t_k and keeps it over [t_k, t_k+1): x_k = (1 - 5 Ts)^k
    assert np.max(np.abs(res["plant_x"] - (1 - 5 * TS) ** np.arange(21))) < 1e-12
    assert res["plant_x"][-1] < 0.4


def test_the_component_order_does_not_change_the_model():
    a, b = _loop(("plant", "gain", "hold")), _loop(("hold", "plant", "gain"))
    grid = TS * np.arange(11)
    ra, rb = simulate(a, grid), simulate(b, grid)
    for n in ("plant_x", "gain_y", "hold_y"):
        assert np.array_equal(ra[n], rb[n]), n


def test_a_loop_through_a_state_needs_no_hold():
    """x' = -2 x through a feedthrough gain: exp(-2 t)."""
    m = compose("StateLoop", [("gain", sources.gain(-2.0)), ("plant", _integrator())],
                {"gain.u": "plant.x", "plant.u": "gain.y"}, "continuous P loop")
    grid = np.linspace(0.0, 1.0, 11)
    assert np.max(np.abs(simulate(m, grid)["plant_x"] - np.exp(-2 * grid))) < 1e-9


def test_an_algebraic_loop_is_refused_and_named():
    with pytest.raises(CompositionError, match=r"algebraic loop.*a\.u = b\.y.*b\.u = a\.y|algebraic loop.*b\.u = a\.y.*a\.u = b\.y"):
        compose("Algebraic", [("a", sources.gain(0.5)), ("b", sources.gain(0.5))],
                {"a.u": "b.y", "b.u": "a.y"}, "a loop of two gains")


@pytest.mark.parametrize("conn,match", [
    ({"gain.u": "plant.x"}, "input plant.u is not connected"),
    ({"gain.u": "plant.nope", "plant.u": "gain.y"}, "plant.nope, which is not an output of a component"),
    ({"gain.u": "plant.x", "plant.u": "gain.y", "plant.w": "gain.y"}, "plant.w is not an input"),
])
def test_bad_connections_are_one_clear_error(conn, match):
    with pytest.raises(CompositionError, match=match):
        compose("Bad", [("gain", sources.gain(-2.0)), ("plant", _integrator())], conn, "bad")


def test_an_instance_name_used_twice_is_refused():
    with pytest.raises(CompositionError, match="used twice: g"):
        compose("Twice", [("g", sources.gain(1.0)), ("g", sources.gain(2.0))], {"g.u": "g.y"}, "twice")


def test_the_gain_source():
    m = sources.gain(-3.0, unit="V")
    assert [v.name for v in m.inputs] == ["u"] and m.outputs[0].unit == "V"
    assert math.isclose(float(m.functions()["out"](0, [], [2.0], [-3.0], [], [])), -6.0)
