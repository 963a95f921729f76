"""The population sweep as sweep tasks: the linkage and the no-load test over DIN 33402-2 hands.

Two families of tasks (:func:`linkage_tasks`, :func:`noload_tasks`), each
run by a task function of :mod:`fingersim.sweep` through the fast FMU runner
(:func:`fingersim.cosim.simulate_cs`):

- :func:`linkage_task`: the UnderactuatedFinger FMU (the paper's crank run)
  with every length scaled to a DIN middle finger;
- :func:`noload_task`: the FingerInverseDynamics FMU along the no-load
  motion law (:mod:`fingersim.noload`) for one hand size and one subject's
  cycle count, readings A and B.

:func:`run_population_sweep` runs both on one dask cluster into
``<out>/linkage`` and ``<out>/noload``; ``fingersim sweep population`` is
its command. :func:`inverse_dynamics_fmu` can also run the FMU through
fmpy's ``simulate_fmu`` (``runner="fmpy"``, the input signal interpolated
by fmpy at each step) for comparison; :func:`task_cpu_comparison` measures
both.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract

from . import anthropometry, noload, sweep
from .cosim.single import simulate_cs
from .data import read_table
from .fmurun import fmu_path, run_fmu
from .models import linkage
from .models.finger_dynamics import JOINTS, default_parameters
from .simulate import simulate
from .sweep import META_COLUMNS
from .timing import load_average, machine_load

__all__ = ["PERCENTILES", "SEXES", "SAMPLES", "LINK_STEP", "LINK_OUTPUTS", "LENGTH_OUTPUTS", "INV_OUTPUTS",
           "READINGS", "DIST_KEYS",
           "linkage_tasks", "noload_tasks", "linkage_task", "noload_task", "inverse_dynamics_fmu",
           "noload_numbers", "hand_parameters", "run_population_sweep", "task_cpu_comparison", "sweep_benchmark",
           "linkage_results", "noload_results", "sweeps_identical", "summary_statistics", "scaling_law_deviation",
           "flat_noload_row", "subject_cases", "noload_distribution", "closest_to_limits", "size_effect",
           "crosscheck_tasks", "fmu_vs_casadi", "linkage_vs_casadi"]

PERCENTILES = (5, 25, 50, 75, 95)
SEXES = (("M", "men"), ("F", "women"))
#: samples per cycle of the inverse dynamics (as noload.inverse_dynamics_along_law)
SAMPLES = 4000
#: communication step of the linkage run, s
LINK_STEP = 1e-3
#: readings of the no-load law: torques and powers with A (the paper's), speeds with B
READINGS = ("A", "B")
LINK_OUTPUTS = ("alpha", "X1", "Y1", "X2", "Y2", "X3", "Y3", "Vx1", "Vy1", "Vx2", "Vy2", "Vx3", "Vy3",
                "Ax1", "Ay1", "Ax2", "Ay2", "Ax3", "Ay3", "V3", "A3", "J3x", "J3y")
#: every linkage output but the crank angle scales with the size of the hand
LENGTH_OUTPUTS = LINK_OUTPUTS[1:]
PARTS = ("tau", "tau_k", "tau_c", "tau_d", "P")
INV_OUTPUTS = tuple(f"{p}_{j}" for p in PARTS for j in JOINTS)
#: the per-case scalar results of the no-load test that the distribution tables summarise
DIST_KEYS = ([f"peak_tau_{j}_N_mm" for j in JOINTS] + [f"peak_tau_{j}_pct_hasser" for j in JOINTS]
             + [f"mean_P_{j}_W" for j in JOINTS] + ["mean_power_W"] + [f"max_P_{j}_W" for j in JOINTS]
             + [f"omega_max_{j}_rad_s" for j in JOINTS])
#: the subjects of the no-load tasks that are not Table 9 subjects (a size at the mean N, the reference hand)
NOT_SUBJECTS = ("mean", "Table 11")


# ------------------------------------------------------------------------------ tasks
def linkage_tasks(percentiles=PERCENTILES):
    """The design hand (80 mm) and every sex x percentile, as task parameters.

    Parameters
    ----------
    percentiles : sequence of float

    Returns
    -------
    list of dict
        ``id``, ``sex``, ``percentile``, ``scale``.
    """
    out = [{"id": "design", "sex": "-", "percentile": 0, "scale": 1.0}]
    for sex, _ in SEXES:
        for p in percentiles:
            out.append({"id": f"{sex}_P{p}", "sex": sex, "percentile": p,
                        "scale": float(anthropometry.linkage_scale(sex, p))})
    return out


def noload_tasks(percentiles=PERCENTILES, subjects_per_sex=None):
    """Every sex x percentile x Table 9 subject, each size at the mean N, and the Table 11 hand.

    Parameters
    ----------
    percentiles : sequence of float
    subjects_per_sex : int, optional
        Only the first subjects of each sex in Table 9.

    Returns
    -------
    list of dict
        ``id``, ``sex``, ``percentile``, ``subject``, ``cycles``, ``hand``
        (``"din"``: :func:`fingersim.anthropometry.finger_parameters` of the
        index finger; ``"table11"``: the reference hand).
    """
    subjects = read_table("noload_cycles")
    out = []
    for sex, _ in SEXES:
        subs = [s for s in subjects if s["sex"] == sex]
        if subjects_per_sex is not None:
            subs = subs[:subjects_per_sex]
        mean_n = noload.CYCLES_MEN if sex == "M" else noload.CYCLES_WOMEN
        for p in percentiles:
            for s in subs:
                out.append({"id": f"{sex}_P{p}_{s['subject']}", "sex": sex, "percentile": p,
                            "subject": str(s["subject"]), "cycles": float(s["cycles_in_10_s"]), "hand": "din"})
            out.append({"id": f"{sex}_P{p}_mean", "sex": sex, "percentile": p, "subject": "mean",
                        "cycles": float(mean_n), "hand": "din"})
    out.append({"id": "Table11_mean_men", "sex": "ref", "percentile": 0, "subject": "Table 11",
                "cycles": float(noload.CYCLES_MEN), "hand": "table11"})
    return out


def hand_parameters(params):
    """The FingerInverseDynamics parameters of a no-load task's hand."""
    if params["hand"] == "table11":
        return default_parameters()
    return anthropometry.finger_parameters(params["sex"], params["percentile"], "index")


