"""Linearisation of the models and design of discrete-time velocity controllers.

Linearisation
-------------
:func:`linearize` turns any model definition into a continuous-time
:class:`control.StateSpace` at an operating point. Every matrix is CasADi
automatic differentiation of the model's own expressions (never finite
differences): with ``xdot = f(t, x, u, p, z)``, ``y = g(t, x, u, p, z)`` and
the implicit unknowns defined by ``0 = r(t, x, u, p, z)`` (solved by Newton's
method at the point), the implicit function theorem eliminates z,

    dz/dx = -r_z^-1 r_x,    dz/du = -r_z^-1 r_u,
    A = f_x + f_z dz/dx,    B = f_u + f_z dz/du,
    C = g_x + g_z dz/dx,    D = g_u + g_z dz/du,

which is the forward directional derivative the FMUs export
(:func:`fingersim.export.fmu.kernels.symbolic_system`), written as whole
Jacobian blocks. Linear unknowns are already eliminated by
:meth:`fingersim.model.Model.explicit`. Discrete states are held at their
values (start values unless given). :func:`fmu_linearize` builds the same
StateSpace from an FMU's ``fmi2GetDirectionalDerivative`` /
``fmi3GetDirectionalDerivative``; the tests compare both.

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

import ctypes
import hashlib
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import control
import numpy as np

from .model import Model

__all__ = [
    "ControlError", "LinearizationError", "DesignError", "PlantMismatchError", "DesignFileError",
    "Linearizer", "linearize", "trim", "fmu_linearize", "max_relative_difference",
    "DesignPoint", "Schedule", "VelocityDesign", "design_lqr", "design_place", "gain_schedule",
    "closed_loop", "load", "velocity_controller_model", "prosthetic_plant", "tip_speed_gain",
    "prosthetic_lqr_weights", "exoskeleton_lqr_weights", "prosthetic_design", "exoskeleton_plant",
    "exoskeleton_design", "PROSTHETIC_TS", "PROSTHETIC_VOLTAGE_LIMIT", "EXOSKELETON_TS",
    "EXOSKELETON_TORQUE_LIMIT", "FORMAT", "FORMAT_VERSION", "ControllerRuntime", "PROSTHETIC_OBSERVER",
    "EXOSKELETON_OBSERVER", "EXOSKELETON_POSES", "reference_state_gain",
]

#: file format name and version of a saved design
FORMAT = "fingersim.VelocityDesign"
FORMAT_VERSION = 1


class ControlError(Exception):
    """Base class of the errors of :mod:`fingersim.control`."""


class LinearizationError(ControlError, ValueError):
    """A linearisation is ill-posed: unknown name, no Newton convergence, singular r_z."""


class DesignError(ControlError, ValueError):
    """A controller cannot be designed, or a designed closed loop is not stable."""


class PlantMismatchError(ControlError, ValueError):
    """A saved controller is used with a plant it was not designed for."""


class DesignFileError(ControlError, ValueError):
    """A design file is not a readable fingersim velocity design."""


# ============================================================ linearisation
def _names(vs):
    return [v.name for v in vs]


def _fill(kind, names, defaults, given):
    """Vector of ``defaults`` (by ``names``) overridden by the dict ``given``."""
    vals = dict(zip(names, (float(d) for d in defaults)))
    for k, v in (given or {}).items():
        if k not in vals:
            raise LinearizationError(f"no {kind} named {k!r}; known: {', '.join(names) or 'none'}")
        v = float(v)
        if not math.isfinite(v):
            raise LinearizationError(f"{kind} {k} = {v} is not finite")
        vals[k] = v
    return np.array([vals[n] for n in names], dtype=float)


class Linearizer:
    """Operating points and AD Jacobians of one model (the CasADi functions are built once).

    Parameters
    ----------
    model : Model
    """

    #: residual (max |r|) below which Newton's solution is accepted
    RESIDUAL_TOL = 1e-9

    def __init__(self, model):
        self.model = model
        self.fun = model.functions()
        self.x_names = _names(model.states)
        self.u_names = _names(model.inputs)
        self.p_names = _names(model.parameters)
        self.z_names = _names(model.implicits)
        self.xd_names = _names(model.discretes)
        nx, nu, npar, nz, nxd = (len(self.x_names), len(self.u_names), len(self.p_names),
                                 len(self.z_names), len(self.xd_names))
        t = ca.SX.sym("t")
        x, u, p, z, xd = (ca.SX.sym(n, k) for n, k in
                          (("x", nx), ("u", nu), ("p", npar), ("z", nz), ("xd", nxd)))
        args = [t, x, u, p, z, xd]
        xdot, y, r = (self.fun[k](*args) for k in ("ode", "out", "resid"))
        jac = [ca.densify(ca.jacobian(e, s)) for e in (xdot, y, r) for s in (x, u, z)]
        self._jac = ca.Function("linearization_blocks", args, jac)
        self._eval = ca.Function("xdot_y", args, [xdot, y])
        if nz:
            g = ca.Function("g", [z, ca.vertcat(t, x, u, p, xd)], [r])
            self._root = ca.rootfinder("operating_point_newton", "newton", g,
                                       {"abstol": model.newton_tolerance, "max_iter": 50,
                                        "error_on_fail": False})
        d = model.defaults()
        self.p_default = np.array(d["p"], dtype=float)
        self.u_default = np.array(d["u"], dtype=float)
        self.z_guess = np.array(d["z"], dtype=float)
        self.xd_default = np.array(d["xd"], dtype=float)

    # ---------------------------------------------------------- points
    def start_states(self, p, t=0.0):
        """States from their start expressions at parameters ``p`` (vector)."""
        nx = len(self.x_names)
        return np.array(self.fun["start"](t, np.zeros(nx), self.u_default, p, self.z_guess,
                                          self.xd_default)).ravel()

    def vectors(self, x=None, u=None, p=None, xd=None, t=0.0):
        """Numeric ``(x, u, p, xd)`` from dicts by name (defaults: starts)."""
        p = _fill("parameter", self.p_names, self.p_default, p)
        u = _fill("input", self.u_names, self.u_default, u)
        xd = _fill("discrete state", self.xd_names, self.xd_default, xd)
        x = _fill("state", self.x_names, self.start_states(p, t), x)
        return x, u, p, xd

    def _newton(self, t, x, u, p, xd, guess):
        z = np.array(self._root(guess, np.concatenate([[t], x, u, p, xd]))).ravel()
        r = np.array(self.fun["resid"](t, x, u, p, z, xd)).ravel()
        ok = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(r))
                  and np.max(np.abs(r)) <= self.RESIDUAL_TOL)
        return z, r, ok

    def solve_z(self, t, x, u, p, xd, z_guess=None):
        """Implicit unknowns at a point by Newton's method.

        With ``z_guess`` Newton starts there. Otherwise it starts from the
        model's guess, which belongs to the model's start point (default
        parameters and inputs, start states); if the point differs, the
        solution is continued along the straight line from the start point
        in 8, 16, ... 64 steps, each warm-started from the previous one, so
        it stays on the branch of the guess (e.g. the linkage's assembly mode).
        """
        if not self.z_names:
            return np.zeros(0)
        if z_guess is not None:
            z, r, ok = self._newton(t, x, u, p, xd, np.asarray(z_guess, dtype=float))
        else:
            x0 = self.start_states(self.p_default, t)
            start = np.concatenate([x0, self.u_default, self.p_default])
            target = np.concatenate([x, u, p])
            nx, nu = len(x), len(u)
            if np.array_equal(start, target):
                z, r, ok = self._newton(t, x, u, p, xd, self.z_guess)
            else:
                ok, n = False, 8
                while not ok and n <= 64:
                    z = self.z_guess.copy()
                    for k in range(1, n + 1):
                        v = start + (target - start) * k / n
                        z, r, ok = self._newton(t, v[:nx], v[nx:nx + nu], v[nx + nu:], xd, z)
                        if not ok:
                            break
                    n *= 2
        if not ok:
            worst = int(np.argmax(np.abs(np.nan_to_num(r, nan=np.inf))))
            raise LinearizationError(
                f"{self.model.name}: Newton found no operating point: residual "
                f"{self.model.residuals[worst][1]!r} = {r[worst]:.3g}")
        return z

    def evaluate(self, x, u, p, xd=None, z_guess=None, t=0.0):
        """``(xdot, y, z)`` at numeric vectors (z solved; outputs in model.outputs order)."""
        xd = self.xd_default if xd is None else np.asarray(xd, dtype=float)
        z = self.solve_z(t, x, u, p, xd, z_guess)
        xdot, y = (np.array(v).ravel() for v in self._eval(t, x, u, p, z, xd))
        return xdot, y, z

    # -------------------------------------------------------- jacobians
    def jacobians(self, x, u, p, xd, z, t=0.0):
        """Full ``(A, B, C, D)`` over all states, inputs and ``model.outputs`` at a solved point."""
        fx, fu, fz, gx, gu, gz, rx, ru, rz = (np.array(m, dtype=float).reshape(m.shape)
                                              for m in self._jac(t, x, u, p, z, xd))
        if self.z_names:
            try:
                dz = -np.linalg.solve(rz, np.hstack([rx, ru]))
            except np.linalg.LinAlgError:
                raise LinearizationError(f"{self.model.name}: the residual Jacobian dr/dz is singular at "
                                         "the operating point") from None
            nx = rx.shape[1]
            dzdx, dzdu = dz[:, :nx], dz[:, nx:]
            return fx + fz @ dzdx, fu + fz @ dzdu, gx + gz @ dzdx, gu + gz @ dzdu
        return fx, fu, gx, gu

    def output_names(self):
        """FMI output order: states marked output, then the outputs."""
        return [v.name for v in self.model.states if v.output] + _names(self.model.outputs)

    def linearize(self, x=None, u=None, p=None, outputs=None, inputs=None, frozen=(), xd=None,
                  z_guess=None, t=0.0):
        """See :func:`linearize`."""
        m = self.model
        xv, uv, pv, xdv = self.vectors(x, u, p, xd, t)
        z = self.solve_z(t, xv, uv, pv, xdv, z_guess)
        A, B, C, D = self.jacobians(xv, uv, pv, xdv, z, t)
        nx = len(self.x_names)
        # outputs: rows of (C, D) of model.outputs, or unit rows for states
        all_out = self.output_names()
        outputs = list(all_out if outputs is None else outputs)
        out_names = _names(m.outputs)
        Crows, Drows = [], []
        for name in outputs:
            if name in out_names:
                k = out_names.index(name)
                Crows.append(C[k]), Drows.append(D[k])
            elif name in self.x_names:
                e = np.zeros(nx)
                e[self.x_names.index(name)] = 1.0
                Crows.append(e), Drows.append(np.zeros(len(self.u_names)))
            else:
                raise LinearizationError(f"{m.name} has no output or state {name!r}; outputs: "
                                         f"{', '.join(all_out) or 'none'}")
        C = np.array(Crows).reshape(len(outputs), nx)
        D = np.array(Drows).reshape(len(outputs), len(self.u_names))
        inputs = list(self.u_names if inputs is None else inputs)
        for name in inputs:
            if name not in self.u_names:
                raise LinearizationError(f"{m.name} has no input {name!r}; inputs: "
                                         f"{', '.join(self.u_names) or 'none'}")
        ui = [self.u_names.index(n) for n in inputs]
        B, D = B[:, ui], D[:, ui]
        for name in frozen:
            if name not in self.x_names:
                raise LinearizationError(f"{m.name} has no state {name!r} to freeze")
        keep = [i for i, n in enumerate(self.x_names) if n not in set(frozen)]
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
        states = [self.x_names[i] for i in keep]
        sys = control.StateSpace(A.reshape(len(keep), len(keep)), B.reshape(len(keep), len(inputs)),
                                 C.reshape(len(outputs), len(keep)), D, 0,
                                 inputs=inputs, outputs=outputs, states=states, name=m.name)
        sys.fingersim = {
            "model": m.name, "t": float(t),
            "x": dict(zip(self.x_names, map(float, xv))), "u": dict(zip(self.u_names, map(float, uv))),
            "p": dict(zip(self.p_names, map(float, pv))), "z": dict(zip(self.z_names, map(float, z))),
            "xd": dict(zip(self.xd_names, map(float, xdv))), "frozen": list(frozen),
            "units": {v.name: v.unit for v in m.variables if v.name in set(inputs) | set(outputs) | set(states)},
            "token": _token(m),
        }
        return sys


def _token(model):
    """The model's FMI instantiation token (interface hash), recorded with each operating point."""
    from .export.fmu.kernels import model_token
    return model_token(model)


def linearize(model, x=None, u=None, p=None, outputs=None, inputs=None, frozen=(), xd=None,
              z_guess=None, t=0.0):
    """Linearise a model at an operating point by CasADi AD.

    Parameters
    ----------
    model : Model or Linearizer
    x, u, p : dict, optional
        States, inputs, parameters by name. Defaults: parameter and input
        start values; states from their start expressions evaluated at p.
    outputs : list of str, optional
        Output rows by name (outputs, or states marked output). Default:
        every FMI output, in FMI order (states marked output first).
    inputs : list of str, optional
        Input columns by name; default all inputs.
    frozen : sequence of str
        States held at their operating values and removed from the state
        vector (a scheduling variable such as the linkage's crank angle, or
        an integrator that feeds nothing back, such as a motor's output angle).
    xd : dict, optional
        Discrete states (held), default their start values.
    z_guess : array_like, optional
        Start of Newton's method for the implicit unknowns (default: the
        model's guess, continued from the start point, see
        :meth:`Linearizer.solve_z`).
    t : float
        Time of the point.

    Returns
    -------
    control.StateSpace
        Continuous time (dt = 0), with input, output and state names, named
        after the model; attribute ``fingersim`` holds the operating point
        (dicts ``x u p z xd`` by name). A model without states gives a
        D-only system.

    Raises
    ------
    LinearizationError
        Unknown name, no Newton convergence, singular dr/dz.
    """
    lin = model if isinstance(model, Linearizer) else Linearizer(model)
    return lin.linearize(x, u, p, outputs, inputs, frozen, xd, z_guess, t)


def trim(model, inputs, states=None, x=None, u=None, p=None, tol=1e-12, max_iter=20):
    """Inputs that make chosen state derivatives vanish (an equilibrium), by Newton's method.

    Parameters
    ----------
    model : Model or Linearizer
    inputs : list of str
        Inputs to adjust (as many as ``states``).
    states : list of str, optional
        States whose derivatives must vanish; default the last
        ``len(inputs)`` states (e.g. the joint rates of a mechanism, whose
        accelerations the joint torques set).
    x, u, p : dict, optional
        The point (see :func:`linearize`); ``u`` gives the start of the
        iteration and the values of the other inputs.

    Returns
    -------
    dict
        All inputs by name at the equilibrium.
    """
    lin = model if isinstance(model, Linearizer) else Linearizer(model)
    states = list(lin.x_names[-len(inputs):] if states is None else states)
    if len(states) != len(inputs):
        raise LinearizationError(f"trim needs as many states as inputs ({len(states)} != {len(inputs)})")
    xv, uv, pv, xdv = lin.vectors(x, u, p)
    si = [lin.x_names.index(s) for s in states]
    ui = [lin.u_names.index(n) for n in inputs]
    z = None
    for _ in range(max_iter):
        xdot, _, z = lin.evaluate(xv, uv, pv, xdv, z_guess=z)
        res = xdot[si]
        if np.max(np.abs(res), initial=0.0) <= tol:
            break
        _, B, _, _ = lin.jacobians(xv, uv, pv, xdv, z)
        uv = uv.copy()
        uv[ui] -= np.linalg.solve(B[np.ix_(si, ui)], res)
    else:
        raise LinearizationError(f"{lin.model.name}: trim did not converge (|xdot| = {np.max(np.abs(res)):.3g})")
    return dict(zip(lin.u_names, map(float, uv)))


def fmu_linearize(fmu_path, x=None, u=None, p=None, outputs=None, inputs=None, start_time=0.0):
    """The same StateSpace as :func:`linearize`, from an FMU's directional derivatives.

    The FMU (FMI 2 or 3) is instantiated for Model Exchange with fmpy's
    low-level classes, parameters and inputs are set, it is initialised and
    put in continuous-time mode, the states are set with
    ``setContinuousStates`` and the Jacobian is assembled column by column
    from ``getDirectionalDerivative`` with unit seeds on the states and inputs.

    Parameters
    ----------
    fmu_path : path
    x, u, p : dict, optional
        States, inputs, parameters by name (defaults: as initialised).
    outputs, inputs : list of str, optional
        As :func:`linearize` (default: every output, every input).

    Returns
    -------
    control.StateSpace
    """
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu_path))
    version = int(md.fmiVersion[0])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    der_vars = [v for v in md.modelVariables if v.derivative is not None]
    states = [v.derivative.name for v in der_vars]
    derivs = [v.name for v in der_vars]
    all_inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    all_outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = list(all_inputs if inputs is None else inputs)
    outputs = list(all_outputs if outputs is None else outputs)
    for n in list(inputs) + list(outputs) + list(x or {}) + list(u or {}) + list(p or {}):
        if n not in vr:
            raise LinearizationError(f"{md.modelName}: the FMU has no variable {n!r}")
    tmp = tempfile.mkdtemp(prefix="fingersim_lin_")
    unzip = extract(str(fmu_path), tmp)
    kw = dict(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier,
              instanceName="linearize")
    if version == 2:
        from fmpy.fmi2 import FMU2Model
        fmu = FMU2Model(**kw)
        fmu.instantiate()
        set_real, get_real = fmu.setReal, fmu.getReal
    else:
        from fmpy.fmi3 import FMU3Model
        fmu = FMU3Model(**kw)
        fmu.instantiate()
        set_real, get_real = fmu.setFloat64, fmu.getFloat64

    def put(values):
        if values:
            set_real([vr[k] for k in values], [float(v) for v in values.values()])

    try:
        put(p)
        put(u)
        if version == 2:
            fmu.setupExperiment(startTime=start_time)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.newDiscreteStates()
        else:
            fmu.enterInitializationMode(startTime=start_time)
            fmu.exitInitializationMode()
            fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        if states:
            xv = np.array(get_real([vr[s] for s in states]), dtype=float)
            for k, v in (x or {}).items():
                if k not in states:
                    raise LinearizationError(f"{md.modelName}: {k!r} is not a state of the FMU")
                xv[states.index(k)] = float(v)
            xv = np.ascontiguousarray(xv)
            fmu.setContinuousStates(xv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), len(xv))
        put(u)
        knowns = [vr[n] for n in states + inputs]
        unknowns = [vr[n] for n in derivs + outputs]
        J = np.zeros((len(unknowns), len(knowns)))
        for j in range(len(knowns)):
            seed = [0.0] * len(knowns)
            seed[j] = 1.0
            J[:, j] = fmu.getDirectionalDerivative(unknowns, knowns, seed)
    finally:
        try:
            fmu.terminate()
        finally:
            fmu.freeInstance()
    nx = len(states)
    sys = control.StateSpace(J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:], 0,
                             inputs=inputs, outputs=outputs, states=states, name=md.modelName)
    return sys


