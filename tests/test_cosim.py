"""Co-simulation master (fingersim.cosim): FMUs and Python blocks by name.

Checks: a block-driven FMU equals the direct FMU run; a closed loop agrees
with a monolithic (CasADi) simulation of the same plant and controller within
a bound that shrinks linearly with the communication step; feedthrough
chains get same-step values; SSP export runs in fmpy with the master's
result; bad input gives one clear error.
"""

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fingersim import cosim
from fingersim.cosim import System
from fingersim.models import linkage
from fingersim.simulate import simulate

from fmi_driver import Driver

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmu"


@pytest.fixture(autouse=True, scope="module")
def _built_fmus(fmu_dir):
    """Build any missing FMU first (conftest's session fixture)."""
    return fmu_dir


def fmu(version, model):
    p = FMU / f"fmi{version}" / f"{model}.fmu"
    if not p.exists():
        pytest.skip(f"{p} not built (run `fingersim build`)")
    return p


# ----------------------------------------------------------------------------- (1) open loop
@pytest.mark.parametrize("version", [2, 3])
def test_block_driven_fmu_equals_direct_run(version):
    """A constant-rate Python block feeding the finger gives the direct FMU run exactly."""
    path = fmu(version, "UnderactuatedFinger")
    w, h, n = -0.35, 1e-3, 600
    sys_ = System()
    sys_.add_fmu("finger", path)
    sys_.add_block("rate", lambda t, u: w, outputs=["omega"])
    sys_.connect("rate.omega", "finger.omega")
    names = ["alpha", "X3", "Y3", "V3", "J3x"]
    res = sys_.run(n * h, h, record=[f"finger.{v}" for v in names], progress=False)
    assert res.dtype.names[0] == "time" and len(res) == n + 1
    np.testing.assert_array_equal(res["time"], np.arange(n + 1) * h)
    assert np.all(res["finger.omega"] == w) and np.all(res["rate.omega"] == w)

    d = Driver(path, "CS", instance="direct")
    try:
        d.set(omega=w)
        d.init(0.0)
        direct = [d.get(*names)]
        for k in range(n):
            d.step(k * h, h)
            direct.append(d.get(*names))
    finally:
        d.free()
    direct = np.array(direct)
    for j, v in enumerate(names):
        np.testing.assert_array_equal(res[f"finger.{v}"], direct[:, j], err_msg=v)


# ----------------------------------------------------------------------------- (2) closed loop


def _initial_tip_speed():
    """V3 at the linkage's start (alpha0, omega = -0.4 rad/s, default geometry), from the model."""
    return float(simulate(linkage.build(), [0.0, 1e-3], {"omega": -0.4})["V3"][0])


V0 = _initial_tip_speed()
KP, KI, S0 = 5.0, 400.0, 0.4


def reference(t):
    """Smooth tip-speed reference starting at the initial speed (no jump at t = 0)."""
    return V0 * (1.0 + 0.3 * math.sin(2 * math.pi * 2.5 * t))


class SampledPI:
    """PI on the tip speed V3 commanding the crank rate omega = -(Kp e + I).

    Sampled at the communication step h; the command computed from the
    sample at t_k is applied from t_(k+1) (one-sample computation delay), so
    the block has no direct feedthrough: V3 depends on omega, and a
    feedthrough controller would close an algebraic loop.
    """

    def __init__(self):
        self.i = S0
        self.cmd = -S0

    def output(self, t):
        return {"omega": self.cmd}

    def step(self, t, h, u):
        e = reference(t) - u["V3"]
        self.i += KI * h * e
        self.cmd = -(KP * e + self.i)


def closed_loop_cosim(h, stop=0.4, version=2):
    pi = SampledPI()
    s = System()
    s.add_fmu("finger", fmu(version, "UnderactuatedFinger"))
    s.add_block("pi", pi.output, inputs=["V3"], outputs=["omega"], feedthrough=False, step=pi.step)
    s.connect("pi.omega", "finger.omega")
    s.connect("finger.V3", "pi.V3")
    return s.run(stop, h, record=["finger.alpha"], progress=False)


