"""A design as a model definition: the VelocityController block and FMU.

Velocity controllers
--------------------
A design is a discrete-time, strictly proper, observer-based state feedback
with integral action, for a plant ``x' = A x + B u``, ``y = C x`` (the
measured velocities y; D = 0) discretised by zero-order hold with the
sample period Ts (``Ad, Bd, Cd``). The controller state is
``xc = (xhat, xi)``:

    xi(k+1)   = xi(k) + Ts (r(k) - y(k))                (integral of the error)
    u(k)      = -Kx xhat(k) - Ki xi(k)                   (state feedback)
    xhat(k+1) = Ad xhat(k) + Bd u(k) + L (y(k) - Cd xhat(k))   (predictor)

The command depends on the controller state only (D_c = 0): the command of
sample k is known at the sample instant, which is what a sampled controller
with one sample of computation time does and what a co-simulation master
can exchange without an algebraic loop. ``K = (Kx, Ki)`` comes from
discrete LQR (:func:`design_lqr`, :func:`control.dlqr` on the plant
augmented with the integrator) or pole placement (:func:`design_place`,
:func:`control.place`); the predictor gain L is the steady-state Kalman
predictor (dual :func:`control.dlqr` with process noise ``Bd Su Bd^T`` and
measurement noise ``Sy``) or placed poles. By the separation principle the
closed-loop poles are ``eig(Aa - Ba K)`` together with ``eig(Ad - L Cd)``;
:func:`closed_loop` forms the discrete closed loop with python-control and
every design checks that all its poles lie inside the unit circle.

Saturation and anti-windup: the command is clipped to
``[command_min, command_max]`` (e.g. the motor supply +-6 V); with
``v = Cc xc + Dc w`` the unclipped and ``c = clip(v)`` the applied command,

    xc(k+1) = Ac xc(k) + Bc w(k) + Baw (c(k) - v(k)),
    Baw = (Bd ; -g_aw pinv(Ki)),

i.e. the predictor is driven by the applied command (so it stays correct in
saturation) and the integrators are corrected by back-calculation with the
per-sample tracking gain ``g_aw`` (default 1: after a saturated sample the
integrator is set so that the unclipped command would have equalled the
applied one). Without saturation ``c = v`` and the controller is the linear
``(Ac, Bc, Cc, Dc)``.

Gain scheduling (:func:`gain_schedule`): one design per value of a
scheduling variable (e.g. the crank angle alpha, along which the linkage's
tip-speed gain |J3| changes); the controller matrices are interpolated
linearly between the points (the variable is clamped to the table range).
All points share the plant's state coordinates, so the realisations are
consistent and element-wise interpolation is meaningful; the closed loops
are checked at every point and at every interval midpoint (interpolated
controller on the plant linearised there).

A :class:`VelocityDesign` saves to JSON (with the plant's name and interface
signature), loads (:func:`load`, raising :class:`PlantMismatchError` for
another plant), gives its controller as a python-control StateSpace,
simulates the linear closed loop with :func:`control.forced_response`, runs
the saturated controller on sequences (:meth:`VelocityDesign.run`) and
becomes a model definition (:func:`velocity_controller_model`, exported as the
VelocityController FMU) that computes the very same commands.

Feedforward
-----------
``velocity_controller_model(design, feedforward=True)`` (and the
``feedforward`` argument of :meth:`VelocityDesign.run` /
:meth:`ControllerRuntime.step`) adds one input ``feedforward_<u>``
(``feedforward`` if SISO) per command, e.g. the joint torques of an
inverse-dynamics model along the reference motion. It is added to the
feedback command BEFORE the saturation, and the anti-windup sees the
saturated total: with ``v = Cc xc + Dc w`` and the feedforward f,

    c = clip(v + f),
    xc(k+1) = Ac xc(k) + Bc w(k) + Baw (c(k) - v(k) - f(k)) + Bff f(k),
    Bff = (Bd ; 0),

so the predictor is driven by the applied total command c (as without
feedforward: ``Ad xhat + Bd c + L (y - Cd xhat)``) and the integrators are
back-calculated only by the part of the total that the saturation removed
(without saturation they integrate the rate error alone, whatever f is).
With f = 0 this is the controller without feedforward. The command then
has direct feedthrough from ``feedforward_<u>`` (still none from the
references and measurements), which the modelDescription declares.

The state feedback ``-Kx xhat`` acts on the whole predicted state: along a
moving reference it opposes the motion itself (for the exoskeleton's LQR
design ``Kx`` adds about 0.03 N m s/rad of damping at the MCP, more than
the joint's own 0.0225), so an inverse-dynamics feedforward alone leaves
that torque to the integrators. With ``reference_state=True`` the state
feedback acts on the deviation from the state that belongs to the
reference, ``-Kx (xhat - Nx r)``: the command gains the term ``Kx Nx r``
(:func:`reference_state_gain`; ``Nx`` from the steady state
``(Ad - I) Nx + Bd Nu = 0``, ``Cd Nx = I``, i.e. ``Nx = I`` for a plant
whose states are the measured rates), treated like f (``e = Kx Nx r + f``
in place of f above: ``c = clip(v + e)``, predictor driven by c,
integrators back-calculated by ``c - v - e``), and the command then also
depends directly on the references. Fixed designs only.
"""

