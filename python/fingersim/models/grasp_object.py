"""GraspObject: a compliant object in the finger's plane, Hunt-Crossley contact with the fingertip pad.

The object is a disc of radius ``r_obj`` centred at ``O = (x_obj, y_obj)``;
the finger touches it with a pad of radius ``r_pad`` around the contact
point ``P = (x, y)`` (the linkage's point C). With ``d = |P - O|``

    penetration  delta     = r_obj + r_pad - d
    rate         delta_dot = -(P - O) . (vx, vy) / d
    normal force F_normal  = max(0, k_obj delta^n_obj (1 + lambda_obj delta_dot))   for delta > 0, else 0
    force on the finger (Fx, Fy) = F_normal (P - O) / d        (pushes P away from O)

This is the Hunt-Crossley law ``F = k delta^n + lambda_HC delta^n delta_dot``
with its damping written as ``lambda_HC = k_obj lambda_obj``: ``lambda_obj``
(s/m) is the damping factor of the law (the alpha of Hunt and Crossley,
1975, J. Appl. Mech. 42:440-445, related to the coefficient of restitution),
which keeps its unit independent of the exponent. The unit of ``k_obj`` is
N/m^n_obj (declared dimensionless because it depends on ``n_obj``). The
``max(0, ...)`` keeps the object from pulling the finger when it is left
faster than the material recovers.

Smoothness at first contact: the force is ``k delta^n (...)``, so it is
continuous at delta = 0 for every n > 0 (no jump, also with damping: the
damping term is multiplied by delta^n as well, which is the point of the
Hunt-Crossley law), and for n > 1 also its derivative dF/d delta =
n k delta^(n-1) starts from 0. The shipped objects use n = 1.5 (Hertz
exponent): the contact stiffness grows from zero, so the CS integrator's
error control and a co-simulation master with a fixed communication step
see no step in force or stiffness when the contact begins. At d = 0 (P at
the centre, physically unreachable) the direction is undefined and the
force is 0.

``F_damage`` (N) is only reported against: ``damage_margin = F_damage -
F_normal`` (negative when the object is damaged).

The three objects of :data:`OBJECTS` are parameter sets of this model
(``fingersim.models.grasp_object.OBJECTS``); their effective (tangent)
stiffness ``dF/d delta = n F / delta`` at the reference force of 2 N spans
100x: 4e4, 4e3 and 4e2 N/m. Their numbers are assumptions with the basis
stated in each entry (the literature on fruit and container compression
reports the same orders of magnitude but no single source gives these
exact sets; they are labelled as assumptions, not as data).
"""

from __future__ import annotations

import casadi as ca

from ..errors import UnknownParameterError
from ..model import Model

__all__ = ["build", "OBJECTS", "DEFAULT_OBJECT", "REFERENCE_FORCE", "HERTZ_EXPONENT", "effective_stiffness",
           "k_for_effective_stiffness"]

#: the force (N) at which the effective stiffness of the shipped objects is stated
REFERENCE_FORCE = 2.0
#: exponent of the shipped objects (Hertz contact of curved bodies)
HERTZ_EXPONENT = 1.5


def k_for_effective_stiffness(k_eff, force=REFERENCE_FORCE, n=HERTZ_EXPONENT):
    """``k_obj`` (N/m^n) whose tangent stiffness at ``force`` is ``k_eff`` (N/m): F = k d^n, k_eff = n F / d."""
    delta = n * force / k_eff
    return force / delta ** n


def effective_stiffness(k_obj, n_obj, force=REFERENCE_FORCE):
    """Tangent stiffness dF/d delta (N/m) of the static law F = k delta^n at ``force``."""
    delta = (force / k_obj) ** (1.0 / n_obj)
    return n_obj * force / delta


def _object(k_eff, r_obj, lambda_obj, F_damage, label, basis):
    return {"x_obj": 0.0, "y_obj": 0.0, "r_obj": r_obj, "r_pad": 5e-3,
            "k_obj": k_for_effective_stiffness(k_eff), "n_obj": HERTZ_EXPONENT,
            "lambda_obj": lambda_obj, "F_damage": F_damage, "label": label, "basis": basis,
            "k_eff_N_m": k_eff}


#: the shipped objects: parameter sets (SI) with their basis; every number is an assumption
OBJECTS = {
    "rigid": _object(
        4.0e4, 0.020, 0.3, 200.0, "rigid object (hard plastic or wooden cylinder, 40 mm)",
        "assumption: the object does not deform; the compliance is the prosthetic fingertip's silicone "
        "pad (about 2 mm thick, contact patch about 1 cm^2, Young's modulus about 1 MPa for a Shore 30A "
        "silicone: E A / t = 5e4 N/m), taken as 4e4 N/m at 2 N; restitution factor lambda 0.3 s/m "
        "(assumption, a lively rubber pad); it is not damaged at any force the finger can apply "
        "(F_damage 200 N, a placeholder far above the 11 N stall force at the tip)"),
    "medium": _object(
        4.0e3, 0.030, 0.5, 15.0, "medium object (firm fruit or soft rubber ball, 60 mm)",
        "assumption: a firm fruit (e.g. a tomato or a plum) or a soft rubber ball, whole-body compression "
        "stiffness of a few N/mm, taken as 4e3 N/m at 2 N; damage (bruising) at 15 N, the order of the "
        "bruising thresholds reported for quasi-static compression of soft fruit; lambda 0.5 s/m "
        "(assumption, a lossy tissue)"),
    "delicate": _object(
        4.0e2, 0.035, 1.0, 3.0, "delicate object (thin-walled plastic cup, 70 mm)",
        "assumption: a thin-walled disposable plastic drinking cup squeezed on its side: lateral stiffness "
        "of a few hundred N/m, taken as 4e2 N/m at 2 N, wall buckling (damage) at 3 N, 'a few newtons' "
        "(the issue's delicate class); lambda 1.0 s/m (assumption, a thin wall dissipates its bending "
        "energy)"),
}
DEFAULT_OBJECT = "medium"

