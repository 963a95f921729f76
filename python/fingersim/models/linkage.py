"""UnderactuatedFinger: the one-DOF prosthetic-finger linkage of Soriano-Heras,
Rubio and Barber (2024), in natural coordinates.

Mechanism (paper Fig. 5): fixed pivots A and D; crank A-1 of length L1 at
angle alpha (the only degree of freedom); link D-2 of length L2; rigid
triangle 1-2-3 (the phalanx, fingertip = point 3) with sides L12, L13, L23.

Natural coordinates q = (X1, Y1, X2, Y2, X3, Y3). The position problem is
five distance constraints plus one driving constraint,

    (X1-XA) - L1 cos(alpha) = 0   where |sin alpha| >= |cos alpha|   (paper eq. 9)
    (Y1-YA) - L1 sin(alpha) = 0   elsewhere                          (paper eq. 8)

(both hold at the solution; the switch only picks the better-conditioned
one), solved by Newton-Raphson warm-started from the previous solution.
Velocity and acceleration come from automatic differentiation of the same
constraint vector Phi(q, alpha):

    Phi_q J = -Phi_alpha                     J = dq/dalpha, qdot = J omega
    Phi_q qddot = -(d/dt Phi_q) qdot - (d/dt Phi_alpha) omega - Phi_alpha omega_dot

Nothing of the paper's Jacobian matrices (eqs. 13-14, 20-21, which carry
errors) is transcribed. All lengths are SI (m); the paper's mm are display
units.

Load path
---------
The three moving bodies are rigid, with mass: the crank A-1 (centre of
mass at the midpoint of A-1), the link D-2 (midpoint of D-2) and the
phalanx 1-2-3 (centroid of the triangle), each with its mass ``m_*`` and
its inertia ``I_*`` about its centre of mass; body angles are
``atan2`` of A-1, D-2 and 1-3. Gravity ``g`` acts along -y of the base
frame. A contact point C on the phalanx,

    C = P1 + contact_u (P3 - P1) + contact_v R90 (P3 - P1)     (R90: +90 deg)

(default u = 1, v = 0: the fingertip, point 3) receives the force
``(Fx_contact, Fy_contact)`` of the object (base frame). With q(alpha) the
position solution and J = dq/dalpha, the kinetic energy is
``T = 1/2 m(alpha) omega^2`` with the reduced inertia

    m(alpha) = sum_b  m_b |d c_b / d alpha|^2 + I_b (d phi_b / d alpha)^2,

the potential ``V = g sum_b m_b y_b``, and the torque the crank must supply
(positive towards increasing alpha) follows from Lagrange's equation for
the one coordinate alpha with the generalised force of the contact force,

    tau_crank = m(alpha) omega_dot + 1/2 m'(alpha) omega^2 + dV/dalpha - J_C^T F,
    J_C = dC/dalpha.

Every derivative is CasADi AD of the body positions: ``d/dalpha`` of an
expression e(q, J) is ``e_q J + e_J H`` with the second sensitivity
``H = d2q/dalpha2`` from ``Phi_q H = -(d/dalpha Phi_q) J - d/dalpha
Phi_alpha`` (the acceleration equation at omega = 1, omega_dot = 0). With
zero masses and zero force ``tau_crank`` is exactly 0, and the kinematic
outputs do not depend on any of the load-path quantities.

Default masses (assumptions, stated with their basis): a 3D-printed PLA
finger of the Table 2 size (density 1240 kg/m^3, the usual datasheet value
of PLA). Crank and link: solid bars of 6 mm x 4 mm section over their
lengths (48.2 mm, 60.0 mm): m = 1.43 g and 1.79 g, I = m (L^2 + 6 mm^2)/12.
Phalanx: the distal finger segment carried by 1-2-3, taken as a printed
shell of 4.0 g (a 35 mm long, 16 mm wide segment at partial infill; the
triangle 1-2-3 itself is almost degenerate, 19.4 + 15.9 = 35.3 mm vs 34.8 mm,
so a plate model of it would be meaningless), I = m (L13^2 + 16 mm^2)/12.
The values scale with the finger (mass with scale^3, inertia with scale^5).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..data import read_table
from ..errors import UnknownParameterError
from ..model import Model

__all__ = ["build", "paper_table", "identify_geometry", "PAPER_STATED_GEOMETRY_MM",
           "ALPHA0", "ALPHA_END", "default_masses", "G_STANDARD", "DURATION", "OMEGA_PAPER", "GEOMETRY_NAMES",
           "loop_closure", "paper_equation_check"]

#: crank angle at t = 0 and at the end of the paper's run (Table 2), rad
ALPHA0 = 1.658
ALPHA_END = 0.6988
#: duration of the paper's run, s
DURATION = 2.4
#: the paper's constant crank rate: alpha from 1.658 to 0.6988 rad in 2.4 s
OMEGA_PAPER = (ALPHA_END - ALPHA0) / DURATION

GEOMETRY_NAMES = ("XA", "YA", "XD", "YD", "L1", "L2", "L12", "L13", "L23")

#: the dimensions stated in Section 4 of the paper (mm), which do NOT
#: reproduce its Table 2 (see identify_geometry)
PAPER_STATED_GEOMETRY_MM = {"XA": 0.0, "YA": 0.0, "XD": 5.0, "YD": 5.0,
                            "L1": 50.0, "L2": 60.0, "L12": 10.0, "L13": 20.0, "L23": 10.0}

_POINTS = ("X1", "Y1", "X2", "Y2", "X3", "Y3")


def paper_table(number):
    """Table 2, 3 or 4 of the paper as ``(times_s, {column: array})`` in paper units (mm, s)."""
    name = {2: "linkage_table2_positions_mm", 3: "linkage_table3_tip_velocity_mm_s",
            4: "linkage_table4_tip_acceleration_mm_s2"}[number]
    rows = read_table(name)
    cols = {k: np.array([r[k] for r in rows]) for k in rows[0] if k != "time_s"}
    return np.array([r["time_s"] for r in rows]), cols


def identify_geometry(points_mm):
    """Identify the linkage geometry from sampled point positions (least squares).

    The distances between the points of one rigid body are constant in time;
    with A at the origin they define the geometry that produced the samples.
    Each length is the least-squares fit of its sampled distances (their
    mean); D is the least-squares centre of the circle traced by point 2
    (Gauss-Newton on the geometric distances, started from the algebraic
    circle fit, with the Jacobian from CasADi).

    Parameters
    ----------
    points_mm : dict
        Arrays ``X1 Y1 X2 Y2 X3 Y3`` (mm), one entry per sample.

    Returns
    -------
    geometry : dict
        ``XA YA XD YD L1 L2 L12 L13 L23`` in mm.
    residuals : dict
        RMS distance residual of each fitted length, mm.
    """
    P = {k: np.asarray(points_mm[k], dtype=float) for k in _POINTS}
    if len({len(v) for v in P.values()}) != 1 or len(P["X1"]) < 3:
        raise ValueError("identify_geometry needs at least 3 samples of every point")

    def dist(a, b):
        return np.hypot(P["X" + b] - P["X" + a], P["Y" + b] - P["Y" + a])

    d1 = np.hypot(P["X1"], P["Y1"])
    d12, d13, d23 = dist("1", "2"), dist("1", "3"), dist("2", "3")
    # circle through the samples of point 2: algebraic fit, then geometric refinement
    x2, y2 = P["X2"], P["Y2"]
    A = np.column_stack([2 * x2, 2 * y2, np.ones_like(x2)])
    c = np.linalg.lstsq(A, x2 ** 2 + y2 ** 2, rcond=None)[0]
    w = ca.SX.sym("w", 2)
    res = ca.sqrt((ca.DM(x2) - w[0]) ** 2 + (ca.DM(y2) - w[1]) ** 2)
    res = res - ca.sum1(res) / len(x2)
    jac = ca.Function("circle_fit", [w], [res, ca.jacobian(res, w)])
    wk = np.array(c[:2])
    for _ in range(20):
        r, J = (np.array(v) for v in jac(wk))
        step = np.linalg.lstsq(J, -r.ravel(), rcond=None)[0]
        wk = wk + step
        if np.max(np.abs(step)) < 1e-13:
            break
    d2 = np.hypot(x2 - wk[0], y2 - wk[1])
    geom = {"XA": 0.0, "YA": 0.0, "XD": float(wk[0]), "YD": float(wk[1]),
            "L1": float(d1.mean()), "L2": float(d2.mean()), "L12": float(d12.mean()),
            "L13": float(d13.mean()), "L23": float(d23.mean())}
    rms = {k: float(np.sqrt(np.mean((d - d.mean()) ** 2)))
           for k, d in (("L1", d1), ("L2", d2), ("L12", d12), ("L13", d13), ("L23", d23))}
    return geom, rms


def identified_geometry_mm():
    """The geometry identified from the paper's Table 2 (mm)."""
    _, cols = paper_table(2)
    return identify_geometry(cols)[0]


