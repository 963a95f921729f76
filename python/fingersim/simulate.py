"""Direct simulation of a model definition with CasADi (no FMU involved).

This is the reference every FMU and Modelica export is compared with: the
states are integrated by SUNDIALS CVODES through :func:`casadi.integrator`,
the implicit unknowns are solved by CasADi's Newton rootfinder warm-started
from the previous solution, and the outputs are evaluated from the same
symbolic expressions the exporters use.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import ComputationError, UnknownParameterError
from .model import Model

__all__ = ["Simulator", "simulate", "SimulationError"]


class SimulationError(ComputationError, RuntimeError):
    """A direct simulation failed (no Newton convergence, integrator failure)."""


class Simulator:
    """Evaluate and integrate a :class:`fingersim.model.Model`.

    Parameters
    ----------
    model : Model
    parameters : dict, optional
        Parameter values overriding the defaults (SI).
    rtol, atol : float
        CVODES tolerances (absolute tolerance scaled by each state's nominal).
    """

    def __init__(self, model, parameters=None, rtol=1e-12, atol=1e-14):
        self.model = model
        self.fun = model.functions()
        names = [v.name for v in model.parameters]
        p = dict(zip(names, model.defaults()["p"]))
        for k, v in (parameters or {}).items():
            if k not in p:
                raise UnknownParameterError.of(k, p, where=model.name)
            p[k] = float(v)
        self.p = np.array([p[n] for n in names], dtype=float)
        self.u_names = [v.name for v in model.inputs]
        self.xd = np.array(model.defaults()["xd"], dtype=float)
        self.nx, self.nz = len(model.states), len(model.implicits)
        self.z = np.array(model.defaults()["z"], dtype=float)
        self.rtol, self.atol = rtol, atol
        t, x, u, pp, z, xd = (ca.SX.sym(n, k) for n, k in
                              (("t", 1), ("x", self.nx), ("u", len(self.u_names)), ("p", len(self.p)),
                               ("z", self.nz), ("xd", len(self.xd))))
        if self.nz:
            r = self.fun["resid"](t, x, u, pp, z, xd)
            g = ca.Function("g", [z, ca.vertcat(t, x, u, pp, xd)], [r])
            self._root = ca.rootfinder("root", "newton", g,
                                       {"abstol": model.newton_tolerance, "max_iter": 50,
                                        "error_on_fail": False})
        self._build_integrator()

    def _build_integrator(self):
        if not self.nx:
            self._integ = None
            return
        m = self.model
        x = ca.MX.sym("x", self.nx)
        t = ca.MX.sym("t")
        # time scaled to s in [0, 1] over one interval of length h = pv[1]
        nu, npar, nxd = len(self.u_names), len(self.p), len(self.xd)
        pv = ca.MX.sym("pv", 2 + nu + npar + self.nz + nxd)
        t0, h = pv[0], pv[1]
        u = pv[2:2 + nu]
        p = pv[2 + nu:2 + nu + npar]
        zg = pv[2 + nu + npar:2 + nu + npar + self.nz]
        xd = pv[2 + nu + npar + self.nz:]
        if self.nz:
            z = self._root(zg, ca.vertcat(t0 + h * t, x, u, p, xd))
        else:
            z = ca.MX(0, 1)
        xdot = h * self.fun["ode"](t0 + h * t, x, u, p, z, xd)
        nominal = np.array([v.nominal for v in m.states])
        self._integ = ca.integrator("F", "cvodes", {"x": x, "t": t, "p": pv, "ode": xdot}, 0.0, 1.0,
                                    {"reltol": self.rtol, "abstol": float(self.atol * nominal.min()),
                                     "max_num_steps": 100000})

    def _step(self, t0, x0, u, h):
        res = self._integ(x0=x0, p=np.concatenate([[t0, h], u, self.p, self.z, self.xd]))
        return np.array(res["xf"]).ravel()

    def _newton(self, t, x, u, p, guess):
        z = np.array(self._root(guess, np.concatenate([[t], x, u, p, self.xd]))).ravel()
        r = np.array(self.fun["resid"](t, x, u, p, z, self.xd)).ravel()
        ok = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(r)) and np.max(np.abs(r)) <= 1e-9)
        return z, r, ok

    def solve_z(self, t, x, u):
        """Solve the implicit unknowns at (t, x, u), warm-started; return z.

        If Newton fails from the warm start, the parameters are moved from the
        model's defaults to the actual values in 2, 4, ... 64 homotopy steps
        (the same strategy as the FMU runtime).
        """
        if not self.nz:
            return np.zeros(0)
        z, r, ok = self._newton(t, x, u, self.p, self.z)
        if not ok:
            p0 = np.array(self.model.defaults()["p"], dtype=float)
            n = 2
            while not ok and n <= 64:
                zh = np.array(self.model.defaults()["z"], dtype=float)
                for k in range(1, n + 1):
                    zh, r, ok = self._newton(t, x, u, p0 + (self.p - p0) * k / n, zh)
                    if not ok:
                        break
                z = zh
                n *= 2
        if not ok:
            worst = int(np.argmax(np.abs(np.nan_to_num(r, nan=np.inf))))
            raise SimulationError(
                f"{self.model.name}: Newton failed at t = {t:g}: residual "
                f"{self.model.residuals[worst][1]!r} = {r[worst]:.3g}")
        self.z = z
        return z

    def evaluate(self, t, x, u):
        """Outputs and derivatives at one point: returns ``(y, xdot, z)``."""
        z = self.solve_z(t, x, u)
        y = np.array(self.fun["out"](t, x, u, self.p, z, self.xd)).ravel()
        xdot = np.array(self.fun["ode"](t, x, u, self.p, z, self.xd)).ravel()
        return y, xdot, z

    def initial_state(self, t0, u0):
        return np.array(self.fun["start"](t0, np.zeros(self.nx), u0, self.p, self.z, self.xd)).ravel()

    def run(self, times, inputs=None):
        """Simulate on the grid ``times`` with inputs held over each interval.

        Parameters
        ----------
        times : array_like
            Increasing output times; the first is the start time.
        inputs : dict or callable, optional
            ``{name: value or callable(t)}`` or ``callable(t) -> dict``;
            missing inputs keep their start values. Inputs are sampled at
            each grid point and held constant until the next one (as in a
            co-simulation with that communication step).

        Returns
        -------
        numpy structured array with ``time``, every state and every output.
        """
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or len(times) < 1 or np.any(np.diff(times) <= 0):
            raise ValueError("times must be a strictly increasing 1-D grid")
        m = self.model
        u_start = dict(zip(self.u_names, m.defaults()["u"]))

        def u_at(t):
            vals = dict(u_start)
            src = inputs(t) if callable(inputs) else (inputs or {})
            for k, v in src.items():
                if k not in vals:
                    raise KeyError(f"{m.name} has no input {k!r}")
                vals[k] = float(v(t)) if callable(v) else float(v)
            return np.array([vals[n] for n in self.u_names], dtype=float)

        names = ["time"] + [v.name for v in m.states] + [v.name for v in m.outputs]
        out = np.zeros(len(times), dtype=[(n, float) for n in names])
        self.xd = np.array(m.defaults()["xd"], dtype=float)
        u = u_at(times[0])
        x = self.initial_state(times[0], u)
        ts = m.sample_period
        if len(self.xd):
            # every sample instant t0 + k Ts must be a grid point
            kk = (times - times[0]) / ts
            on = np.abs(kk - np.round(kk)) < 1e-9 * np.maximum(1.0, kk)
            expected = int(np.floor((times[-1] - times[0]) / ts + 1e-9)) + 1
            if np.count_nonzero(on) != expected:
                raise ValueError(f"{m.name}: the grid must contain every sample instant "
                                 f"(sample period {ts:g} s)")
        for k, t in enumerate(times):
            u = u_at(t)
            y, _, z = self.evaluate(t, x, u)
            out[k] = (t, *x, *y)
            if len(self.xd) and on[k]:
                # sample: outputs above used the held xd; now xd(k+1) = h(..., xd(k))
                self.xd = np.array(self.fun["update"](t, x, u, self.p, z, self.xd)).ravel()
            if k + 1 < len(times) and self.nx:
                x = self._step(t, x, u, times[k + 1] - t)
        return out


def simulate(model: Model, times, inputs=None, parameters: dict | None = None, **kw) -> np.ndarray:
    """Simulate a model definition directly with CasADi (the reference of every export).

    Shorthand for ``Simulator(model, parameters, **kw).run(times, inputs)``.

    Parameters
    ----------
    model : Model
    times : array_like
        Increasing output times; the first is the start time.
    inputs : dict or callable, optional
        ``{name: value or callable(t)}`` or ``callable(t) -> dict``; sampled
        at each grid point and held until the next one.
    parameters : dict, optional
        Parameter values overriding the defaults (SI).
    **kw
        ``rtol``, ``atol`` of CVODES.

    Returns
    -------
    numpy.ndarray
        Structured array with ``time``, every state and every output.

    Raises
    ------
    SimulationError
        No Newton convergence or an integrator failure.
    """
    return Simulator(model, parameters, **kw).run(times, inputs)
