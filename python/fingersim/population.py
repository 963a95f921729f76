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
from .timing import load_average, machine_load

__all__ = ["PERCENTILES", "SEXES", "SAMPLES", "LINK_STEP", "LINK_OUTPUTS", "INV_OUTPUTS", "READINGS",
           "linkage_tasks", "noload_tasks", "linkage_task", "noload_task", "inverse_dynamics_fmu",
           "noload_numbers", "hand_parameters", "run_population_sweep", "task_cpu_comparison", "sweep_benchmark"]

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
PARTS = ("tau", "tau_k", "tau_c", "tau_d", "P")
INV_OUTPUTS = tuple(f"{p}_{j}" for p in PARTS for j in JOINTS)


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
