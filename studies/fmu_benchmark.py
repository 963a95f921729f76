"""Study fmu_benchmark: cost of the generated FMUs, as ratios against baselines
run side by side in the same process.

For every model with a Co-Simulation FMU, three ways of advancing the same
default experiment are timed back to back, each repeated and the median
taken:

* ``fmu_cs``: the FMI 3 CS FMU through fmpy's low-level API (doStep + reading
  every output each step): what an importer pays;
* ``fmpy_overhead``: the same loop with the same number of fmpy calls on the
  same FMU, but doStep replaced by a cheap fmi3GetFloat64 of one value: the
  Python/ctypes cost that is not the FMU's;
* ``casadi_direct``: the model definition evaluated directly by CasADi from
  Python (one output evaluation per step, through ``Function.__call__``),
  the obvious alternative to an FMU for a Python user.

The report gives microseconds per step and the ratios
``fmu_cs / casadi_direct`` and ``(fmu_cs - fmpy_overhead)`` (the FMU's own
cost). Timings are wall-clock on the machine that runs the study; the
ratios, not the absolute numbers, are what carries over.

Then the C side, measured in the same run (:mod:`fingersim.benchmark.side_by_side`,
thread CPU time, interleaved rounds): the UnderactuatedFinger CS step driven
from C against its floor (the generated kernels alone), 1 ms steps of the
stiff models with every FMU integrator beside RK4 with 100 substeps in C,
scipy's ``solve_ivp`` and Pinocchio's ABA with RK4 (errors against CVODES
beside the costs), and the master's overhead against a bare ctypes loop.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fingersim.fmi import Instance
from fingersim.fmurun import fmu_path
from fingersim.catalog import MODELS
from fingersim.benchmark import side_by_side
from fingersim.runner import StudyResult

REPEATS = 5
STEPS = 2000


def _time_fmu(path, steps, h):
    # the default experiment of some models leaves a documented range (e.g. FingerDynamics
    # settling under gravity past theta_pip = 0): not the subject of a benchmark, so no logging
    inst = Instance(path, "CS", "bench", logging=False)
    md, fmu = inst.md, inst.fmu
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    inst.initialize(0.0)
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        fmu.doStep(t, h)
        fmu.getFloat64(outs)
        t += h
    dt_step = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    for _ in range(steps):
        fmu.getFloat64(outs[:1])
        fmu.getFloat64(outs)
    dt_over = (time.perf_counter() - t0) / steps
    inst.free()
    return dt_step, dt_over


def _time_casadi(model, steps):
    f = model.functions()["out"]
    d = model.defaults()
    x = np.array([0.0] * len(model.states))
    args = (0.0, x, np.array(d["u"]), np.array(d["p"]), np.array(d["z"]), np.array(d["xd"]))
    t0 = time.perf_counter()
    for _ in range(steps):
        f(*args)
    return (time.perf_counter() - t0) / steps


def main(out_dir, fmu_dir="fmu", rounds=3):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for name, builder in MODELS.items():
        model = builder()
        path = fmu_path(fmu_dir, name, 3)
        h = model.step_size
        fm, ov, ca_ = [], [], []
        for _ in range(REPEATS):
            a, b = _time_fmu(path, STEPS, h)
            fm.append(a)
            ov.append(b)
            ca_.append(_time_casadi(model, STEPS))
        r = {"step_s": h, "fmu_cs_us": 1e6 * float(np.median(fm)),
             "fmpy_overhead_us": 1e6 * float(np.median(ov)),
             "casadi_direct_us": 1e6 * float(np.median(ca_))}
        r["fmu_own_us"] = max(r["fmu_cs_us"] - r["fmpy_overhead_us"], 0.0)
        r["ratio_fmu_to_casadi"] = r["fmu_cs_us"] / r["casadi_direct_us"]
        r["ratio_fmu_own_to_casadi"] = r["fmu_own_us"] / r["casadi_direct_us"]
        rows[name] = r
    L = ["# Study fmu_benchmark", "", __doc__.split("\n", 1)[1].strip(), "",
         f"{STEPS} steps per run, median of {REPEATS} runs, FMI 3 Co-Simulation.", "",
         "| model | step (s) | FMU doStep + outputs (us) | fmpy call overhead (us) | FMU own cost (us) | "
         "CasADi direct, outputs only (us) | FMU / CasADi | FMU own / CasADi |",
         "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        L.append(f"| {name} | {r['step_s']:g} | {r['fmu_cs_us']:.1f} | {r['fmpy_overhead_us']:.1f} | "
                 f"{r['fmu_own_us']:.1f} | {r['casadi_direct_us']:.1f} | {r['ratio_fmu_to_casadi']:.2f} | "
                 f"{r['ratio_fmu_own_to_casadi']:.2f} |")
    L += ["", "The FMU step integrates the states over the step (with the FMU's default method) and "
          "solves the implicit unknowns at the end of the step (and at every stage when the "
          "derivatives depend on them), so it does more work than one CasADi output "
          "evaluation; a ratio below 1 means the compiled step is cheaper than calling the "
          "model from Python even so.", ""]
    c_side, lines = side_by_side.run_all(Path(fmu_dir), rounds=rounds, python_steps=20)
    L += lines
    return StudyResult({"fmpy": rows, "c_side": c_side}, "\n".join(L))
