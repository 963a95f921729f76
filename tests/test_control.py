"""Linearisation (AD against finite differences and the FMUs) and velocity-controller designs."""

import math
from pathlib import Path

import numpy as np
import pytest

import control as ct
from fingersim import control as fc
from fingersim import designs as presets
from fingersim.catalog import MODELS, build
from fingersim.errors import UnknownParameterError, UnknownVariableError
from fingersim.models import dcmotor, linkage
from fingersim.simulate import simulate

#: operating points away from rest (nonzero rates, loads and inputs)
POINTS = {
    "DCMotor": ({"current": 0.05, "omega_motor": 500.0, "angle": 0.3}, {"voltage": 3.0, "tau_load": 0.1}),
    "UnderactuatedFinger": ({"alpha": 1.2}, {"omega": -0.3, "omega_dot": 0.5}),
    "FingerDynamics": ({"theta_mcp": -0.4, "theta_pip": -0.6, "theta_dip": -0.3, "omega_mcp": 1.0,
                        "omega_pip": -2.0, "omega_dip": 0.5},
                       {"tau_mcp": 0.05, "tau_pip": 0.02, "tau_dip": 0.01, "F1x": 0.1, "F1y": -0.5,
                        "F2x": 0.2, "F2y": -0.3, "F3x": 0.0, "F3y": -1.0}),
}


def _full(sys):
    return np.block([[np.asarray(sys.A), np.asarray(sys.B)], [np.asarray(sys.C), np.asarray(sys.D)]])


def _finite_differences(model, x, u):
    """[A B; C D] by fourth-order central differences of model.functions() (z by Newton)."""
    lin = fc.Linearizer(model)
    xv, uv, pv, xd = lin.vectors(x, u)
    _, _, z0 = lin.evaluate(xv, uv, pv, xd)
    nx = len(xv)
    outs = lin.output_names()
    names = [v.name for v in model.outputs]

    def f(v):
        xdot, y, _ = lin.evaluate(v[:nx], v[nx:], pv, xd, z_guess=z0)
        ymap = dict(zip(names, y))
        xmap = dict(zip(lin.x_names, v[:nx]))
        return np.concatenate([xdot, [ymap[o] if o in ymap else xmap[o] for o in outs]])

    base = np.concatenate([xv, uv])
    nominal = np.array([v.nominal for v in model.states] + [1.0] * len(uv))
    cols = []
    for j in range(len(base)):
        h = 1e-4 * max(abs(base[j]), nominal[j], 1e-2)
        e = np.zeros(len(base))
        e[j] = h
        cols.append((-f(base + 2 * e) + 8 * f(base + e) - 8 * f(base - e) + f(base - 2 * e)) / (12 * h))
    return np.array(cols).T


@pytest.mark.parametrize("name", list(POINTS))
def test_linearization_matches_finite_differences(name):
    model = build(name)
    x, u = POINTS[name]
    sys = fc.linearize(model, x, u)
    assert sys.isctime(strict=True)
    assert sys.state_labels == [v.name for v in model.states]
    assert sys.input_labels == [v.name for v in model.inputs]
    ad, fd = _full(sys), _finite_differences(model, x, u)
    nz = ad != 0
    rel = np.abs(ad - fd)[nz] / np.abs(ad[nz])
    assert rel.max() < 1e-6, rel.max()
    # structural zeros of AD are zeros of the differences too (at the row's scale)
    rowscale = np.max(np.abs(ad), axis=1, keepdims=True) * np.ones_like(ad)
    assert np.all(np.abs(fd)[~nz] <= 1e-9 * rowscale[~nz])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", list(POINTS))
def test_linearization_matches_fmu_directional_derivatives(fmu_dir, name, version):
    model = build(name)
    x, u = POINTS[name]
    sys = fc.linearize(model, x, u)
    fmu = fc.fmu_linearize(Path(fmu_dir) / f"fmi{version}" / f"{name}.fmu", x, u)
    assert fmu.state_labels == sys.state_labels
    assert fmu.input_labels == sys.input_labels
    assert fmu.output_labels == sys.output_labels
    assert fc.max_relative_difference(fmu, sys) < 1e-6