def constraints(q, alpha, g):
    """The constraint vector Phi(q, alpha) with the switching driving constraint.

    ``g`` maps the geometry names to symbols or numbers.
    """
    X1, Y1, X2, Y2, X3, Y3 = (q[i] for i in range(6))
    drive_x = (X1 - g["XA"]) - g["L1"] * ca.cos(alpha)
    drive_y = (Y1 - g["YA"]) - g["L1"] * ca.sin(alpha)
    use_x = ca.fabs(ca.sin(alpha)) >= ca.fabs(ca.cos(alpha))
    return ca.vertcat(
        (X1 - g["XA"]) ** 2 + (Y1 - g["YA"]) ** 2 - g["L1"] ** 2,
        (X2 - g["XD"]) ** 2 + (Y2 - g["YD"]) ** 2 - g["L2"] ** 2,
        (X2 - X1) ** 2 + (Y2 - Y1) ** 2 - g["L12"] ** 2,
        (X3 - X1) ** 2 + (Y3 - Y1) ** 2 - g["L13"] ** 2,
        (X3 - X2) ** 2 + (Y3 - Y2) ** 2 - g["L23"] ** 2,
        ca.if_else(use_x, drive_x, drive_y),
    )


CONSTRAINT_NAMES = (
    "crank A-1 length (L1)",
    "link D-2 length (L2)",
    "phalanx side 1-2 (L12)",
    "phalanx side 1-3 (L13)",
    "phalanx side 2-3 (L23)",
    "driving constraint (crank angle alpha)",
)


