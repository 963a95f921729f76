"""Design algorithms: discrete LQR and pole placement with integral action, gain scheduling."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from ..model import Model
from .design import DesignPoint, Schedule, VelocityDesign, _discrete_plant, _jsonable, closed_loop
from .exceptions import DesignError
from .linearize import Linearizer

__all__ = ["design_lqr", "design_place", "gain_schedule"]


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


def design_lqr(plant_ss: control.StateSpace, Ts: float, Q, R, observer: dict | None = None,
               command_limit: float | None = None, aw_gain: float = 1.0, description: str = "") -> VelocityDesign:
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


def design_place(plant_ss: control.StateSpace, Ts: float, poles, observer: dict | None = None,
                 command_limit: float | None = None, aw_gain: float = 1.0, description: str = "") -> VelocityDesign:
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


def gain_schedule(plant: Model, values: Sequence[float], Ts: float, method: str = "lqr",
                  schedule: str | None = None, inputs: Sequence[str] | None = None,
                  outputs: Sequence[str] | None = None, x: dict | None = None, u: dict | None = None,
                  p: dict | None = None, frozen: Sequence[str] = (), midpoint_check: bool = True,
                  command_limit: float | None = None, aw_gain: float = 1.0, description: str = "",
                  **design) -> VelocityDesign:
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



def _stable_poles(design, pt):
    """Closed-loop poles of a design point on its own plant (DesignError if not all inside |z| < 1)."""
    sys = closed_loop(design, None, pt.value)
    return np.sort_complex(sys.poles())