def test_static_model_gives_a_d_only_system():
    sys = fc.linearize(build("FingerInverseDynamics"), u={"omega_mcp": 1.0, "theta_pip": -0.5})
    assert sys.nstates == 0 and sys.ninputs == 9 and sys.noutputs == 15
    assert np.any(np.asarray(sys.D) != 0)


def test_subsets_frozen_states_and_bad_names():
    motor = build("DCMotor")
    sys = fc.linearize(motor, inputs=["voltage"], outputs=["omega"], frozen=["angle"])
    assert (sys.input_labels, sys.output_labels, sys.state_labels) == (["voltage"], ["omega"],
                                                                       ["current", "omega_motor"])
    p = dcmotor.DEFAULTS
    dc_gain = p["kt"] / (p["kt"] ** 2 + p["R"] * p["b"]) / p["ratio"]
    assert float(np.real(ct.dcgain(sys))) == pytest.approx(dc_gain, rel=1e-12)
    # unknown names: one error class per kind of name, a user mistake (exit 2), one message form
    with pytest.raises(UnknownVariableError, match=r"DCMotor: unknown input 'volts' \(did you mean 'voltage'"):
        fc.linearize(motor, inputs=["volts"])
    with pytest.raises(UnknownVariableError, match="DCMotor: unknown output or state 'speed'"):
        fc.linearize(motor, outputs=["speed"])
    with pytest.raises(UnknownParameterError, match=r"unknown parameter 'K' \(did you mean 'kt'\?\); known: R, Lm"):
        fc.linearize(motor, p={"K": 1.0})
    with pytest.raises(UnknownParameterError, match=r"DCMotor: unknown parameter 'kT' \(did you mean 'kt'"):
        dcmotor.build({"kT": 1.0})


def test_dcmotor_defaults_reach_the_linkage_speeds():
    motor = build("DCMotor")
    res = simulate(motor, np.linspace(0.0, 0.1, 11))      # 23 mechanical time constants
    omega_out = res["omega"][-1]
    p = dcmotor.DEFAULTS
    assert omega_out == pytest.approx(6.0 * p["kt"] / (p["kt"] ** 2 + p["R"] * p["b"]) / p["ratio"], rel=1e-6)
    assert omega_out > 10 * abs(linkage.OMEGA_PAPER)      # crank rate 0.40 rad/s
    assert omega_out * 0.084 > 5 * 0.040                   # approach tip speed 40 mm/s at the smallest |J3|
    assert [v.name for v in motor.parameters] == ["R", "Lm", "kt", "J", "b", "ratio"]
    assert [v.name for v in motor.inputs] == ["voltage", "tau_load"]
    fmi_outputs = [v.name for v in motor.states if v.output] + [v.name for v in motor.outputs]
    assert sorted(fmi_outputs) == ["angle", "current", "omega", "omega_dot"]
    assert "DCMotor" in MODELS


def test_tip_speed_gain_varies_along_the_stroke():
    finger = fc.Linearizer(linkage.build())
    g = [presets.tip_speed_gain(a, finger) for a in (linkage.ALPHA_END, linkage.ALPHA0)]
    assert g[0] == pytest.approx(0.08413, abs=1e-5)
    assert g[1] == pytest.approx(0.10064, abs=1e-5)
    plant = presets.prosthetic_plant(1.2, finger=finger)
    assert plant.name == "ProstheticFinger"
    # V3 = |J3| * motor output speed: the DC gain is |J3| times the motor's
    motor = fc.linearize(build("DCMotor"), inputs=["voltage"], outputs=["omega"], frozen=["angle"])
    ratio = float(np.real(ct.dcgain(plant))) / float(np.real(ct.dcgain(motor)))
    assert ratio == pytest.approx(presets.tip_speed_gain(1.2, finger), rel=1e-9)