def closed_loop_monolithic(h, stop=0.4):
    """The same plant (CasADi model, CVODES) and the same controller, one program, step h."""
    from fingersim.simulate import Simulator

    model = linkage.build()
    sim = Simulator(model)
    iv3 = [v.name for v in model.outputs].index("V3")
    pi = SampledPI()
    n = int(round(stop / h))
    u = np.array([pi.cmd, 0.0, 0.0, 0.0])
    x = sim.initial_state(0.0, u)
    alpha, v3 = np.zeros(n + 1), np.zeros(n + 1)
    for k in range(n + 1):
        t = k * h
        u = np.array([pi.output(t)["omega"], 0.0, 0.0, 0.0])
        y, _, _ = sim.evaluate(t, x, u)
        alpha[k], v3[k] = x[0], y[iv3]
        if k == n:
            break
        pi.step(t, h, {"V3": y[iv3]})
        x = sim._step(t, x, u, h)
    return alpha, v3


def test_closed_loop_converges_to_monolithic_with_the_step():
    """Co-simulation error against a fine-step monolithic loop shrinks linearly with h.

    Reference: the CasADi model with the same PI at h_ref = 0.125 ms (the
    sampled loop converges to the continuous PI loop as h -> 0). Measured
    (max over the common grid, 0..0.4 s): h = 4, 2, 1 ms -> alpha error
    2.4e-4, 1.2e-4, 5.4e-5 rad; V3 error 2.8e-4, 1.3e-4, 6.0e-5 m/s. At the
    same h the co-simulation equals the monolithic loop to < 1e-12: the whole
    difference is the communication step.
    """
    h_ref = 1.25e-4
    ref_alpha, ref_v3 = closed_loop_monolithic(h_ref)
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        res = closed_loop_cosim(h)
        stride = int(round(h / h_ref))
        ea = np.max(np.abs(res["finger.alpha"] - ref_alpha[::stride]))
        ev = np.max(np.abs(res["pi.V3"] - ref_v3[::stride]))
        errs.append((h, ea, ev))
        # the bound, linear in h (constants from the measured 0.06 rad/s and 0.07 m/s^2)
        assert ea <= 0.1 * h, (h, ea)
        assert ev <= 0.1 * h, (h, ev)
        # same step, same controller: co-simulation == monolithic simulation
        ma, mv = closed_loop_monolithic(h)
        assert np.max(np.abs(res["finger.alpha"] - ma)) < 1e-10
        assert np.max(np.abs(res["pi.V3"] - mv)) < 1e-10
    for (h1, a1, v1), (h2, a2, v2) in zip(errs, errs[1:]):
        # halving h roughly halves the error (first order: ZOH + one-sample delay)
        assert 1.6 < a1 / a2 < 2.6, errs
        assert 1.6 < v1 / v2 < 2.6, errs


def test_closed_loop_same_in_fmi2_and_fmi3():
    a = closed_loop_cosim(2e-3, stop=0.1, version=2)
    b = closed_loop_cosim(2e-3, stop=0.1, version=3)
    np.testing.assert_allclose(a["finger.alpha"], b["finger.alpha"], rtol=0, atol=1e-13)


# ----------------------------------------------------------------------------- (5) order
def test_feedthrough_chain_gets_same_step_values():
    """A.y -> B.u (feedthrough) -> C.u: C sees 2 (t + 1) at t, whatever the insertion order."""
    seen = []
    s = System()
    # added and connected in reverse order on purpose
    s.add_block("C", lambda t, u: None, inputs=["u"], outputs=[],
                step=lambda t, h, u: seen.append((t, u["u"])))
    s.add_block("B", lambda t, u: 2.0 * u["u"], inputs=["u"], outputs=["y"])
    s.add_block("A", lambda t, u: t + 1.0, outputs=["y"])
    s.connect("B.y", "C.u")
    s.connect("A.y", "B.u")
    assert s.evaluation_order() == [["A.y"], ["B.u"], ["B.y"], ["C.u"]]
    h = 0.01
    res = s.run(0.1, h, progress=False)
    t = np.arange(11) * h
    np.testing.assert_array_equal(res["time"], t)
    np.testing.assert_array_equal(res["C.u"], 2.0 * (t + 1.0))
    assert [v for _, v in seen] == list(2.0 * (t[:-1] + 1.0))


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_feedthrough_output_is_current(version):
    """A ramp block -> finger.omega; finger.V3 (feedthrough on omega) -> sink at the same point."""
    h = 1e-3
    s = System()
    s.add_block("sink", lambda t, u: None, inputs=["v"], outputs=[])
    s.add_fmu("finger", fmu(version, "UnderactuatedFinger"))
    s.add_block("ramp", lambda t, u: -0.4 - 5.0 * t, outputs=["w"])
    s.connect("finger.V3", "sink.v")
    s.connect("ramp.w", "finger.omega")
    res = s.run(0.2, h, record=["finger.J3x", "finger.J3y"], progress=False)
    w = -0.4 - 5.0 * res["time"]
    expected = np.hypot(res["finger.J3x"], res["finger.J3y"]) * np.abs(w)   # V3 = |J3| |omega|
    np.testing.assert_allclose(res["sink.v"], expected, rtol=1e-12, atol=0)
    # the check discriminates: the value one step late differs by ~|J3| * 5 h
    lagged = np.hypot(res["finger.J3x"][1:], res["finger.J3y"][1:]) * np.abs(w[:-1])
    assert np.min(np.abs(res["sink.v"][1:] - lagged)) > 1e-4 * 5 * h