from __future__ import annotations

import math
import re

import casadi as ca
import control
import numpy as np

from ..model import Model
from .design import VelocityDesign, _dm
from .exceptions import DesignError
from .runtime import reference_state_gain

__all__ = ["velocity_controller_model", "controller_model"]


def velocity_controller_model(design: VelocityDesign, name: str = "VelocityController",
                              feedforward: bool = False, reference_state: bool = False) -> Model:
    """The design as a model definition (for the FMU and Modelica exporters).

    The interface of the model:

    inputs
        ``reference`` and ``measurement`` (SISO; ``reference_<y>`` and
        ``measurement_<y>`` per measured velocity y otherwise), in the
        plant's units; for a gain-scheduled design also ``schedule``: the
        scheduling variable (e.g. the crank angle alpha in rad), clamped
        to the table range.
    output
        ``command`` (``command_<u>`` per plant input otherwise), saturated.
    parameters
        ``command_min`` and ``command_max`` (``..._<u>`` per command) when
        the design saturates its commands; the controller matrices are
        constants of the definition (a new design is a new model).
    discrete states
        ``xhat_<plant state>`` and ``xi_<measurement>``, from 0, updated
        every ``sample_period = Ts`` seconds from ``t = 0``.

    At the sample instant ``t_k = k Ts`` the command is
    ``c = clip(Cc xc + Dc w)`` with the held state, then
    ``xc <- Ac xc + Bc w + Baw (c - v)``: exactly :meth:`VelocityDesign.run`.

    Parameters
    ----------
    design : VelocityDesign
    name : str
        Model (and FMU) name.
    feedforward : bool
        Add the inputs ``feedforward_<u>`` (``feedforward`` if SISO; after
        all the other inputs, start 0, in the command's unit), one per
        command, added to the command before the saturation; the
        anti-windup sees the saturated total (the module's *Feedforward*:
        ``c = clip(v + f)``, ``xc <- Ac xc + Bc w + Baw (c - v - f) + Bff f``,
        exactly :meth:`VelocityDesign.run` with ``feedforward``). The
        command then depends directly on these inputs (and on nothing else
        but the held state). Without it (the default) the model is exactly
        the one without this option.
    reference_state : bool
        State feedback on the deviation from the reference's state,
        ``-Kx (xhat - Nx r)`` (fixed designs; the command then depends
        directly on the references too); see the module's *Feedforward*
        and :func:`reference_state_gain`.

    Returns
    -------
    Model
    """
    d = design
    sched = " (gain-scheduled on " + d.schedule.name + ")" if d.scheduled else ""
    doc = (f"Discrete-time velocity controller for the plant {d.plant} designed by "
           f"{'LQR' if d.method == 'lqr' else 'pole placement'} with integral action{sched}, "
           f"sample period {d.Ts:g} s.\n\n" + __doc__.split("Velocity controllers\n--------------------\n")[1]
           .split("A :class:`VelocityDesign` saves")[0])
    if feedforward or reference_state:
        doc += "\n" + __doc__.split("Feedforward\n-----------\n")[1]
    m = Model(name, f"Discrete linear state-space velocity controller for {d.plant}{sched}, Ts = {d.Ts:g} s",
              start_time=0.0, stop_time=max(1.0, 100 * d.Ts), step_size=d.Ts, documentation=doc)
    m.sample_period = d.Ts
    units_y = [_unit_of(d, y) for y in d.plant_outputs]
    units_u = [_unit_of(d, u) for u in d.plant_inputs]
    lo = hi = None
    if d.command_min is not None:
        lo, hi = [], []
        for cname, un, a, b in zip(d.command_names, units_u, d.command_min, d.command_max):
            suffix = cname[len("command"):]
            lo.append(m.add_parameter("command_min" + suffix, a, un, f"lower limit of {cname}"))
            hi.append(m.add_parameter("command_max" + suffix, b, un, f"upper limit of {cname}"))
            m.add_assertion(lo[-1] < hi[-1], f"command_min{suffix} must be below command_max{suffix}")
    r = [m.add_input(n, 0.0, un, f"reference of {y}") for n, un, y in zip(d.reference_names, units_y, d.plant_outputs)]
    y = [m.add_input(n, 0.0, un, f"measured {yy}") for n, un, yy in
         zip(d.measurement_names, units_y, d.plant_outputs)]
    s = None
    if d.scheduled:
        s = m.add_input("schedule", float(d.values[0]), d.schedule.unit,
                        f"scheduling variable {d.schedule.name}"
                        + (f" ({d.schedule.description})" if d.schedule.description else "")
                        + f", clamped to [{d.values[0]:g}, {d.values[-1]:g}]")
    f = None
    if feedforward:
        f = ca.vertcat(*[m.add_input(n, 0.0, un, f"feedforward of {u}, added to {cn} before the saturation")
                         for n, un, u, cn in zip(d.feedforward_names, units_u, d.plant_inputs, d.command_names)])
    xc = [m.add_discrete_state(n, 0.0, _controller_state_unit(d, n), _controller_state_description(n))
          for n in d.state_names]
    xc = ca.vertcat(*xc)
    w = ca.vertcat(*r, *y)
    Ac, Bc, Cc, Dc, Baw = _scheduled_expr(d, s)
    v = ca.mtimes(Cc, xc) + ca.mtimes(Dc, w)
    extra = None                    # what is added to the linear controller's command
    if reference_state:
        extra = ca.mtimes(_dm(reference_state_gain(d)), ca.vertcat(*r))
    if f is not None:
        extra = f if extra is None else extra + f
    tot = v if extra is None else v + extra
    if lo is not None:
        c = ca.vertcat(*[ca.fmin(ca.fmax(tot[i], lo[i]), hi[i]) for i in range(tot.shape[0])])
    else:
        c = tot
    if extra is None:
        nxt = ca.mtimes(Ac, xc) + ca.mtimes(Bc, w) + ca.mtimes(Baw, c - v)
    else:
        nh = len(d.plant_states)
        Bff = ca.vertcat(Baw[:nh, :], ca.DM.zeros(Baw.shape[0] - nh, Baw.shape[1]))
        nxt = ca.mtimes(Ac, xc) + ca.mtimes(Bc, w) + ca.mtimes(Baw, c - tot) + ca.mtimes(Bff, extra)
    for i, n in enumerate(d.state_names):
        m.set_update(n, nxt[i])
    for i, n in enumerate(d.command_names):
        m.add_output(n, c[i], units_u[i], f"command to the plant input {d.plant_inputs[i]}"
                     + (" plus its feedforward" if f is not None else "")
                     + (" (saturated)" if lo is not None else ""))
    return m.validate()