# ------------------------------------------------------------------ designs
@pytest.fixture(scope="module")
def designs():
    return {
        "prosthetic_lqr_fixed": presets.prosthetic_design("lqr", alphas=[1.2]),
        "prosthetic_place_fixed": presets.prosthetic_design("place", alphas=[1.2]),
        "prosthetic_lqr_scheduled": presets.prosthetic_design("lqr"),
        "prosthetic_place_scheduled": presets.prosthetic_design("place"),
        "exo_lqr_extended": presets.exoskeleton_design("lqr", "extended"),
        "exo_place_extended": presets.exoskeleton_design("place", "extended"),
        "exo_lqr_flexed": presets.exoskeleton_design("lqr", "flexed"),
        "exo_place_flexed": presets.exoskeleton_design("place", "flexed"),
    }


DESIGNS = ["prosthetic_lqr_fixed", "prosthetic_place_fixed", "prosthetic_lqr_scheduled",
           "prosthetic_place_scheduled", "exo_lqr_extended", "exo_place_extended", "exo_lqr_flexed",
           "exo_place_flexed"]


@pytest.mark.parametrize("key", DESIGNS)
def test_every_closed_loop_is_stable(designs, key):
    d = designs[key]
    for pt in d.points:
        sys = fc.closed_loop(d, schedule=pt.value)
        assert sys.isdtime(strict=True) and sys.dt == d.Ts
        assert np.max(np.abs(sys.poles())) < 1.0
        assert np.max(np.abs(pt.poles)) < 1.0
    if d.scheduled:
        assert len(d.points) == 9
        mids = d.settings["midpoint_pole_radius"]
        assert len(mids) == 8 and max(r for _, r in mids) < 1.0


@pytest.mark.parametrize("key", ["prosthetic_lqr_scheduled", "prosthetic_place_scheduled"])
def test_scheduled_loops_stable_on_independently_linearised_plants(designs, key):
    d = designs[key]
    finger = fc.Linearizer(linkage.build())
    for a in np.linspace(linkage.ALPHA_END, linkage.ALPHA0, 7):
        sys = fc.closed_loop(d, presets.prosthetic_plant(a, finger=finger), schedule=a)
        assert np.max(np.abs(sys.poles())) < 1.0


def test_exoskeleton_design_is_robust_across_poses(designs):
    sys = fc.closed_loop(designs["exo_lqr_extended"], presets.exoskeleton_plant("flexed"))
    assert np.max(np.abs(sys.poles())) < 1.0


def test_unstable_closed_loop_is_a_design_error(designs):
    d = designs["prosthetic_lqr_fixed"]
    p = presets.prosthetic_plant(1.2)
    flipped = ct.StateSpace(p.A, p.B, -np.asarray(p.C), p.D, 0, inputs=p.input_labels,
                            outputs=p.output_labels, states=p.state_labels, name=p.name)
    with pytest.raises(fc.DesignError, match="unstable"):
        fc.closed_loop(d, flipped)


def test_lqr_integral_action_tracks_the_reference(designs):
    d = designs["prosthetic_lqr_scheduled"]
    T = np.arange(0, 0.4, d.Ts)
    res = d.simulate(T, 0.04 * np.ones_like(T), schedule=1.2)
    v3 = res.outputs[0]
    assert v3[-1] == pytest.approx(0.04, rel=1e-6)
    assert np.max(v3) <= 0.04 * 1.02
    t90 = T[np.argmax(v3 > 0.036)]
    assert 0.02 < t90 < 0.08


def test_controller_ss_interface(designs):
    d = designs["prosthetic_lqr_fixed"]
    c = d.controller_ss()
    assert c.isdtime(strict=True) and c.dt == d.Ts
    assert c.input_labels == ["reference", "measurement"] and c.output_labels == ["command"]
    assert np.all(np.asarray(c.D) == 0)     # strictly proper: the command depends on the state only
    e = designs["exo_lqr_extended"].controller_ss()
    assert e.input_labels[:3] == ["reference_omega_mcp", "reference_omega_pip", "reference_omega_dip"]
    assert e.output_labels == ["command_tau_mcp", "command_tau_pip", "command_tau_dip"]


