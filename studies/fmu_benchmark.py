"""Study fmu_benchmark: cost of the generated FMUs, as ratios against baselines
run side by side in the same process.

For every model with a Co-Simulation FMU, three ways of advancing the same
default experiment (default inputs, every output read after each step) are
timed in interleaved rounds (thread CPU time, medians):

* ``fmpy``: the FMI 3 CS FMU through fmpy's low-level API (``doStep`` and
  ``getFloat64`` of every output each step from Python): what a Python
  importer pays;
* ``c``: the same FMU and the same calls from C (the ``cs_step`` harness of
  :mod:`fingersim.benchmark`): the FMU's own cost, measured directly;
* ``casadi_direct``: the model definition evaluated directly by CasADi from
  Python (one output evaluation per step, through ``Function.__call__``),
  the obvious alternative to an FMU for a Python user.

(An earlier version estimated the FMU's own cost as the fmpy loop minus the
same loop with ``doStep`` replaced by a cheap call; for the fast FMUs that
difference is below the timing noise and came out as 0.0, so the own cost is
now measured from C instead.)

Then the C side, measured in the same run (:mod:`fingersim.benchmark.side_by_side`,
thread CPU time, interleaved rounds): the UnderactuatedFinger CS step driven
from C against its floor (the generated kernels alone), 1 ms steps of the
stiff models with every FMU integrator beside RK4 with 100 substeps in C,
scipy's ``solve_ivp`` and Pinocchio's ABA with RK4 (errors against CVODES
beside the costs), and the master's overhead against a bare ctypes loop.
Last, the sweeps of issue 13 goal 5 on a small scale: the CPU time of one
population task through fmpy's ``simulate_fmu`` against the fast runner
(:func:`fingersim.population.task_cpu_comparison`) and the no-load sweep
serially against a dask.distributed LocalCluster of two workers for a few task
counts (:func:`fingersim.population.sweep_benchmark`; the population_sweep
study runs the full sizes).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fingersim import population
from fingersim.benchmark import Harness, side_by_side
from fingersim.catalog import MODELS
from fingersim.fmi import Instance
from fingersim.fmurun import fmu_path
from fingersim.runner import StudyResult

REPEATS = 5
STEPS = 2000
#: task counts and workers of the small sweep benchmark
SWEEP_SIZES = (8, 24)
SWEEP_WORKERS = 2


def _time_fmpy(path, steps, h):
    """Thread CPU time per step of doStep + every output through fmpy (one run)."""
    # the default experiment of some models leaves a documented range (e.g. FingerDynamics
    # settling under gravity past theta_pip = 0): not the subject of a benchmark, so no logging
    inst = Instance(path, "CS", "bench", logging=False)
    md, fmu = inst.md, inst.fmu
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    inst.initialize(0.0)
    t = 0.0
    t0 = time.thread_time()
    for _ in range(steps):
        fmu.doStep(t, h)
        fmu.getFloat64(outs)
        t += h
    dt = (time.thread_time() - t0) / steps
    inst.free()
    return dt


def _time_casadi(model, steps):
    f = model.functions()["out"]
    d = model.defaults()
    x = np.array([0.0] * len(model.states))
    args = (0.0, x, np.array(d["u"]), np.array(d["p"]), np.array(d["z"]), np.array(d["xd"]))
    t0 = time.thread_time()
    for _ in range(steps):
        f(*args)
    return (time.thread_time() - t0) / steps


def _model_row(name, builder, fmu_dir):
    """One model: the three paths in interleaved rounds, medians in us per step."""
    model = builder()
    path = fmu_path(fmu_dir, name, 3)
    h = model.step_size
    got = {"fmpy": [], "c": [], "casadi": []}
    with Harness("cs_step", path) as cs:
        for _ in range(REPEATS):
            got["fmpy"].append(_time_fmpy(path, STEPS, h))
            got["c"].append(1e-9 * cs.cs_step(h, STEPS, 1).ns_per_step)
            got["casadi"].append(_time_casadi(model, STEPS))
    r = {"step_s": h, "fmpy_us": 1e6 * float(np.median(got["fmpy"])), "c_us": 1e6 * float(np.median(got["c"])),
         "casadi_direct_us": 1e6 * float(np.median(got["casadi"]))}
    r["python_share"] = 1 - r["c_us"] / r["fmpy_us"]
    r["ratio_fmpy_to_casadi"] = r["fmpy_us"] / r["casadi_direct_us"]
    r["ratio_c_to_casadi"] = r["c_us"] / r["casadi_direct_us"]
    return r


def _fmpy_lines(rows):
    L = [f"{STEPS} steps per run, median of {REPEATS} interleaved rounds, thread CPU time, FMI 3 "
         "Co-Simulation, every output read after each step.", "",
         "| model | step (s) | FMU through fmpy (us) | same FMU from C (us) | fmpy/Python share | "
         "CasADi direct, outputs only (us) | fmpy / CasADi | C / CasADi |",
         "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        L.append(f"| {name} | {r['step_s']:g} | {r['fmpy_us']:.1f} | {r['c_us']:.2f} | "
                 f"{100 * r['python_share']:.0f} % | {r['casadi_direct_us']:.1f} | "
                 f"{r['ratio_fmpy_to_casadi']:.2f} | {r['ratio_c_to_casadi']:.3f} |")
    return L + ["", "The FMU step integrates the states over the step (with the FMU's default method) and "
                "solves the implicit unknowns at the end of the step (and at every stage when the "
                "derivatives depend on them), so it does more work than one CasADi output "
                "evaluation; a ratio below 1 means the compiled step is cheaper than calling the "
                "model from Python even so. The fmpy/Python share is the part of the fmpy loop's "
                "time that is not the FMU's own (1 - C / fmpy).", ""]


def _sweep_lines(cpu, bench):
    L = ["## Sweeps (issue 13 goal 5, small sizes)", "",
         f"One population task (the Table 11 hand, readings A and B) costs {1e3 * cpu['fmpy_cpu_s']:.1f} ms "
         f"of thread CPU time through fmpy's `simulate_fmu` and {1e3 * cpu['fast_cpu_s']:.1f} ms through the "
         f"fast runner: {cpu['ratio']:.2f}x less (goal: >= 4x), numbers equal to "
         f"{cpu['max_rel_difference']:.1e} (relative).", "",
         f"The first N no-load tasks serially and on a LocalCluster of {bench['workers']} workers (started "
         f"once in {bench['cluster_start_s']:.2f} s, warmed up), one after the other, on {bench['cpu_count']} "
         "CPUs:", "", "| tasks | serial (s) | LocalCluster (s) | speed-up | CPUs used, serial | "
         "CPUs used, LocalCluster |", "|---|---|---|---|---|---|"]
    for n in bench["sizes"]:
        u = bench["cores_used"][n]
        L.append(f"| {n} | {bench['serial_s'][n]:.2f} | {bench['distributed_s'][n]:.2f} | "
                 f"{bench['speedup'][n]:.2f} | {u['serial']:.2f} | {u['distributed']:.2f} |")
    sf, df = bench["serial_fit"], bench["distributed_fit"]
    L += ["", f"Per task: serial {1e3 * sf['per_task_s']:.1f} ms, LocalCluster {1e3 * df['per_task_s']:.1f} ms "
          f"(slope of a straight line through the times; the workers' median task CPU time "
          f"{1e3 * bench['task_cpu_s']:.1f} ms). {bench['machine_load']['sentence']} The speed-up target "
          "(>= 1.7x on 2 workers) needs the two workers to get a CPU each; the population_sweep study "
          "reports it at the full sweep sizes.", ""]
    return L


def _sweep_figure(out, bench):
    """fig_sweep_cost.png: wall time of the small sweeps against the number of tasks."""
    from matplotlib.figure import Figure   # no pyplot: no global figure state

    fig = Figure(figsize=(5, 3.4))
    ax = fig.add_subplot()
    n = bench["sizes"]
    ax.plot(n, [bench["serial_s"][k] for k in n], "o-", label="serial")
    ax.plot(n, [bench["distributed_s"][k] for k in n], "s-", label=f"LocalCluster, {bench['workers']} workers")
    ax.set(xlabel="no-load tasks", ylabel="wall time (s)", title="sweep cost against the number of tasks")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig_sweep_cost.png", dpi=110)
    return "fig_sweep_cost.png"


def _summary():
    """The module docstring without its title: the report's opening paragraphs."""
    text = __doc__.split(":", 1)[1].strip()
    return text[0].upper() + text[1:]


def main(out_dir, fmu_dir="fmu", rounds=3):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = {name: _model_row(name, builder, fmu_dir) for name, builder in MODELS.items()}
    L = ["# Study fmu_benchmark", "", _summary(), "", *_fmpy_lines(rows)]
    c_side, lines = side_by_side.run_all(Path(fmu_dir), rounds=rounds, python_steps=20)
    L += lines
    cpu = population.task_cpu_comparison(fmu_dir, repeats=3)
    bench = population.sweep_benchmark(fmu_dir, workers=SWEEP_WORKERS, sizes=SWEEP_SIZES)
    L += _sweep_lines(cpu, bench) + [f"Figure: `{_sweep_figure(out, bench)}` (these times against the tasks).", ""]
    return StudyResult({"fmpy": rows, "c_side": c_side, "sweep": {"task_cpu": cpu, "benchmark": bench}},
                       "\n".join(L), ["fig_sweep_cost.png"])
