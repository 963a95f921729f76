"""The fast paths of the FMU runtime and generator (issue 13): the closed-form solve of
triangular implicit equations, block-wise linear solves, exact integration of constant
derivatives, the stiff default integrator. Correctness only (no timing): each fast path
against an independent reference."""

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

from fingersim import catalog
from fingersim.export.fmu.builder import build_fmu
from fingersim.export.fmu.closed_form import closed_form_solution
from fingersim.export.fmu.kernels import branch_signs, ode_const
from fingersim.export.fmu.symbolic import symbolic_system
from fingersim.export.fmu.variables import STIFF_RATIO, constant_jacobian, solver_starts, stiffness_ratio
from fingersim.model import Model, block_solve


def _slave(path, name="t"):
    md = read_model_description(str(path))
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(logMessage=lambda *a: None)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return md, fmu, vr


_NEWTON = {}


def _converged_z(model, x, u, p, z0):
    """Newton on the model's residuals in numpy, iterated until the step stops shrinking."""
    key = id(model)
    if key not in _NEWTON:
        fun = model.functions()
        zs, xs = ca.SX.sym("z", len(z0)), ca.SX.sym("x", len(model.states))
        us, ps = ca.SX.sym("u", len(model.inputs)), ca.SX.sym("p", len(model.parameters))
        r = fun["resid"](model.start_time, xs, us, ps, zs, [])
        _NEWTON[key] = (model, ca.Function("rj", [zs, xs, us, ps], [r, ca.jacobian(r, zs)]))
    f = _NEWTON[key][1]
    z = np.array(z0, dtype=float)
    for _ in range(12):
        rv, J = (np.array(v, dtype=float) for v in f(z, x, u, p))
        z = z - np.linalg.solve(J, rv.ravel())
    return z


# --------------------------------------------------------------------- closed form
def test_linkage_closed_form_equals_converged_newton():
    m = catalog.build("UnderactuatedFinger")
    s = symbolic_system(m)
    zc, zg = closed_form_solution(m, s, branch_signs(m))
    f = ca.Function("cf", [s["x"], s["p"], zg], [zc])
    d = m.defaults()
    z = np.array(d["z"])
    worst = 0.0
    for alpha in np.linspace(1.658, 0.45, 60):      # both sides of the driving-constraint switch
        z = _converged_z(m, [alpha], d["u"], d["p"], z)
        # a guess far from the solution: the roots are chosen by the branch indicators
        zcf = np.array(f([alpha], d["p"], np.zeros(6))).ravel()
        worst = max(worst, np.max(np.abs(zcf - z)) / np.max(np.abs(z)))
    assert worst < 1e-13


def _quadratic(sign, cubic=False):
    m = Model("Root", "a root of an implicit equation")
    p = m.add_parameter("p", 4.0, "1", "the squared root")
    x = m.add_state("x", 1.0, "1", "a state")
    m.set_derivative("x", -x)
    z = m.add_implicit("z", 3.0 * sign, "1", "the unknown")
    m.add_residual(z ** 3 + z - p * z if cubic else z * z - p * x, "the defining equation")
    m.add_branch(z, "sign of the root")
    m.add_output("y", z, "1", "the root")
    return m.validate()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_closed_form_of_a_quadratic_follows_the_branch(tmp_path, sign):
    m = _quadratic(sign)
    s = symbolic_system(m)
    assert closed_form_solution(m, s, branch_signs(m)) is not None
    path = build_fmu(m, 3, tmp_path / "Root.fmu")
    md, fmu, vr = _slave(path)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    t = 0.0
    for _ in range(20):
        fmu.doStep(t, 0.05)
        t += 0.05
        x, y = fmu.getFloat64([vr["x"], vr["y"]])
        assert y == pytest.approx(sign * np.sqrt(4.0 * x), rel=1e-14)
    fmu.terminate()
    fmu.freeInstance()


