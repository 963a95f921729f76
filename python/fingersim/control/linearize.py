"""Linearisation of model definitions (CasADi AD) and of FMUs (directional derivatives)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

import casadi as ca
import control
import numpy as np
from fmpy import read_model_description

from ..export.fmu.variables import model_token
from ..errors import UnknownParameterError, UnknownVariableError
from ..fmi import Instance
from ..model import Model
from .exceptions import LinearizationError

__all__ = ["Linearizer", "linearize", "trim", "fmu_linearize", "max_relative_difference"]


def _names(vs):
    return [v.name for v in vs]


def _fill(kind, names, defaults, given):
    """Vector of ``defaults`` (by ``names``) overridden by the dict ``given``."""
    vals = dict(zip(names, (float(d) for d in defaults)))
    for k, v in (given or {}).items():
        if k not in vals:
            err = UnknownParameterError if kind == "parameter" else UnknownVariableError
            raise err.of(k, names, kind=kind)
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
                raise UnknownVariableError.of(name, list(all_out) + list(self.x_names), where=m.name,
                                              kind="output or state")
        C = np.array(Crows).reshape(len(outputs), nx)
        D = np.array(Drows).reshape(len(outputs), len(self.u_names))
        inputs = list(self.u_names if inputs is None else inputs)
        for name in inputs:
            if name not in self.u_names:
                raise UnknownVariableError.of(name, self.u_names, where=m.name, kind="input")
        ui = [self.u_names.index(n) for n in inputs]
        B, D = B[:, ui], D[:, ui]
        for name in frozen:
            if name not in self.x_names:
                raise UnknownVariableError.of(name, self.x_names, where=m.name, kind="state to freeze")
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
    return model_token(model)


def linearize(model: Model, x: Mapping[str, float] | None = None, u: Mapping[str, float] | None = None,
              p: Mapping[str, float] | None = None, outputs: Sequence[str] | None = None,
              inputs: Sequence[str] | None = None, frozen: Sequence[str] = (),
              xd: Mapping[str, float] | None = None, z_guess=None, t: float = 0.0) -> control.StateSpace:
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


def fmu_linearize(fmu_path: str | os.PathLike, x: Mapping[str, float] | None = None,
                  u: Mapping[str, float] | None = None, p: Mapping[str, float] | None = None,
                  outputs: Sequence[str] | None = None, inputs: Sequence[str] | None = None,
                  start_time: float = 0.0) -> control.StateSpace:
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

    md = read_model_description(str(fmu_path))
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
            raise UnknownVariableError.of(n, vr, where=f"{md.modelName} (FMU)")
    inst = Instance(fmu_path, "ME", "linearize", model_description=md)
    try:
        inst.set_values(p or {})
        inst.set_values(u or {})
        inst.initialize(start_time)
        if states:
            xv = np.array(inst.get(*states), dtype=float)
            for k, v in (x or {}).items():
                if k not in states:
                    raise UnknownVariableError.of(k, states, where=f"{md.modelName} (FMU)", kind="state")
                xv[states.index(k)] = float(v)
            inst.set_continuous_states(xv)
        inst.set_values(u or {})
        knowns = states + inputs
        unknowns = derivs + outputs
        J = np.zeros((len(unknowns), len(knowns)))
        for j in range(len(knowns)):
            seed = [0.0] * len(knowns)
            seed[j] = 1.0
            J[:, j] = inst.directional(unknowns, knowns, seed)
    finally:
        inst.free()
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