def test_anti_windup_shortens_the_saturated_recovery():
    plant = presets.prosthetic_plant(1.2)
    Q = presets._prosthetic_Q(plant, presets.prosthetic_lqr_weights())
    R = [1 / 36]

    def recovery(aw):
        d = fc.design_lqr(plant, 1e-3, Q, R, presets.PROSTHETIC_OBSERVER, 6.0, aw_gain=aw)
        # large reference the motor cannot follow while the measurement stays at 0, then back
        n = 300
        r = np.r_[np.full(n, 5.0), np.full(n, 0.0)]
        cmd = d.run(r, np.zeros(2 * n))
        assert np.all(np.abs(cmd) <= 6.0)
        assert np.all(cmd[:n][10:] == 6.0)
        below = np.nonzero(cmd[n:] < 6.0)[0]
        return int(below[0]) if below.size else n

    assert recovery(1.0) <= 2
    assert recovery(0.0) > 100


# -------------------------------------------------------------- save/load
def test_save_load_round_trip(designs, tmp_path):
    for key in ("prosthetic_lqr_scheduled", "exo_place_extended"):
        d = designs[key]
        path = d.save(tmp_path / f"{key}.json")
        e = fc.load(path)
        assert (e.plant, e.Ts, e.method, e.schedule, e.command_min, e.command_max, e.units) == \
            (d.plant, d.Ts, d.method, d.schedule, d.command_min, d.command_max, d.units)
        for a, b in zip(d.points, e.points):
            for k in fc.DesignPoint._MATS:
                assert np.array_equal(getattr(a, k), getattr(b, k)), k
            assert np.array_equal(a.poles, b.poles)
        n = 50
        r = np.ones((n, d.n_measurements)) * 0.1
        s = np.linspace(0.7, 1.6, n) if d.scheduled else None
        assert np.array_equal(d.run(r, 0 * r, s), e.run(r, 0 * r, s))


def test_loading_for_another_plant_is_one_clear_error(designs, tmp_path):
    path = designs["prosthetic_lqr_scheduled"].save(tmp_path / "prosthetic.json")
    with pytest.raises(fc.PlantMismatchError) as err:
        fc.load(path, plant=build("DCMotor"))
    assert str(err.value) == f"controller {path} was designed for plant 'ProstheticFinger', not 'DCMotor'"
    with pytest.raises(fc.PlantMismatchError, match="not 'FingerDynamics'"):
        fc.load(path, plant=presets.exoskeleton_plant())
    assert fc.load(path, plant=presets.prosthetic_plant(1.0)).plant == "ProstheticFinger"
    exo = designs["exo_lqr_extended"].save(tmp_path / "exo.json")
    assert fc.load(exo, plant=build("FingerDynamics")).plant == "FingerDynamics"
    with pytest.raises(fc.PlantMismatchError, match="designed for plant 'FingerDynamics', not 'ProstheticFinger'"):
        fc.load(exo, plant="ProstheticFinger")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    with pytest.raises(fc.DesignFileError, match="not a fingersim velocity design"):
        fc.load(bad)