def assembly_guess_mm(geometry_mm, alpha):
    """Assembled configuration (mm) of ``geometry_mm`` at crank angle ``alpha``.

    Found by continuation from the paper's configuration (Table 2, first
    row, with the identified geometry): the geometry is moved in 32 steps
    from the identified one to ``geometry_mm`` and the crank from 1.658 rad
    to ``alpha``, each step a Newton solve warm-started from the previous
    one, so the result lies on the same assembly branch as the paper's.
    """
    _, t2 = paper_table(2)
    q = np.array([float(t2[k][0]) for k in _POINTS])
    g0 = identified_geometry_mm()
    qs = ca.SX.sym("q", 6)
    ps = ca.SX.sym("g", len(GEOMETRY_NAMES) + 1)
    gs = dict(zip(GEOMETRY_NAMES, [ps[i] for i in range(len(GEOMETRY_NAMES))]))
    f = ca.Function("assembly", [qs, ps], [constraints(qs, ps[-1], gs)])
    solver = ca.rootfinder("assembly_newton", "newton", f, {"abstol": 1e-12, "error_on_fail": False})
    target = np.array([geometry_mm[k] for k in GEOMETRY_NAMES] + [alpha], dtype=float)
    start = np.array([g0[k] for k in GEOMETRY_NAMES] + [ALPHA0])
    for k in range(1, 33):
        pk = start + (target - start) * k / 32
        q = np.array(solver(q, pk)).ravel()
    res = np.array(f(q, target)).ravel()
    if not np.all(np.isfinite(q)) or np.max(np.abs(res)) > 1e-8 * max(1.0, np.max(np.abs(q))) ** 2:
        worst = int(np.argmax(np.abs(np.nan_to_num(res, nan=np.inf))))
        raise ValueError(f"the linkage geometry {geometry_mm} does not assemble at alpha = {alpha}: "
                         f"constraint {CONSTRAINT_NAMES[worst]!r} has residual {res[worst]:.3g} mm^2")
    return [float(v) for v in q]


