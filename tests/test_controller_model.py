"""controller_model(): any discrete control.StateSpace as a model definition, and the
design's loop analysis (margins, frequency responses)."""

import math

import control
import numpy as np
import pytest

import fingersim
from fingersim import designs as presets
from fingersim.control import DesignError, controller_model
from fingersim.simulate import simulate

TS = 0.01


def _pi():
    """PI controller 2 + 10/s, discretised by ZOH: one state, direct feedthrough."""
    return control.c2d(control.tf2ss(control.tf([2.0, 10.0], [1.0, 0.0])), TS)


def _mimo():
    rng = np.random.default_rng(3)
    A = np.diag([0.9, 0.5, -0.3]) + 0.05 * rng.standard_normal((3, 3))
    return control.ss(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)),
                      rng.standard_normal((2, 2)), TS)


def _reference(sys, u):
    """x(k+1) = A x + B u(k), y(k) = C x(k) + D u(k), by hand (u: samples x inputs)."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    x = np.zeros(A.shape[0])
    ys = []
    for uk in u:
        ys.append(C @ x + D @ uk)
        x = A @ x + B @ uk
    return np.array(ys)


def test_names_units_and_sampling():
    m = controller_model(_pi(), "PIController", inputs=["error"], outputs=["command"],
                         units={"error": "m/s", "command": "V"}, output_min=-6, output_max=6)
    assert [v.name for v in m.inputs] == ["error"] and [v.name for v in m.outputs] == ["command"]
    assert m.sample_period == TS and len(m.discretes) == 1
    assert m.inputs[0].unit == "m/s" and m.outputs[0].unit == "V"
    assert [v.name for v in m.parameters] == ["command_min", "command_max"]
    # default names from python-control's labels, made identifiers
    d = controller_model(_mimo(), "Mimo")
    assert [v.name for v in d.inputs] == ["u0", "u1"] and [v.name for v in d.outputs] == ["y0", "y1"]
    assert [v.name for v in d.discretes] == ["x0", "x1", "x2"]


@pytest.mark.parametrize("make", [_pi, _mimo])
def test_samples_equal_the_difference_equation(make):
    sys = make()
    m = controller_model(sys, "Ctrl")
    n = 60
    rng = np.random.default_rng(1)
    u = rng.standard_normal((n, sys.ninputs))
    grid = TS * np.arange(n)
    names = [v.name for v in m.inputs]
    # inputs sampled at the grid points and held (the simulator's convention)
    res = simulate(m, grid, {nm: (lambda t, j=j: u[min(int(round(t / TS)), n - 1), j])
                             for j, nm in enumerate(names)})
    got = np.column_stack([res[v.name] for v in m.outputs])
    ref = _reference(sys, u)
    assert np.max(np.abs(got - ref)) < 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_saturation_clips_the_outputs():
    m = controller_model(_pi(), "PISat", output_min=-0.5, output_max=0.5)
    grid = TS * np.arange(40)
    res = simulate(m, grid, {"u0": 1.0})
    y = res["y0"]
    ref = _reference(_pi(), np.ones((40, 1)))[:, 0]
    assert np.all(y <= 0.5 + 1e-15) and np.any(ref > 0.5)
    np.testing.assert_allclose(y, np.clip(ref, -0.5, 0.5), atol=1e-12)


def test_fmu_of_a_state_space_controller(tmp_path):
    """The FMU (FMI 3, Co-Simulation) of a strictly proper MIMO controller, run by fmpy with inputs
    that change at the samples: the row at t_k holds y(k) = C x(k) (the state after k updates)."""
    from fmpy import simulate_fmu
    full = _mimo()
    sys = control.ss(full.A, full.B, full.C, np.zeros((2, 2)), TS)
    m = controller_model(sys, "MimoFmu", inputs=["a", "b"], outputs=["p", "q"])
    path = fingersim.build_fmu(m, 3, tmp_path / "MimoFmu.fmu")
    n = 30
    u = np.random.default_rng(5).standard_normal((n, 2))
    sig = np.zeros(n, dtype=[("time", float), ("a", float), ("b", float)])
    sig["time"], sig["a"], sig["b"] = TS * np.arange(n), u[:, 0], u[:, 1]
    res = simulate_fmu(str(path), stop_time=TS * (n - 1), output_interval=TS, step_size=TS, input=sig,
                       output=["p", "q"])
    got = np.column_stack([res["p"], res["q"]])
    ref = _reference(sys, u)
    k = min(len(got), len(ref))
    assert k >= n - 1
    assert np.max(np.abs(got[:k] - ref[:k])) < 1e-12 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("kw,match", [
    ({"sys": control.ss(-1.0, 1.0, 1.0, 0.0)}, "discrete-time"),
    ({"sys": control.ss(0.5, 1.0, 1.0, 0.0, True)}, "unspecified"),
    ({"sys": control.ss(0.5, 1.0, 1.0, 0.0, TS), "sample_period": 0.02}, "differs"),
    ({"sys": control.ss(0.5, 1.0, 1.0, 0.0, TS), "inputs": ["a", "b"]}, "needs 1 names"),
    ({"sys": control.ss(0.5, 1.0, 1.0, 0.0, TS), "output_min": 1.0, "output_max": -1.0}, "output_min"),
    ({"sys": control.tf([1.0], [1.0, 0.5], TS)}, "StateSpace"),
])
def test_bad_controllers_are_design_errors(kw, match):
    sys = kw.pop("sys")
    with pytest.raises(DesignError, match=match):
        controller_model(sys, "Bad", **kw)


def test_design_margins_and_frequency_responses():
    d = presets.prosthetic_design("lqr", alphas=[1.2])
    mg = d.margins()
    L = d.loop_gain()
    gm, pm, _, _, wgc, _ = control.stability_margins(L, returnall=False)
    assert mg["phase_margin_deg"] == pytest.approx(pm) and mg["crossover_rad_s"] == pytest.approx(wgc)
    assert mg["phase_margin_deg"] > 30.0 and mg["gain_margin_dB"] > 6.0
    # the phase margin is 180 deg plus the phase of L at the gain crossover (independently evaluated)
    ph = math.degrees(np.angle(complex(L(np.exp(1j * wgc * d.Ts)))))
    assert (180.0 + ph) % 360.0 == pytest.approx(mg["phase_margin_deg"], abs=0.1)   # crossover found numerically
    # at the crossover |L| = 1, and the open-loop response equals L evaluated there
    w = np.array([0.5 * wgc, wgc, 2 * wgc])
    fr = d.frequency_response(w, loop="open")
    mag = np.abs(np.asarray(fr.complex).ravel())
    assert mag[1] == pytest.approx(1.0, rel=1e-2) and mag[0] > 1.0 > mag[2]
    z = np.exp(1j * w * d.Ts)
    np.testing.assert_allclose(np.asarray(fr.complex).ravel(), [complex(L(zk)) for zk in z], rtol=1e-9)
    # closed loop from the reference to the speed: unit DC gain (integral action)
    cl = d.frequency_response([1e-3], loop="closed")
    assert abs(np.asarray(cl.complex)[0, 0, 0]) == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(DesignError):
        d.frequency_response(w, loop="sideways")


def test_margins_need_a_siso_loop():
    d = presets.exoskeleton_design("lqr", "extended")
    with pytest.raises(DesignError, match="one command"):
        d.margins()
    assert d.loop_gain().ninputs == 3
