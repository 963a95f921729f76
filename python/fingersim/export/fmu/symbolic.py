"""The symbolic system of a model as the FMU kernels see it (dense SX, forward seeds)."""

from __future__ import annotations

import casadi as ca

__all__ = ["symbolic_system"]


def symbolic_system(model):
    """Dense SX symbols and expressions of the model, with forward seeds.

    Returns a dict with the symbols ``t x u p z xd dx du dp`` and the
    expressions ``xdot y r a xdn dz dxdot dy`` (all column vectors; ``xdn``
    is the sample update of the discrete states ``xd``).
    """
    fun = model.functions(blocks=True)   # the linear systems solved block by block
    nx, nu, npar, nz, nd = (len(model.states), len(model.inputs), len(model.parameters),
                            len(model.implicits), len(model.discretes))
    t = ca.SX.sym("t")
    x, u, p, z, xd = (ca.SX.sym(n, k) for n, k in (("x", nx), ("u", nu), ("p", npar), ("z", nz),
                                                   ("xd", nd)))
    dx, du, dp = (ca.SX.sym(n, k) for n, k in (("dx", nx), ("du", nu), ("dp", npar)))
    args = [t, x, u, p, z, xd]
    xdot = fun["ode"](*args)
    y = fun["out"](*args)
    r = fun["resid"](*args)
    a = fun["asserts"](*args)
    xdn = fun["update"](*args)
    known = ca.vertcat(x, u, p)
    dknown = ca.vertcat(dx, du, dp)
    if nz:
        dr = ca.jtimes(r, known, dknown)
        dz = -ca.solve(ca.jacobian(r, z), dr)
    else:
        dz = ca.SX(0, 1)
    allv = ca.vertcat(known, z)
    seeds = ca.vertcat(dknown, dz)
    dxdot = ca.jtimes(xdot, allv, seeds) if nx else ca.SX(0, 1)
    dy = ca.jtimes(y, allv, seeds) if y.numel() else ca.SX(0, 1)
    return dict(t=t, x=x, u=u, p=p, z=z, xd=xd, dx=dx, du=du, dp=dp, xdot=xdot, y=y, r=r,
                a=a, xdn=xdn, dz=dz, dxdot=dxdot, dy=dy)