@functools.lru_cache(maxsize=1)
def _linkage_geometry():
    return {v.name: float(v.start) for v in linkage.build().parameters if v.name in linkage.GEOMETRY_NAMES}


@functools.lru_cache(maxsize=1)
def _hasser():
    return dict(noload.published()["hasser_max_torque"])


def linkage_task(params, fmus, series=True):
    """One hand of the linkage sweep: the FMU with every length times ``params["scale"]``.

    Parameters
    ----------
    params : dict
        As :func:`linkage_tasks` gives them.
    fmus : dict
        ``{"linkage": path}`` of an UnderactuatedFinger Co-Simulation FMU.
    series : bool
        Return the 23 outputs at every 1 ms point too.

    Returns
    -------
    dict
        Tip speed at start and end (mm/s), its drop (%), tip path length (mm),
        peak tip acceleration (mm/s^2), and ``series``.
    """
    s = params["scale"]
    sv = {k: v * s for k, v in _linkage_geometry().items()}
    r = simulate_cs(fmus["linkage"], linkage.DURATION, LINK_STEP, start_values=sv, outputs=list(LINK_OUTPUTS))
    v0, v1 = float(r["V3"][0]), float(r["V3"][-1])
    out = {"middle_finger_mm": s * anthropometry.LINKAGE_DESIGN_LENGTH_MM,
           "tip_speed_start_mm_s": 1e3 * v0, "tip_speed_end_mm_s": 1e3 * v1,
           "tip_speed_drop_pct": 100.0 * (v0 - v1) / v0,
           "tip_path_length_mm": 1e3 * float(np.sum(np.hypot(np.diff(r["X3"]), np.diff(r["Y3"])))),
           "peak_tip_acceleration_mm_s2": 1e3 * float(np.max(r["A3"]))}
    if series:
        out["series"] = {n: r[n] for n in r.dtype.names}
    return out


def _law_inputs(t, cycles, reading):
    """The motion law's inputs of FingerInverseDynamics at ``t``, by name (no time column)."""
    sig = noload.motion_signal(t, cycles, reading)
    return {n: sig[n] for n in sig.dtype.names if n != "time"}


