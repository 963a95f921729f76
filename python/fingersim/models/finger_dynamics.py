"""FingerDynamics and FingerInverseDynamics: the Euler-Lagrange model of the
planar 3R index finger of Chen Chen et al. (2013), Section 5, Table 11.

Mechanics
---------
The metacarpal is fixed; the base frame is R2 with x along the extended
finger and y up (gravity acts along -y; the paper's potential, eq. 32,
is ``m g y_G``). The generalized coordinates are the relative joint angles

    theta = (theta_mcp, theta_pip, theta_dip)      (flexion negative)

and the absolute link angles are their partial sums
``phi_1 = theta_mcp``, ``phi_2 = phi_1 + theta_pip``,
``phi_3 = phi_2 + theta_dip``. Phalanx i has its frame at its proximal
joint, x along the phalanx; its length is L_i, its centre of mass is
b_i = (b_ix, b_iy) and its contact point e_i = (e_ix, e_iy), both in that
frame, its mass m_i and its inertia I_i about the centre of mass (z axis).

From the primitive definitions

    T = sum_i 1/2 m_i |v_Gi|^2 + 1/2 I_i (dphi_i/dt)^2
    U = sum_i m_i g y_Gi + sum_i 1/2 k_i theta_i^2
    F = sum_i 1/2 c_i omega_i^2                       (Rayleigh dissipation)

CasADi forms, by automatic differentiation, the Euler-Lagrange equations

    M(theta) domega + h(theta, omega) + dU/dtheta + dF/domega = Q

with ``M = hessian(T, omega)``, the bias (Coriolis and centrifugal)
``h = d/dtheta(dT/domega) . omega - dT/dtheta``, and the generalized
forces from the virtual work

    Q = (tau_mcp, tau_pip, tau_dip) + sum_j J_ej^T R(phi_j) F_j,

where tau_* are the muscle torques acting at the joints (between phalanx
j-1 and phalanx j), F_j = (F_jx, F_jy) the contact force on phalanx j
given in the phalanx-j frame, R(phi_j) its rotation to R2 and J_ej the
Jacobian of the base-frame position of e_j. Nothing of the paper's
Appendix B (which is garbled) or of any hand-derived matrix is used. The
forward model solves ``M domega = rhs`` as a linear system (never an
inverse).

Parameters (defaults Table 11, converted to SI)
-----------------------------------------------
m = (7.05, 3.97, 2.70) g, I = (1000, 240, 120) g mm^2,
L = (50, 20, 25) mm, b = (25, 0), (10, 0), (12.5, 0) mm (Table 11 prints
b_i = [b_ix 0 0]^T, hence b_iy = 0), e = (25, -8), (10, -7), (12, -6) mm,
k_i = 0.0902 N m/rad, c_i = 0.0225 N m s/rad. The paper gives no value
for g; its eq. 32 and Appendix B use the symbol g for the standard
gravity, so the default is g = 9.81 m/s^2 (y up); the no-load study
supports it: Table 10's MCP dynamic fraction (4.37 %) is matched by
4.05 % with gravity and missed by 2.58 % without (fingersim.noload).
The paper's text calls
k1, k2, k3 the MCP, DIP, PIP stiffness (a typo); here k1, k2, k3 and
c1, c2, c3 belong to MCP, PIP, DIP, which makes no difference with
Table 11's equal values.

Joint ranges (FMI min/max of the angles) are the static ranges of the
index finger in Table 6 (Cobos et al.), flexion negative, taking the
outer end of each printed range: MCP [-90, +40] deg (flexion 90, extension
30-40), PIP [-110, 0] deg, DIP [-90, +5] deg (flexion 80-90, extension 5).

Start of the states: the extended finger at rest (all angles and rates
0), which is also the start of the paper's no-load motion law. The spec
interface has no start parameters, so the start is a build-time constant
(keywords ``theta0``, ``omega0`` of :func:`build_dynamics`).
"""

from __future__ import annotations

import math

import casadi as ca

from ..model import Model
from ..errors import UnknownParameterError

__all__ = ["build_dynamics", "build_inverse_dynamics", "default_parameters", "parameter_values",
           "kinematics", "energies", "lagrange_terms", "energy_functions", "PARAMETER_NAMES",
           "JOINTS", "JOINT_LIMITS_DEG", "STANDARD_GRAVITY", "FingerParameterError"]