def _scheduled_expr(d, s):
    """Controller matrices as CasADi expressions of the schedule input (constants if fixed)."""
    keys = ("Ac", "Bc", "Cc", "Dc", "Baw")
    if not d.scheduled or len(d.points) == 1:
        return tuple(_dm(getattr(d.points[0], k)) for k in keys)
    vals = d.values
    sc = ca.fmin(ca.fmax(s, float(vals[0])), float(vals[-1]))
    n = len(vals)
    out = []
    for k in keys:
        expr = 0
        for j in range(n - 1):
            a, b = getattr(d.points[j], k), getattr(d.points[j + 1], k)
            wj = (sc - float(vals[j])) / float(vals[j + 1] - vals[j])
            # the interval VelocityDesign._interval picks for the clamped value
            conds = ([] if j == 0 else [sc >= float(vals[j])]) + ([] if j == n - 2 else [sc < float(vals[j + 1])])
            inside = conds[0] if len(conds) == 1 else ca.logic_and(*conds) if conds else 1
            expr = expr + ca.if_else(inside, _dm(a) + wj * _dm(b - a), ca.DM.zeros(a.shape))
        out.append(expr)
    return tuple(out)


_INTEGRAL_UNIT = {"m/s": "m", "rad/s": "rad", "m/s2": "m/s", "rad/s2": "rad/s", "1/s": "1"}


