"""The C-side rows of the benchmark study, measured side by side in one run.

Each function times its paths in interleaved rounds (every path once per round,
thread CPU time, medians over the rounds) and puts the accuracy of each
integrator beside its cost, against a tight reference:

* :func:`linkage`: the UnderactuatedFinger CS step from C (input ``omega`` set
  every step, every output read) against its floor, the generated kernels
  alone (closed-form position solve and outputs, no runtime);
* :func:`stiff` (FingerDynamics, DCMotor): 1 ms CS steps with new inputs every
  step, every integrator of the FMU, RK4 with 100 substeps on the generated
  ODE in C, scipy's ``solve_ivp`` (Radau with the CasADi Jacobian) and, for the
  finger, Pinocchio's ABA with RK4 (Python); errors are the largest deviation
  of the rate states from SUNDIALS CVODES (BDF, rtol 1e-13) over the run.
"""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np
from fmpy import read_model_description
from scipy.integrate import solve_ivp

from .. import catalog
from ..cosim.bench import master_overhead
from . import Harness, rigid_body

__all__ = ["linkage", "stiff", "cvodes_reference", "report_lines", "run_all", "LINKAGE_INPUT", "STIFF_CASES"]

#: the linkage's input, set every step: omega = A cos(W t)
LINKAGE_INPUT = [("omega", -0.4, 1.0)]

#: per stiff model: inputs (name, A, W: A cos(W t) held over each step), the rate states
#: whose error is reported, and per stiff method the loosest cs_rtol (of 1e-8, 5e-10, 1e-10)
#: at which it meets 1e-8 (the goal's bound; measured, see the study's report)
STIFF_CASES = {
    "FingerDynamics": {"inputs": [("tau_mcp", 0.02, 5.0), ("tau_pip", 0.01, 7.0), ("tau_dip", 0.005, 3.0)],
                       "rates": ["omega_mcp", "omega_pip", "omega_dip"], "rtol_1e-8": {3: 1e-8, 2: 5e-10}},
    "DCMotor": {"inputs": [("voltage", 6.0, 20.0)], "rates": ["omega_motor"], "rtol_1e-8": {3: 1e-8, 2: 1e-10}},
}


def _fmu(fmu_dir, name):
    return fmu_dir / "fmi3" / f"{name}.fmu"


def _interleaved(calls, rounds):
    """{key: median ns per step} over ``rounds`` rounds of every call, order rotated."""
    keys = list(calls)
    got = {k: [] for k in keys}
    for r in range(rounds):
        for k in keys[r % len(keys):] + keys[:r % len(keys)]:
            got[k].append(calls[k]())
    return {k: float(np.median(v)) for k, v in got.items()}


def linkage(fmu_dir, steps=2400, rounds=5):
    """The UnderactuatedFinger CS step from C against the generated kernels alone.

    Returns a dict with ``fmu_ns`` and ``floor_ns`` (median ns per step), their
    ``ratio`` and ``max_rel_diff`` (the kernels' outputs against the FMU's at the
    FMU's states, relative to each output's largest value).
    """
    path = _fmu(fmu_dir, "UnderactuatedFinger")
    model = catalog.build("UnderactuatedFinger")
    with Harness("cs_step", path) as cs, Harness("kernels", path) as kn:
        outs = [v.name for v in cs.md.modelVariables if v.causality == "output"]
        run = cs.cs_step(1e-3, steps, 1, inputs=LINKAGE_INPUT, outputs=outs, trace=True)
        t = run.trace[:, 0] - 1e-3
        u = np.zeros((steps, len(model.inputs)))
        names_u = [v.name for v in model.inputs]
        for n, a, w in LINKAGE_INPUT:
            u[:, names_u.index(n)] = a * np.cos(w * t)
        x = run.trace[:, [1 + outs.index(v.name) for v in model.states]]
        floor = kn.kernels(x, u, 1)
        got = run.trace[:, [1 + outs.index(o.name) for o in model.outputs]]
        diff = float(np.max(np.abs(floor.trace[:, 1:] - got) / np.abs(got).max(axis=0)))
        med = _interleaved({
            "fmu_ns": lambda: cs.cs_step(1e-3, steps, 1, inputs=LINKAGE_INPUT, outputs=outs).ns_per_step,
            "floor_ns": lambda: kn.kernels(x, u, 1).ns_per_step}, rounds)
    return {**med, "ratio": med["fmu_ns"] / med["floor_ns"], "max_rel_diff": diff, "steps": steps,
            "rounds": rounds, "outputs": len(outs)}


def _inputs_fn(model, inputs):
    names = [v.name for v in model.inputs]
    base = np.array([v.start for v in model.inputs], dtype=float)

    def at(t):
        u = base.copy()
        for n, a, w in inputs:
            u[names.index(n)] = a * np.cos(w * t)
        return u
    return at


