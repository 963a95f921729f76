"""A closed-form solve of the implicit equations, derived from their structure.

Many implicit systems of mechanisms are *triangular*: ordered by the
block-triangular form of the residuals' Jacobian pattern (Dulmage-Mendelsohn,
CasADi ``Sparsity.btf``), each block fixes one or two unknowns from unknowns
fixed before. A planar linkage in natural coordinates is the typical case:
every point is the intersection of two circles (distance constraints to two
known points) or of a circle and a line (a driving constraint). This module
recognises blocks that have a closed-form solution, from the residual
expressions alone (nothing is known of the model):

========================  =====================================================
block                     solution
========================  =====================================================
1 unknown, linear         ``w = -r(0) / r'``
1 unknown, quadratic      the two roots of ``a w^2 + b w + c``
2 unknowns, two lines     2 x 2 linear solve (Cramer)
2 unknowns, line+circle   the intersections of the line and the circle
2 unknowns, two circles   the difference of the two is a line: as above
========================  =====================================================

A residual is *linear* in the block's unknowns ``w`` when its Hessian in w
is zero, a *circle* when its Hessian is ``2 k I`` (independent of w, no
mixed term, equal diagonal; checked symbolically for the independence and
at sample points for the rest): then ``r / k = |w|^2 + g.w + e`` with centre
``-grad r(0) / (2 k)`` and squared radius ``|centre|^2 - r(0) / k``.

Where a block has two solutions, the one kept is chosen by a branch
indicator of the model (:meth:`fingersim.model.Model.add_branch`) that
depends on nothing not yet solved: the candidate on which the indicator has
its documented sign. Without such an indicator, the candidate nearer to the
guess (the previous solution, which the FMU passes) is kept.

The result is one CasADi expression of ``z`` in terms of
``(t, x, u, p, zguess, xd)``; the FMU evaluates it first and checks it like
a Newton result (residuals within tolerance, on the branch); Newton remains
the fallback (for instance where a square root has a negative argument and
the closed form is NaN). Models whose implicit equations have another
structure have no closed form (:func:`closed_form_solution` returns None).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["closed_form_solution"]

#: number of random sample points of the numeric structure checks
_SAMPLES = 4


def _samples(model, system, rng):
    """Points (t, x, u, p, z, xd) near the documented start, for the numeric checks."""
    d = model.defaults()
    base = [np.array([model.start_time]), np.array([v.start for v in model.states], dtype=float),
            np.array(d["u"], dtype=float), np.array(d["p"], dtype=float), np.array(d["z"], dtype=float),
            np.array(d["xd"], dtype=float)]
    out = []
    for _ in range(_SAMPLES):
        out.append([b * (1 + 0.1 * rng.standard_normal(b.shape)) + 0.01 * rng.standard_normal(b.shape)
                    for b in base])
    return out


def _always_zero(expr, args, points):
    """True if ``expr`` (of args) is structurally zero or numerically zero at every point."""
    if expr.is_zero():
        return True
    f = ca.Function("probe", args, [expr])
    for pt in points:
        v = np.array(f(*pt)).ravel()
        scale = 1.0
        if not np.all(np.isfinite(v)) or np.max(np.abs(v)) > 1e-12 * scale:
            return False
    return True


def _classify(r, w, args, points):
    """('line', a, c) with r = a.w + c, ('circle', k, centre, radius2), or None."""
    H = ca.hessian(r, w)[0]
    if ca.depends_on(H, w):
        return None
    grad0 = ca.substitute(ca.gradient(r, w), w, ca.DM.zeros(w.numel()))
    r0 = ca.substitute(r, w, ca.DM.zeros(w.numel()))
    if _always_zero(ca.vec(H), args, points):
        return ("line", grad0, r0)
    if w.numel() == 1:
        return ("quadratic", H[0, 0] / 2, grad0[0], r0)
    if not (_always_zero(H[0, 1], args, points) and _always_zero(H[0, 0] - H[1, 1], args, points)):
        return None
    k = H[0, 0] / 2
    centre = -grad0 / (2 * k)
    return ("circle", k, centre, ca.dot(centre, centre) - r0 / k)


def _pick(cands, w, guess_w, indicators):
    """One of the candidate solutions of w: by a branch indicator, else the nearest to the guess."""
    a, b = cands
    for expr, sign in indicators:
        ia = ca.substitute(expr, w, a)
        return ca.if_else(ia * sign > 0, a, b)
    da = ca.sumsqr(a - guess_w)
    db = ca.sumsqr(b - guess_w)
    return ca.if_else(da <= db, a, b)


def _line_circle(a, c, centre, radius2):
    """The two intersections of the line a.w + c = 0 and a circle."""
    na = ca.norm_2(a)
    n = a / na
    dist = (ca.dot(a, centre) + c) / na
    foot = centre - dist * n
    half = ca.sqrt(radius2 - dist ** 2)
    perp = ca.vertcat(-n[1], n[0])
    return foot + half * perp, foot - half * perp


def _solve_block(kinds, w, guess_w, indicators):
    """Closed-form w of one block from the classified residuals, or None."""
    if w.numel() == 1:
        kind = kinds[0]
        if kind[0] == "line":
            return -kind[2] / kind[1][0]
        _, qa, qb, qc = kind
        disc = ca.sqrt(qb ** 2 - 4 * qa * qc)
        # the cancellation-free pair of roots
        q = -0.5 * (qb + ca.sign(qb) * disc + (qb == 0) * disc)
        return _pick((q / qa, qc / q), w, guess_w, indicators)
    lines = [k for k in kinds if k[0] == "line"]
    circles = [k for k in kinds if k[0] == "circle"]
    if len(lines) == 2:
        (_, a1, c1), (_, a2, c2) = lines
        det = a1[0] * a2[1] - a1[1] * a2[0]
        return ca.vertcat((-c1 * a2[1] + c2 * a1[1]) / det, (-a1[0] * c2 + a2[0] * c1) / det)
    if len(circles) == 2:
        # the difference of |w|^2 + g.w + e for both circles is the radical line
        (_, _, m1, q1), (_, _, m2, q2) = circles
        a = 2 * (m2 - m1)
        c = ca.dot(m1, m1) - q1 - ca.dot(m2, m2) + q2
        lines = [("line", a, c)]
    if len(lines) == 1 and circles:
        _, a, c = lines[0]
        _, _, centre, radius2 = circles[0]
        return _pick(_line_circle(a, c, centre, radius2), w, guess_w, indicators)
    return None


def closed_form_solution(model, system, signs=()):
    """Closed-form ``z(t, x, u, p, zguess, xd)`` of the model's implicit equations, or None.

    Parameters
    ----------
    model : Model
        The model definition (its branch indicators choose between roots).
    system : dict
        :func:`~fingersim.export.fmu.symbolic.symbolic_system` of the model.
    signs : sequence of float
        The documented sign (+1/-1) of each branch indicator of the model.

    Returns
    -------
    casadi.SX or None
        The solution as an expression of the symbols ``t x u p xd`` of
        ``system`` and of ``zguess`` (returned as the second item), or None
        when a block of the implicit equations has no closed form here.
    """
    s = system
    z, r = s["z"], s["r"]
    nz = z.numel()
    if nz == 0:
        return None
    args = [s[k] for k in ("t", "x", "u", "p", "z", "xd")]
    points = _samples(model, s, np.random.default_rng(20261215))
    zguess = ca.SX.sym("zguess", nz)
    fun = model.functions()
    branches = fun["branch"](*args) if model.branches else ca.SX(0, 1)

    sp = ca.jacobian(r, z).sparsity()
    nb, rowperm, colperm, rowblock, colblock, _, _ = sp.btf()
    blocks = [([rowperm[i] for i in range(rowblock[k], rowblock[k + 1])],
               [colperm[j] for j in range(colblock[k], colblock[k + 1])]) for k in range(nb)]
    if any(len(rows) != len(cols) or len(cols) > 2 for rows, cols in blocks):
        return None
    solved = {}                      # unknown index -> its closed-form expression
    pending = list(blocks)
    while pending:
        for bi, (rows, cols) in enumerate(pending):
            needs = {j for i in rows for j in range(nz) if ca.depends_on(r[i], z[j])} - set(cols)
            if needs <= set(solved):
                break
        else:
            return None
        pending.pop(bi)
        w = ca.vertcat(*[z[j] for j in cols])
        known_idx = sorted(solved)
        known = ca.vertcat(*[z[j] for j in known_idx]) if known_idx else ca.SX(0, 1)
        known_val = ca.vertcat(*[solved[j] for j in known_idx]) if known_idx else ca.SX(0, 1)
        rb = ca.vertcat(*[r[i] for i in rows])
        kinds = [_classify(rb[i], w, args, points) for i in range(len(rows))]
        if any(k is None for k in kinds):
            return None
        free = set(range(nz)) - set(solved) - set(cols)
        indicators = []
        for bk in range(branches.numel()):
            e = branches[bk]
            if ca.depends_on(e, w) and not any(ca.depends_on(e, z[j]) for j in free):
                indicators.append((e, signs[bk]))
        wsol = _solve_block(kinds, w, ca.vertcat(*[zguess[j] for j in cols]), indicators)
        if wsol is None:
            return None
        if known_idx:
            wsol = ca.substitute(wsol, known, known_val)
        for n, j in enumerate(cols):
            solved[j] = wsol[n]
    return ca.vertcat(*[solved[j] for j in range(nz)]), zguess