def test_delayed_connection_gives_previous_value():
    s = System()
    s.add_block("src", lambda t, u: 10.0 * t, outputs=["y"])
    s.add_block("dst", lambda t, u: u["u"], inputs=["u"], outputs=["y"], start_values={"u": -1.0})
    s.connect("src.y", "dst.u", delay=True)
    res = s.run(0.05, 0.01, progress=False)
    np.testing.assert_allclose(res["dst.y"], [-1.0, 0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-15)


# ----------------------------------------------------------------------------- (3) SSP
def _chain(version=2):
    """FingerDynamics under constant torques -> FingerInverseDynamics (recovers the torques)."""
    tau = {"tau_mcp": -0.02, "tau_pip": -0.01, "tau_dip": -0.005}
    s = System()
    s.add_fmu("fd", fmu(version, "FingerDynamics"), start_values=tau)
    s.add_fmu("inv", fmu(version, "FingerInverseDynamics"))
    for j in ("mcp", "pip", "dip"):
        for q in ("theta", "omega", "domega"):
            s.connect(f"fd.{q}_{j}", f"inv.{q}_{j}")
    return s, tau


def test_ssp_export_runs_in_fmpy_with_the_masters_result(tmp_path):
    """fmpy's SSP simulator reproduces the master exactly, after the documented alignment.

    fmpy labels with t_k the values reached at t_k + h, hands every connected
    input 0.0 in the first step and never re-reads feedthrough outputs after
    setting inputs (see cosim.run_ssp). This chain's connections all start at
    state outputs (no feedthrough), so: fmpy row k == master row k + 1 for
    FingerDynamics and every connected input, and the stateless inverse
    dynamics' outputs in fmpy row k >= 1 == master row k. Bound: 0 (bitwise).
    """
    s, tau = _chain()
    rec = ["inv.tau_mcp", "inv.tau_pip", "inv.tau_dip", "fd.x_tip"]
    h, stop = 1e-3, 0.2
    master = s.run(stop, h, record=rec, progress=False)
    path = s.to_ssp(tmp_path / "chain.ssp", stop_time=stop, step=h, record=rec)
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd", "resources/fd.fmu", "resources/inv.fmu", "resources/fd.ssv"} <= names
    assert "resources/inv.ssv" not in names       # no start values, no binding

    ssp = cosim.run_ssp(path)           # experiment and start values from the archive
    assert len(ssp) in (200, 201)      # fmpy accumulates t += h: round-off may add a step
    n = min(len(ssp), len(master) - 1)
    ssp = ssp[:n]
    bound = {f"fd.{k}" for k in tau}     # the bound inputs are connectors too (kind parameter)
    assert set(ssp.dtype.names) == {"time"} | {c for conn in s.connections for c in conn[:2]} | set(rec) | bound
    for name in ssp.dtype.names[1:]:
        if name in bound:
            continue    # fmpy reports parameter connectors as 0.0 (it never reads them back)
        if name.startswith("inv.tau"):
            np.testing.assert_array_equal(ssp[name][1:], master[name][1:n], err_msg=name)
        else:
            np.testing.assert_array_equal(ssp[name], master[name][1:n + 1], err_msg=name)
    # the physics: inverse dynamics of the forward run gives back the applied torques
    for j in ("mcp", "pip", "dip"):
        assert np.max(np.abs(master[f"inv.tau_{j}"] - tau[f"tau_{j}"])) < 1e-12


def test_ssp_archive_is_valid_ssd(tmp_path):
    from fmpy.ssp.ssd import read_ssd, read_ssv

    s, tau = _chain()
    path = s.to_ssp(tmp_path / "chain.ssp", stop_time=0.5, step=1e-3)
    ssd = read_ssd(str(path))           # validates against the SSP 1.0 schema
    assert [c.name for c in ssd.system.elements] == ["fd", "inv"]
    assert len(ssd.system.connections) == 9
    ps = read_ssv(str(path), resource="resources/fd.ssv")
    assert {p.name: float(p.value) for p in ps.parameters} == tau
    # bound per component, with a connector for each bound variable
    fd = ssd.system.elements[0]
    assert len(fd.parameterBindings) == 1 and fd.parameterBindings[0].source == "resources/fd.ssv"
    assert {c.name: c.kind for c in fd.connectors if c.name.startswith("tau")} == {k: "parameter" for k in tau}
    assert cosim.ssp.bound_start_values(path) == {"fd": tau}
    assert not ssd.system.parameterBindings
    assert cosim.ssp._experiment(path)[:3] == (0.0, 0.5, 1e-3)


def test_ssp_export_refuses_blocks_and_fmi3(tmp_path):
    s = System()
    s.add_fmu("finger", fmu(2, "UnderactuatedFinger"))
    s.add_block("rate", lambda t, u: -0.4, outputs=["w"])
    s.connect("rate.w", "finger.omega")
    with pytest.raises(cosim.SSPExportError, match="Python blocks cannot go into an SSP archive: rate"):
        s.to_ssp(tmp_path / "x.ssp")
    s3, _ = _chain(version=3)
    with pytest.raises(cosim.SSPExportError, match="FMI 3.0"):
        s3.to_ssp(tmp_path / "y.ssp")
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "y.ssp").exists()