#: joint name suffixes, proximal to distal
JOINTS = ("mcp", "pip", "dip")

#: the paper gives no number for g; standard gravity is assumed
STANDARD_GRAVITY = 9.81

#: static ranges of the index finger (Table 6), deg, flexion negative: (min, max)
JOINT_LIMITS_DEG = {"mcp": (-90.0, 40.0), "pip": (-110.0, 0.0), "dip": (-90.0, 5.0)}


class FingerParameterError(UnknownParameterError):
    """An unknown parameter name was given to a finger-dynamics builder."""


_G, _GMM2, _MM = 1e-3, 1e-9, 1e-3

#: name -> (default SI, unit, display unit, description, must be positive)
_PARAMS = {
    "m1": (7.05 * _G, "kg", "g", "mass of the proximal phalanx", True),
    "m2": (3.97 * _G, "kg", "g", "mass of the middle phalanx", True),
    "m3": (2.70 * _G, "kg", "g", "mass of the distal phalanx", True),
    "I1": (1000 * _GMM2, "kg.m2", "g.mm2", "inertia of the proximal phalanx about z at its centre of mass", True),
    "I2": (240 * _GMM2, "kg.m2", "g.mm2", "inertia of the middle phalanx about z at its centre of mass", True),
    "I3": (120 * _GMM2, "kg.m2", "g.mm2", "inertia of the distal phalanx about z at its centre of mass", True),
    "L1": (50 * _MM, "m", "mm", "length of the proximal phalanx (MCP to PIP)", True),
    "L2": (20 * _MM, "m", "mm", "length of the middle phalanx (PIP to DIP)", True),
    "L3": (25 * _MM, "m", "mm", "length of the distal phalanx (DIP to fingertip)", True),
    "b1x": (25 * _MM, "m", "mm", "centre of mass of the proximal phalanx, x in its frame", False),
    "b1y": (0.0, "m", "mm", "centre of mass of the proximal phalanx, y in its frame", False),
    "b2x": (10 * _MM, "m", "mm", "centre of mass of the middle phalanx, x in its frame", False),
    "b2y": (0.0, "m", "mm", "centre of mass of the middle phalanx, y in its frame", False),
    "b3x": (12.5 * _MM, "m", "mm", "centre of mass of the distal phalanx, x in its frame", False),
    "b3y": (0.0, "m", "mm", "centre of mass of the distal phalanx, y in its frame", False),
    "e1x": (25 * _MM, "m", "mm", "contact point on the proximal phalanx, x in its frame", False),
    "e1y": (-8 * _MM, "m", "mm", "contact point on the proximal phalanx, y in its frame", False),
    "e2x": (10 * _MM, "m", "mm", "contact point on the middle phalanx, x in its frame", False),
    "e2y": (-7 * _MM, "m", "mm", "contact point on the middle phalanx, y in its frame", False),
    "e3x": (12 * _MM, "m", "mm", "contact point on the distal phalanx, x in its frame", False),
    "e3y": (-6 * _MM, "m", "mm", "contact point on the distal phalanx, y in its frame", False),
    "k1": (0.0902, "N.m/rad", "N.mm/rad", "rotational stiffness of the MCP joint", False),
    "k2": (0.0902, "N.m/rad", "N.mm/rad", "rotational stiffness of the PIP joint", False),
    "k3": (0.0902, "N.m/rad", "N.mm/rad", "rotational stiffness of the DIP joint", False),
    "c1": (0.0225, "N.m.s/rad", "N.mm.s/rad", "rotational damping of the MCP joint", False),
    "c2": (0.0225, "N.m.s/rad", "N.mm.s/rad", "rotational damping of the PIP joint", False),
    "c3": (0.0225, "N.m.s/rad", "N.mm.s/rad", "rotational damping of the DIP joint", False),
    "g": (STANDARD_GRAVITY, "m/s2", None, "gravitational acceleration (acts along -y of the base frame R2)",
          False),
}

#: parameter names in declaration order
PARAMETER_NAMES = tuple(_PARAMS)

_NONNEGATIVE = {"k1", "k2", "k3", "c1", "c2", "c3"}


def default_parameters():
    """Table 11 of Chen Chen et al. (2013) in SI units, plus g = 9.81 m/s^2.

    Returns
    -------
    dict
        Parameter name -> value (kg, kg m^2, m, N m/rad, N m s/rad, m/s^2).
    """
    return {k: v[0] for k, v in _PARAMS.items()}