#: PLA density (kg/m^3) of the default masses (datasheet value of PLA)
PLA_DENSITY = 1240.0
#: section of the crank and link bars (m): in-plane width and thickness
BAR_WIDTH = 6e-3
BAR_THICKNESS = 4e-3
#: mass (kg) and in-plane width (m) of the phalanx segment (assumption, see the module text)
PHALANX_MASS = 4.0e-3
PHALANX_WIDTH = 16e-3
#: standard gravity, m/s^2
G_STANDARD = 9.80665


def default_masses(geometry_mm=None, scale=1.0):
    """The default masses and inertias (SI) of the three bodies for a geometry (mm) and scale.

    See the module text: PLA bars of :data:`BAR_WIDTH` x :data:`BAR_THICKNESS`
    for the crank and the link, a :data:`PHALANX_MASS` segment for the
    phalanx; masses scale with ``scale**3``, inertias with ``scale**5``.
    """
    geom = dict(identified_geometry_mm() if geometry_mm is None else geometry_mm)
    out = {}
    for body, length in (("crank", geom["L1"]), ("link", geom["L2"])):
        L = length * 1e-3
        m = PLA_DENSITY * L * BAR_WIDTH * BAR_THICKNESS
        out["m_" + body] = m * scale ** 3
        out["I_" + body] = m * (L ** 2 + BAR_WIDTH ** 2) / 12.0 * scale ** 5
    L13 = geom["L13"] * 1e-3
    out["m_phalanx"] = PHALANX_MASS * scale ** 3
    out["I_phalanx"] = PHALANX_MASS * (L13 ** 2 + PHALANX_WIDTH ** 2) / 12.0 * scale ** 5
    return out