# ----------------------------------------------------------------------------- (4) bad input
@pytest.fixture
def finger_pi():
    s = System()
    s.add_fmu("finger", fmu(2, "UnderactuatedFinger"))
    s.add_block("pi", lambda t, u: -0.4, inputs=["V3"], outputs=["omega"])
    return s


def test_unknown_variable_in_connection(finger_pi):
    with pytest.raises(cosim.UnknownVariableError) as e:
        finger_pi.connect("finger.X9", "pi.V3")
    msg = str(e.value)
    assert msg.startswith("no output 'X9' in finger (UnderactuatedFinger); its outputs: alpha, X1, Y1")
    with pytest.raises(cosim.UnknownVariableError, match="no input 'omga' in finger .*its inputs: omega, omega_dot"):
        finger_pi.connect("pi.omega", "finger.omga")
    with pytest.raises(cosim.UnknownVariableError, match="no output 'w' in block pi"):
        finger_pi.connect("pi.w", "finger.omega")
    with pytest.raises(cosim.UnknownComponentError, match="no instance 'fingr'.*instances: finger, pi"):
        finger_pi.connect("fingr.V3", "pi.V3")
    with pytest.raises(cosim.UnknownVariableError, match="'Instance.variable'"):
        finger_pi.connect("V3", "pi.V3")
    with pytest.raises(cosim.UnknownVariableError, match="no variable 'nope'"):
        finger_pi.run(0.01, 1e-3, record=["finger.nope"])


def test_wrong_direction_and_double_connection(finger_pi):
    with pytest.raises(cosim.InvalidConnectionError, match="finger.omega is an input: a connection starts at an output"):
        finger_pi.connect("finger.omega", "pi.V3")
    with pytest.raises(cosim.InvalidConnectionError, match="finger.V3 is an output: a connection ends at an input"):
        finger_pi.connect("pi.omega", "finger.V3")
    with pytest.raises(cosim.InvalidConnectionError, match="pi.V3 is an input"):
        finger_pi.connect("pi.V3", "finger.omega")
    with pytest.raises(cosim.InvalidConnectionError, match="finger.L1 is a parameter"):
        finger_pi.connect("pi.omega", "finger.L1")
    finger_pi.connect("pi.omega", "finger.omega")
    with pytest.raises(cosim.InvalidConnectionError, match="already connected \\(from pi.omega\\)"):
        finger_pi.connect("pi.omega", "finger.omega")


@pytest.mark.parametrize("kw, match", [
    (dict(stop_time=0.1, step=0.0), "communication step must be > 0, got 0"),
    (dict(stop_time=0.1, step=-1e-3), "communication step must be > 0"),
    (dict(stop_time=0.1, step=float("nan")), "step must be finite"),
    (dict(stop_time=0.0, step=1e-3), "stop_time \\(0\\) must be greater than start_time \\(0\\)"),
    (dict(stop_time=0.1, step=1e-3, start_time=0.2), "must be greater than start_time"),
    (dict(stop_time=float("inf"), step=1e-3), "stop_time must be finite"),
    (dict(stop_time=0.1, step=0.03), "not a whole number of communication steps"),
])
def test_bad_experiment(finger_pi, kw, match):
    finger_pi.connect("pi.omega", "finger.omega")
    finger_pi.connect("finger.alpha", "pi.V3")
    with pytest.raises(cosim.ExperimentError, match=match):
        finger_pi.run(**kw)