def test_no_closed_form_keeps_newton(tmp_path):
    m = _quadratic(1.0, cubic=True)
    assert closed_form_solution(m, symbolic_system(m), branch_signs(m)) is None
    path = build_fmu(m, 3, tmp_path / "Cubic.fmu")
    md, fmu, vr = _slave(path)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1)
    (y,) = fmu.getFloat64([vr["y"]])
    assert y ** 3 + y - 4.0 * y == pytest.approx(0.0, abs=1e-12) and y > 0
    fmu.freeInstance()


# ------------------------------------------------------------------ block solves
def test_block_solve_equals_dense_solve_on_the_linkage():
    m = catalog.build("UnderactuatedFinger")
    d = m.defaults()
    z = _converged_z(m, [1.2], d["u"], d["p"], d["z"])
    subs_from = ca.vertcat(m.vec("state"), m.vec("parameter"), m.vec("implicit"), m.vec("input"))
    subs_to = ca.DM(np.concatenate([[1.2], d["p"], z, d["u"]]))
    for ls in m.linear_systems:
        A = np.array(ca.evalf(ca.substitute(ls.A, subs_from, subs_to)))
        b = ca.SX.sym("b", ls.b.shape[0])
        v = np.array(ca.evalf(ca.substitute(block_solve(ls.A, b), ca.vertcat(subs_from, b),
                                            ca.vertcat(subs_to, ca.DM(np.arange(1.0, 7.0)))))).ravel()
        ref = np.linalg.solve(A, np.arange(1.0, 7.0))
        assert np.max(np.abs(v - ref)) <= 1e-13 * np.max(np.abs(ref))


# ---------------------------------------------- linkage FMU outputs (1e-12 bound)
def test_linkage_fmu_outputs_match_converged_reference(fmu_dir):
    """Every output of the CS FMU, the input omega set each step, against the model's
    outputs at the converged position solve: within 1e-12 of each signal's largest value."""
    m = catalog.build("UnderactuatedFinger")
    md, fmu, vr = _slave(fmu_dir / "fmi3" / "UnderactuatedFinger.fmu")
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.name in
            {o.name for o in m.outputs}]
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    d = m.defaults()
    names_u = [v.name for v in m.inputs]
    out_f = m.functions()["out"]
    t, z = 0.0, np.array(d["z"])
    got, ref = [], []
    for k in range(400):
        omega = -0.4 * np.cos(3.0 * t)
        fmu.setFloat64([vr["omega"]], [omega])
        fmu.doStep(t, 1e-3)
        t += 1e-3
        alpha = fmu.getFloat64([vr["alpha"]])[0]
        got.append(fmu.getFloat64([vr[n] for n in outs]))
        u = [omega if n == "omega" else d["u"][i] for i, n in enumerate(names_u)]
        z = _converged_z(m, [alpha], u, d["p"], z)
        y = np.array(out_f(t, [alpha], u, d["p"], z, [])).ravel()
        ref.append([y[[o.name for o in m.outputs].index(n)] for n in outs])
    fmu.freeInstance()
    got, ref = np.array(got), np.array(ref)
    scale = np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(got - ref) / scale) <= 1e-12


def test_constant_derivative_integrated_exactly(fmu_dir):
    assert ode_const(catalog.build("UnderactuatedFinger"))
    assert not ode_const(catalog.build("FingerDynamics"))
    md, fmu, vr = _slave(fmu_dir / "fmi3" / "UnderactuatedFinger.fmu")
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    alpha = fmu.getFloat64([vr["alpha"]])[0]
    t = 0.0
    for k in range(50):
        omega = -0.3 + 0.01 * k
        fmu.setFloat64([vr["omega"]], [omega])
        fmu.doStep(t, 2e-3)
        t += 2e-3
        alpha += 2e-3 * omega
        assert fmu.getFloat64([vr["alpha"]])[0] == pytest.approx(alpha, rel=1e-15, abs=1e-15)
    fmu.freeInstance()