def build(geometry_mm=None, alpha0=ALPHA0, omega=OMEGA_PAPER, scale=1.0, guess_mm=None, masses=None):
    """Build the UnderactuatedFinger model.

    Parameters
    ----------
    geometry_mm : dict, optional
        ``XA YA XD YD L1 L2 L12 L13 L23`` in mm; default: the geometry
        identified from Table 2 (:func:`identify_geometry`).
    alpha0 : float
        Initial crank angle (rad), default 1.658 (Table 2).
    omega : float
        Start value of the crank rate input (rad/s), default the paper's
        constant rate (1.658 -> 0.6988 rad in 2.4 s).
    scale : float
        Uniform scale of all lengths and pivot positions (see
        :func:`fingersim.anthropometry.linkage_scale`).
    guess_mm : sequence of 6 floats, optional
        Initial guess of (X1, Y1, X2, Y2, X3, Y3) in mm (unscaled) for the
        first position solve; default :func:`assembly_guess_mm` (the first
        row of Table 2 for the identified geometry).
    masses : dict, optional
        Overrides of :func:`default_masses` (``m_crank I_crank m_link
        I_link m_phalanx I_phalanx``, SI) and of ``g``.

    Returns
    -------
    Model
    """
    geom = dict(identified_geometry_mm() if geometry_mm is None else geometry_mm)
    missing = set(GEOMETRY_NAMES) - set(geom)
    if missing:
        raise ValueError(f"geometry_mm lacks {sorted(missing)}")
    if guess_mm is None:
        guess_mm = assembly_guess_mm(geom, alpha0)
    m = Model(
        "UnderactuatedFinger",
        "One-DOF underactuated prosthetic finger linkage in natural coordinates "
        "(Soriano-Heras, Rubio, Barber 2024)",
        start_time=0.0, stop_time=DURATION, step_size=1e-3,
        documentation=__doc__,
    )
    mm = 1e-3 * scale
    desc = {
        "XA": "x of the fixed crank pivot A", "YA": "y of the fixed crank pivot A",
        "XD": "x of the fixed pivot D", "YD": "y of the fixed pivot D",
        "L1": "length of the crank A-1", "L2": "length of the link D-2",
        "L12": "phalanx side 1-2", "L13": "phalanx side 1-3", "L23": "phalanx side 2-3",
    }
    g = {}
    for name in GEOMETRY_NAMES:
        is_len = name.startswith("L")
        g[name] = m.add_parameter(name, geom[name] * mm, "m", desc[name], display_unit="mm",
                                  min=0.0 if is_len else None)
        if is_len:
            m.add_assertion(g[name] > 0, f"{name} must be positive")
    omega_in = m.add_input("omega", omega, "rad/s", "crank angular velocity d(alpha)/dt",
                           display_unit="deg/s")
    omega_dot = m.add_input("omega_dot", 0.0, "rad/s2", "crank angular acceleration d(omega)/dt",
                            display_unit="deg/s2")
    # the start of the state alpha is the initial crank angle (one source of it:
    # there is no separate parameter that could disagree with it)
    alpha = m.add_state("alpha", alpha0, "rad", "crank angle (the degree of freedom); its start "
                        "value is the initial crank angle", display_unit="deg", output=True)
    m.set_derivative("alpha", omega_in)

    nominal = max(abs(v) for v in guess_mm) * 1e-3 * scale
    q = ca.vertcat(*[m.add_implicit("q_" + k, guess_mm[i] * mm, "m",
                                    f"natural coordinate {k} (position solve)",
                                    display_unit="mm", nominal=nominal)
                     for i, k in enumerate(_POINTS)])
    phi = constraints(q, alpha, g)
    for i, name in enumerate(CONSTRAINT_NAMES):
        # scale the squared-distance rows to lengths so the tolerance reads in metres
        m.add_residual(phi[i] / (2 * g["L1"]) if i < 5 else phi[i], name, unit="m")

    # the solution branch: the assembly of Table 2 (the guess). Point 1 lies along the crank
    # direction alpha (the switching driving constraint fixes one coordinate of 1, whose
    # circle about A then has a mirrored second point), point 2 on one side of the line 1-D
    # (the loop A-1-2-D closes in two mirrored ways), and the phalanx triangle 1-2-3 has one
    # orientation; the FMU keeps all three signs whatever the step
    X1, Y1, X2, Y2, X3, Y3 = (q[i] for i in range(6))
    m.add_branch((X1 - g["XA"]) * ca.cos(alpha) + (Y1 - g["YA"]) * ca.sin(alpha),
                 "crank direction (point 1 along the angle alpha from A)")
    m.add_branch((X2 - X1) * (g["YD"] - Y1) - (Y2 - Y1) * (g["XD"] - X1),
                 "assembly mode of the loop A-1-2-D (side of point 2 relative to the line 1-D)")
    m.add_branch((X2 - X1) * (Y3 - Y1) - (Y2 - Y1) * (X3 - X1),
                 "orientation of the phalanx triangle 1-2-3")

    phi_q = ca.jacobian(phi, q)
    phi_a = ca.jacobian(phi, alpha)
    J = m.add_linear(["dq_dalpha_" + k for k in _POINTS], phi_q, -phi_a,
                     "position sensitivity dq/dalpha (Phi_q J = -Phi_alpha)", unit="m/rad")
    qd = J * omega_in
    # acceleration: d/dt (Phi_q qd + Phi_alpha omega) = 0, derived by AD with qd as a seed
    qd_s = ca.SX.sym("qd", 6)
    w_s = ca.SX.sym("w")
    vel_res = ca.mtimes(phi_q, qd_s) + phi_a * w_s
    gamma_t = ca.jtimes(vel_res, q, qd_s) + ca.jacobian(vel_res, alpha) * w_s

    def gamma_of(qdot, rate):
        return ca.substitute(gamma_t, ca.vertcat(qd_s, w_s), ca.vertcat(qdot, rate))

    gamma = gamma_of(qd, omega_in)
    qdd = m.add_linear(["qdd_" + k for k in _POINTS], phi_q, -gamma - phi_a * omega_dot,
                       "accelerations (Phi_q qdd = -(d/dt Phi_q) qd - (d/dt Phi_alpha) omega "
                       "- Phi_alpha omega_dot)", unit="m/s2")

    for i, k in enumerate(_POINTS):
        m.add_output(k, q[i], "m", f"position {k} of point {k[1]}", display_unit="mm")
    for i, k in enumerate(_POINTS):
        m.add_output("V" + k[0].lower() + k[1], qd[i], "m/s",
                     f"velocity d{k}/dt of point {k[1]}", display_unit="mm/s")
    for i, k in enumerate(_POINTS):
        m.add_output("A" + k[0].lower() + k[1], qdd[i], "m/s2",
                     f"acceleration d2{k}/dt2 of point {k[1]}", display_unit="mm/s2")
    m.add_output("V3", ca.sqrt(qd[4] ** 2 + qd[5] ** 2), "m/s",
                 "speed of the fingertip (point 3)", display_unit="mm/s", min=0.0)
    m.add_output("A3", ca.sqrt(qdd[4] ** 2 + qdd[5] ** 2), "m/s2",
                 "magnitude of the fingertip acceleration", display_unit="mm/s2", min=0.0)
    m.add_output("J3x", J[4], "m/rad", "dX3/dalpha: tip velocity per crank rate, x "
                 "(the paper's linear velocity model)", display_unit="mm/rad")
    m.add_output("J3y", J[5], "m/rad", "dY3/dalpha: tip velocity per crank rate, y",
                 display_unit="mm/rad")
    _load_path(m, g, q, J, phi_q, gamma_of, omega_in, omega_dot, geom, scale, masses)
    m.newton_tolerance = 1e-13
    return m.validate()