def _ode(model):
    fun = model.functions()
    d = model.defaults()
    xs, us = ca.SX.sym("x", len(model.states)), ca.SX.sym("u", len(model.inputs))
    xdot = fun["ode"](0, xs, us, d["p"], d["z"], d["xd"])
    return xs, us, xdot


def cvodes_reference(model, steps, h, inputs):
    """States after each of ``steps`` steps of size ``h`` from the model's start, the
    inputs (name, A, W) held over each step: CVODES (BDF, rtol 1e-13, atol 1e-15)."""
    xs, us, xdot = _ode(model)
    F = ca.integrator("F", "cvodes", {"x": xs, "p": us, "ode": xdot}, 0.0, h,
                      {"abstol": 1e-15, "reltol": 1e-13, "max_num_steps": 100000})
    at = _inputs_fn(model, inputs)
    x = np.array([v.start for v in model.states], dtype=float)
    out = np.empty((steps, len(x)))
    for k in range(steps):
        x = np.array(F(x0=x, p=at(k * h))["xf"]).ravel()
        out[k] = x
    return out


def _scipy_run(model, steps, h, inputs, rtol):
    xs, us, xdot = _ode(model)
    f = ca.Function("f", [xs, us], [xdot, ca.jacobian(xdot, xs)])
    at = _inputs_fn(model, inputs)
    x = np.array([v.start for v in model.states], dtype=float)
    out = np.empty((steps, len(x)))
    t0 = time.thread_time()
    for k in range(steps):
        u = at(k * h)
        sol = solve_ivp(lambda t, y: np.array(f(y, u)[0]).ravel(), (k * h, (k + 1) * h), x, method="Radau",
                        rtol=rtol, atol=rtol * 1e-2, jac=lambda t, y: np.array(f(y, u)[1]))
        x = sol.y[:, -1]
        out[k] = x
    return 1e9 * (time.thread_time() - t0) / steps, out


def stiff(fmu_dir, name, steps=200, rounds=3, python_steps=40):
    """1 ms CS steps of a stiff model: cost (ns per step) and error of every path.

    Returns ``{"rows": [{"path", "ns", "error", "ratio_to_rk4"}...], "reference": ...}``;
    the Python paths (scipy, Pinocchio) run the first ``python_steps`` steps only.
    """
    case = STIFF_CASES[name]
    model = catalog.build(name)
    path = _fmu(fmu_dir, name)
    h = 1e-3
    ref = cvodes_reference(model, steps, h, case["inputs"])
    states = [v.name for v in model.states]
    rate_idx = [states.index(n) for n in case["rates"]]
    ins = case["inputs"]
    default = int(float(next(v.start for v in read_model_description(str(path)).modelVariables
                             if v.name == "cs_method")))
    names = {0: "Dormand-Prince 5(4)", 1: "RODAS3", 2: "extrapolated linearly implicit Euler",
             3: "exponential Rosenbrock exprb43"}

    def label(method, rtol):
        return (f"FMU cs_method {method} ({names[method]}{', the default' if method == default else ''}), "
                f"cs_rtol {rtol:g}")
    fmu_paths = {label(m_, r_): (m_, r_) for m_, r_ in case["rtol_1e-8"].items()}
    for method, rtol in ((3, 1e-10), (2, 1e-10), (0, 1e-10), (0, 1e-8), (1, 1e-8), (1, 1e-10)):
        fmu_paths.setdefault(label(method, rtol), (method, rtol))
    rows = []
    with Harness("cs_step", path) as cs, Harness("rk4_ode", path) as rk:
        calls, errors = {}, {}
        for label, (method, rtol) in fmu_paths.items():
            settings = [("cs_method", float(method)), ("cs_rtol", rtol)]
            tr = cs.cs_step(h, steps, 1, inputs=ins, outputs=states, settings=settings, trace=True)
            errors[label] = float(np.max(np.abs(tr.trace[:, 1:][:, rate_idx] - ref[:, rate_idx])))
            calls[label] = (lambda s=settings: cs.cs_step(h, steps, 1, inputs=ins, outputs=states,
                                                          settings=s).ns_per_step)
        tr = rk.rk4(h, steps, 100, 1, inputs=ins, trace=True)
        errors["RK4, 100 substeps, C (generated ODE)"] = float(
            np.max(np.abs(tr.trace[:, 1:][:, rate_idx] - ref[:, rate_idx])))
        calls["RK4, 100 substeps, C (generated ODE)"] = lambda: rk.rk4(h, steps, 100, 1, inputs=ins).ns_per_step
        med = _interleaved(calls, rounds)
    rk4_ns = med["RK4, 100 substeps, C (generated ODE)"]
    for label, ns in med.items():
        rows.append({"path": label, "ns": ns, "error": errors[label], "ratio_to_rk4": ns / rk4_ns})
    ns, out = _scipy_run(model, python_steps, h, ins, 1e-10)
    rows.append({"path": "scipy solve_ivp Radau, rtol 1e-10, CasADi Jacobian (Python)", "ns": ns,
                 "error": float(np.max(np.abs(out[:, rate_idx] - ref[:python_steps, rate_idx]))),
                 "ratio_to_rk4": ns / rk4_ns, "steps": python_steps})
    if name == "FingerDynamics" and rigid_body.available():
        p = dict(zip([v.name for v in model.parameters], model.defaults()["p"]))
        at = _inputs_fn(model, ins)
        t0 = time.thread_time()
        out = rigid_body.rk4_run(p, [v.start for v in model.states], h, python_steps, 100, lambda t: at(t)[:3])
        ns = 1e9 * (time.thread_time() - t0) / python_steps
        rows.append({"path": "Pinocchio ABA + RK4, 100 substeps (Python)", "ns": ns,
                     "error": float(np.max(np.abs(out[:, rate_idx] - ref[:python_steps, rate_idx]))),
                     "ratio_to_rk4": ns / rk4_ns, "steps": python_steps})
    return {"model": name, "steps": steps, "rounds": rounds, "rows": rows, "default_method": default,
            "rtol_for_1e-8": case["rtol_1e-8"]}


