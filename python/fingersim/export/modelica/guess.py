"""Initial positions of the implicit unknowns that follow the parameters.

A block in manifold form (see :mod:`.blocks`) starts its implicit unknowns
``z`` at a solution of ``0 = r(t0, x0, p, z)``. The residuals have several
solutions (assembly branches), and a tool's initialization solver started
from fixed numbers (the guesses of the documented start) finds another
branch, or none, once ``p`` or the initial states ``x0`` move away from the
documented start. The block therefore continues the solution instead: from
the documented start (default parameters, the states' start values, the
guesses polished by Newton's method) along the straight path to the actual
``(x0, p)`` in :data:`STEPS` Euler-predictor steps (tangent from the implicit
function theorem, ``r_z dz = -(r_x dx + r_p dp)``), each followed by
:data:`CORRECTIONS` Newton corrections, :data:`FINAL_CORRECTIONS` at the end.
This is a generated Modelica function of the block (the residuals and their
Jacobians printed from the CasADi definition, derivatives by automatic
differentiation; the linear solves by Gaussian elimination with partial
pivoting); its result sets ``z`` in the initial equations, and assertions
check that the residuals vanish and that the model's branch indicators keep
their documented signs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .expressions import ExpressionPrinter, ModelicaExportError, _num, _string

__all__ = ["StartFunction", "start_function", "INITIAL_RESIDUAL_TOL", "STEPS", "CORRECTIONS",
           "FINAL_CORRECTIONS"]

#: predictor steps, Newton corrections per step and at the end of the path
STEPS, CORRECTIONS, FINAL_CORRECTIONS = 8, 1, 3
#: largest residual (in the residuals' unit) accepted after initialization
INITIAL_RESIDUAL_TOL = 1e-9


def _reference(model):
    """(t0, x_ref, u_ref, p_ref, z_ref): the documented start, z polished by Newton."""
    d = model.defaults()
    t, x, u, p, z = (model.t, model.vec("state"), model.vec("input"), model.vec("parameter"),
                     model.vec("implicit"))
    _, _, r = model.explicit()
    p_ref = np.array(d["p"], dtype=float)
    x_ref = np.array(ca.Function("x0", [p], [model.start_expr()])(p_ref), dtype=float).ravel()
    u_ref = np.array(d["u"], dtype=float)
    f = ca.Function("rj", [t, x, u, p, z], [r, ca.jacobian(r, z)])
    zk = np.array(d["z"], dtype=float)
    for _ in range(20):
        rv, J = (np.array(a, dtype=float) for a in f(model.start_time, x_ref, u_ref, p_ref, zk))
        if not np.all(np.isfinite(rv)) or np.max(np.abs(rv)) == 0:
            break
        zk = zk - np.linalg.solve(J, rv.ravel())
    rv = np.array(f(model.start_time, x_ref, u_ref, p_ref, zk)[0], dtype=float).ravel()
    if not np.all(np.isfinite(rv)) or np.max(np.abs(rv)) > INITIAL_RESIDUAL_TOL:
        raise ModelicaExportError(f"{model.name}: the guesses of the implicit unknowns do not solve the "
                                  f"residuals at the documented start (largest residual {np.max(np.abs(rv)):g})")
    return model.start_time, x_ref, u_ref, p_ref, zk


class StartFunction:
    """The generated start function of one block.

    Attributes
    ----------
    lines : list of str
        Modelica text of the two local functions (the linear solver and the start function).
    arguments : list of str
        For each input of the start function: the parameter or state of the block it takes
        (a state stands for its initial value).
    branch_signs : list of float
        Sign of each branch indicator of the model at the documented start.
    """

    def __init__(self, lines, arguments, branch_signs):
        self.lines, self.arguments, self.branch_signs = lines, arguments, branch_signs


def _solver_lines(name, n):
    """A local function ``name(A, b)``: the solution of A x = b (n x n, Gaussian elimination
    with partial pivoting; loops with literal bounds only)."""
    return [
        f"  function {name} \"solution x of A x = b (Gaussian elimination with partial pivoting)\"",
        f"    input Real A[{n}, {n}];",
        f"    input Real b[{n}];",
        f"    output Real x[{n}];",
        "  protected",
        f"    Real M[{n}, {n}];",
        f"    Real v[{n}];",
        "    Integer piv;",
        "    Integer i;",
        "    Real t;",
        "  algorithm",
        "    M := A;",
        "    v := b;",
        f"    x := zeros({n});",
        f"    for k in 1:{n} loop",
        "      piv := k;",
        f"      for ii in 1:{n} loop",
        "        if ii > k and abs(M[ii, k]) > abs(M[piv, k]) then",
        "          piv := ii;",
        "        end if;",
        "      end for;",
        f"      for j in 1:{n} loop",
        "        t := M[k, j];",
        "        M[k, j] := M[piv, j];",
        "        M[piv, j] := t;",
        "      end for;",
        "      t := v[k];",
        "      v[k] := v[piv];",
        "      v[piv] := t;",
        f"      for ii in 1:{n} loop",
        "        if ii > k then",
        "          t := M[ii, k] / M[k, k];",
        f"          for j in 1:{n} loop",
        "            M[ii, j] := M[ii, j] - t * M[k, j];",
        "          end for;",
        "          v[ii] := v[ii] - t * v[k];",
        "        end if;",
        "      end for;",
        "    end for;",
        f"    for ii in 1:{n} loop",
        f"      i := {n + 1} - ii;",
        "      t := v[i];",
        f"      for j in 1:{n} loop",
        "        if j > i then",
        "          t := t - M[i, j] * x[j];",
        "        end if;",
        "      end for;",
        "      x[i] := t / M[i, i];",
        "    end for;",
        f"  end {name};",
    ]


def start_function(model, fname, solver_name):
    """The start function of a manifold-form block (see the module documentation).

    Parameters
    ----------
    model : fingersim.model.Model
        A validated model with implicit unknowns whose residuals depend on no input.
    fname, solver_name : str
        Names of the two local functions (free in the block).

    Returns
    -------
    StartFunction
    """
    t, x, u, p, z = (model.t, model.vec("state"), model.vec("input"), model.vec("parameter"),
                     model.vec("implicit"))
    _, _, r = model.explicit()
    used = {e.name() for e in ca.symvar(r)}
    if used & {v.sym.name() for v in model.inputs}:
        raise ModelicaExportError(f"{model.name}: residuals that depend on inputs have no continued start")
    t0, x_ref, u_ref, p_ref, z_ref = _reference(model)
    r = ca.substitute(r, t, ca.DM(t0))
    # the knowns the residuals depend on: (variable, its value at the documented start)
    knowns = [(v, x_ref[k]) for k, v in enumerate(model.states) if v.sym.name() in used]
    knowns += [(v, p_ref[k]) for k, v in enumerate(model.parameters) if v.sym.name() in used]
    nz, nq = z.shape[0], len(knowns)
    taken = {v.name for v in model.variables}
    local = {}
    for base in ("J", "rhs", "dz", "s", "k", "it"):
        n = base
        while n in taken:
            n = n + "_"
        taken.add(n)
        local[base] = n
    path = {}
    for v, _ in knowns:
        n = "path_" + v.name
        while n in taken:
            n = n + "_"
        taken.add(n)
        path[v.name] = n
    target = ca.vertcat(*[ca.SX.sym("target_" + v.name) for v, _ in knowns])
    ref = ca.DM([val for _, val in knowns])
    q = ca.vertcat(*[v.sym for v, _ in knowns])
    symbols = {v.sym.name(): path[v.name] for v, _ in knowns}
    symbols.update({v.sym.name(): v.name for v in model.implicits})
    symbols.update({f"target_{v.name}": v.name for v, _ in knowns})
    Jz = ca.jacobian(r, z)
    rhs = ca.mtimes(ca.jacobian(r, q), target - ref) / STEPS
    J, L = local["J"], []

    def block(exprs, prefix, indent):
        """Assignments of a set of (target text, expression) with shared intermediates."""
        pr = ExpressionPrinter(symbols, temp_prefix=prefix, reserved=taken)
        hs = [(lhs, pr.add(e)) for lhs, e in exprs]
        pr.finish()
        out = [f"{indent}{n} := {text};" for n, text in pr.temporaries]
        out += [f"{indent}{lhs} := {pr.text(h)};" for lhs, h in hs]
        return pr.temporaries, out

    def path_at(s_text, indent):
        def num(val):
            text = _num(val)
            return f"({text})" if text.startswith("-") else text
        return [f"{indent}{path[v.name]} := {num(val)} + {s_text}*({v.name} - {num(val)});"
                for v, val in knowns]

    jac = [(f"{J}[{i + 1}, {j + 1}]", Jz[i, j]) for i in range(nz) for j in range(nz)]
    t_pred, pred = block(jac + [(f"{local['rhs']}[{i + 1}]", rhs[i]) for i in range(nz)], "wp", "      ")
    t_corr, corr = block(jac + [(f"{local['rhs']}[{i + 1}]", r[i]) for i in range(nz)], "wc", "          ")
    s_, k_, it_ = local["s"], local["k"], local["it"]
    desc = (f"initial values of the implicit unknowns, continued from the documented start to the "
            f"actual parameters and initial states ({STEPS} predictor steps, Newton corrections)")
    L += _solver_lines(solver_name, nz)
    L.append(f"  function {fname} {_string(desc)}")
    for v, _ in knowns:
        what = "initial value" if v.kind == "state" else "value"
        L.append(f"    input Real {v.name} {_string(f'{what} of {v.name}')};")
    L.append(f"    output Real z[{nz}] \"initial values of {', '.join(v.name for v in model.implicits)}\";")
    L.append("  protected")
    for v in model.implicits:
        L.append(f"    Real {v.name};")
    for v, _ in knowns:
        L.append(f"    Real {path[v.name]};")
    L.append(f"    Real {J}[{nz}, {nz}];")
    L.append(f"    Real {local['rhs']}[{nz}];")
    L.append(f"    Real {local['dz']}[{nz}];")
    L.append(f"    Real {s_};")
    for n, _ in t_pred + t_corr:
        L.append(f"    Real {n};")
    L.append("  algorithm")
    for v, val in zip(model.implicits, z_ref):
        L.append(f"    {v.name} := {_num(val)};")
    L.append(f"    for {k_} in 1:{STEPS} loop")
    L.append(f"      {s_} := ({k_} - 1) / {STEPS};")
    L += path_at(s_, "      ")
    L += pred
    L.append(f"      {local['dz']} := {solver_name}({J}, {local['rhs']});")
    for i, v in enumerate(model.implicits):
        L.append(f"      {v.name} := {v.name} - {local['dz']}[{i + 1}];")
    L.append(f"      {s_} := {k_} / {STEPS};")
    L += path_at(s_, "      ")
    L.append(f"      for {it_} in 1:{FINAL_CORRECTIONS} loop")
    L.append(f"        if {it_} <= {CORRECTIONS} or {k_} == {STEPS} then")
    L += corr
    L.append(f"          {local['dz']} := {solver_name}({J}, {local['rhs']});")
    for i, v in enumerate(model.implicits):
        L.append(f"          {v.name} := {v.name} - {local['dz']}[{i + 1}];")
    L.append("        end if;")
    L.append("      end for;")
    L.append("    end for;")
    L.append(f"    z := {{{', '.join(v.name for v in model.implicits)}}};")
    L.append(f"  end {fname};")
    signs = []
    if model.branches:
        b = ca.Function("b", [t, x, u, p, z, model.vec("discrete")], [model.branch_expr()])
        xd = np.array(model.defaults()["xd"], dtype=float)
        bv = np.array(b(t0, x_ref, u_ref, p_ref, z_ref, xd), dtype=float).ravel()
        if np.any(bv == 0) or not np.all(np.isfinite(bv)):
            raise ModelicaExportError(f"{model.name}: a branch indicator is zero at the documented start")
        signs = [float(np.sign(v)) for v in bv]
    return StartFunction(L, [v.name for v, _ in knowns], signs)