_MASS_DESC = {
    "m_crank": ("kg", "g", "mass of the crank A-1 (centre of mass at the midpoint of A-1)"),
    "I_crank": ("kg.m2", "g.cm2", "inertia of the crank about its centre of mass"),
    "m_link": ("kg", "g", "mass of the link D-2 (centre of mass at the midpoint of D-2)"),
    "I_link": ("kg.m2", "g.cm2", "inertia of the link about its centre of mass"),
    "m_phalanx": ("kg", "g", "mass of the phalanx 1-2-3 (centre of mass at the centroid of 1-2-3)"),
    "I_phalanx": ("kg.m2", "g.cm2", "inertia of the phalanx about its centre of mass"),
}


def _load_path(m, g, q, J, phi_q, gamma_of, omega_in, omega_dot, geom, scale, masses):
    """Masses, gravity, contact point C and the crank torque (module text, *Load path*)."""
    values = default_masses(geom, scale)
    values["g"] = G_STANDARD
    for k, v in (masses or {}).items():
        if k not in values:
            raise UnknownParameterError.of(k, values, where="UnderactuatedFinger load path")
        values[k] = float(v)
    p = {}
    for name, (unit, disp, desc) in _MASS_DESC.items():
        p[name] = m.add_parameter(name, values[name], unit, desc, display_unit=disp, min=0.0)
        m.add_assertion(p[name] >= 0, f"{name} must not be negative")
    grav = m.add_parameter("g", values["g"], "m/s2", "gravitational acceleration, acting along -y of the base frame")
    cu = m.add_parameter("contact_u", 1.0, "1", "contact point C = P1 + contact_u (P3 - P1) + contact_v R90 (P3 - P1)")
    cv = m.add_parameter("contact_v", 0.0, "1", "contact point: normal offset factor (R90 = rotation by +90 deg)")
    Fx = m.add_input("Fx_contact", 0.0, "N", "x force of the object on the finger at the contact point C (base frame)")
    Fy = m.add_input("Fy_contact", 0.0, "N", "y force of the object on the finger at the contact point C (base frame)")
    # second sensitivity H = d2q/dalpha2: the acceleration equation at omega = 1, omega_dot = 0
    H = m.add_linear(["d2q_dalpha2_" + k for k in _POINTS], phi_q, -gamma_of(J, 1.0), "second position sensitivity d2q/dalpha2 "
                     "(Phi_q H = -(d/dalpha Phi_q) J - d/dalpha Phi_alpha)", unit="m/rad")
    P1, P2, P3 = q[0:2], q[2:4], q[4:6]
    A = ca.vertcat(g["XA"], g["YA"])
    D = ca.vertcat(g["XD"], g["YD"])
    bodies = (
        (p["m_crank"], p["I_crank"], 0.5 * (A + P1), P1 - A),
        (p["m_link"], p["I_link"], 0.5 * (D + P2), P2 - D),
        (p["m_phalanx"], p["I_phalanx"], (P1 + P2 + P3) / 3.0, P3 - P1),
    )

    def d_dalpha(e):
        return ca.mtimes(ca.jacobian(e, q), J)

    mred = 0
    V = 0
    for mass, inertia, com, axis in bodies:
        dc = d_dalpha(com)
        dphi = d_dalpha(ca.atan2(axis[1], axis[0]))
        mred = mred + mass * ca.dot(dc, dc) + inertia * dphi ** 2
        V = V + grav * mass * com[1]
    dmred = ca.mtimes(ca.jacobian(mred, q), J) + ca.mtimes(ca.jacobian(mred, J), H)
    dV = d_dalpha(V)
    e = P3 - P1
    C = P1 + cu * e + cv * ca.vertcat(-e[1], e[0])
    JC = d_dalpha(C)
    tau = mred * omega_dot + 0.5 * dmred * omega_in ** 2 + dV - (Fx * JC[0] + Fy * JC[1])
    m.add_output("XC", C[0], "m", "x of the contact point C", display_unit="mm")
    m.add_output("YC", C[1], "m", "y of the contact point C", display_unit="mm")
    m.add_output("VxC", JC[0] * omega_in, "m/s", "x velocity of the contact point C", display_unit="mm/s")
    m.add_output("VyC", JC[1] * omega_in, "m/s", "y velocity of the contact point C", display_unit="mm/s")
    m.add_output("tau_crank", tau, "N.m", "torque the crank must supply (positive towards increasing alpha) "
                 "against inertia, gravity and the contact force", display_unit="N.mm")