def max_relative_difference(sys1, sys2, floor=1e-12):
    """Largest element-wise relative difference of the (A, B, C, D) of two systems.

    Each element difference is divided by ``max(|element of sys2|,
    floor * max |matrix of sys2|)``, so structurally zero elements compare
    absolutely at the scale of their matrix.
    """
    worst = 0.0
    for a, b in zip((sys1.A, sys1.B, sys1.C, sys1.D), (sys2.A, sys2.B, sys2.C, sys2.D)):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if a.shape != b.shape:
            raise ValueError(f"matrix shapes differ: {a.shape} vs {b.shape}")
        if not a.size:
            continue
        scale = max(np.max(np.abs(b)), 1e-300)
        rel = np.abs(a - b) / np.maximum(np.abs(b), floor * scale)
        worst = max(worst, float(np.max(rel)))
    return worst


# ================================================================= designs
def _dm(a):
    """A numpy matrix as a sparse CasADi DM (exact zeros dropped, so they add no terms)."""
    return ca.sparsify(ca.DM(np.asarray(a, dtype=float)))


@dataclass
class DesignPoint:
    """The controller (and its discrete plant) at one operating point.

    Attributes
    ----------
    Ac, Bc, Cc, Dc : ndarray
        Linear controller: ``xc+ = Ac xc + Bc w``, ``v = Cc xc + Dc w`` with
        ``w = (reference, measurement)``.
    Baw : ndarray
        Anti-windup input matrix (multiplies ``clip(v) - v``).
    K, L : ndarray
        State feedback ``(Kx, Ki)`` and predictor gain.
    Ad, Bd, Cd, Dd : ndarray
        The plant discretised by zero-order hold.
    poles : ndarray (complex)
        Closed-loop poles (discrete).
    value : float or None
        The scheduling variable's value (None for a fixed design).
    operating_point : dict
        What the plant linearisation recorded (``StateSpace.fingersim``).
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Baw: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    poles: np.ndarray
    value: float | None = None
    operating_point: dict = field(default_factory=dict)

    _MATS = ("Ac", "Bc", "Cc", "Dc", "Baw", "K", "L", "Ad", "Bd", "Cd", "Dd")

    def to_json(self):
        d = {k: np.asarray(getattr(self, k)).tolist() for k in self._MATS}
        d["shapes"] = {k: list(np.asarray(getattr(self, k)).shape) for k in self._MATS}
        d["poles"] = [[float(z.real), float(z.imag)] for z in np.asarray(self.poles)]
        d["value"] = self.value
        d["operating_point"] = self.operating_point
        return d

    @classmethod
    def from_json(cls, d):
        mats = {k: np.array(d[k], dtype=float).reshape(d["shapes"][k]) for k in cls._MATS}
        poles = np.array([complex(a, b) for a, b in d["poles"]])
        return cls(**mats, poles=poles, value=d["value"], operating_point=d.get("operating_point", {}))


@dataclass
class Schedule:
    """The scheduling variable of a gain-scheduled design.

    Attributes
    ----------
    name : str
        What is scheduled on (e.g. ``'alpha'``); the controller model's
        extra input is called ``schedule`` and carries this variable.
    unit : str
        Its unit (e.g. ``'rad'``).
    description : str
    """

    name: str
    unit: str = "1"
    description: str = ""


@dataclass
class VelocityDesign:
    """A discrete-time velocity controller with integral action (fixed or gain-scheduled).

    Build it with :func:`design_lqr`, :func:`design_place` or
    :func:`gain_schedule`; save with :meth:`save`, load with :func:`load`.

    Attributes
    ----------
    plant : str
        Name of the plant it was designed for.
    plant_inputs, plant_outputs, plant_states : list of str
        The plant's signals: commands, measured velocities, states.
    Ts : float
        Sample period, s.
    method : str
        ``'lqr'`` or ``'place'``.
    settings : dict
        Weights (``Q``, ``R``), observer noise (``Su``, ``Sy``) or poles,
        anti-windup gain: everything the design was made from.
    points : list of DesignPoint
        One for a fixed design; one per scheduling value otherwise.
    schedule : Schedule or None
    command_min, command_max : list of float or None
        Saturation of each command (None: no saturation).
    """

    plant: str
    plant_inputs: list
    plant_outputs: list
    plant_states: list
    Ts: float
    method: str
    settings: dict
    points: list
    schedule: Schedule | None = None
    command_min: list | None = None
    command_max: list | None = None
    description: str = ""
    units: dict = field(default_factory=dict)

    # ---------------------------------------------------------- names
    @property
    def n_commands(self):
        return len(self.plant_inputs)

    @property
    def n_measurements(self):
        return len(self.plant_outputs)

    @property
    def scheduled(self):
        return self.schedule is not None

    def _signal(self, prefix, names):
        return [prefix] if len(names) == 1 else [f"{prefix}_{n}" for n in names]

    @property
    def reference_names(self):
        """Controller input names of the references (``reference`` if SISO)."""
        return self._signal("reference", self.plant_outputs)

    @property
    def measurement_names(self):
        """Controller input names of the measurements (``measurement`` if SISO)."""
        return self._signal("measurement", self.plant_outputs)

    @property
    def command_names(self):
        """Controller output names (``command`` if SISO)."""
        return self._signal("command", self.plant_inputs)

    @property
    def feedforward_names(self):
        """Feedforward input names of the model with ``feedforward=True`` (``feedforward`` if SISO)."""
        return self._signal("feedforward", self.plant_inputs)

    @property
    def state_names(self):
        """Controller state names: ``xhat_<plant state>`` then ``xi_<measurement>``."""
        return [f"xhat_{s}" for s in self.plant_states] + [f"xi_{y}" for y in self.plant_outputs]

    @property
    def signature(self):
        """Hash of the plant's name and interface (what a plant must match to use this design)."""
        return _signature(self.plant, self.plant_inputs, self.plant_outputs, self.plant_states)

    @property
    def values(self):
        """Scheduling values of the points (None for a fixed design)."""
        return None if self.schedule is None else np.array([pt.value for pt in self.points])

    # ------------------------------------------------------- matrices
    def _interval(self, s):
        """``(j, w)``: interval j of the table and the weight of point j+1 (0 <= w <= 1)."""
        vals = self.values
        s = min(max(float(s), vals[0]), vals[-1])
        j = int(np.searchsorted(vals, s, side="right")) - 1
        j = min(max(j, 0), len(vals) - 2)
        return j, (s - vals[j]) / (vals[j + 1] - vals[j])

    def matrices(self, schedule=None):
        """``(Ac, Bc, Cc, Dc, Baw)`` of the controller, interpolated at ``schedule`` if scheduled.

        Interpolation: ``M = M_j + w (M_{j+1} - M_j)`` on the interval j
        holding the clamped value, ``w = (s - s_j) / (s_{j+1} - s_j)``.
        """
        keys = ("Ac", "Bc", "Cc", "Dc", "Baw")
        if not self.scheduled:
            return tuple(getattr(self.points[0], k) for k in keys)
        if schedule is None:
            raise DesignError(f"the design for {self.plant} is scheduled on {self.schedule.name}: "
                              "give its value (schedule=...)")
        if len(self.points) == 1:
            return tuple(getattr(self.points[0], k) for k in keys)
        j, w = self._interval(schedule)
        a, b = self.points[j], self.points[j + 1]
        return tuple(getattr(a, k) + w * (getattr(b, k) - getattr(a, k)) for k in keys)

    def point(self, schedule=None):
        """The design point nearest to ``schedule`` (the only one for a fixed design)."""
        if not self.scheduled or schedule is None:
            return self.points[0]
        return self.points[int(np.argmin(np.abs(self.values - float(schedule))))]

    def controller_ss(self, schedule=None):
        """The linear controller as a discrete :class:`control.StateSpace` (dt = Ts).

        Inputs ``reference_names + measurement_names``, outputs
        ``command_names``, states ``state_names``.
        """
        Ac, Bc, Cc, Dc, _ = self.matrices(schedule)
        return control.StateSpace(Ac, Bc, Cc, Dc, self.Ts,
                                  inputs=self.reference_names + self.measurement_names,
                                  outputs=self.command_names, states=self.state_names,
                                  name="VelocityController")

    # --------------------------------------------------- closed loops
    def closed_loop(self, plant_ss=None, schedule=None):
        """See :func:`closed_loop`."""
        return closed_loop(self, plant_ss, schedule)

    def simulate(self, T, reference, plant_ss=None, schedule=None, X0=0.0):
        """Linear closed-loop response by :func:`control.forced_response`.

        Parameters
        ----------
        T : array_like
            Sample times (multiples of Ts from 0).
        reference : array_like
            References, shape (n_measurements, len(T)) or (len(T),) for SISO.
        plant_ss : control.StateSpace, optional
            Plant (continuous, discretised by ZOH); default the design's own
            discrete plant at ``schedule``.

        Returns
        -------
        control.TimeResponseData
            Outputs: the plant outputs then the commands.
        """
        sys = self.closed_loop(plant_ss, schedule)
        return control.forced_response(sys, T=np.asarray(T, dtype=float), U=np.asarray(reference, dtype=float),
                                       X0=X0)

    # --------------------------------------------- nonlinear controller
    def runtime(self, reference_state=False):
        """A :class:`ControllerRuntime` (the saturated controller, sample by sample)."""
        return ControllerRuntime(self, reference_state)

    def run(self, reference, measurement, schedule=None, feedforward=None, reference_state=False):
        """Commands of the saturated controller for sequences of inputs (from rest).

        Parameters
        ----------
        reference, measurement : array_like
            Shape (N,) for SISO or (N, n_measurements).
        schedule : array_like, optional
            Shape (N,); required for a scheduled design.
        feedforward : array_like, optional
            Shape (N,) for one command or (N, n_commands): added to the
            feedback command before the saturation (see the module's
            *Feedforward*); what the model with ``feedforward=True`` computes.
        reference_state : bool
            State feedback on ``xhat - Nx r`` (the model's ``reference_state``).

        Returns
        -------
        ndarray
            Commands, shape (N,) for one command or (N, n_commands).
        """
        rt = self.runtime(reference_state)
        r = np.asarray(reference, dtype=float).reshape(len(reference), -1)
        y = np.asarray(measurement, dtype=float).reshape(len(measurement), -1)
        s = [None] * len(r) if schedule is None else list(np.asarray(schedule, dtype=float))
        if feedforward is None:
            out = np.array([rt.step(rk, yk, sk) for rk, yk, sk in zip(r, y, s)])
        else:
            f = np.asarray(feedforward, dtype=float).reshape(len(feedforward), -1)
            if len(f) != len(r):
                raise DesignError(f"feedforward has {len(f)} samples, the references {len(r)}")
            out = np.array([rt.step(rk, yk, sk, fk) for rk, yk, sk, fk in zip(r, y, s, f)])
        return out[:, 0] if self.n_commands == 1 else out

    # ----------------------------------------------------- save/load
    def to_json(self):
        from . import __version__
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "fingersim_version": __version__,
            "description": self.description,
            "plant": {"name": self.plant, "signature": self.signature, "inputs": list(self.plant_inputs),
                      "outputs": list(self.plant_outputs), "states": list(self.plant_states)},
            "Ts": self.Ts, "method": self.method, "settings": _jsonable(self.settings),
            "schedule": None if self.schedule is None else vars(self.schedule),
            "command_min": self.command_min, "command_max": self.command_max,
            "units": dict(self.units), "points": [pt.to_json() for pt in self.points],
        }

    def save(self, path):
        """Write the design as JSON to ``path`` (floats round-trip exactly)."""
        Path(path).write_text(json.dumps(self.to_json(), indent=1))
        return Path(path)

    @classmethod
    def from_json(cls, d, source="<design>"):
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise DesignFileError(f"{source} is not a fingersim velocity design")
        if d.get("format_version") != FORMAT_VERSION:
            raise DesignFileError(f"{source} has design format version {d.get('format_version')}; "
                                  f"this fingersim reads version {FORMAT_VERSION}")
        try:
            pl = d["plant"]
            des = cls(plant=pl["name"], plant_inputs=pl["inputs"], plant_outputs=pl["outputs"],
                      plant_states=pl["states"], Ts=float(d["Ts"]), method=d["method"],
                      settings=d["settings"], points=[DesignPoint.from_json(p) for p in d["points"]],
                      schedule=None if d["schedule"] is None else Schedule(**d["schedule"]),
                      command_min=d["command_min"], command_max=d["command_max"],
                      description=d.get("description", ""), units=d.get("units", {}))
        except (KeyError, TypeError, ValueError) as e:
            raise DesignFileError(f"{source} is a damaged velocity design ({e})") from None
        if des.signature != pl.get("signature"):
            raise DesignFileError(f"{source}: the plant signature does not match its interface (edited file?)")
        return des

    def check_plant(self, plant, source="the controller"):
        """Raise :class:`PlantMismatchError` unless ``plant`` is the plant of this design.

        ``plant`` is a plant name, a :class:`fingersim.model.Model` (its name
        must match and it must have the design's commands as inputs, its
        measurements as outputs and its states), or a
        :class:`control.StateSpace` (name and signals must match).
        """
        name = plant if isinstance(plant, str) else getattr(plant, "name", None)
        if name != self.plant:
            raise PlantMismatchError(f"{source} was designed for plant {self.plant!r}, not {name!r}")
        if isinstance(plant, Model):
            have_in = _names(plant.inputs)
            have_out = [v.name for v in plant.states if v.output] + _names(plant.outputs)
            have_x = _names(plant.states)
            missing = ([n for n in self.plant_inputs if n not in have_in]
                       + [n for n in self.plant_outputs if n not in have_out]
                       + [n for n in self.plant_states if n not in have_x])
            if missing:
                raise PlantMismatchError(f"{source} was designed for plant {self.plant!r} with signals "
                                         f"{', '.join(missing)}, which this {name!r} lacks")
        elif isinstance(plant, control.StateSpace):
            sig = _signature(name, plant.input_labels, plant.output_labels, plant.state_labels)
            if sig != self.signature:
                raise PlantMismatchError(
                    f"{source} was designed for plant {self.plant!r} with inputs {self.plant_inputs}, "
                    f"outputs {self.plant_outputs}, states {self.plant_states}; this {name!r} has inputs "
                    f"{plant.input_labels}, outputs {plant.output_labels}, states {plant.state_labels}")
        return self


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        if np.iscomplexobj(v):
            return [[float(z.real), float(z.imag)] for z in v.ravel()]
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, complex):
        return [v.real, v.imag]
    return v


