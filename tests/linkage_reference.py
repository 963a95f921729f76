"""An implementation of the linkage kinematics independent of the generated code.

Positions in closed form (intersections of circles), velocities and
accelerations by complex-step differentiation of the closed form along
alpha: nothing here shares code with fingersim's CasADi model.
"""

import numpy as np


def _intersect(c1, r1, c2, r2, branch):
    """Intersection of circle (c1, r1) and circle (c2, r2); branch = +1 or -1
    selects the point on the left (+1) or right (-1) of the line c1 -> c2."""
    d = c2 - c1
    dist = np.sqrt(d[0] ** 2 + d[1] ** 2)
    a = (r1 ** 2 - r2 ** 2 + dist ** 2) / (2 * dist)
    h = np.sqrt(r1 ** 2 - a ** 2)
    base = c1 + a * d / dist
    perp = np.array([-d[1], d[0]]) / dist
    return base + branch * h * perp


def positions(alpha, g, branches=(-1, 1)):
    """(X1, Y1, X2, Y2, X3, Y3) in the units of ``g`` (works for complex alpha)."""
    A = np.array([g["XA"], g["YA"]], dtype=complex)
    D = np.array([g["XD"], g["YD"]], dtype=complex)
    P1 = A + g["L1"] * np.array([np.cos(alpha), np.sin(alpha)])
    P2 = _intersect(D, g["L2"], P1, g["L12"], branches[0])
    P3 = _intersect(P1, g["L13"], P2, g["L23"], branches[1])
    return np.concatenate([P1, P2, P3])


def branches_for(alpha, g, q_guess):
    """The circle-intersection branches that match a guessed configuration."""
    best = None
    for b1 in (-1, 1):
        for b2 in (-1, 1):
            q = positions(alpha, g, (b1, b2)).real
            e = np.max(np.abs(q - q_guess))
            if best is None or e < best[0]:
                best = (e, (b1, b2))
    return best[1]


def kinematics(alpha, omega, omega_dot, g, branches, h=1e-20, h2=1e-4):
    """Positions, velocities, accelerations (6 each) at one instant."""
    q = positions(alpha, g, branches).real
    dq = positions(alpha + 1j * h, g, branches).imag / h
    dqp = positions(alpha + h2 + 1j * h, g, branches).imag / h
    dqm = positions(alpha - h2 + 1j * h, g, branches).imag / h
    ddq = (dqp - dqm) / (2 * h2)
    return q, dq * omega, ddq * omega ** 2 + dq * omega_dot, dq