def test_algebraic_loop_is_named_and_delay_breaks_it(finger_pi):
    finger_pi.connect("pi.omega", "finger.omega")
    finger_pi.connect("finger.V3", "pi.V3")
    with pytest.raises(cosim.AlgebraicLoopError) as e:
        finger_pi.run(0.01, 1e-3)
    assert "finger.V3 -> pi.V3 -> pi.omega -> finger.omega -> finger.V3" in str(e.value)
    assert "delay=True" in str(e.value)

    s = System()
    s.add_fmu("finger", fmu(2, "UnderactuatedFinger"))
    s.add_block("pi", lambda t, u: -0.4, inputs=["V3"], outputs=["omega"])
    s.connect("pi.omega", "finger.omega")
    s.connect("finger.V3", "pi.V3", delay=True)
    res = s.run(0.01, 1e-3, progress=False)
    assert res["pi.V3"][0] == 0.0            # a block input without start value starts at 0
    np.testing.assert_array_equal(res["pi.V3"][1:], res["finger.V3"][:-1])


def test_bad_start_values_and_blocks():
    with pytest.raises(cosim.UnknownVariableError, match="no variable 'L7' in finger"):
        System().add_fmu("finger", fmu(2, "UnderactuatedFinger"), start_values={"L7": 0.01})
    with pytest.raises(cosim.UnknownVariableError, match="cannot set a start value for 'X3'"):
        System().add_fmu("finger", fmu(2, "UnderactuatedFinger"), start_values={"X3": 0.01})
    with pytest.raises(cosim.ExperimentError, match="start value of finger.L1 must be finite"):
        System().add_fmu("finger", fmu(2, "UnderactuatedFinger"), start_values={"L1": float("nan")})
    with pytest.raises(cosim.CosimError, match="no FMU at"):
        System().add_fmu("finger", FMU / "fmi2" / "Nope.fmu")
    with pytest.raises(cosim.CosimError, match="Co-Simulation FMUs only"):
        System().add_fmu("finger", fmu(2, "UnderactuatedFinger"), fmi_type="ModelExchange")
    s = System()
    s.add_block("a", lambda t, u: 1.0, outputs=["y"])
    with pytest.raises(cosim.CosimError, match="already an instance named 'a'"):
        s.add_block("a", lambda t, u: 1.0, outputs=["y"])
    with pytest.raises(cosim.CosimError, match="without dots"):
        s.add_block("a.b", lambda t, u: 1.0, outputs=["y"])
    s.add_block("b", lambda t, u: u["u"], inputs=["u"], outputs=["y"])
    with pytest.raises(cosim.BlockError, match="input 'u' is neither connected nor given a start value"):
        s.run(0.01, 1e-3)
    s.connect("a.y", "b.u")
    s.add_block("c", lambda t, u: {"z": 1.0}, outputs=["y"])
    with pytest.raises(cosim.BlockError, match="block c returned no value for output 'y' at t = 0"):
        s.run(0.01, 1e-3)


def test_non_finite_signal_is_reported():
    s = System()
    s.add_block("a", lambda t, u: 1.0 if t < 0.0045 else float("nan"), outputs=["y"])
    s.add_block("b", lambda t, u: u["u"], inputs=["u"], outputs=["y"])
    s.connect("a.y", "b.u")
    with pytest.raises(cosim.NonFiniteError, match="a.y = nan at t = 0.005"):
        s.run(0.01, 1e-3)


def test_block_exception_is_wrapped():
    def boom(t, u):
        raise ZeroDivisionError("division by zero")
    s = System()
    s.add_block("a", boom, outputs=["y"])
    with pytest.raises(cosim.BlockError, match="block a raised ZeroDivisionError at t = 0: division by zero"):
        s.run(0.01, 1e-3)