_PARAMS = (
    # name, unit, display unit, description
    ("x_obj", "m", "mm", "x of the centre O of the object disc (base frame)"),
    ("y_obj", "m", "mm", "y of the centre O of the object disc (base frame)"),
    ("r_obj", "m", "mm", "radius of the object disc"),
    ("r_pad", "m", "mm", "radius of the fingertip pad around the contact point"),
    ("k_obj", "1", None, "contact stiffness of the Hunt-Crossley law, in N/m^n_obj "
                         "(declared dimensionless: its unit depends on n_obj)"),
    ("n_obj", "1", None, "exponent of the penetration (1.5: Hertz; > 1 for a smooth first contact)"),
    ("lambda_obj", "s/m", None, "Hunt-Crossley damping factor (lambda_HC = k_obj lambda_obj)"),
    ("F_damage", "N", None, "normal force at which the object is damaged (reported against only)"),
)


def build(obj=DEFAULT_OBJECT, **overrides):
    """Build the GraspObject model with the parameter set ``obj`` (a key of :data:`OBJECTS` or a dict).

    ``overrides`` replace single parameters (SI), e.g. ``x_obj=0.05``.
    """
    values = dict(OBJECTS[obj] if isinstance(obj, str) else obj)
    for k, v in overrides.items():
        if k not in dict(_PARAMS_BY_NAME):
            raise UnknownParameterError.of(k, _PARAMS_BY_NAME, where="GraspObject")
        values[k] = float(v)
    m = Model("GraspObject", "Compliant disc-shaped object with Hunt-Crossley contact against the fingertip pad",
              start_time=0.0, stop_time=1.0, step_size=1e-3, documentation=__doc__)
    p = {}
    for name, unit, disp, desc in _PARAMS:
        kw = {"min": 0.0} if name not in ("x_obj", "y_obj") else {}
        if name == "n_obj":
            kw = {"min": 1.0}
        p[name] = m.add_parameter(name, values[name], unit, desc, display_unit=disp, **kw)
    m.add_assertion(p["r_obj"] > 0, "r_obj must be positive")
    m.add_assertion(p["r_pad"] >= 0, "r_pad must not be negative")
    m.add_assertion(p["k_obj"] >= 0, "k_obj (contact stiffness) must not be negative")
    m.add_assertion(p["n_obj"] >= 1, "n_obj must be at least 1")
    m.add_assertion(p["lambda_obj"] >= 0, "lambda_obj must not be negative")
    m.add_assertion(p["F_damage"] > 0, "F_damage must be positive")
    # default inputs: the pad 1 mm into the object on its +x side, approaching at 10 mm/s
    x = m.add_input("x", values["x_obj"] + values["r_obj"] + values["r_pad"] - 1e-3, "m",
                    "x of the finger's contact point P", display_unit="mm")
    y = m.add_input("y", values["y_obj"], "m", "y of the finger's contact point P", display_unit="mm")
    vx = m.add_input("vx", -0.01, "m/s", "x velocity of the contact point", display_unit="mm/s")
    vy = m.add_input("vy", 0.0, "m/s", "y velocity of the contact point", display_unit="mm/s")
    dx, dy = x - p["x_obj"], y - p["y_obj"]
    dist = ca.sqrt(dx ** 2 + dy ** 2)
    dsafe = ca.fmax(dist, 1e-12)
    delta = p["r_obj"] + p["r_pad"] - dist
    delta_dot = -(dx * vx + dy * vy) / dsafe
    # delta^n only where delta > 0: a base of 1 elsewhere keeps every derivative finite (AD of x^n
    # with a symbolic exponent carries log(x), which is -inf at x = 0)
    touching = ca.logic_and(delta > 0, dist > 1e-12)
    base = ca.if_else(touching, delta, 1.0)
    fn = ca.if_else(touching, ca.fmax(0.0, p["k_obj"] * base ** p["n_obj"] * (1.0 + p["lambda_obj"] * delta_dot)),
                    0.0)
    m.add_output("Fx", fn * dx / dsafe, "N", "x force of the object on the finger")
    m.add_output("Fy", fn * dy / dsafe, "N", "y force of the object on the finger")
    m.add_output("F_normal", fn, "N", "normal contact force (Hunt-Crossley)", min=0.0)
    m.add_output("penetration", delta, "m", "penetration r_obj + r_pad - |P - O| (negative: no contact)",
                 display_unit="mm")
    m.add_output("damage_margin", p["F_damage"] - fn, "N", "F_damage - F_normal (negative: object damaged)")
    return m.validate()


_PARAMS_BY_NAME = {name: unit for name, unit, _, _ in _PARAMS}