def _signature(name, inputs, outputs, states):
    text = json.dumps([name, list(inputs), list(outputs), list(states)])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load(path, plant=None):
    """Load a saved :class:`VelocityDesign`.

    Parameters
    ----------
    path : path
    plant : str, Model or control.StateSpace, optional
        The plant it is to be used with; checked by
        :meth:`VelocityDesign.check_plant`.

    Raises
    ------
    DesignFileError
        Not a (readable) design file.
    PlantMismatchError
        ``controller <path> was designed for plant X, not Y``.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DesignFileError(f"cannot read the design {path}: {e}") from None
    design = VelocityDesign.from_json(data, source=str(path))
    if plant is not None:
        design.check_plant(plant, source=f"controller {path}")
    return design


class ControllerRuntime:
    """The saturated controller, one sample at a time (the reference of the FMU's commands).

    At sample k with inputs ``w = (r, y)``: ``v = Cc xc + Dc w``,
    ``c = clip(v, command_min, command_max)``, then
    ``xc = Ac xc + Bc w + Baw (c - v)``; :meth:`step` returns c. With a
    feedforward f (see the module's *Feedforward*): ``c = clip(v + f)``,
    ``xc = Ac xc + Bc w + Baw (c - v - f) + Bff f``.
    """

    def __init__(self, design, reference_state=False):
        self.design = design
        self.xc = np.zeros(len(design.state_names))
        self.R = reference_state_gain(design) if reference_state else None
        lo, hi = design.command_min, design.command_max
        self.lo = None if lo is None else np.asarray(lo, dtype=float)
        self.hi = None if hi is None else np.asarray(hi, dtype=float)

    def step(self, reference, measurement, schedule=None, feedforward=None):
        Ac, Bc, Cc, Dc, Baw = self.design.matrices(schedule)
        w = np.concatenate([np.atleast_1d(np.asarray(reference, dtype=float)),
                            np.atleast_1d(np.asarray(measurement, dtype=float))])
        v = Cc @ self.xc + Dc @ w
        if feedforward is None and self.R is None:
            c = v if self.lo is None else np.minimum(np.maximum(v, self.lo), self.hi)
            self.xc = Ac @ self.xc + Bc @ w + Baw @ (c - v)
            return c
        extra = np.zeros_like(v)        # what is added to the linear controller's command
        if self.R is not None:
            extra = extra + self.R @ w[:self.design.n_measurements]
        if feedforward is not None:
            f = np.atleast_1d(np.asarray(feedforward, dtype=float))
            if f.shape != v.shape:
                raise DesignError(f"feedforward needs {v.shape[0]} values (one per command), not {f.shape[0]}")
            extra = extra + f
        tot = v + extra
        c = tot if self.lo is None else np.minimum(np.maximum(tot, self.lo), self.hi)
        self.xc = Ac @ self.xc + Bc @ w + Baw @ (c - tot) + _feedforward_matrix(Baw, self.design) @ extra
        return c


def reference_state_gain(design):
    """``Kx Nx``: the command per unit reference of ``-Kx (xhat - Nx r)`` (fixed designs).

    ``Nx`` solves ``[[Ad - I, Bd], [Cd, 0]] [Nx; Nu] = [0; I]`` (least
    squares if the system is not square): the plant state of a steady
    reference. See the module's *Feedforward*.
    """
    if design.scheduled and len(design.points) > 1:
        raise DesignError("reference_state is available for fixed designs only")
    pt = design.points[0]
    nx, nu, ny = pt.Ad.shape[0], pt.Bd.shape[1], pt.Cd.shape[0]
    M = np.block([[pt.Ad - np.eye(nx), pt.Bd], [pt.Cd, np.zeros((ny, nu))]])
    rhs = np.vstack([np.zeros((nx, ny)), np.eye(ny)])
    N = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return pt.K[:, :nx] @ N[:nx]


def _feedforward_matrix(Baw, design):
    """``Bff = (Bd ; 0)``: the predictor rows of ``Baw``, the integrator rows zeroed."""
    B = np.array(Baw, dtype=float, copy=True)
    B[len(design.plant_states):, :] = 0.0
    return B


# ------------------------------------------------------------- synthesis
def _discrete_plant(plant_ss, Ts):
    """``(Ad, Bd, Cd, Dd)`` of the plant at sample period Ts (ZOH if continuous)."""
    if not isinstance(plant_ss, control.StateSpace):
        raise DesignError("the plant must be a control.StateSpace (see fingersim.control.linearize)")
    if not (Ts > 0 and math.isfinite(Ts)):
        raise DesignError(f"the sample period must be positive, not {Ts}")
    if plant_ss.nstates == 0:
        raise DesignError(f"plant {plant_ss.name!r} has no states: a velocity controller needs dynamics")
    if plant_ss.isctime(strict=True):
        d = plant_ss.sample(Ts, method="zoh")
    elif plant_ss.isdtime(strict=True) and np.isclose(plant_ss.dt, Ts, rtol=1e-12, atol=0):
        d = plant_ss
    else:
        raise DesignError(f"plant {plant_ss.name!r} has dt = {plant_ss.dt}; give it in continuous time "
                          f"or sampled at Ts = {Ts}")
    Ad, Bd, Cd, Dd = (np.asarray(m, dtype=float) for m in (d.A, d.B, d.C, d.D))
    if np.any(Dd != 0):
        raise DesignError(f"plant {plant_ss.name!r} has direct feedthrough from its inputs to its "
                          "measurements (D != 0); the velocity controllers need D = 0")
    return Ad, Bd, Cd, Dd


def _augment(Ad, Bd, Cd, Ts):
    nx, ny = Ad.shape[0], Cd.shape[0]
    Aa = np.block([[Ad, np.zeros((nx, ny))], [-Ts * Cd, np.eye(ny)]])
    Ba = np.vstack([Bd, np.zeros((ny, Bd.shape[1]))])
    return Aa, Ba


def _as_weight(w, n, what):
    w = np.asarray(w, dtype=float)
    if w.ndim <= 1:
        w = np.diag(np.broadcast_to(w, (n,)).astype(float))
    if w.shape != (n, n):
        raise DesignError(f"{what} must be {n}x{n} (or {n} diagonal entries), not {w.shape}")
    if not np.allclose(w, w.T) or np.min(np.linalg.eigvalsh((w + w.T) / 2)) < -1e-12 * max(1.0, np.abs(w).max()):
        raise DesignError(f"{what} must be symmetric positive semidefinite")
    return w


def _observer_gain(Ad, Bd, Cd, observer):
    """Predictor gain L from ``{'Su': ..., 'Sy': ...}`` (Kalman) or ``{'poles': [...]}``."""
    nx, nu, ny = Ad.shape[0], Bd.shape[1], Cd.shape[0]
    if "poles" in observer:
        poles = np.asarray(observer["poles"], dtype=complex)
        if len(poles) != nx:
            raise DesignError(f"observer_poles needs {nx} poles, not {len(poles)}")
        try:
            return np.asarray(control.place(Ad.T, Cd.T, poles), dtype=float).T
        except Exception as e:  # scipy's place_poles raises ValueError/LinAlgError variants
            raise DesignError(f"observer pole placement failed: {e}") from None
    Su = _as_weight(observer["Su"], nu, "Su (process noise at the plant inputs)")
    Sy = _as_weight(observer["Sy"], ny, "Sy (measurement noise)")
    W = Bd @ Su @ Bd.T
    W = (W + W.T) / 2 + 1e-12 * np.trace(W) / nx * np.eye(nx)
    try:
        Lt, _, _ = control.dlqr(Ad.T, Cd.T, W, Sy)
    except Exception as e:
        raise DesignError(f"the Kalman predictor could not be designed: {e}") from None
    return np.asarray(Lt, dtype=float).T


def _controller(Ad, Bd, Cd, K, L, Ts, aw_gain):
    """Controller realisation ``(Ac, Bc, Cc, Dc, Baw)`` of the predictor-based integral state feedback."""
    nx, nu, ny = Ad.shape[0], Bd.shape[1], Cd.shape[0]
    Kx, Ki = K[:, :nx], K[:, nx:]
    Ac = np.block([[Ad - Bd @ Kx - L @ Cd, -Bd @ Ki], [np.zeros((ny, nx)), np.eye(ny)]])
    Bc = np.block([[np.zeros((nx, ny)), L], [Ts * np.eye(ny), -Ts * np.eye(ny)]])
    Cc = np.hstack([-Kx, -Ki])
    Dc = np.zeros((nu, 2 * ny))
    Baw = np.vstack([Bd, -aw_gain * np.linalg.pinv(Ki)])
    return Ac, Bc, Cc, Dc, Baw


def _limits(command_limit, nu):
    """``(command_min, command_max)`` lists from a number, a pair or per-channel pairs."""
    if command_limit is None:
        return None, None
    a = np.asarray(command_limit, dtype=float)
    if a.ndim == 0:
        lo, hi = -np.abs(a) * np.ones(nu), np.abs(a) * np.ones(nu)
    elif a.shape == (2,) and nu != 2:
        lo, hi = np.full(nu, a[0]), np.full(nu, a[1])
    elif a.shape == (nu, 2):
        lo, hi = a[:, 0], a[:, 1]
    else:
        raise DesignError(f"command_limit must be a number, (min, max) or {nu} (min, max) pairs")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise DesignError("command limits must be finite with min < max")
    return [float(v) for v in lo], [float(v) for v in hi]


def _finish(plant_ss, Ts, K, L, Ad, Bd, Cd, Dd, aw_gain, value=None):
    """A :class:`DesignPoint` (poles filled in by :func:`_new_design`)."""
    Ac, Bc, Cc, Dc, Baw = _controller(Ad, Bd, Cd, K, L, Ts, aw_gain)
    return DesignPoint(Ac, Bc, Cc, Dc, Baw, K, L, Ad, Bd, Cd, Dd, np.zeros(0), value,
                       _jsonable(getattr(plant_ss, "fingersim", {})))


def _new_design(plant_ss, Ts, method, settings, points, command_limit, schedule=None, description=""):
    lo, hi = _limits(command_limit, plant_ss.ninputs)
    des = VelocityDesign(plant=plant_ss.name, plant_inputs=list(plant_ss.input_labels),
                         plant_outputs=list(plant_ss.output_labels), plant_states=list(plant_ss.state_labels),
                         Ts=float(Ts), method=method, settings=settings, points=points, schedule=schedule,
                         command_min=lo, command_max=hi, description=description,
                         units=dict(getattr(plant_ss, "fingersim", {}).get("units", {})))
    for pt in des.points:
        pt.poles = _stable_poles(des, pt)
    return des


def _lqr_gain(Ad, Bd, Cd, Ts, Q, R):
    nx, nu, ny = Ad.shape[0], Bd.shape[1], Cd.shape[0]
    Aa, Ba = _augment(Ad, Bd, Cd, Ts)
    Q = _as_weight(Q, nx + ny, "Q (weights of the plant states and the integrators)")
    R = _as_weight(R, nu, "R (weights of the commands)")
    if np.min(np.linalg.eigvalsh(R)) <= 0:
        raise DesignError("R must be positive definite")
    try:
        K, _, _ = control.dlqr(Aa, Ba, Q, R)
    except Exception as e:
        raise DesignError(f"LQR design failed (is the plant with integrators stabilisable and "
                          f"detectable through Q?): {e}") from None
    return np.asarray(K, dtype=float), Q, R


def _default_observer(observer, Bd, Cd):
    if observer is not None:
        return dict(observer)
    return {"Su": np.ones(Bd.shape[1]), "Sy": 1e-4 * np.ones(Cd.shape[0])}


def design_lqr(plant_ss, Ts, Q, R, observer=None, command_limit=None, aw_gain=1.0, description=""):
    """Discrete LQR velocity controller with integral action.

    Parameters
    ----------
    plant_ss : control.StateSpace
        Continuous-time plant (or discrete with dt = Ts): inputs = commands,
        outputs = the measured velocities (D = 0), e.g. from :func:`linearize`.
    Ts : float
        Sample period, s.
    Q : array_like
        Weight of the augmented state ``(x, xi)``: ``(nx + ny)`` square or
        diagonal entries; ``xi`` is the integral of the velocity error
        (a position error).
    R : array_like
        Weight of the commands (``nu`` square or diagonal).
    observer : dict, optional
        ``{'Su': ..., 'Sy': ...}``: covariances of process noise at the plant
        inputs and of measurement noise for the Kalman predictor, or
        ``{'poles': [...]}`` for placed predictor poles. Default
        ``Su = I``, ``Sy = 1e-4 I`` (plant units).
    command_limit : float, pair or list of pairs, optional
        Saturation of the commands (a number c means +-c).
    aw_gain : float
        Back-calculation gain of the anti-windup (per sample, 0..1).

    Returns
    -------
    VelocityDesign

    Raises
    ------
    DesignError
        Bad weights, no stabilising solution, or an unstable closed loop.
    """
    Ad, Bd, Cd, Dd = _discrete_plant(plant_ss, Ts)
    K, Q, R = _lqr_gain(Ad, Bd, Cd, Ts, Q, R)
    obs = _default_observer(observer, Bd, Cd)
    L = _observer_gain(Ad, Bd, Cd, obs)
    settings = {"Q": Q, "R": R, "observer": obs, "aw_gain": float(aw_gain)}
    pt = _finish(plant_ss, Ts, K, L, Ad, Bd, Cd, Dd, aw_gain)
    return _new_design(plant_ss, Ts, "lqr", _jsonable(settings), [pt], command_limit, description=description)


def design_place(plant_ss, Ts, poles, observer=None, command_limit=None, aw_gain=1.0, description=""):
    """Pole-placement velocity controller with integral action.

    Parameters
    ----------
    plant_ss : control.StateSpace
        As :func:`design_lqr`.
    Ts : float
    poles : array_like
        ``nx + ny`` discrete closed-loop poles of the state feedback (inside
        the unit circle; a continuous pole s maps to ``exp(s Ts)``);
        multiplicity at most the number of commands.
    observer : dict, optional
        As :func:`design_lqr` (``{'poles': ...}`` places the predictor).
    command_limit, aw_gain, description
        As :func:`design_lqr`.

    Returns
    -------
    VelocityDesign
    """
    Ad, Bd, Cd, Dd = _discrete_plant(plant_ss, Ts)
    Aa, Ba = _augment(Ad, Bd, Cd, Ts)
    poles = np.asarray(poles, dtype=complex)
    if len(poles) != Aa.shape[0]:
        raise DesignError(f"pole placement needs {Aa.shape[0]} poles (plant states + integrators), "
                          f"not {len(poles)}")
    if np.any(np.abs(poles) >= 1):
        raise DesignError(f"requested poles outside the unit circle: {poles[np.abs(poles) >= 1]}")
    try:
        K = np.asarray(control.place(Aa, Ba, poles), dtype=float)
    except Exception as e:
        raise DesignError(f"pole placement failed: {e}") from None
    obs = _default_observer(observer, Bd, Cd)
    L = _observer_gain(Ad, Bd, Cd, obs)
    settings = {"poles": poles, "observer": obs, "aw_gain": float(aw_gain)}
    pt = _finish(plant_ss, Ts, K, L, Ad, Bd, Cd, Dd, aw_gain)
    return _new_design(plant_ss, Ts, "place", _jsonable(settings), [pt], command_limit, description=description)


def gain_schedule(plant, values, Ts, method="lqr", schedule=None, inputs=None, outputs=None,
                  x=None, u=None, p=None, frozen=(), midpoint_check=True, command_limit=None, aw_gain=1.0,
                  description="", **design):
    """Gain-scheduled design: one design per value of a scheduling variable.

    Parameters
    ----------
    plant : callable or Model
        ``plant(value) -> control.StateSpace`` (continuous plant at that
        value), or a Model whose state ``schedule`` is the scheduling
        variable (linearised with that state frozen at each value, with
        ``inputs``, ``outputs``, ``x``, ``u``, ``p`` and further ``frozen``
        states as :func:`linearize`).
    values : array_like
        Strictly increasing scheduling values (at least 2).
    Ts : float
    method : {'lqr', 'place'}
    schedule : Schedule or str
        The scheduling variable (name or :class:`Schedule`); default
        ``Schedule('schedule')`` for a callable plant.
    midpoint_check : bool
        Also check the closed loop of the interpolated controller on the
        plant at each interval midpoint (:class:`DesignError` if unstable).
    **design
        ``Q``, ``R`` (callables of the value allowed, for weights that
        follow the plant), ``poles``, ``observer`` of :func:`design_lqr` /
        :func:`design_place`.

    Returns
    -------
    VelocityDesign
        With ``schedule`` set and one :class:`DesignPoint` per value.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or len(values) < 2 or np.any(np.diff(values) <= 0):
        raise DesignError("gain scheduling needs at least two strictly increasing values")
    if isinstance(plant, Model):
        if not isinstance(schedule, (str, Schedule)):
            raise DesignError("give the scheduling state of the model (schedule='<state name>')")
        sname = schedule if isinstance(schedule, str) else schedule.name
        lin = Linearizer(plant)
        if sname not in lin.x_names:
            raise DesignError(f"{plant.name} has no state {sname!r} to schedule on")
        var = plant.variable(sname)
        if isinstance(schedule, str):
            schedule = Schedule(sname, var.unit, var.description)

        def plant_at(v):
            return lin.linearize(dict(x or {}, **{sname: v}), u, p, outputs, inputs,
                                 frozen=[sname] + [f for f in frozen if f != sname])
    elif callable(plant):
        plant_at = plant
        schedule = Schedule(schedule or "schedule") if not isinstance(schedule, Schedule) else schedule
    else:
        raise DesignError("plant must be a Model or a callable value -> StateSpace")
    if method not in ("lqr", "place"):
        raise DesignError(f"method must be 'lqr' or 'place', not {method!r}")

    def at(v, key):
        w = design.get(key)
        return w(v) if callable(w) else w

    points, plants, settings_list = [], [], []
    for v in values:
        sys = plant_at(float(v))
        Ad, Bd, Cd, Dd = _discrete_plant(sys, Ts)
        if plants and (sys.state_labels != plants[0].state_labels or sys.input_labels != plants[0].input_labels
                       or sys.output_labels != plants[0].output_labels):
            raise DesignError("the plants of a schedule must have the same signals and states at every value")
        obs = _default_observer(at(v, "observer"), Bd, Cd)
        if method == "lqr":
            K, Q, R = _lqr_gain(Ad, Bd, Cd, Ts, at(v, "Q"), at(v, "R"))
            st = {"value": float(v), "Q": Q, "R": R, "observer": obs}
        else:
            single = design_place(sys, Ts, at(v, "poles"), obs)
            K = single.points[0].K
            st = {"value": float(v), "poles": np.asarray(at(v, "poles"), dtype=complex), "observer": obs}
        L = _observer_gain(Ad, Bd, Cd, obs)
        points.append(_finish(sys, Ts, K, L, Ad, Bd, Cd, Dd, aw_gain, value=float(v)))
        plants.append(sys)
        settings_list.append(st)
    settings = {"points": settings_list, "aw_gain": float(aw_gain)}
    des = _new_design(plants[0], Ts, method, _jsonable(settings), points, command_limit, schedule, description)
    if midpoint_check:
        mids = []
        for a, b in zip(values[:-1], values[1:]):
            m = 0.5 * (a + b)
            poles = closed_loop(des, plant_at(float(m)), schedule=m).poles()
            mids.append([float(m), float(np.max(np.abs(poles)))])
        des.settings["midpoint_pole_radius"] = mids
    return des


def closed_loop(design, plant_ss=None, schedule=None):
    """The discrete closed loop of a design's linear controller and a plant.

    Parameters
    ----------
    design : VelocityDesign
    plant_ss : control.StateSpace, optional
        Continuous plant (discretised by ZOH with the design's Ts) or
        discrete with dt = Ts; default the design's own discrete plant (at
        the point nearest to ``schedule``).
    schedule : float, optional
        Scheduling value (scheduled designs).

    Returns
    -------
    control.StateSpace
        dt = Ts; inputs the references, outputs the plant outputs then the
        commands; states the plant's then the controller's.

    Raises
    ------
    DesignError
        If a pole is on or outside the unit circle.
    """
    Ac, Bc, Cc, Dc, _ = design.matrices(schedule)
    if plant_ss is None:
        pt = design.point(schedule)
        Ad, Bd, Cd, Dd = pt.Ad, pt.Bd, pt.Cd, pt.Dd
        pname, x_labels = design.plant, list(design.plant_states)
    else:
        if list(plant_ss.input_labels) != list(design.plant_inputs) or \
                list(plant_ss.output_labels) != list(design.plant_outputs):
            raise PlantMismatchError(
                f"the controller was designed for plant {design.plant!r} (inputs {design.plant_inputs}, "
                f"outputs {design.plant_outputs}), not {plant_ss.name!r} (inputs {plant_ss.input_labels}, "
                f"outputs {plant_ss.output_labels})")
        Ad, Bd, Cd, Dd = _discrete_plant(plant_ss, design.Ts)
        pname, x_labels = plant_ss.name, list(plant_ss.state_labels)
    ny = Cd.shape[0]
    Dr, Dy = Dc[:, :ny], Dc[:, ny:]
    Bcr, Bcy = Bc[:, :ny], Bc[:, ny:]
    E = np.linalg.inv(np.eye(Dd.shape[1]) - Dy @ Dd)
    # u = E (Dy Cd x + Cc xc + Dr r); y = Cd x + Dd u
    Ux, Uc, Ur = E @ Dy @ Cd, E @ Cc, E @ Dr
    Yx, Yc, Yr = Cd + Dd @ Ux, Dd @ Uc, Dd @ Ur
    A = np.block([[Ad + Bd @ Ux, Bd @ Uc], [Bcy @ Yx, Ac + Bcy @ Yc]])
    B = np.vstack([Bd @ Ur, Bcr + Bcy @ Yr])
    C = np.vstack([np.hstack([Yx, Yc]), np.hstack([Ux, Uc])])
    D = np.vstack([Yr, Ur])
    sys = control.StateSpace(A, B, C, D, design.Ts, inputs=design.reference_names,
                             outputs=list(design.plant_outputs) + design.command_names,
                             states=[f"plant_{s}" for s in x_labels] + design.state_names,
                             name=f"{pname}_closed_loop")
    radius = float(np.max(np.abs(sys.poles())))
    if not radius < 1.0:
        raise DesignError(f"the closed loop of the controller for {design.plant!r} with {pname!r}"
                          + (f" at {design.schedule.name} = {schedule:g}" if design.scheduled and schedule is not None
                             else "")
                          + f" is unstable: largest |pole| = {radius:.6g}")
    return sys


def _stable_poles(design, pt):
    """Closed-loop poles of a design point on its own plant (DesignError if not all inside |z| < 1)."""
    sys = closed_loop(design, None, pt.value)
    return np.sort_complex(sys.poles())


# ======================================================= controller model
def velocity_controller_model(design, name="VelocityController", feedforward=False, reference_state=False):
    """The design as a model definition (for the FMU and Modelica exporters).

    Interface
    ---------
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


# ============================================== the studies' plants/designs
#: sample period of the prosthetic finger's velocity loop, s (1 kHz)
PROSTHETIC_TS = 1e-3
#: motor supply: the command (voltage) saturates at +-6 V
PROSTHETIC_VOLTAGE_LIMIT = 6.0
#: sample period of the exoskeleton's joint-rate loop, s (1 kHz)
EXOSKELETON_TS = 1e-3
#: joint torque limit of the exoskeleton actuators, N m
EXOSKELETON_TORQUE_LIMIT = 0.5


def tip_speed_gain(alpha, finger=None, omega_crank=None):
    """``|J3|`` (m/rad) of the linkage at crank angle ``alpha`` (from the model's J3x, J3y)."""
    from .models import linkage
    lin = finger if isinstance(finger, Linearizer) else Linearizer(finger or linkage.build())
    w = linkage.OMEGA_PAPER if omega_crank is None else omega_crank
    x, u, p, xd = lin.vectors({"alpha": alpha}, {"omega": w})
    _, y, _ = lin.evaluate(x, u, p, xd)
    names = _names(lin.model.outputs)
    return float(math.hypot(y[names.index("J3x")], y[names.index("J3y")]))


def prosthetic_plant(alpha, motor=None, finger=None, omega_crank=None):
    """Plant of the prosthetic study: motor voltage -> fingertip speed V3 at frozen crank angle.

    The DCMotor's output shaft drives the linkage crank with the crank rate
    ``omega_crank = -omega`` (positive voltage flexes the finger: alpha
    decreases). Both models are linearised by :func:`linearize`: the motor
    (voltage -> omega, output angle frozen: it feeds nothing back), the
    linkage (omega -> V3 at crank angle alpha, frozen, and crank rate
    ``omega_crank``, default the paper's -0.40 rad/s), whose D is
    ``dV3/domega_crank = -|J3(alpha)|``. In series:
    ``V3 = |J3(alpha)| omega`` -- the plant gain varies along the stroke.

    Parameters
    ----------
    alpha : float
        Crank angle, rad.
    motor, finger : Model or Linearizer, optional
        Default the registered DCMotor and UnderactuatedFinger.
    omega_crank : float, optional
        Crank rate of the operating point (rad/s, nonzero: V3 = |v3| has
        no derivative at rest).

    Returns
    -------
    control.StateSpace
        Named ``ProstheticFinger``; input ``voltage``, output ``V3``,
        states ``current``, ``omega_motor``.
    """
    from .models import dcmotor, linkage
    ml = motor if isinstance(motor, Linearizer) else Linearizer(motor or dcmotor.build())
    fl = finger if isinstance(finger, Linearizer) else Linearizer(finger or linkage.build())
    w = linkage.OMEGA_PAPER if omega_crank is None else float(omega_crank)
    if w == 0:
        raise LinearizationError("the tip speed V3 = |v3| has no derivative at crank rate 0")
    motor_ss = ml.linearize(u={"voltage": 0.0}, inputs=["voltage"], outputs=["omega"], frozen=["angle"])
    finger_ss = fl.linearize({"alpha": alpha}, {"omega": w}, inputs=["omega"], outputs=["V3"], frozen=["alpha"])
    g = float(np.asarray(finger_ss.D)[0, 0]) * -1.0     # dV3/domega_motor_out = -dV3/domega_crank
    sys = control.StateSpace(motor_ss.A, motor_ss.B, g * np.asarray(motor_ss.C), g * np.asarray(motor_ss.D), 0,
                             inputs=["voltage"], outputs=["V3"], states=list(motor_ss.state_labels),
                             name="ProstheticFinger")
    sys.fingersim = {"motor": motor_ss.fingersim, "finger": finger_ss.fingersim, "alpha": float(alpha),
                     "tip_speed_gain": g,
                     "units": {"voltage": "V", "V3": "m/s", "current": "A", "omega_motor": "rad/s"}}
    return sys


def prosthetic_lqr_weights(speed_error=5e-3, position_error=1e-4, voltage=PROSTHETIC_VOLTAGE_LIMIT):
    """LQR weights of the prosthetic design by Bryson's rule (the scalars).

    :func:`prosthetic_design` forms ``Q = blockdiag(C^T C / speed_error^2,
    1 / position_error^2)`` on (current, omega_motor; integral of the
    tip-speed error), i.e. a weight on the tip speed itself and one on its
    integrated error (the tip's position lag), and ``R = 1 / voltage^2``.
    Defaults: tolerated tip-speed error 5 mm/s, tolerated position lag
    0.1 mm, command scale 6 V. The closed loop's dominant pole then sits
    near ``speed_error / position_error`` = 50 rad/s (90 % rise in 48 ms,
    no overshoot) at every crank angle.
    """
    return {"speed_error": speed_error, "position_error": position_error, "voltage": voltage}


def _prosthetic_Q(sys, w):
    C = np.asarray(sys.C, dtype=float)
    nx = C.shape[1]
    Q = np.zeros((nx + 1, nx + 1))
    Q[:nx, :nx] = C.T @ C / w["speed_error"] ** 2
    Q[nx, nx] = 1.0 / w["position_error"] ** 2
    return Q


#: Kalman predictor noise of the prosthetic plant: process noise 0.05 V at the
#: motor terminals (unmodelled friction, load torque), tip-speed measurement
#: noise 1 mm/s (speed from a motor encoder)
PROSTHETIC_OBSERVER = {"Su": [0.05 ** 2], "Sy": [1e-3 ** 2]}


def prosthetic_design(method="lqr", alphas=None, Ts=PROSTHETIC_TS, weights=None, poles_s=None,
                      motor=None, finger=None):
    """The prosthetic study's gain-scheduled tip-speed controller (over the crank angle alpha).

    Parameters
    ----------
    method : {'lqr', 'place'}
    alphas : array_like, optional
        Scheduling crank angles (rad); default 9 points over the paper's
        stroke 0.6988 .. 1.658 rad. A single value gives a fixed design.
    weights : dict, optional
        :func:`prosthetic_lqr_weights` keywords.
    poles_s : array_like, optional
        Continuous-time poles for 'place' (mapped by exp(s Ts)); default a
        pair at 40 rad/s with damping 0.8, and the electrical pole kept.
    """
    from .models import dcmotor, linkage
    ml = motor if isinstance(motor, Linearizer) else Linearizer(motor or dcmotor.build())
    fl = finger if isinstance(finger, Linearizer) else Linearizer(finger or linkage.build())
    alphas = np.linspace(linkage.ALPHA_END, linkage.ALPHA0, 9) if alphas is None else np.atleast_1d(alphas)
    w = prosthetic_lqr_weights(**(weights or {}))
    R = [1.0 / w["voltage"] ** 2]

    def plant(a):
        return prosthetic_plant(a, ml, fl)

    if method == "lqr":
        kw = {"Q": lambda a: _prosthetic_Q(plant(a), w), "R": R}
    else:
        if poles_s is None:
            sys0 = plant(float(alphas[0]))
            fast = np.sort(np.real(np.linalg.eigvals(np.asarray(sys0.A))))[0]
            wn, zeta = 40.0, 0.8
            poles_s = [complex(-zeta * wn, wn * math.sqrt(1 - zeta ** 2)),
                       complex(-zeta * wn, -wn * math.sqrt(1 - zeta ** 2)), fast]
        kw = {"poles": np.exp(np.asarray(poles_s, dtype=complex) * Ts)}
    kw["observer"] = PROSTHETIC_OBSERVER
    desc = "prosthetic finger: motor voltage -> fingertip speed, scheduled on the crank angle alpha"
    if len(alphas) == 1:
        sys = plant(float(alphas[0]))
        if method == "lqr":
            des = design_lqr(sys, Ts, kw["Q"](float(alphas[0])), R, PROSTHETIC_OBSERVER,
                             PROSTHETIC_VOLTAGE_LIMIT, description=desc)
        else:
            des = design_place(sys, Ts, kw["poles"], PROSTHETIC_OBSERVER, PROSTHETIC_VOLTAGE_LIMIT,
                               description=desc)
    else:
        des = gain_schedule(plant, np.sort(alphas), Ts, method,
                            Schedule("alpha", "rad", "crank angle of the UnderactuatedFinger linkage"),
                            command_limit=PROSTHETIC_VOLTAGE_LIMIT, description=desc, **kw)
    des.settings["weights"] = w if method == "lqr" else {"poles_s": _jsonable(np.asarray(poles_s, dtype=complex))}
    return des


#: the exoskeleton design's operating poses (rad): extended and mid-flexion
EXOSKELETON_POSES = {
    "extended": {"theta_mcp": 0.0, "theta_pip": 0.0, "theta_dip": 0.0},
    "flexed": {"theta_mcp": -math.radians(45), "theta_pip": -math.radians(50), "theta_dip": -math.radians(35)},
}


def exoskeleton_plant(pose="extended", model=None):
    """Plant of the exoskeleton study: FingerDynamics joint torques -> joint rates (3x3), frozen pose.

    Linearised at rest in ``pose`` (:data:`EXOSKELETON_POSES` key or a dict
    of joint angles) with the joint torques that hold the pose (gravity and
    joint stiffness compensated, found by :func:`trim`), with the joint
    angles frozen: the plant states are the three joint rates. The angles
    are frozen because the rate plant with its angle states has a
    transmission zero at s = 0 (tau -> omega = s theta through the joint
    stiffness), which an integrator of the rate error would cancel (a
    closed-loop mode at z = 1 that no controller can move); at a frozen
    pose the stiffness and gravity torques are a slowly varying load that
    the integral action rejects, and the design is repeated at other poses
    (gain scheduling over the pose, as over the crank angle of the
    prosthetic finger).
    """
    from .models import finger_dynamics
    lin = model if isinstance(model, Linearizer) else Linearizer(model or finger_dynamics.build_dynamics())
    x = EXOSKELETON_POSES[pose] if isinstance(pose, str) else dict(pose)
    taus = ["tau_mcp", "tau_pip", "tau_dip"]
    u = trim(lin, taus, ["omega_mcp", "omega_pip", "omega_dip"], x=x)
    sys = lin.linearize(x, u, inputs=taus, outputs=["omega_mcp", "omega_pip", "omega_dip"],
                        frozen=["theta_mcp", "theta_pip", "theta_dip"])
    sys.fingersim["pose"] = pose if isinstance(pose, str) else "custom"
    return sys


def exoskeleton_lqr_weights(rate_error=0.2, angle_error=0.005, torque=0.1):
    """Bryson weights of the exoskeleton design (per joint).

    ``Q = blockdiag(C^T C / rate_error^2, I / angle_error^2)`` on (joint
    rates; integrals of the rate errors), ``R = I / torque^2``. Defaults:
    tolerated joint-rate error 0.2 rad/s, tolerated integrated rate error
    (joint angle lag) 0.005 rad, torque scale 0.1 N m; dominant closed-loop
    poles near ``rate_error / angle_error`` = 40 rad/s (90 % rise in 59 ms).
    """
    return {"rate_error": rate_error, "angle_error": angle_error, "torque": torque}


#: Kalman predictor noise of the exoskeleton plant: 0.01 N m torque
#: disturbance per joint, 0.01 rad/s rate-measurement noise
EXOSKELETON_OBSERVER = {"Su": [1e-4] * 3, "Sy": [1e-4] * 3}


def exoskeleton_design(method="lqr", pose="extended", Ts=EXOSKELETON_TS, weights=None, poles_s=None, model=None):
    """The exoskeleton study's 3x3 joint-rate controller (fixed, at one pose).

    LQR with :func:`exoskeleton_lqr_weights`, or pole placement of the 6
    augmented poles (3 joint rates, 3 integrators) at ``poles_s`` (default:
    -40, -45, -50 rad/s for the integral/rate loops and the plant's own three
    rate poles kept, mapped by exp(s Ts)).
    """
    sys = exoskeleton_plant(pose, model)
    w = exoskeleton_lqr_weights(**(weights or {}))
    C = np.asarray(sys.C)
    nx, ny = C.shape[1], C.shape[0]
    desc = f"exoskeleton: joint torques -> joint rates of FingerDynamics at the {pose} pose"
    if method == "lqr":
        Q = np.zeros((nx + ny, nx + ny))
        Q[:nx, :nx] = C.T @ C / w["rate_error"] ** 2
        Q[nx:, nx:] = np.eye(ny) / w["angle_error"] ** 2
        R = np.eye(sys.ninputs) / w["torque"] ** 2
        des = design_lqr(sys, Ts, Q, R, EXOSKELETON_OBSERVER, EXOSKELETON_TORQUE_LIMIT, description=desc)
        des.settings["weights"] = w
    else:
        if poles_s is None:
            poles_s = np.concatenate([[-40.0, -45.0, -50.0], np.sort(np.real(np.linalg.eigvals(np.asarray(sys.A))))])
        des = design_place(sys, Ts, np.exp(np.asarray(poles_s, dtype=complex) * Ts), EXOSKELETON_OBSERVER,
                           EXOSKELETON_TORQUE_LIMIT, description=desc)
        des.settings["weights"] = {"poles_s": _jsonable(np.asarray(poles_s, dtype=complex))}
    return des