# --------------------------------------------------------- stiff default integrator
def test_default_method_from_stiffness():
    fd, dc = catalog.build("FingerDynamics"), catalog.build("DCMotor")
    assert stiffness_ratio(fd) > STIFF_RATIO > stiffness_ratio(dc)
    assert solver_starts(fd)["cs_method"] == 3.0
    assert solver_starts(dc)["cs_method"] == 3.0      # affine in x, constant Jacobian: exact
    assert constant_jacobian(dc) and not constant_jacobian(fd)
    assert solver_starts(catalog.build("UnderactuatedFinger"))["cs_method"] == 0.0


_REFERENCE = {}


def _finger_reference(model, steps, h, inputs):
    """Tight reference of the states (FingerDynamics, DCMotor) at the communication points: SUNDIALS
    CVODES (BDF, rtol 1e-13, through CasADi) on the model's ODE, the inputs held over each step."""
    if (model.name, steps, h) in _REFERENCE:
        return _REFERENCE[model.name, steps, h]
    fun = model.functions()
    d = model.defaults()
    xs, us = ca.SX.sym("x", len(model.states)), ca.SX.sym("u", len(model.inputs))
    xdot = fun["ode"](0, xs, us, d["p"], d["z"], d["xd"])
    F = ca.integrator("F", "cvodes", {"x": xs, "p": us, "ode": xdot}, 0.0, h,
                      {"abstol": 1e-15, "reltol": 1e-13, "max_num_steps": 100000})
    x = np.array([v.start for v in model.states])
    out = []
    for k in range(steps):
        x = np.array(F(x0=x, p=inputs(k * h))["xf"]).ravel()
        out.append(x.copy())
    _REFERENCE[model.name, steps, h] = np.array(out)
    return _REFERENCE[model.name, steps, h]


def _cs_states(fmu_dir, m, inputs, method, rtol, steps, h):
    """The states of the FMI 3 CS FMU of ``m`` after each of ``steps`` steps of ``h`` with
    cs_method, cs_rtol set and every input set to ``inputs(t)`` before each step; the FMU's
    default cs_method must be 3 (the exponential method)."""
    md, fmu, vr = _slave(fmu_dir / "fmi3" / f"{m.name}.fmu")
    assert next(v for v in md.modelVariables if v.name == "cs_method").start == "3.0"
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr["cs_method"], vr["cs_rtol"]], [float(method), rtol])
    fmu.exitInitializationMode()
    got = []
    for k in range(steps):
        fmu.setFloat64([vr[v.name] for v in m.inputs], inputs(k * h))
        fmu.doStep(k * h, h)
        got.append(fmu.getFloat64([vr[v.name] for v in m.states]))
    fmu.freeInstance()
    return np.array(got)


def _finger_inputs(t):
    return [0.02 * np.cos(5 * t), 0.01 * np.cos(7 * t), 0.005 * np.cos(3 * t)] + [0.0] * 6


@pytest.mark.parametrize("method,rtol,bound", [(3, 1e-8, 1e-8), (3, 1e-10, 1e-8), (2, 5e-10, 1e-8),
                                               (0, 1e-10, 1e-8), (1, 1e-10, 1e-8)])
def test_finger_dynamics_methods_against_reference(fmu_dir, method, rtol, bound):
    """cs_method 3 (exprb43, the stiff default) at cs_rtol 1e-8 (one internal step per 1 ms) and
    at the default 1e-10 keeps the joint rates within 1e-8 rad/s of a tight reference over 1 ms
    steps with new torques every step; the old methods are still selectable and as accurate at
    their usual tolerance."""
    m = catalog.build("FingerDynamics")
    steps, h = 150, 1e-3
    ref = _finger_reference(m, steps, h, _finger_inputs)
    got = _cs_states(fmu_dir, m, _finger_inputs, method, rtol, steps, h)
    omega = [i for i, v in enumerate(m.states) if v.name.startswith("omega")]
    assert np.max(np.abs(got[:, omega] - ref[:, omega])) <= bound