def inverse_dynamics_fmu(path, params, cycles, reading, samples=SAMPLES, runner="fast"):
    """The FingerInverseDynamics FMU along one cycle of the no-load law, on noload's grid.

    Parameters
    ----------
    path : path-like
        Co-Simulation FMU (``.fmu`` or extracted directory).
    params : dict
        FMU parameters of the hand.
    cycles : float
        Cycles in 10 s.
    reading : {'A', 'B'}
    samples : int
        Uniform samples of the cycle (end point excluded), as
        :func:`fingersim.noload.inverse_dynamics_along_law`.
    runner : {'fast', 'fmpy'}
        :func:`fingersim.cosim.simulate_cs` with the law given at every
        communication point, or fmpy's ``simulate_fmu`` with the law as an
        input signal (fmpy records the outputs of the inputs held from t_k at
        t_k + h: its rows 1..n are the samples).

    Returns
    -------
    dict
        ``t``, ``theta``, ``omega``, ``domega`` (the law), ``period``, ``w`` and
        one array per output of :data:`INV_OUTPUTS`, the layout of
        :func:`fingersim.noload.inverse_dynamics_along_law`.
    """
    T = noload.period(cycles, reading)
    n = samples
    dt = T / n
    t_ref = np.arange(n) * dt
    if runner == "fast":
        r = simulate_cs(path, (n - 1) * dt, dt, start_values=params, inputs=_law_inputs(t_ref, cycles, reading),
                        outputs=list(INV_OUTPUTS))
        rows = slice(0, n)
    elif runner == "fmpy":
        t = np.arange(n + 1) * dt
        u = _law_inputs(t, cycles, reading)
        sig = np.zeros(n + 1, dtype=[("time", float)] + [(k, float) for k in u])
        sig["time"] = t
        for k, v in u.items():
            sig[k] = v
        r = run_fmu(path, "CoSimulation", t[-1], dt, start_values=params, inputs=sig, output=list(INV_OUTPUTS))
        rows = slice(1, n + 1)
    else:
        raise ValueError(f"runner must be 'fast' or 'fmpy', got {runner!r}")
    if len(r) != len(t_ref) + (rows.start or 0) or np.max(np.abs(r["time"][rows] - t_ref - rows.start * dt)) > 1e-9:
        raise RuntimeError(f"unexpected output grid from the {runner} runner")
    th, om, dom = noload.motion_law(t_ref, cycles, reading)
    res = {"t": t_ref, "theta": th, "omega": om, "domega": dom, "period": T,
           "w": noload.angular_frequency(cycles, reading)}
    for name in INV_OUTPUTS:
        res[name] = np.asarray(r[name][rows], dtype=float)
    return res


def noload_numbers(res, hasser=None):
    """The scalar no-load results of one inverse-dynamics run (FMU or CasADi alike).

    Parameters
    ----------
    res : dict
        As :func:`inverse_dynamics_fmu` or
        :func:`fingersim.noload.inverse_dynamics_along_law` return it.
    hasser : dict, optional
        Hasser's limits per joint (N mm; default the paper's).

    Returns
    -------
    dict
        ``peak_tau_<j>_N_mm``, ``peak_tau_<j>_pct_hasser``, ``mean_P_<j>_W``,
        ``mean_power_W``, ``max_P_<j>_W``.
    """
    hasser = hasser or _hasser()
    tq = noload.torque_peaks(res)
    pw = noload.power_candidates(res)
    out = {}
    for j in JOINTS:
        out[f"peak_tau_{j}_N_mm"] = 1e3 * tq["peak"][j]
        out[f"peak_tau_{j}_pct_hasser"] = 100.0 * 1e3 * tq["peak"][j] / hasser[j]
    for j in JOINTS:
        out[f"mean_P_{j}_W"] = float(np.mean(res["P_" + j]))
    out["mean_power_W"] = pw["mean"]["mean_net_sum"]
    for j in JOINTS:
        out[f"max_P_{j}_W"] = pw["max"]["max_P"][j]
    return out


def noload_task(params, fmus, runner="fast", samples=SAMPLES):
    """One hand x subject of the no-load test, readings A and B.

    Parameters
    ----------
    params : dict
        As :func:`noload_tasks` gives them.
    fmus : dict
        ``{"inverse": path}`` of a FingerInverseDynamics Co-Simulation FMU.
    runner : {'fast', 'fmpy'}
        See :func:`inverse_dynamics_fmu`.
    samples : int

    Returns
    -------
    dict
        ``L_total_mm`` and, for each reading R, the numbers of
        :func:`noload_numbers`, ``omega_max_<j>_rad_s`` and ``period_s``,
        each suffixed ``_R``.
    """
    prm = hand_parameters(params)
    out = {"L_total_mm": 1e3 * (prm["L1"] + prm["L2"] + prm["L3"])}
    for rd in READINGS:
        r = inverse_dynamics_fmu(fmus["inverse"], prm, params["cycles"], rd, samples, runner)
        nums = noload_numbers(r)
        om = noload.omega_max(params["cycles"], rd)
        nums.update({f"omega_max_{j}_rad_s": om[j] for j in JOINTS})
        nums["period_s"] = r["period"]
        out.update({f"{k}_{rd}": v for k, v in nums.items()})
    return out


