"""The FMI variable table of a model: value references, causality, initial.

One table serves the FMI 2 and FMI 3 modelDescription.xml writers and the
generated C table of the runtime, so the three cannot disagree.

Value references: 0 is time; then the states, their derivatives, the
inputs, the parameters, the discrete-time states, the outputs and the
runtime's solver settings, each group in the order of the model definition.
(Models without discrete states are numbered exactly as before they existed.)
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .symbolic import symbolic_system

__all__ = ["FmiVariable", "fmi_variables", "SOLVER_SETTINGS", "dependencies", "model_token",
           "linearisation", "stiffness_ratio", "constant_jacobian", "solver_starts", "STIFF_RATIO"]

#: runtime-owned parameters appended to every model with states:
#: (name, index in the runtime's solver array, start, description)
SOLVER_SETTINGS = (
    ("cs_rtol", 0, 1e-10,
     "relative tolerance of the co-simulation integrator (error control of the embedded "
     "method selected by cs_method); absolute tolerance is cs_rtol times each state's nominal"),
    ("cs_method", 1, 0.0,
     "co-simulation integrator: 0 = Dormand-Prince 5(4), explicit; 1 = RODAS3, an L-stable "
     "Rosenbrock method of order 3(2) with the exact Jacobian; 2 = the linearly implicit Euler "
     "method with extrapolation (order adaptive, the exact Jacobian once per step); 3 = the "
     "exponential Rosenbrock method exprb43 of order 4(3) (the linearisation integrated exactly, "
     "the exact Jacobian once per step; exact in one step where der(x) is affine in x with a "
     "constant Jacobian), for stiff models. The start value is chosen per model: 3 where the "
     "linearisation at the documented start is stiff (stiffness ratio above 1e4) or der(x) is "
     "affine in x (constant Jacobian, independent of t), else 0"),
)

#: stiffness ratio (largest over smallest nonzero decay rate of the linearisation at the
#: documented start) above which a model's default co-simulation method is the stiff one
STIFF_RATIO = 1e4
#: cs_method of the explicit and of the stiff default
METHOD_EXPLICIT, METHOD_STIFF = 0.0, 3.0


def linearisation(model):
    """d der(x) / d x at the documented start (z, if any, eliminated at its guess), as an array.

    The documented start: start time, state and input start values, default
    parameters, the implicit unknowns' guess and the discrete states' starts.
    """
    fun = model.functions()
    d = model.defaults()
    x0 = [v.start for v in model.states]
    xs, zs = ca.SX.sym("x", len(x0)), ca.SX.sym("z", len(d["z"]))
    xdot = fun["ode"](model.start_time, xs, d["u"], d["p"], zs, d["xd"])
    parts = [ca.jacobian(xdot, xs)]
    if zs.numel():
        r = fun["resid"](model.start_time, xs, d["u"], d["p"], zs, d["xd"])
        parts += [ca.jacobian(xdot, zs), ca.jacobian(r, xs), ca.jacobian(r, zs)]
    vals = [np.array(v, dtype=float) for v in ca.Function("lin", [xs, zs], parts).call([x0, d["z"]])]
    J = vals[0]
    if zs.numel() and vals[1].any():
        J = J - vals[1] @ np.linalg.solve(vals[3], vals[2])
    return J


def stiffness_ratio(model):
    """Largest over smallest nonzero |Re lambda| of :func:`linearisation` (1 if none decays)."""
    if not model.states:
        return 1.0
    rates = np.abs(np.linalg.eigvals(linearisation(model)).real)
    rates = rates[rates > 1e-12 * max(1.0, rates.max())]
    return float(rates.max() / rates.min()) if rates.size else 1.0


def constant_jacobian(model, system=None):
    """True if d der(x) / d x (z eliminated) depends on the parameters only: der(x) is affine in x.

    With inputs held over a step and der(x) independent of t, the exponential method
    (cs_method 3) is then exact in one step, x + h phi_1(h J) der(x), and the runtime keeps
    phi_1(h J) while the step and the parameters stay the same.
    """
    s = system or symbolic_system(model)
    if not s["x"].numel() or not s["xdot"].numel():
        return False
    seeds = ca.vertcat(s["du"], s["dp"])
    dxdot = ca.substitute(s["dxdot"], seeds, ca.DM.zeros(seeds.numel(), 1))
    jac = ca.jacobian(dxdot, s["dx"])
    return not ca.depends_on(jac, ca.vertcat(s["t"], s["x"], s["u"], s["z"], s["xd"]))


def solver_starts(model):
    """Start values of the solver settings of ``model`` (name -> value).

    ``cs_method`` is the exponential method (3) where :func:`stiffness_ratio`
    exceeds :data:`STIFF_RATIO` or where der(x) is affine in x with a constant
    Jacobian (:func:`constant_jacobian`) and independent of t, so that method is
    exact in one step (not where der(x) depends on no state at all: that is
    integrated exactly by any method); else Dormand-Prince (0); ``cs_rtol`` is 1e-10.
    """
    out = {name: start for name, _, start, _ in SOLVER_SETTINGS}
    if not model.states:
        return out
    s = symbolic_system(model)
    depends_on_x = ca.depends_on(s["xdot"], ca.vertcat(s["x"], s["z"]))
    linear = depends_on_x and not ca.depends_on(s["xdot"], s["t"]) and constant_jacobian(model, s)
    if linear or stiffness_ratio(model) > STIFF_RATIO:
        out["cs_method"] = METHOD_STIFF
    return out


#: bounds of the solver settings (the runtime's FM_RTOL_MIN / FM_RTOL_MAX for cs_rtol)
SOLVER_BOUNDS = {"cs_rtol": (1e-14, 1e-2), "cs_method": (0.0, 3.0)}


@dataclass
class FmiVariable:
    name: str
    vr: int
    kind: str            # time, state, derivative, input, parameter, discrete, output, solver
    index: int           # index into the runtime vector of that kind
    causality: str
    variability: str
    initial: str | None
    start: float | None
    unit: str | None
    display_unit: str | None
    min: float | None
    max: float | None
    nominal: float | None
    description: str
    derivative_of: int | None = None   # vr of the state (derivatives only)
    tunable: bool = False


def fmi_variables(model):
    """Build the list of :class:`FmiVariable` of ``model`` (sorted by value reference)."""
    out = [FmiVariable("time", 0, "time", 0, "independent", "continuous", None, None, "s",
                       None, None, None, None, "simulation time")]
    vr = 1

    def add(**kw):
        nonlocal vr
        out.append(FmiVariable(vr=vr, **kw))
        vr += 1
        return vr - 1

    state_vr = []
    for i, v in enumerate(model.states):
        state_vr.append(add(name=v.name, kind="state", index=i,
                            causality="output" if v.output else "local", variability="continuous",
                            initial="exact", start=v.start, unit=v.unit, display_unit=v.display_unit,
                            min=v.min, max=v.max, nominal=v.nominal, description=v.description))
    for i, v in enumerate(model.states):
        dunit = _der_unit(v.unit)
        add(name=f"der({v.name})", kind="derivative", index=i, causality="local",
            variability="continuous", initial="calculated", start=None, unit=dunit,
            display_unit=None, min=None, max=None, nominal=None,
            description=f"time derivative of {v.name}", derivative_of=state_vr[i])
    for i, v in enumerate(model.inputs):
        add(name=v.name, kind="input", index=i, causality="input", variability="continuous",
            initial=None, start=v.start, unit=v.unit, display_unit=v.display_unit, min=v.min,
            max=v.max, nominal=None, description=v.description)
    for i, v in enumerate(model.parameters):
        add(name=v.name, kind="parameter", index=i, causality="parameter",
            variability="tunable" if v.tunable else "fixed", initial="exact", start=v.start,
            unit=v.unit, display_unit=v.display_unit, min=v.min, max=v.max, nominal=None,
            description=v.description, tunable=v.tunable)
    for i, v in enumerate(model.discretes):
        # held between sample instants; the start value is the value before the first sample
        add(name=v.name, kind="discrete", index=i, causality="output" if v.output else "local",
            variability="discrete", initial="exact", start=v.start, unit=v.unit,
            display_unit=v.display_unit, min=v.min, max=v.max, nominal=None,
            description=v.description)
    for i, v in enumerate(model.outputs):
        add(name=v.name, kind="output", index=i, causality="output", variability="continuous",
            initial="calculated", start=None, unit=v.unit, display_unit=v.display_unit,
            min=v.min, max=v.max, nominal=None, description=v.description)
    if model.states:
        starts = solver_starts(model)
        for name, idx, _, desc in SOLVER_SETTINGS:
            lo, hi = SOLVER_BOUNDS[name]
            add(name=name, kind="solver", index=idx, causality="parameter", variability="tunable",
                initial="exact", start=starts[name], unit="1", display_unit=None, min=lo, max=hi,
                nominal=None, description=desc, tunable=True)
    return out


def model_token(model, fvars=None):
    """A deterministic FMI 2 guid / FMI 3 instantiation token of the model's interface.

    ``fvars`` is the model's :func:`fmi_variables` table (built here if not given).
    """
    h = hashlib.sha256()
    h.update(model.name.encode())
    for v in fvars or fmi_variables(model):
        h.update(f"{v.vr}:{v.name}:{v.kind}:{v.causality}:{v.variability}:{v.start}:{v.unit}".encode())
    h.update(str([str(e) for e, _ in model.residuals]).encode())
    digest = h.hexdigest()
    return "{%s-%s-%s-%s-%s}" % (digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])


_DER_UNITS = {"rad": "rad/s", "rad/s": "rad/s2", "m": "m/s", "m/s": "m/s2", "A": None, "1": "1/s"}


def _der_unit(unit):
    return _DER_UNITS.get(unit)


def dependencies(model, system=None):
    """Structural dependencies of the unknowns, from CasADi sparsity.

    The forward directional derivative of ``(xdot, y)`` (z eliminated by the
    implicit function theorem) is linear in the seeds; the sparsity of its
    Jacobian with respect to the seeds is the structural dependency.

    Returns
    -------
    dict of lists (one entry per unknown, each a list of known names):
      ``'xdot'``, ``'y'``: knowns are the states and inputs (continuous time);
      ``'init_xdot'``, ``'init_y'``: knowns are the states, inputs, parameters
      and discrete states (initialization: all of them are ``initial="exact"``
      start values or inputs).

    Discrete states are held between samples, so in continuous time nothing
    depends on them as a known (and they depend on no known). ``system`` is
    :func:`~fingersim.export.fmu.symbolic.symbolic_system` of the model (built
    here if not given).
    """
    s = system or symbolic_system(model)
    unknowns = ca.vertcat(s["dxdot"], s["dy"])
    nxd, ny = s["dxdot"].numel(), s["dy"].numel()
    names_xu = [v.name for v in model.states] + [v.name for v in model.inputs]
    names_xup = names_xu + [v.name for v in model.parameters]

    def rows(expr, seeds, names):
        if expr.numel() == 0:
            return []
        if seeds.numel() == 0:
            return [[] for _ in range(expr.numel())]
        dense = np.array(ca.DM(ca.jacobian(expr, seeds).sparsity(), 1)).astype(bool)
        return [[names[j] for j in np.nonzero(dense[i])[0]] for i in range(expr.numel())]

    cont = ca.substitute(unknowns, s["dp"], ca.DM.zeros(s["dp"].shape))
    dep = rows(cont, ca.vertcat(s["dx"], s["du"]), names_xu)
    init_dep = rows(unknowns, ca.vertcat(s["dx"], s["du"], s["dp"]), names_xup)
    if s["xd"].numel():
        # (xdot, y) along a seed dxd of the discrete states, z eliminated
        dxd = ca.SX.sym("dxd", s["xd"].numel())
        if s["z"].numel():
            dz = -ca.solve(ca.jacobian(s["r"], s["z"]), ca.jtimes(s["r"], s["xd"], dxd))
        else:
            dz = ca.SX(0, 1)
        along = ca.vertcat(s["xdot"], s["y"])
        dxd_unknowns = ca.jtimes(along, ca.vertcat(s["xd"], s["z"]), ca.vertcat(dxd, dz)) \
            if along.numel() else ca.SX(0, 1)
        by_xd = rows(dxd_unknowns, dxd, [v.name for v in model.discretes])
        init_dep = [a + b for a, b in zip(init_dep, by_xd)]
    return {"xdot": dep[:nxd], "y": dep[nxd:],
            "init_xdot": init_dep[:nxd], "init_y": init_dep[nxd:nxd + ny]}