def paper_alpha(t):
    """Crank angle of the paper's run at time t (constant omega)."""
    return ALPHA0 + OMEGA_PAPER * np.asarray(t)


def sweep_degrees():
    """The crank sweep of the paper's run, degrees (about 55)."""
    return math.degrees(ALPHA0 - ALPHA_END)


def loop_closure(geometry_mm=None, alphas=None):
    """Can the loop A-1-2-D close over the crank sweep? (geometry in mm)

    Point 1 is fixed by the crank (A, L1, alpha); point 2 must lie on the
    circle of radius L2 about D and on the circle of radius L12 about 1,
    which intersect only when ``|L2 - L12| <= |1 - D| <= L2 + L12``.
    Returns the distance |1 - D| over ``alphas`` (default: 241 angles of the
    paper's sweep), its min and max, both bounds, whether the loop closes
    at any angle of the sweep, and the triangle defect ``L12 + L23 - L13``
    of the phalanx (0: points 1, 2, 3 collinear).
    """
    g = dict(PAPER_STATED_GEOMETRY_MM if geometry_mm is None else geometry_mm)
    a = np.linspace(ALPHA_END, ALPHA0, 241) if alphas is None else np.asarray(alphas, dtype=float)
    x1 = g["XA"] + g["L1"] * np.cos(a)
    y1 = g["YA"] + g["L1"] * np.sin(a)
    d = np.hypot(x1 - g["XD"], y1 - g["YD"])
    lo, hi = abs(g["L2"] - g["L12"]), g["L2"] + g["L12"]
    ok = (d >= lo) & (d <= hi)
    return {"distance_1_D_min_mm": float(d.min()), "distance_1_D_max_mm": float(d.max()),
            "alpha_at_min_rad": float(a[int(np.argmin(d))]), "alpha_at_max_rad": float(a[int(np.argmax(d))]),
            "lower_bound_L2_minus_L12_mm": lo, "upper_bound_L2_plus_L12_mm": hi,
            "closes_somewhere": bool(ok.any()), "closes_everywhere": bool(ok.all()),
            "shortfall_min_mm": float(lo - d.max()),
            "triangle_defect_L12_plus_L23_minus_L13_mm": g["L12"] + g["L23"] - g["L13"]}