# ------------------------------------------------------------------------------ running
def run_population_sweep(out_dir, fmu_dir="fmu", scheduler=None, workers=None, percentiles=PERCENTILES,
                         subjects_per_sex=None, progress=None, restart=False, fmi_version=3):
    """Run the linkage and the no-load tasks into ``<out_dir>/linkage`` and ``<out_dir>/noload``.

    Parameters
    ----------
    out_dir : path-like
    fmu_dir : path-like
        Where the built FMUs are.
    scheduler, workers, progress, restart
        As :func:`fingersim.sweep.run_sweep` (one cluster serves both sweeps).
    percentiles : sequence of float
    subjects_per_sex : int, optional
    fmi_version : {2, 3}

    Returns
    -------
    dict
        ``{"linkage": SweepResult, "noload": SweepResult}``.
    """
    out = Path(out_dir)
    link_fmu = fmu_path(fmu_dir, "UnderactuatedFinger", fmi_version)
    inv_fmu = fmu_path(fmu_dir, "FingerInverseDynamics", fmi_version)
    jobs = (("linkage", linkage_task, linkage_tasks(percentiles), {"linkage": link_fmu}),
            ("noload", noload_task, noload_tasks(percentiles, subjects_per_sex), {"inverse": inv_fmu}))
    with sweep.session(scheduler, workers) as sched:
        return {name: sweep.run_sweep(fn, tasks, out / name, fmus=fmus, scheduler=sched, progress=progress,
                                      restart=restart)
                for name, fn, tasks, fmus in jobs}