def report_lines(link, stiff_results, master=None):
    """Markdown tables of :func:`linkage`, :func:`stiff` results (and the master overhead)."""
    L = ["## The linkage step from C against its floor", "",
         f"UnderactuatedFinger, FMI 3 CS, 1 ms steps, input `omega` set every step, all {link['outputs']} "
         f"outputs read ({link['steps']} steps, median of {link['rounds']} interleaved rounds, thread CPU time).",
         "", "| path | ns per step | vs floor |", "|---|---|---|",
         f"| floor: the generated kernels alone (closed-form position solve + outputs, no runtime) | "
         f"{link['floor_ns']:.0f} | 1.00x |",
         f"| FMU from C: fmi3SetFloat64 + fmi3DoStep + fmi3GetFloat64 | {link['fmu_ns']:.0f} | "
         f"{link['ratio']:.2f}x |", "",
         f"The kernels' outputs at the FMU's states agree with the FMU's to {link['max_rel_diff']:.1e} "
         "(relative to each output's largest value).", ""]
    for r in stiff_results:
        rk = next(x for x in r["rows"] if x["path"].startswith("RK4"))
        L += [f"## {r['model']}: 1 ms steps, accuracy beside cost", "",
              f"{r['steps']} steps of 1 ms with new inputs every step (Python paths: their first "
              f"{next((x['steps'] for x in r['rows'] if 'steps' in x), r['steps'])} steps); error: the largest "
              "deviation of the rate states from CVODES (BDF, rtol 1e-13); median of "
              f"{r['rounds']} interleaved rounds for the C paths.", "",
              "| path | us per step | error of the rates | cost / RK4-100 in C |", "|---|---|---|---|"]
        for x in r["rows"]:
            L.append(f"| {x['path']} | {x['ns'] / 1e3:.2f} | {x['error']:.2e} | {x['ratio_to_rk4']:.3f} |")
        best = min((x for x in r["rows"] if x["path"].startswith("FMU") and x["error"] <= 1e-8),
                   key=lambda x: x["ns"], default=None)
        L += ["", (f"Cheapest FMU path within 1e-8: {best['path']}, {best['ratio_to_rk4']:.2f}x the "
                   f"RK4-100 baseline (its error {best['error']:.1e}; RK4-100: {rk['error']:.1e})." if best else
                   "No FMU path is within 1e-8 here."), ""]
    if master:
        L += ["## Master overhead", "",
              f"`System.run` (DCMotor + linkage + controller, FMI {master['version']}) "
              f"{master['master_us_per_step']:.1f} us per step against a bare ctypes loop over the same "
              f"FMUs {master['bare_us_per_step']:.1f} us: {master['ratio']:.2f}x (results bit-identical: "
              f"{master['identical']}).", ""]
    return L


def run_all(fmu_dir, steps=2400, stiff_steps=200, rounds=5, python_steps=40, master=True):
    """Every C-side row in one run: ``(metrics, report lines)``.

    The linkage against its floor, FingerDynamics and DCMotor 1 ms steps (every
    integrator with its error), and the master overhead
    (:func:`fingersim.cosim.bench.master_overhead`) unless ``master`` is False.
    """
    fmu_dir = Path(fmu_dir)
    link = linkage(fmu_dir, steps=steps, rounds=rounds)
    stiff_results = [stiff(fmu_dir, n, steps=stiff_steps, rounds=rounds, python_steps=python_steps)
                     for n in STIFF_CASES]
    over = master_overhead(fmu_dir, rounds=rounds) if master else None
    metrics = {"linkage": link, "stiff": {r["model"]: r for r in stiff_results}, "master": over}
    return metrics, report_lines(link, stiff_results, over)