def _unit_of(d, name):
    return d.units.get(name, "1")


def _controller_state_unit(d, n):
    if n.startswith("xhat_"):
        return _unit_of(d, n[5:])
    return _INTEGRAL_UNIT.get(_unit_of(d, n[3:]), "1")


def _controller_state_description(n):
    if n.startswith("xhat_"):
        return f"predicted plant state {n[5:]}"
    return f"integral of the error of {n[3:]} (reference - measurement)"


# ============================================== any discrete state-space controller
def _identifier(label, prefix, k):
    """A Modelica/FMI-safe name from a python-control signal label (``u[0]`` -> ``u0``)."""
    s = re.sub(r"\W", "", str(label))
    if not s or not (s[0].isalpha() or s[0] == "_"):
        s = f"{prefix}{k}"
    return s


def _per_signal(value, names, what):
    """None, one number for all, or one per name (None entries allowed) -> list."""
    if value is None:
        return [None] * len(names)
    if np.ndim(value) == 0:
        return [float(value)] * len(names)
    vals = list(value)
    if len(vals) != len(names):
        raise DesignError(f"{what} needs {len(names)} values (one per output), not {len(vals)}")
    return [None if v is None else float(v) for v in vals]


def controller_model(sys: control.StateSpace, name: str = "Controller", *, sample_period: float | None = None,
                     inputs: list[str] | None = None, outputs: list[str] | None = None,
                     states: list[str] | None = None, units: dict | None = None,
                     output_min=None, output_max=None, x0=None, description: str | None = None,
                     documentation: str = "") -> Model:
    """Any discrete-time linear state-space controller as a model definition.

    The model samples every ``sample_period`` seconds from the start time:

    .. code-block:: text

        x(k+1) = A x(k) + B u(k)
        y(k)   = clip(C x(k) + D u(k), output_min, output_max)

    with the inputs ``u`` held between samples (the FMU's and Modelica
    block's semantics of discrete states, see
    :mod:`fingersim.export.modelica.blocks`). It exports like any model
    (:func:`fingersim.build_fmu`, Co-Simulation only; :func:`fingersim.write_modelica`).
    A design of :mod:`fingersim.control` with its anti-windup is exported by
    :func:`velocity_controller_model`; this function takes a controller from any
    method (python-control, another tool, hand-tuned).

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time (``sys.dt`` > 0, or ``True`` with ``sample_period`` given).
    name : str
        The model (and FMU) name: an identifier.
    sample_period : float, optional
        Sample period in s (default ``sys.dt``); must equal ``sys.dt`` if both are numbers.
    inputs, outputs, states : list of str, optional
        Signal names (default: the system's labels, with characters that are
        not allowed in identifiers dropped: ``u[0]`` becomes ``u0``).
    units : dict, optional
        Signal name -> unit (fingersim unit strings such as ``'m/s'``, ``'V'``; default ``'1'``).
    output_min, output_max : float or sequence, optional
        Saturation of the outputs (one number for all or one per output; None: no limit).
        Each finite limit becomes a parameter ``<output>_min`` / ``<output>_max``.
    x0 : sequence of float, optional
        Initial controller state (default zeros).
    description, documentation : str, optional

    Returns
    -------
    Model
        Inputs ``inputs``, discrete states ``states``, outputs ``outputs``.

    Raises
    ------
    DesignError
        Continuous-time system, missing or inconsistent sample period, wrong
        number of names or limits, or min > max.

    Examples
    --------
    >>> import control
    >>> pi = control.c2d(control.tf2ss(control.tf([2.0, 10.0], [1.0, 0.0])), 0.01)
    >>> m = controller_model(pi, "PIController", inputs=["error"], outputs=["command"],
    ...                      units={"error": "m/s", "command": "V"}, output_min=-6, output_max=6)
    >>> [v.name for v in m.inputs], [v.name for v in m.outputs], m.sample_period
    (['error'], ['command'], 0.01)
    """
    if not isinstance(sys, control.StateSpace):
        raise DesignError(f"controller_model needs a control.StateSpace, not {type(sys).__name__} "
                          "(convert a transfer function with control.tf2ss)")
    dt = sys.dt
    if dt is None or dt is False or (dt is not True and float(dt) == 0.0):
        raise DesignError("controller_model needs a discrete-time system (sys.dt > 0): discretise it "
                          "first, e.g. control.c2d(sys, Ts)")
    if sample_period is None:
        if dt is True:
            raise DesignError("the system's sample period is unspecified (dt=True): give sample_period")
        sample_period = float(dt)
    sample_period = float(sample_period)
    if not (math.isfinite(sample_period) and sample_period > 0):
        raise DesignError(f"the sample period must be positive, not {sample_period}")
    if dt is not True and not math.isclose(float(dt), sample_period, rel_tol=1e-12):
        raise DesignError(f"sample_period {sample_period:g} s differs from the system's dt {float(dt):g} s")
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (sys.A, sys.B, sys.C, sys.D))
    nx, nu, ny = sys.nstates, sys.ninputs, sys.noutputs

    def names(given, labels, prefix, n, what):
        out = list(given) if given is not None else [_identifier(s, prefix, k) for k, s in enumerate(labels)]
        if len(out) != n:
            raise DesignError(f"{what} needs {n} names, not {len(out)}")
        return out
    u_names = names(inputs, sys.input_labels, "u", nu, "inputs")
    y_names = names(outputs, sys.output_labels, "y", ny, "outputs")
    x_names = names(states, sys.state_labels, "x", nx, "states")
    if len(set(u_names + y_names + x_names)) != nu + ny + nx:
        raise DesignError(f"signal names must be distinct: {u_names + y_names + x_names}")
    units = dict(units or {})
    lo = _per_signal(output_min, y_names, "output_min")
    hi = _per_signal(output_max, y_names, "output_max")
    start = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if start.shape != (nx,):
        raise DesignError(f"x0 needs {nx} values, not {start.size}")
    desc = description or f"Discrete linear state-space controller, Ts = {sample_period:g} s"
    doc = documentation or (
        f"Discrete-time linear controller ({nx} states, {nu} inputs, {ny} outputs) sampled every "
        f"{sample_period:g} s: x(k+1) = A x(k) + B u(k), y(k) = C x(k) + D u(k)"
        + (", saturated" if any(v is not None for v in lo + hi) else "") + ". Generated by "
        "fingersim.control.controller_model from a python-control StateSpace.")
    m = Model(name, desc, start_time=0.0, stop_time=max(1.0, 100 * sample_period), step_size=sample_period,
              documentation=doc)
    m.sample_period = sample_period
    limits = []
    for yn, a, b in zip(y_names, lo, hi):
        if a is not None and b is not None and a > b:
            raise DesignError(f"output {yn}: output_min {a:g} > output_max {b:g}")
        un = units.get(yn, "1")
        pa = None if a is None else m.add_parameter(f"{yn}_min", a, un, f"lower limit of {yn}")
        pb = None if b is None else m.add_parameter(f"{yn}_max", b, un, f"upper limit of {yn}")
        if pa is not None and pb is not None:
            m.add_assertion(pa <= pb, f"{yn}_min must not exceed {yn}_max")
        limits.append((pa, pb))
    u = ca.vertcat(*[m.add_input(n, 0.0, units.get(n, "1"), f"controller input {n}") for n in u_names])
    x = ca.vertcat(*[m.add_discrete_state(n, float(s0), units.get(n, "1"), f"controller state {n}")
                     for n, s0 in zip(x_names, start)])
    if nx:
        nxt = ca.mtimes(_dm(A), x) + (ca.mtimes(_dm(B), u) if nu else 0)
        for i, n in enumerate(x_names):
            m.set_update(n, nxt[i])
    yv = (ca.mtimes(_dm(C), x) if nx else ca.DM.zeros(ny, 1)) + (ca.mtimes(_dm(D), u) if nu else 0)
    for i, (n, (pa, pb)) in enumerate(zip(y_names, limits)):
        e = yv[i]
        if pa is not None:
            e = ca.fmax(e, pa)
        if pb is not None:
            e = ca.fmin(e, pb)
        m.add_output(n, e, units.get(n, "1"), f"controller output {n}"
                     + (" (saturated)" if pa is not None or pb is not None else ""))
    return m.validate()