def paper_equation_check(row=0):
    """The AD terms at a Table 2 configuration beside what the paper's eqs. 13-14 and 20-21 print.

    At row ``row`` of Table 2 (identified geometry, paper units mm, s, rad),
    CasADi differentiates the constraint vector of :func:`constraints`:
    the Jacobian Phi_q, the velocity from Phi_q qdot = -Phi_t and the
    acceleration right-hand side gamma = -(d/dt Phi_q) qdot - Phi_tt. Three
    entries show the printed equations wrong:

    * eqs. 13-14, row 1, column Y1: AD ``2 (Y1 - YA)``; printed 0;
    * eq. 14, rows 3 and 4, column X1: printed ``+2 (X2 - X1)`` and
      ``+2 (X3 - X1)``; AD gives the negatives (eq. 13 prints them right);
    * eqs. 20-21, row 1: AD ``-2 (X1dot^2 + Y1dot^2)`` (quadratic in the
      velocities); printed ``-(2 X1^2 + 2 Y1^2)`` (positions).

    Returns the numbers.
    """
    _, t2 = paper_table(2)
    g = identified_geometry_mm()
    q0 = np.array([float(t2[k][row]) for k in _POINTS])
    alpha0 = float(t2["alpha_rad"][row])
    q = ca.SX.sym("q", 6)
    qd = ca.SX.sym("qd", 6)
    al = ca.SX.sym("alpha")
    phi = constraints(q, al, g)
    J = ca.jacobian(phi, q)
    phi_a = ca.jacobian(phi, al)
    w = OMEGA_PAPER
    jqd = ca.mtimes(J, qd)
    gamma = -(ca.mtimes(ca.jacobian(jqd, q), qd) + ca.jacobian(jqd, al) * w
              + ca.mtimes(ca.jacobian(phi_a * w, q), qd) + ca.jacobian(phi_a * w, al) * w)
    fJ = ca.Function("J", [q, al], [J, phi_a])
    Jn, pa = (np.array(v) for v in fJ(q0, alpha0))
    qdot = np.linalg.solve(Jn, -pa.ravel() * w)
    gam = float(np.array(ca.Function("g", [q, qd, al], [gamma])(q0, qdot, alpha0)).ravel()[0])
    X1, Y1, X2, Y2, X3, Y3 = q0
    drive = "eq18" if abs(math.sin(alpha0)) >= abs(math.cos(alpha0)) else "eq17"
    printed_v = (-g["L1"] * math.sin(alpha0) * w) if drive == "eq18" else (g["L1"] * math.cos(alpha0) * w)
    return {"row": row, "alpha_rad": alpha0,
            "eq17_18_rhs_row6": {"equation": drive, "ad": float(-pa.ravel()[5] * w), "printed": printed_v,
                                 "rows1_5_ad_max_abs": float(np.max(np.abs(pa.ravel()[:5])))},
            "eq13_14_row1_col_Y1": {"ad": float(Jn[0, 1]), "printed": 0.0},
            "eq14_row3_col_X1": {"ad": float(Jn[2, 0]), "printed": 2 * (X2 - X1)},
            "eq14_row4_col_X1": {"ad": float(Jn[3, 0]), "printed": 2 * (X3 - X1)},
            "eq20_21_row1_rhs": {"ad": gam, "ad_formula": float(-2 * (qdot[0] ** 2 + qdot[1] ** 2)),
                                 "printed": float(-(2 * X1 ** 2 + 2 * Y1 ** 2))}}
