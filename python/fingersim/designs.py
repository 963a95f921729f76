"""The plants and default controller designs of the prosthetic and exoskeleton studies.

Presets over :mod:`fingersim.control`: the linearised plants of the models
and the LQR / pole-placement designs the studies and the catalog use.
"""

from __future__ import annotations

import math

import control
import numpy as np

from .control.linearize import Linearizer, _names, trim
from .control.synthesis import design_lqr, design_place, gain_schedule
from .control.design import Schedule, _jsonable, closed_loop
from .control.exceptions import LinearizationError
from .models import dcmotor, finger_dynamics, linkage

__all__ = ["prosthetic_plant", "tip_speed_gain", "prosthetic_lqr_weights", "exoskeleton_lqr_weights",
           "prosthetic_design", "exoskeleton_plant", "exoskeleton_design", "PROSTHETIC_TS",
           "PROSTHETIC_VOLTAGE_LIMIT", "EXOSKELETON_TS", "EXOSKELETON_TORQUE_LIMIT", "PROSTHETIC_OBSERVER",
           "EXOSKELETON_OBSERVER", "EXOSKELETON_POSES", "tip_path_length", "prosthetic_pole_radii",
           "prosthetic_margins"]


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


# ------------------------------------------------------------------ analysis of the prosthetic loop
def tip_path_length(alpha_from, alpha_to, finger=None, n=401) -> float:
    """Length of the fingertip's path (m) between two crank angles: the integral of ``|J3| d alpha``.

    Parameters
    ----------
    alpha_from, alpha_to : float
        Crank angles (rad), ``alpha_from < alpha_to``.
    finger : Model or Linearizer, optional
        The linkage (default :func:`fingersim.models.linkage.build`).
    n : int
        Odd number of points of Simpson's rule.

    Returns
    -------
    float
    """
    lin = finger if isinstance(finger, Linearizer) else Linearizer(finger or linkage.build())
    a = np.linspace(alpha_from, alpha_to, n)
    j = np.array([tip_speed_gain(x, lin) for x in a])
    w = np.ones(n)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return float((a[1] - a[0]) / 3.0 * np.sum(w * j))


def prosthetic_pole_radii(design, alphas, finger=None) -> list:
    """Largest closed-loop pole radius of a design on the prosthetic plant frozen at each crank angle.

    Parameters
    ----------
    design : VelocityDesign
        Scheduled designs are evaluated at each angle.
    alphas : sequence of float
        Crank angles (rad).
    finger : Model or Linearizer, optional
        The linkage (default the paper's).

    Returns
    -------
    list of [float, float]
        ``[alpha, max |pole|]`` per angle.
    """
    radii = []
    for a in alphas:
        sys = closed_loop(design, prosthetic_plant(a, finger=finger), schedule=a if design.scheduled else None)
        radii.append([float(a), float(np.max(np.abs(sys.poles())))])
    return radii


def prosthetic_margins(design, alpha, finger=None, horizon=0.5) -> dict:
    """Stability margins and ramp lag of a design on the prosthetic plant frozen at one crank angle.

    Parameters
    ----------
    design : VelocityDesign
    alpha : float
        Crank angle (rad).
    finger : Model or Linearizer, optional
        The linkage (default the paper's).
    horizon : float
        Length of the unit step response summed for the ramp lag (s).

    Returns
    -------
    dict
        ``tip_speed_gain_mm_rad``, the margins of :meth:`VelocityDesign.margins`
        and ``ramp_lag_ms``: the area between 1 and the unit step response,
        i.e. the speed error per unit slope of a reference ramp (the loop's lag behind a ramp).
    """
    mg = design.margins(prosthetic_plant(alpha, finger=finger), alpha)
    T = np.arange(0, horizon + design.Ts / 2, design.Ts)
    step = design.simulate(T, np.ones_like(T), prosthetic_plant(alpha, finger=finger),
                           schedule=alpha if design.scheduled else None).outputs[0]
    return {"tip_speed_gain_mm_rad": tip_speed_gain(alpha, finger) * 1e3, **mg,
            "ramp_lag_ms": float(design.Ts * np.sum(1.0 - step) * 1e3)}