def parameter_values(params=None):
    """Table 11 defaults (SI) overridden by ``params``; unknown names raise FingerParameterError."""
    p = default_parameters()
    for k, v in (params or {}).items():
        if k not in p:
            raise FingerParameterError.of(k, p, where="finger dynamics")
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"finger parameter {k} = {v} is not finite")
        p[k] = v
    return p


def _declare_parameters(m, params):
    """Declare all parameters (with assertions) on model m; return name -> symbol."""
    p = parameter_values(params)
    sym = {}
    for name, (_, unit, disp, desc, positive) in _PARAMS.items():
        lo = 0.0 if positive or name in _NONNEGATIVE else None
        sym[name] = m.add_parameter(name, p[name], unit, desc, display_unit=disp, min=lo)
        if positive:
            m.add_assertion(sym[name] > 0, f"{name} must be positive")
        elif name in _NONNEGATIVE:
            m.add_assertion(sym[name] >= 0, f"{name} must not be negative")
    return sym


def _rot(a):
    return ca.vertcat(ca.horzcat(ca.cos(a), -ca.sin(a)), ca.horzcat(ca.sin(a), ca.cos(a)))


def kinematics(theta, p):
    """Base-frame geometry of the finger.

    Parameters
    ----------
    theta : casadi.SX (3x1)
        Relative joint angles (MCP, PIP, DIP), rad.
    p : dict
        Parameter symbols or numbers by name.

    Returns
    -------
    dict
        ``phi`` (list of absolute link angles), ``origin`` (list of the
        joint positions MCP, PIP, DIP as 2x1), ``com`` (centres of mass),
        ``contact`` (points e_j), ``R`` (rotation matrices), ``tip``.
    """
    phi, origin, R, com, contact = [], [], [], [], []
    o = ca.SX.zeros(2, 1)
    a = 0
    for i in range(3):
        a = a + theta[i]
        Ri = _rot(a)
        phi.append(a)
        origin.append(o)
        R.append(Ri)
        n = str(i + 1)
        com.append(o + ca.mtimes(Ri, ca.vertcat(p["b" + n + "x"], p["b" + n + "y"])))
        contact.append(o + ca.mtimes(Ri, ca.vertcat(p["e" + n + "x"], p["e" + n + "y"])))
        o = o + ca.mtimes(Ri, ca.vertcat(p["L" + n], 0))
    return {"phi": phi, "origin": origin, "R": R, "com": com, "contact": contact, "tip": o}


def energies(theta, omega, p):
    """Kinetic energy T, gravity potential Ug, spring potential Uk, dissipation F.

    All are CasADi scalars built from the primitive definitions (velocities
    of the centres of mass by AD of their positions).
    """
    kin = kinematics(theta, p)
    T = 0
    Ug = 0
    for i in range(3):
        n = str(i + 1)
        v = ca.jtimes(kin["com"][i], theta, omega)
        w = ca.jtimes(kin["phi"][i], theta, omega)
        T = T + 0.5 * p["m" + n] * ca.dot(v, v) + 0.5 * p["I" + n] * w ** 2
        Ug = Ug + p["m" + n] * p["g"] * kin["com"][i][1]
    Uk = sum(0.5 * p["k" + str(i + 1)] * theta[i] ** 2 for i in range(3))
    F = sum(0.5 * p["c" + str(i + 1)] * omega[i] ** 2 for i in range(3))
    return T, Ug, Uk, F, kin


def lagrange_terms(theta, omega, p, forces=None):
    """The terms of ``M domega + h + G + K + C = Q`` by automatic differentiation.

    Parameters
    ----------
    theta, omega : casadi.SX (3x1)
        Joint angles and rates (the symbols to differentiate with).
    p : dict
        Parameter symbols by name.
    forces : sequence of 3 casadi 2x1, optional
        Contact forces F_j in the phalanx-j frames.

    Returns
    -------
    dict
        ``M`` (3x3), ``h`` bias, ``G`` gravity, ``K`` stiffness, ``C``
        damping, ``Qf`` generalized contact forces (each 3x1), the energies
        ``T Ug Uk F`` and the kinematics ``kin``.
    """
    T, Ug, Uk, F, kin = energies(theta, omega, p)
    M = ca.hessian(T, omega)[0]
    dT_domega = ca.gradient(T, omega)
    h = ca.jtimes(dT_domega, theta, omega) - ca.gradient(T, theta)
    G = ca.gradient(Ug, theta)
    K = ca.gradient(Uk, theta)
    C = ca.gradient(F, omega)
    Qf = ca.SX.zeros(3, 1)
    if forces is not None:
        for j in range(3):
            Jej = ca.jacobian(kin["contact"][j], theta)
            Qf = Qf + ca.mtimes(Jej.T, ca.mtimes(kin["R"][j], forces[j]))
    return {"M": M, "h": h, "G": G, "K": K, "C": C, "Qf": Qf, "T": T, "Ug": Ug, "Uk": Uk, "F": F,
            "kin": kin}