# ------------------------------------------------------------ benchmark harnesses
def test_benchmark_harnesses_agree_with_the_fmu(fmu_dir):
    """The C harnesses compute what the FMU computes: the kernels floor gives the FMU's
    outputs at the FMU's states (1e-12), RK4/100 the stiff FMU's states (1e-8 rad/s)."""
    from fingersim import benchmark
    uf = fmu_dir / "fmi3" / "UnderactuatedFinger.fmu"
    md = read_model_description(str(uf))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    run = benchmark.cs_step(uf, 1e-3, 300, 1, inputs=[("omega", -0.4, 1.0)], outputs=outs, trace=True)
    assert run.ns_per_step > 0 and np.allclose(run.final, run.trace[-1, 1:], rtol=0, atol=0)
    t = run.trace[:, 0]
    u = np.column_stack([-0.4 * np.cos(t - 1e-3), np.zeros((len(t), 3))])
    floor = benchmark.kernels(uf, run.trace[:, [1 + outs.index("alpha")]], u, 1)
    model_outs = [o.name for o in catalog.build("UnderactuatedFinger").outputs]
    got = run.trace[:, [1 + outs.index(n) for n in model_outs]]
    assert np.max(np.abs(floor.trace[:, 1:] - got) / np.abs(got).max(axis=0)) <= 1e-12
    fd = fmu_dir / "fmi3" / "FingerDynamics.fmu"
    ins = [("tau_mcp", 0.02, 5.0), ("tau_pip", 0.01, 7.0), ("tau_dip", 0.005, 3.0)]
    base = benchmark.rk4(fd, 1e-3, 100, 100, 1, inputs=ins, trace=True)
    ref = _finger_reference(catalog.build("FingerDynamics"), 150, 1e-3, _finger_inputs)[:100]
    assert np.max(np.abs(base.trace[:, 4:7] - ref[:, 3:6])) <= 1e-8


def test_pinocchio_aba_matches_the_casadi_model():
    """The finger's Euler-Lagrange model (CasADi AD of the energies) against Pinocchio's
    articulated-body algorithm from the same masses, centres of mass and inertias."""
    import os
    from fingersim.benchmark import rigid_body
    if not rigid_body.available():
        if os.environ.get("CI") == "true":
            pytest.fail("Pinocchio (pin, the bench extra) is not installed")
        pytest.skip("Pinocchio (pin) not installed")
    from fingersim.models.finger_dynamics import default_parameters
    m = catalog.build("FingerDynamics")
    p = default_parameters()
    model, data = rigid_body.finger_model(p)
    ode = m.functions()["ode"]
    d = m.defaults()
    rng = np.random.default_rng(7)
    for _ in range(20):
        th, om, tau = rng.uniform(-1.2, 0.3, 3), rng.uniform(-3, 3, 3), rng.uniform(-0.05, 0.05, 3)
        xdot = np.array(ode(0, np.concatenate([th, om]), list(tau) + [0.0] * 6, d["p"], d["z"], d["xd"])).ravel()
        acc = rigid_body.forward_dynamics(model, data, p, th, om, tau)
        assert np.max(np.abs(acc - xdot[3:])) <= 1e-12 * np.max(np.abs(xdot[3:]))


def _forced_stiff():
    m = Model("Forced", "a stiff, nonlinear, time-dependent test equation")
    x = m.add_state("x", 0.5, "1", "fast state")
    y = m.add_state("y", 0.0, "1", "its integral")
    m.set_derivative("x", -1000.0 * (x - ca.cos(10.0 * m.t)) - x ** 3)
    m.set_derivative("y", x)
    m.add_output("x_out", x, "1", "x")
    return m.validate()