def test_fmu_error_carries_the_fmus_message():
    """FingerInverseDynamics rejects a parameter below its min; the error quotes the FMU's log."""
    s = System()
    s.add_block("q", lambda t, u: 0.1, outputs=["theta"])
    s.add_fmu("inv", fmu(2, "FingerInverseDynamics"), start_values={"m1": -1.0})
    s.connect("q.theta", "inv.theta_mcp")
    with pytest.raises(cosim.FMUError, match="inv: fmi2SetReal returned Error at t = 0; FMU log: .*"
                                             "m1 = -1 is below its minimum"):
        s.run(0.01, 1e-3)
    s = System()
    s.add_block("q", lambda t, u: 0.1, outputs=["theta"])
    s.add_fmu("inv", fmu(3, "FingerInverseDynamics"), start_values={"m1": -1.0})
    s.connect("q.theta", "inv.theta_mcp")
    with pytest.raises(cosim.FMUError, match="inv: fmi3SetFloat64 returned Error at t = 0"):
        s.run(0.01, 1e-3)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_discard_and_init_error_carry_the_fmus_message(version):
    """A geometry that leaves its assembly range mid-run: doStep returns Discard."""
    fn = "fmi2DoStep" if version == 2 else "fmi3DoStep"
    s = System()
    s.add_fmu("finger", fmu(version, "UnderactuatedFinger"), start_values={"omega": 3.0, "L2": 0.062})
    with pytest.raises(cosim.FMUError, match=f"finger: {fn} returned Discard at t = .*; FMU log: .*"
                                             "could not solve the implicit equations.*discarded"):
        s.run(1.0, 1e-2, progress=False)
    s = System()
    s.add_fmu("finger", fmu(version, "UnderactuatedFinger"), start_values={"L2": 0.07})
    with pytest.raises(cosim.FMUError, match="EnterInitializationMode returned Error at t = 0; FMU log: "
                                             ".*could not solve the implicit equations at t = 0"):
        s.run(1.0, 1e-2, progress=False)


def test_errors_are_cosim_errors():
    for cls in (cosim.UnknownComponentError, cosim.UnknownVariableError, cosim.InvalidConnectionError,
                cosim.AlgebraicLoopError, cosim.ExperimentError, cosim.BlockError, cosim.NonFiniteError,
                cosim.SSPExportError):
        assert issubclass(cls, cosim.CosimError)
    # a failing FMU call is the FMU wrapper's error, the same in the master and elsewhere
    from fingersim.errors import ComputationError
    from fingersim.fmi import FMUError
    assert cosim.FMUError is FMUError and issubclass(FMUError, ComputationError)


# ----------------------------------------------------------------------------- misc
def test_progress_bar_and_csv(tmp_path, capsys, monkeypatch):
    import fcntl
    import os
    import pty
    import struct
    import sys
    import termios
    s = System()
    s.add_fmu("finger", fmu(2, "UnderactuatedFinger"))
    s.add_block("rate", lambda t, u: -0.4, outputs=["w"])
    s.connect("rate.w", "finger.omega")
    res = s.run(1.2, 1e-3, record=["finger.X3"], progress=True)     # 1200 steps, not a terminal: no bar
    assert capsys.readouterr().err == ""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))   # a terminal of 80 columns
    os.set_blocking(master, False)
    with os.fdopen(slave, "w") as tty:
        monkeypatch.setattr(sys, "stderr", tty)
        s.run(1.2, 1e-3, progress=True)                             # on a terminal: a bar
        tty.flush()
        assert "co-simulation" in os.read(master, 65536).decode(errors="replace")
        s.run(0.5, 1e-3, progress=True)                             # 500 steps: no bar
        tty.flush()
        try:
            shown = os.read(master, 65536)
        except BlockingIOError:
            shown = b""
        assert b"co-simulation" not in shown
        monkeypatch.undo()
    os.close(master)
    p = cosim.write_csv(res, tmp_path / "run.csv")
    lines = Path(p).read_text().splitlines()
    assert lines[0] == "time,rate.w,finger.omega,finger.X3"
    back = np.loadtxt(p, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back[:, 3], res["finger.X3"])
    assert len(back) == 1201


def test_zero_order_hold_keeps_the_sample_value():
    """add_hold at a step of a quarter period: the output is the input at the last sample instant."""
    ts, h = 4e-3, 1e-3
    s = System()
    s.add_block("ramp", lambda t: {"r": 1.0 + 10.0 * t}, outputs=["r"], feedthrough=False)
    s.add_hold("zoh", ts, value=-1.0)
    s.connect("ramp.r", "zoh.u")
    res = s.run(0.02, h, record=["zoh.y"], progress=False)
    t = res["time"]
    last_sample = np.floor(t / ts + 1e-9) * ts
    np.testing.assert_allclose(res["zoh.y"], 1.0 + 10.0 * last_sample, rtol=0, atol=1e-12)
    with pytest.raises(cosim.ExperimentError):
        System().add_hold("bad", 0.0)