def energy_functions(params=None):
    """Numeric CasADi Function ``(theta, omega) -> (T, Ug, Uk, F, M)`` for fixed parameters.

    A convenience for studies; the tests use an independent formulation.
    """
    p = parameter_values(params)
    th = ca.SX.sym("theta", 3)
    om = ca.SX.sym("omega", 3)
    t = lagrange_terms(th, om, p)
    return ca.Function("finger_energy", [th, om], [t["T"], t["Ug"], t["Uk"], t["F"], t["M"]],
                       ["theta", "omega"], ["T", "Ug", "Uk", "F", "M"])


_JOINT_LONG = {"mcp": "metacarpophalangeal (MCP)", "pip": "proximal interphalangeal (PIP)",
               "dip": "distal interphalangeal (DIP)"}


def _angle_bounds(j):
    lo, hi = JOINT_LIMITS_DEG[j]
    return math.radians(lo), math.radians(hi)


def _power_outputs(m, omega, tau):
    for i, j in enumerate(JOINTS):
        m.add_output("P_" + j, tau[i] * omega[i], "W",
                     f"power of the {j.upper()} joint torque (tau_{j} * omega_{j})", display_unit="mW")


def build_dynamics(params=None, theta0=(0.0, 0.0, 0.0), omega0=(0.0, 0.0, 0.0)):
    """Build the FingerDynamics model (forward dynamics).

    Parameters
    ----------
    params : dict, optional
        Parameter defaults overriding Table 11 (SI; names as
        :data:`PARAMETER_NAMES`).
    theta0, omega0 : sequence of 3 floats
        Start of the joint angles (rad) and rates (rad/s), MCP, PIP, DIP;
        default the extended finger at rest.

    Returns
    -------
    Model
        Validated model named ``FingerDynamics``.
    """
    if len(theta0) != 3 or len(omega0) != 3:
        raise ValueError("theta0 and omega0 need three values (MCP, PIP, DIP)")
    m = Model("FingerDynamics",
              "Forward dynamics of the planar 3R index finger (Chen Chen et al. 2013, Section 5)",
              start_time=0.0, stop_time=1.0, step_size=1e-4, documentation=__doc__)
    p = _declare_parameters(m, params)
    tau = ca.vertcat(*[m.add_input("tau_" + j, 0.0, "N.m",
                                   f"muscle torque at the {_JOINT_LONG[j]} joint (C_m{i + 1})",
                                   display_unit="N.mm") for i, j in enumerate(JOINTS)])
    forces = []
    for n, name in zip("123", ("proximal", "middle", "distal")):
        fx = m.add_input(f"F{n}x", 0.0, "N", f"contact force on the {name} phalanx, x of its frame, at e{n}")
        fy = m.add_input(f"F{n}y", 0.0, "N", f"contact force on the {name} phalanx, y of its frame, at e{n}")
        forces.append(ca.vertcat(fx, fy))
    theta, omega = [], []
    for i, j in enumerate(JOINTS):
        lo, hi = _angle_bounds(j)
        theta.append(m.add_state("theta_" + j, float(theta0[i]), "rad",
                                 f"{_JOINT_LONG[j]} joint angle, relative (flexion negative)",
                                 display_unit="deg", min=lo, max=hi, output=True))
    for i, j in enumerate(JOINTS):
        omega.append(m.add_state("omega_" + j, float(omega0[i]), "rad/s",
                                 f"{_JOINT_LONG[j]} joint rate d(theta_{j})/dt", display_unit="deg/s",
                                 output=True, nominal=10.0))
    theta = ca.vertcat(*theta)
    omega = ca.vertcat(*omega)
    t = lagrange_terms(theta, omega, p, forces)
    rhs = tau + t["Qf"] - t["h"] - t["G"] - t["K"] - t["C"]
    acc = m.add_linear(["acc_" + j for j in JOINTS], t["M"], rhs,
                       "joint accelerations (M(theta) domega = tau + J_e^T R F - h - dU/dtheta - dF/domega)",
                       unit="rad/s2", display_unit="deg/s2")
    for i, j in enumerate(JOINTS):
        m.set_derivative("theta_" + j, omega[i])
        m.set_derivative("omega_" + j, acc[i])
    for i, j in enumerate(JOINTS):
        m.add_output("domega_" + j, acc[i], "rad/s2", f"{j.upper()} joint acceleration",
                     display_unit="deg/s2")
    kin = t["kin"]
    m.add_output("x_tip", kin["tip"][0], "m", "fingertip x in the base frame R2", display_unit="mm")
    m.add_output("y_tip", kin["tip"][1], "m", "fingertip y in the base frame R2 (up)", display_unit="mm")
    _power_outputs(m, omega, tau)
    m.add_importer_note(
        "FMPy 0.3.32, Model Exchange with time-varying torque inputs: simulate_fmu sets continuous "
        "inputs only at the output instants and does not reset CVode there, so this stiff model "
        "(damping over inertia about 2e5 1/s) sees a staircase of torques applied late; measured by "
        "the finger_dynamics study with the no-load torque signal: 2.0e-4 rad error at rtol 1e-6, and "
        "CVode fails (error test at hmin, t = 3.8e-4 s) at rtol 1e-10. Under constant inputs ME agrees "
        "with CS to 5e-10 rad. Use Co-Simulation (the FMU's own integrator), or an importer that "
        "restarts its integrator where the inputs change.")
    return m.validate()