def task_cpu_comparison(fmu_dir="fmu", repeats=3, fmi_version=3):
    """Thread CPU time of one no-load task through fmpy's simulate_fmu and through the fast runner.

    The Table 11 hand at N = 26.1, readings A and B (two FMU runs of 4000
    steps each), run alternately ``repeats`` times each; the medians, their
    ratio and the largest relative difference of the task's numbers.

    Parameters
    ----------
    fmu_dir : path-like
    repeats : int
    fmi_version : {2, 3}

    Returns
    -------
    dict
        ``fmpy_cpu_s``, ``fast_cpu_s``, ``ratio`` (fmpy / fast),
        ``max_rel_difference``.
    """
    params = next(t for t in noload_tasks(percentiles=(50,), subjects_per_sex=0) if t["hand"] == "table11")
    tmp = tempfile.mkdtemp(prefix="fingersim_cpu_")
    try:
        d = extract(str(fmu_path(fmu_dir, "FingerInverseDynamics", fmi_version)), unzipdir=os.path.join(tmp, "x"))
        fmus = {"inverse": d}
        noload_task(params, fmus, "fast")            # warm caches (description, imports)
        times = {"fmpy": [], "fast": []}
        res = {}
        for _ in range(repeats):
            for runner in ("fmpy", "fast"):
                c0 = time.thread_time()
                res[runner] = noload_task(params, fmus, runner)
                times[runner].append(time.thread_time() - c0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    a, b = float(np.median(times["fmpy"])), float(np.median(times["fast"]))
    diff = max(abs(res["fmpy"][k] - res["fast"][k]) / max(abs(res["fmpy"][k]), 1e-300) for k in res["fast"])
    return {"fmpy_cpu_s": a, "fast_cpu_s": b, "ratio": a / b, "max_rel_difference": float(diff)}


def sweep_benchmark(fmu_dir="fmu", workers=2, sizes=(8, 16, 32, 64, None), fmi_version=3):
    """Wall time of the no-load sweep serially and on a LocalCluster, against the number of tasks.

    For each size N (the first N no-load tasks; None: all of them) the sweep
    runs serially in this process and on the cluster (started once, warmed up
    with one task per worker, then reused), one after the other, each into a
    fresh folder (results written per task in both). A straight line
    ``t = fixed + per_task * N`` is fitted to each.

    Parameters
    ----------
    fmu_dir : path-like
    workers : int
        Worker processes of the LocalCluster.
    sizes : sequence of int or None
    fmi_version : {2, 3}

    Returns
    -------
    dict
        ``sizes``, ``serial_s``, ``distributed_s``, ``speedup`` (per size),
        ``cluster_start_s``, ``serial_fit`` and ``distributed_fit``
        (``fixed_s``, ``per_task_s``), ``task_cpu_s`` (median thread CPU time
        of a task on the workers), ``cores_used`` (per size, the tasks' CPU time over
        the wall time, serial and distributed: how many CPUs the sweep actually
        got), ``workers``, ``cpu_count`` and ``machine_load``
        (:func:`fingersim.timing.machine_load`).
    """
    tasks = noload_tasks()
    ns = sorted({len(tasks) if n is None else min(int(n), len(tasks)) for n in sizes})
    fmus = {"inverse": fmu_path(fmu_dir, "FingerInverseDynamics", fmi_version)}
    tmp = Path(tempfile.mkdtemp(prefix="fingersim_sweep_bench_"))
    serial, dist, cpu, busy = {}, {}, [], {}
    load_before = load_average()
    try:
        t0 = time.perf_counter()
        with sweep.session(None, workers) as client:
            client.wait_for_workers(workers)
            start = time.perf_counter() - t0
            sweep.run_sweep(noload_task, tasks[-workers:], tmp / "warm", fmus=fmus, scheduler=client)
            for n in ns:
                rs = sweep.run_sweep(noload_task, tasks[:n], tmp / f"s{n}", fmus=fmus, scheduler="serial",
                                     progress=False)
                r = sweep.run_sweep(noload_task, tasks[:n], tmp / f"d{n}", fmus=fmus, scheduler=client,
                                    progress=False)
                serial[n], dist[n] = rs.wall_s, r.wall_s
                cpu += [row["task_cpu_s"] for row in r.rows]
                busy[n] = {"serial": sum(rs.column("task_cpu_s")) / rs.wall_s,
                           "distributed": sum(r.column("task_cpu_s")) / r.wall_s}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load_after = load_average()

    def fit(times):
        x = np.array(ns, dtype=float)
        y = np.array([times[n] for n in ns])
        if len(ns) < 2:
            return {"fixed_s": None, "per_task_s": float(y[0] / x[0])}
        b, a = np.polyfit(x, y, 1)
        return {"fixed_s": float(a), "per_task_s": float(b)}

    return {"sizes": ns, "serial_s": serial, "distributed_s": dist,
            "speedup": {n: serial[n] / dist[n] for n in ns}, "cluster_start_s": start,
            "serial_fit": fit(serial), "distributed_fit": fit(dist), "task_cpu_s": float(np.median(cpu)),
            "cores_used": busy,
            "workers": workers, "cpu_count": os.cpu_count(),
            "machine_load": machine_load(load_before, load_after, os.cpu_count())}


# ------------------------------------------------------------------------------ results
def linkage_results(result: sweep.SweepResult) -> list[dict]:
    """The rows of a linkage sweep with their series, as ``{"metrics", "series"}`` per hand.

    Parameters
    ----------
    result : fingersim.sweep.SweepResult
        What :func:`run_population_sweep` returns under ``"linkage"``.

    Returns
    -------
    list of dict
        ``metrics``: ``key``, ``sex``, ``percentile``, ``scale`` and the
        numbers of :func:`linkage_task` (no sweep meta columns); ``series``:
        the outputs of the run by name (read back from the sweep's folder).
    """
    out = []
    for i, row in enumerate(result.rows):
        m = {"key": row["id"], "sex": row["sex"], "percentile": row["percentile"], "scale": row["scale"]}
        m.update({k: v for k, v in row.items() if k not in m and k not in ("id", "task", *META_COLUMNS)})
        s = result.series(i)
        out.append({"metrics": m, "series": {n: s[n] for n in s.dtype.names}})
    return out


def noload_results(result: sweep.SweepResult) -> list[dict]:
    """The rows of a no-load sweep, the numbers of each reading grouped.

    Parameters
    ----------
    result : fingersim.sweep.SweepResult
        What :func:`run_population_sweep` returns under ``"noload"``.

    Returns
    -------
    list of dict
        ``key``, ``sex``, ``percentile``, ``subject``, ``cycles``,
        ``L_total_mm`` and, per reading R of :data:`READINGS`, ``R``: the
        numbers of :func:`noload_task` without their ``_R`` suffix.
    """
    out = []
    for row in result.rows:
        m = {"key": row["id"], "sex": row["sex"], "percentile": row["percentile"], "subject": row["subject"],
             "cycles": row["cycles"], "L_total_mm": row["L_total_mm"]}
        for rd in READINGS:
            m[rd] = {k[:-len(rd) - 1]: v for k, v in row.items() if k.endswith("_" + rd)}
        out.append(m)
    return out


def sweeps_identical(a: dict, b: dict) -> bool:
    """Whether two runs of :func:`run_population_sweep` gave bitwise the same numbers, series included.

    Parameters
    ----------
    a, b : dict
        ``{"linkage": SweepResult, "noload": SweepResult}`` each.

    Returns
    -------
    bool
        The rows without their meta columns (CPU and wall time, worker) and
        every linkage series are equal.
    """
    def strip(rows):
        return [{k: v for k, v in r.items() if k not in META_COLUMNS} for r in rows]
    for name in a:
        if strip(a[name].rows) != strip(b[name].rows):
            return False
    for i in range(len(a["linkage"].ids)):
        x, y = a["linkage"].series(i), b["linkage"].series(i)
        if x.dtype != y.dtype or any(not np.array_equal(x[n], y[n]) for n in x.dtype.names):
            return False
    return True


def summary_statistics(values) -> dict:
    """Count, mean, sample standard deviation, minimum and maximum of some numbers.

    Parameters
    ----------
    values : array_like
        At least one number.

    Returns
    -------
    dict
        ``n``, ``mean``, ``sd`` (ddof 1; 0 for a single value), ``min``, ``max``.
    """
    v = np.asarray(values, dtype=float)
    return {"n": int(v.size), "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "max": float(v.max())}


def scaling_law_deviation(hands: list[dict], reference: dict) -> dict:
    """How far scaled linkage runs are from the geometric scaling law ``y(s) = s y(1)``.

    With every length times s and the same crank law, each length-carrying
    output (:data:`LENGTH_OUTPUTS`) must be s times the design run's and the
    crank angle identical.

    Parameters
    ----------
    hands : list of dict
        Runs as :func:`linkage_results` gives them (``metrics["scale"]``,
        ``series``).
    reference : dict
        The design run (scale 1), the same layout.

    Returns
    -------
    dict
        ``max_rel_deviation`` (max over hands and outputs of
        ``max_t |y(s) - s y(1)| / max_t |s y(1)|``), ``worst_hand``,
        ``worst_output``, ``alpha_max_abs_deviation_rad`` and ``per_hand``.
    """
    per_hand, worst = {}, (0.0, None, None)
    for c in hands:
        s = c["metrics"]["scale"]
        devs = {}
        for k in LENGTH_OUTPUTS:
            law = s * reference["series"][k]
            devs[k] = float(np.max(np.abs(c["series"][k] - law)) / np.max(np.abs(law)))
        devs["alpha"] = float(np.max(np.abs(c["series"]["alpha"] - reference["series"]["alpha"])))
        k = max(LENGTH_OUTPUTS, key=devs.get)
        per_hand[c["metrics"]["key"]] = {"max_rel_deviation": devs[k], "worst_output": k,
                                         "alpha_max_abs_deviation_rad": devs["alpha"]}
        if devs[k] >= worst[0]:
            worst = (devs[k], c["metrics"]["key"], k)
    return {"max_rel_deviation": worst[0], "worst_hand": worst[1], "worst_output": worst[2],
            "alpha_max_abs_deviation_rad": max(v["alpha_max_abs_deviation_rad"] for v in per_hand.values()),
            "per_hand": per_hand}


def flat_noload_row(case: dict) -> dict:
    """One no-load case of :func:`noload_results` as a flat row (the readings' numbers suffixed ``_R``).

    Parameters
    ----------
    case : dict

    Returns
    -------
    dict
    """
    row = {k: case[k] for k in ("key", "sex", "percentile", "subject", "cycles", "L_total_mm")}
    for rd in READINGS:
        for k, v in case[rd].items():
            row[f"{k}_{rd}"] = v
    return row


def subject_cases(cases: list) -> list:
    """The no-load cases (or tasks) of Table 9 subjects (not a size at the mean N, not the reference hand).

    Parameters
    ----------
    cases : list of dict
        With a ``subject`` each.

    Returns
    -------
    list of dict
    """
    return [c for c in cases if c["subject"] not in NOT_SUBJECTS]


def noload_distribution(cases: list[dict], keys=DIST_KEYS) -> tuple[dict, list[dict]]:
    """The distribution of the no-load numbers over the Table 9 subjects of each sex, per reading.

    Parameters
    ----------
    cases : list of dict
        As :func:`noload_results` gives them.
    keys : sequence of str
        The numbers to summarise (default :data:`DIST_KEYS`).

    Returns
    -------
    dist : dict
        ``{"men"|"women": {reading: {key: summary_statistics(...)}}}`` (a sex
        without subjects is left out).
    rows : list of dict
        The same as table rows: ``sex``, ``reading``, ``quantity`` and the statistics.
    """
    subj = subject_cases(cases)
    dist, rows = {}, []
    for sex, name in SEXES:
        grp = [m for m in subj if m["sex"] == sex]
        if not grp:
            continue
        dist[name] = {}
        for rd in READINGS:
            dist[name][rd] = {q: summary_statistics([m[rd][q] for m in grp]) for q in keys}
            for q in keys:
                rows.append({"sex": name, "reading": rd, "quantity": q, **dist[name][rd][q]})
    return dist, rows


def closest_to_limits(cases: list[dict], reading: str) -> dict:
    """The subject case and joint whose peak torque comes closest to Hasser's limit.

    Parameters
    ----------
    cases : list of dict
        As :func:`noload_results` gives them (only the Table 9 subjects count).
    reading : {'A', 'B'}

    Returns
    -------
    dict
        ``key``, ``sex``, ``percentile``, ``subject``, ``cycles``, ``joint``,
        ``peak_tau_N_mm`` and ``pct_of_limit``.
    """
    subj = subject_cases(cases)
    best = max(subj, key=lambda m: max(m[reading][f"peak_tau_{j}_pct_hasser"] for j in JOINTS))
    j = max(JOINTS, key=lambda j: best[reading][f"peak_tau_{j}_pct_hasser"])
    return {"key": best["key"], "sex": best["sex"], "percentile": best["percentile"],
            "subject": best["subject"], "cycles": best["cycles"], "joint": j,
            "peak_tau_N_mm": best[reading][f"peak_tau_{j}_N_mm"],
            "pct_of_limit": best[reading][f"peak_tau_{j}_pct_hasser"]}


def size_effect(cases: list[dict], percentiles, reading: str = READINGS[0]) -> dict:
    """Relative change (%) of the no-load numbers from the smallest to the largest size at the mean N.

    Parameters
    ----------
    cases : list of dict
        As :func:`noload_results` gives them (the ``<sex>_P<p>_mean`` cases are used).
    percentiles : sequence of float
        The swept percentiles (first: smallest, last: largest).
    reading : {'A', 'B'}

    Returns
    -------
    dict
        ``{"men"|"women": {key: percent}}`` over :data:`DIST_KEYS` but the
        speeds, for each sex with two distinct extreme sizes.
    """
    out = {}
    for sex, name in SEXES:
        lo = next((m for m in cases if m["key"] == f"{sex}_P{percentiles[0]}_mean"), None)
        hi = next((m for m in cases if m["key"] == f"{sex}_P{percentiles[-1]}_mean"), None)
        if lo and hi and lo is not hi:
            out[name] = {q: 100.0 * (hi[reading][q] - lo[reading][q]) / lo[reading][q]
                         for q in DIST_KEYS if not q.startswith("omega")}
    return out


# ------------------------------------------------------------------------------ cross-checks
def crosscheck_tasks(tasks: list[dict], percentiles) -> list[dict]:
    """A few no-load tasks to evaluate with both the FMU and CasADi.

    The Table 11 hand, the middle size's man, the smallest size's woman and
    the largest size's man at the mean N, then the fastest and the slowest
    subject.

    Parameters
    ----------
    tasks : list of dict
        As :func:`noload_tasks` gives them.
    percentiles : sequence of float
        The swept percentiles.

    Returns
    -------
    list of dict
        The chosen tasks (each once).
    """
    pick = []
    for want in ("Table11_mean_men",
                 f"M_P{percentiles[len(percentiles) // 2]}_mean",
                 f"F_P{percentiles[0]}_mean", f"M_P{percentiles[-1]}_mean"):
        pick += [s for s in tasks if s["id"] == want and s not in pick]
    subj_specs = subject_cases(tasks)
    if subj_specs:   # the fastest and the slowest subject
        pick.append(max(subj_specs, key=lambda s: (s["cycles"], s["percentile"])))
        pick.append(min(subj_specs, key=lambda s: (s["cycles"], -s["percentile"])))
    return pick


def fmu_vs_casadi(tasks: list[dict], fmus: dict, sweep_cases: list[dict], hasser: dict | None = None) -> dict:
    """FingerInverseDynamics FMUs against :func:`fingersim.noload.inverse_dynamics_along_law` (CasADi).

    Parameters
    ----------
    tasks : list of dict
        No-load tasks (e.g. :func:`crosscheck_tasks`), both readings each.
    fmus : dict
        Label -> Co-Simulation FMU path (e.g. ``{"FMI3 CS": ..., "FMI2 CS": ...}``).
    sweep_cases : list of dict
        The sweep's own results (:func:`noload_results`) for these tasks.
    hasser : dict, optional
        Hasser's limits per joint (N mm; default the paper's).

    Returns
    -------
    dict
        ``cases`` (per task, reading and FMU: ``max_rel_deviation_series``,
        the max over :data:`INV_OUTPUTS` of ``max_t |y_FMU - y_CasADi| /
        max_t |y_CasADi|``; ``max_rel_deviation_numbers`` of
        :func:`noload_numbers`; both mean powers) and
        ``sweep_numbers_max_rel_deviation`` (the sweep's numbers against CasADi).
    """
    hasser = hasser or _hasser()
    rows = []
    by_key = {c["key"]: c for c in sweep_cases}
    sweep_dev = 0.0
    for spec in tasks:
        k, n, prm = spec["id"], spec["cycles"], hand_parameters(spec)
        for rd in READINGS:
            cas = noload.inverse_dynamics_along_law(n, rd, prm, SAMPLES)
            cn = noload_numbers(cas, hasser)
            for label, f in fmus.items():
                fr = inverse_dynamics_fmu(f, prm, n, rd)
                dev = max(float(np.max(np.abs(fr[o] - cas[o])) / np.max(np.abs(cas[o]))) for o in INV_OUTPUTS)
                fn = noload_numbers(fr, hasser)
                ndev = max(abs(fn[q] - cn[q]) / abs(cn[q]) for q in cn)
                rows.append({"key": k, "reading": rd, "fmu": label, "max_rel_deviation_series": dev,
                             "max_rel_deviation_numbers": float(ndev),
                             "mean_power_W_fmu": fn["mean_power_W"], "mean_power_W_casadi": cn["mean_power_W"]})
            sweep_dev = max(sweep_dev, max(abs(by_key[k][rd][q] - cn[q]) / abs(cn[q]) for q in cn))
    return {"cases": rows, "sweep_numbers_max_rel_deviation": sweep_dev}


def linkage_vs_casadi(hands: list[dict], percentile) -> list[dict]:
    """Linkage FMU runs against the CasADi model (:func:`fingersim.simulate`, CVODES and Newton).

    Parameters
    ----------
    hands : list of dict
        Runs as :func:`linkage_results` gives them (1 ms series of the crank run).
    percentile : float
        Only the hands of this percentile are simulated again.

    Returns
    -------
    list of dict
        ``key``, ``scale``, ``max_rel_deviation`` (max over
        :data:`LENGTH_OUTPUTS` of ``max_t |y_FMU - y_CasADi| / max_t
        |y_CasADi|``), ``worst_output`` and CasADi's tip speed at start and end (mm/s).
    """
    grid = np.round(np.arange(0.0, linkage.DURATION + LINK_STEP / 2, LINK_STEP), 12)
    out = []
    for c in hands:
        mc = c["metrics"]
        if mc["percentile"] != percentile:
            continue
        cas = simulate(linkage.build(scale=mc["scale"]), grid)
        if len(cas) != len(c["series"]["time"]) or np.max(np.abs(cas["time"] - c["series"]["time"])) > 1e-9:
            raise RuntimeError("linkage FMU and CasADi grids differ")
        dev = {k: float(np.max(np.abs(c["series"][k] - cas[k])) / np.max(np.abs(cas[k]))) for k in LENGTH_OUTPUTS}
        k = max(dev, key=dev.get)
        out.append({"key": mc["key"], "scale": mc["scale"], "max_rel_deviation": dev[k], "worst_output": k,
                    "tip_speed_start_mm_s_casadi": 1e3 * float(cas["V3"][0]),
                    "tip_speed_end_mm_s_casadi": 1e3 * float(cas["V3"][-1])})
    return out