@pytest.mark.parametrize("rtol", [1e-6, 1e-10])
def test_exponential_method_with_time_dependent_derivatives(tmp_path, rtol):
    """cs_method 3 on der(x) that depends on t (t carried as a state, df/dt in the Jacobian):
    against scipy's Radau at rtol 1e-12, within 100 cs_rtol."""
    from scipy.integrate import solve_ivp
    m = _forced_stiff()
    path = build_fmu(m, 3, tmp_path / "Forced.fmu")
    md, fmu, vr = _slave(path)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr["cs_method"], vr["cs_rtol"]], [3.0, rtol])
    fmu.exitInitializationMode()
    h, steps = 0.01, 50
    got = []
    for k in range(steps):
        fmu.doStep(k * h, h)
        got.append(fmu.getFloat64([vr["x"], vr["y"]]))
    fmu.freeInstance()

    def f(t, s):
        return [-1000.0 * (s[0] - np.cos(10.0 * t)) - s[0] ** 3, s[0]]
    ref = solve_ivp(f, (0, h * steps), [0.5, 0.0], method="Radau", rtol=1e-12, atol=1e-14,
                    t_eval=h * np.arange(1, steps + 1)).y.T
    assert np.max(np.abs(np.array(got) - ref)) <= 100 * rtol


def _motor_inputs(t):
    return [6.0 * np.cos(20.0 * t), 2e-3 * np.sin(5.0 * t)]


@pytest.mark.parametrize("method,rtol", [(3, 1e-10), (3, 1e-6), (0, 1e-10)])
def test_dc_motor_methods_against_reference(fmu_dir, method, rtol):
    """DCMotor (affine in x, constant Jacobian) with its default cs_method 3 takes each 1 ms step
    as its exact solution (any cs_rtol): within 1e-8 rad/s of CVODES over 150 steps with new
    voltage and load every step, like Dormand-Prince at 1e-10; the rate is ~1000 rad/s."""
    m = catalog.build("DCMotor")
    steps, h = 150, 1e-3
    ref = _finger_reference(m, steps, h, _motor_inputs)
    got = _cs_states(fmu_dir, m, _motor_inputs, method, rtol, steps, h)
    w = [v.name for v in m.states].index("omega_motor")
    assert np.max(np.abs(got[:, w] - ref[:, w])) <= 1e-8
    assert np.max(np.abs(ref[:, w])) > 500


def test_exponential_method_with_implicit_unknowns_in_the_derivatives(tmp_path):
    """cs_method 3 where der(x) depends on an implicit unknown (Newton, no closed form): the
    stages solve z and the Jacobian eliminates it; against Radau at rtol 1e-12 within 1e-10."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq
    m = Model("Zed", "an implicit unknown in the derivatives")
    x = m.add_state("x", 1.0, "1", "the state")
    z = m.add_implicit("z", 1.0, "1", "the unknown")
    m.add_residual(z + z ** 3 - x, "z + z^3 = x")
    m.set_derivative("x", -500.0 * z)
    m.add_output("z_out", z, "1", "z")
    md, fmu, vr = _slave(build_fmu(m.validate(), 3, tmp_path / "Zed.fmu"))
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr["cs_method"], vr["cs_rtol"]], [3.0, 1e-10])
    fmu.exitInitializationMode()
    got = []
    for k in range(20):
        fmu.doStep(k * 0.01, 0.01)
        got.append(fmu.getFloat64([vr["x"]])[0])
    fmu.freeInstance()

    def zeta(v):
        return brentq(lambda w: w + w ** 3 - v, -10, 10)
    ref = solve_ivp(lambda t, s: [-500.0 * zeta(s[0])], (0, 0.2), [1.0], method="Radau", rtol=1e-12,
                    atol=1e-15, t_eval=0.01 * np.arange(1, 21)).y[0]
    assert np.max(np.abs(np.array(got) - ref)) <= 1e-10