def build_inverse_dynamics(params=None):
    """Build the FingerInverseDynamics model (no states, no contact forces).

    The muscle torques that produce a given motion without external load:
    ``tau = tau_d + tau_k + tau_c`` with the dynamic part
    ``tau_d = M domega + h + G`` (inertia, bias and gravity), the
    stiffness part ``tau_k = dU_spring/dtheta`` and the damping part
    ``tau_c = dF/domega``.

    Parameters
    ----------
    params : dict, optional
        Parameter defaults overriding Table 11 (SI).

    Returns
    -------
    Model
        Validated model named ``FingerInverseDynamics``.
    """
    m = Model("FingerInverseDynamics",
              "Inverse dynamics (no load) of the planar 3R index finger (Chen Chen et al. 2013, Section 5)",
              start_time=0.0, stop_time=1.0, step_size=1e-3, documentation=__doc__)
    p = _declare_parameters(m, params)
    theta, omega, domega = [], [], []
    for j in JOINTS:
        lo, hi = _angle_bounds(j)
        theta.append(m.add_input("theta_" + j, 0.0, "rad",
                                 f"{_JOINT_LONG[j]} joint angle, relative (flexion negative)",
                                 display_unit="deg", min=lo, max=hi))
    for j in JOINTS:
        omega.append(m.add_input("omega_" + j, 0.0, "rad/s", f"{j.upper()} joint rate", display_unit="deg/s"))
    for j in JOINTS:
        domega.append(m.add_input("domega_" + j, 0.0, "rad/s2", f"{j.upper()} joint acceleration",
                                  display_unit="deg/s2"))
    theta, omega, domega = (ca.vertcat(*v) for v in (theta, omega, domega))
    t = lagrange_terms(theta, omega, p)
    tau_d = ca.mtimes(t["M"], domega) + t["h"] + t["G"]
    tau = tau_d + t["K"] + t["C"]
    for i, j in enumerate(JOINTS):
        m.add_output("tau_" + j, tau[i], "N.m", f"muscle torque at the {j.upper()} joint (total)",
                     display_unit="N.mm")
    for part, vec, what in (("k", t["K"], "stiffness part"), ("c", t["C"], "damping part"),
                            ("d", tau_d, "dynamic part (inertia + bias + gravity)")):
        for i, j in enumerate(JOINTS):
            m.add_output(f"tau_{part}_{j}", vec[i], "N.m", f"{what} of the {j.upper()} muscle torque",
                         display_unit="N.mm")
    _power_outputs(m, omega, tau)
    return m.validate()