# ---------------------------------------------------- controller as a model
def _sequences(d, n, seed=0):
    rng = np.random.default_rng(seed)
    ny = d.n_measurements
    scale = 30.0 if d.plant == "FingerDynamics" else 2.0     # saturates now and then
    r = np.repeat(rng.uniform(-1, 1, (n // 40 + 1, ny)), 40, axis=0)[:n] * scale
    y = 0.3 * r + 0.01 * rng.normal(size=(n, ny))
    s = np.linspace(0.5, 1.8, n) if d.scheduled else None     # beyond both ends of the table too
    return r, y, s


def test_controller_model_interface(designs):
    m = fc.velocity_controller_model(designs["prosthetic_lqr_fixed"])
    assert m.name == "VelocityController"
    assert [v.name for v in m.inputs] == ["reference", "measurement"]
    assert [v.name for v in m.outputs] == ["command"]
    assert m.sample_period == 1e-3 and not m.states
    ms = fc.velocity_controller_model(designs["prosthetic_lqr_scheduled"])
    assert [v.name for v in ms.inputs] == ["reference", "measurement", "schedule"]
    assert ms.variable("schedule").unit == "rad"
    assert ms.variable("reference").unit == "m/s" and ms.variable("command").unit == "V"


@pytest.mark.parametrize("key", ["prosthetic_lqr_fixed", "prosthetic_place_scheduled",
                                 "prosthetic_lqr_scheduled", "exo_lqr_extended"])
def test_controller_model_gives_the_python_commands(designs, key):
    d = designs[key]
    n = 400
    r, y, s = _sequences(d, n)
    expected = d.run(r, y, s).reshape(n, -1)
    assert np.any(np.abs(expected) >= np.array(d.command_max) - 1e-12), "exercise the saturation"
    m = fc.velocity_controller_model(d)
    Ts = d.Ts
    times = np.arange(n) * Ts

    def k(t):
        return int(round(t / Ts))

    inputs = {}
    for i, name in enumerate(d.reference_names):
        inputs[name] = (lambda i: lambda t: r[k(t), i])(i)
    for i, name in enumerate(d.measurement_names):
        inputs[name] = (lambda i: lambda t: y[k(t), i])(i)
    if d.scheduled:
        inputs["schedule"] = lambda t: s[k(t)]
    res = simulate(m, times, inputs)
    got = np.column_stack([res[c] for c in d.command_names])
    assert np.max(np.abs(got - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["prosthetic_lqr_fixed", "prosthetic_lqr_scheduled", "exo_place_extended"])
def test_controller_fmu_gives_the_python_commands(designs, key, version, tmp_path):
    from fingersim.export.fmu.builder import build_fmu
    from fmi_driver import Driver

    d = designs[key]
    path = tmp_path / f"fmi{version}" / "VelocityController.fmu"
    build_fmu(fc.velocity_controller_model(d), version, path)
    n = 300
    r, y, s = _sequences(d, n, seed=1)
    expected = d.run(r, y, s).reshape(n, -1)
    drv = Driver(path, "CS")
    try:
        drv.init(0.0)
        got = []
        for k in range(n):
            vals = dict(zip(d.reference_names + d.measurement_names, np.r_[r[k], y[k]]))
            if d.scheduled:
                vals["schedule"] = s[k]
            drv.set(**vals)
            got.append(drv.get(*d.command_names))   # commands of sample k (held state x_c(k))
            drv.step(k * d.Ts, d.Ts)                # performs sample k: x_c(k+1)
    finally:
        drv.free()
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))


def test_bad_design_inputs_raise_design_errors():
    plant = presets.prosthetic_plant(1.2)
    with pytest.raises(fc.DesignError, match="needs 3 poles"):
        fc.design_place(plant, 1e-3, [0.5, 0.6])
    with pytest.raises(fc.DesignError, match="outside the unit circle"):
        fc.design_place(plant, 1e-3, [0.5, 0.6, 1.2])
    with pytest.raises(fc.DesignError, match="must be 3x3"):
        fc.design_lqr(plant, 1e-3, np.eye(2), [1.0])
    with pytest.raises(fc.DesignError, match="positive"):
        fc.design_lqr(plant, -1.0, np.eye(3), [1.0])
    static = fc.linearize(build("FingerInverseDynamics"))
    with pytest.raises(fc.DesignError, match="no states"):
        fc.design_lqr(static, 1e-3, [1.0], [1.0])
    assert math.isfinite(presets.tip_speed_gain(1.0))


def test_gain_schedule_over_a_model_state():
    """Scheduling on a frozen state of a model definition (the exoskeleton over the MCP angle)."""
    d = fc.gain_schedule(build("FingerDynamics"), [-0.8, -0.4, 0.0], 1e-3, schedule="theta_mcp",
                         frozen=["theta_pip", "theta_dip"], inputs=["tau_mcp", "tau_pip", "tau_dip"],
                         outputs=["omega_mcp", "omega_pip", "omega_dip"],
                         Q=np.r_[np.full(3, 25.0), np.full(3, 4e4)], R=np.full(3, 100.0), command_limit=0.5)
    assert d.schedule.name == "theta_mcp" and d.schedule.unit == "rad"
    assert max(float(np.max(np.abs(pt.poles))) for pt in d.points) < 1.0
    assert max(r for _, r in d.settings["midpoint_pole_radius"]) < 1.0
    m = fc.velocity_controller_model(d)
    assert [v.name for v in m.inputs][-1] == "schedule"
    assert [v.name for v in m.outputs] == ["command_tau_mcp", "command_tau_pip", "command_tau_dip"]


# ------------------------------------------------------- feedforward option
def _ff_sequences(d, n, seed=0):
    r, y, s = _sequences(d, n, seed)
    rng = np.random.default_rng(seed + 100)
    lim = np.array(d.command_max)
    f = np.repeat(rng.uniform(-1.2, 1.2, (n // 25 + 1, d.n_commands)), 25, axis=0)[:n] * lim
    return r, y, s, f


def test_feedforward_option_interface(designs):
    d = designs["exo_lqr_extended"]
    plain = fc.velocity_controller_model(d)
    ff = fc.velocity_controller_model(d, feedforward=True)
    base = d.reference_names + d.measurement_names
    assert [v.name for v in plain.inputs] == base
    assert [v.name for v in ff.inputs] == base + ["feedforward_tau_mcp", "feedforward_tau_pip", "feedforward_tau_dip"]
    assert d.feedforward_names == ["feedforward_tau_mcp", "feedforward_tau_pip", "feedforward_tau_dip"]
    assert ff.variable("feedforward_tau_pip").unit == ff.variable("command_tau_pip").unit
    assert [v.name for v in ff.outputs] == [v.name for v in plain.outputs]
    assert "feedforward_<u>" in ff.documentation and "feedforward" not in plain.documentation.lower()
    siso = fc.velocity_controller_model(designs["prosthetic_lqr_scheduled"], feedforward=True)
    assert [v.name for v in siso.inputs] == ["reference", "measurement", "schedule", "feedforward"]
    # the plain call is exactly the model it was before the option existed
    assert fc.velocity_controller_model(d, feedforward=False).functions()["out"].str() == \
        plain.functions()["out"].str()


def test_zero_feedforward_is_the_plain_controller(designs):
    for key in ("exo_lqr_extended", "prosthetic_lqr_scheduled"):
        d = designs[key]
        r, y, s = _sequences(d, 300)
        zero = np.zeros((300, d.n_commands))
        assert np.array_equal(d.run(r, y, s, feedforward=zero), d.run(r, y, s))


def test_feedforward_saturates_the_total_predictor_sees_the_applied_command(designs):
    """c = clip(v + f); the predictor is driven by c; the integrators integrate the error alone
    unless the saturation removed part of the total (then back-calculation by c - v - f)."""
    d = designs["exo_lqr_extended"]
    pt = d.points[0]
    rng = np.random.default_rng(5)
    for f_scale in (0.05, 2.0):             # unsaturated, saturated
        rt = d.runtime()
        rt.xc = rng.normal(size=6) * np.r_[np.full(3, 2.0), np.full(3, 0.01)]
        x0 = rt.xc.copy()
        r, y = rng.normal(size=3) * 5, rng.normal(size=3) * 5
        f = rng.normal(size=3) * f_scale
        v = pt.Cc @ x0
        c = rt.step(r, y, None, f)
        assert np.array_equal(c, np.clip(v + f, -0.5, 0.5))
        xhat, xi = x0[:3], x0[3:]
        assert np.allclose(rt.xc[:3], pt.Ad @ xhat + pt.Bd @ c + pt.L @ (y - xhat), rtol=0, atol=1e-12)
        xi_next = xi + d.Ts * (r - y) - np.linalg.pinv(pt.K[:, 3:]) @ (c - v - f)
        assert np.allclose(rt.xc[3:], xi_next, rtol=0, atol=1e-14)
        if f_scale < 1:
            assert np.all(np.abs(v + f) < 0.5)
            assert np.allclose(rt.xc[3:], xi + d.Ts * (r - y), rtol=0, atol=1e-15)


def test_reference_state_with_exact_feedforward_tracks_the_linear_plant(designs):
    d = designs["exo_lqr_extended"]
    pt = d.points[0]
    n = 600
    t = np.arange(n + 1) * d.Ts
    r = np.column_stack([-10 * np.sin(16.4 * t), -12 * np.sin(16.4 * t), -8 * np.sin(16.4 * t)])
    ff = np.array([np.linalg.solve(pt.Bd, r[k + 1] - pt.Ad @ r[k]) for k in range(n)])

    def track(rs):
        rt = d.runtime(rs)
        y = np.zeros(3)
        err = 0.0
        for k in range(n):
            err = max(err, float(np.max(np.abs(y - r[k]))))
            y = pt.Ad @ y + pt.Bd @ rt.step(r[k], y, None, ff[k])
        return err

    assert track(True) < 1e-10          # exact: the state feedback acts on xhat - r
    assert track(False) > 1.0           # the LQR's -Kx xhat damps the reference motion
    assert np.allclose(fc.reference_state_gain(d), pt.K[:, :3], atol=1e-9)
    with pytest.raises(fc.DesignError, match="fixed designs only"):
        fc.reference_state_gain(designs["prosthetic_lqr_scheduled"])


# reference_state is for fixed designs only (a scheduled design raises DesignError, tested above)
@pytest.mark.parametrize("key,refstate", [
    ("prosthetic_lqr_fixed", False), ("prosthetic_lqr_fixed", True), ("prosthetic_lqr_scheduled", False),
    ("exo_lqr_extended", False), ("exo_lqr_extended", True)])
def test_controller_model_with_feedforward_gives_the_python_commands(designs, key, refstate):
    d = designs[key]
    n = 400
    r, y, s, f = _ff_sequences(d, n)
    expected = d.run(r, y, s, feedforward=f, reference_state=refstate).reshape(n, -1)
    assert np.any(np.abs(expected) >= np.array(d.command_max) - 1e-12), "exercise the saturation"
    m = fc.velocity_controller_model(d, feedforward=True, reference_state=refstate)
    Ts = d.Ts

    def k(t):
        return int(round(t / Ts))

    inputs = {}
    for i, name in enumerate(d.reference_names):
        inputs[name] = (lambda i: lambda t: r[k(t), i])(i)
    for i, name in enumerate(d.measurement_names):
        inputs[name] = (lambda i: lambda t: y[k(t), i])(i)
    for i, name in enumerate(d.feedforward_names):
        inputs[name] = (lambda i: lambda t: f[k(t), i])(i)
    if d.scheduled:
        inputs["schedule"] = lambda t: s[k(t)]
    res = simulate(m, np.arange(n) * Ts, inputs)
    got = np.column_stack([res[c] for c in d.command_names])
    assert np.max(np.abs(got - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["prosthetic_lqr_scheduled", "exo_lqr_extended"])
def test_controller_fmu_with_feedforward_gives_the_python_commands(designs, key, version, tmp_path):
    from fmpy import read_model_description
    from fingersim.export.fmu.builder import build_fmu
    from fmi_driver import Driver

    d = designs[key]
    path = tmp_path / f"fmi{version}" / "VelocityController.fmu"
    build_fmu(fc.velocity_controller_model(d, feedforward=True), version, path)
    md = read_model_description(str(path))
    deps = {o.variable.name: sorted(x.name for x in (o.dependencies or [])) for o in md.outputs}
    assert deps == {c: sorted([ff] + (["schedule"] if d.scheduled else []))
                    for c, ff in zip(d.command_names, d.feedforward_names)}
    n = 300
    r, y, s, f = _ff_sequences(d, n, seed=1)
    expected = d.run(r, y, s, feedforward=f).reshape(n, -1)
    drv = Driver(path, "CS")
    try:
        drv.init(0.0)
        got = []
        for k in range(n):
            vals = dict(zip(d.reference_names + d.measurement_names + d.feedforward_names,
                            np.r_[r[k], y[k], f[k]]))
            if d.scheduled:
                vals["schedule"] = s[k]
            drv.set(**vals)
            got.append(drv.get(*d.command_names))
            drv.step(k * d.Ts, d.Ts)
    finally:
        drv.free()
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))
