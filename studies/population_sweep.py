"""Study population_sweep: the prosthetic linkage and the no-load finger test over a population of hands.

1. The UnderactuatedFinger FMU (FMI 3 Co-Simulation, the paper's crank run:
   alpha 1.658 -> 0.6988 rad in 2.4 s at constant omega) scaled to the
   DIN 33402-2 middle finger of men and women at the 5/25/50/75/95th
   percentiles (:func:`fingersim.anthropometry.linkage_scale`), checked
   against the exact geometric scaling law (at constant omega every
   position, velocity and acceleration scales with the size).
2. The no-load test of Chen Chen et al. (2013) with the
   FingerInverseDynamics FMU (FMI 3 Co-Simulation, the motion law of
   :mod:`fingersim.noload` as its inputs) for every sex x percentile
   (:func:`fingersim.anthropometry.finger_parameters`, index finger) x
   subject of that sex in Table 9 (each subject's own cycle count N), plus
   the Table 9 mean N per size and the Table 11 reference hand.
3. FMU against CasADi (:func:`fingersim.noload.inverse_dynamics_along_law`)
   for a few hands.

The cases are the tasks of :mod:`fingersim.population`, run by
:func:`fingersim.sweep.run_sweep` through the fast FMU runner: serially and
on a dask.distributed LocalCluster; the study checks both give the same
numbers, reports the speed-up, the cost against the number of tasks
(:func:`fingersim.population.sweep_benchmark`) and the CPU time of a task
against fmpy's ``simulate_fmu`` (:func:`fingersim.population.task_cpu_comparison`).
Writes ``report.md``, ``metrics.json``, the sweeps' folders, CSVs and PNG
figures to the output folder. Run with ``fingersim study population_sweep``.
"""


from __future__ import annotations

import os
import time
from pathlib import Path

from fingersim import noload, population
from fingersim.fmurun import fmu_path
from fingersim.models.finger_dynamics import JOINTS
from fingersim.population import DIST_KEYS, PERCENTILES, READINGS, SAMPLES, SEXES
from fingersim.results import write_csv, write_rows
from fingersim.runner import StudyResult
from fingersim.timing import faster_sentence, load_average, machine_load, speedup_sentences

#: FMI version and interface used for the sweep
FMI_VERSION = 3
INTERFACE = "CoSimulation"
#: the no-load reading for the torques and powers (the paper's, see fingersim.noload) and for the speeds
READING_DYN, READING_SPEED = READINGS
#: the ways the sweep is run and timed: serially in this process, on a LocalCluster
SCHEDULERS = ("serial", "local")
#: numbers of tasks of the cost-growth benchmark (None: every no-load task)
BENCHMARK_SIZES = (8, 16, 32, 64, None)


# --------------------------------------------------------------------------------- main
def main(out_dir, fmu_dir="fmu", workers=None, *, percentiles=PERCENTILES, subjects_per_sex=None,
         schedulers=SCHEDULERS, benchmark_sizes=BENCHMARK_SIZES):
    """Run the study and write its results to ``out_dir``; return the metrics.

    Parameters
    ----------
    out_dir, fmu_dir : path-like
    workers : int, optional
        Worker processes of the LocalCluster (default: the machine's CPU count).
    percentiles : sequence of float
        DIN percentiles of the sweep (default 5, 25, 50, 75, 95).
    subjects_per_sex : int, optional
        Use only the first subjects of each sex in Table 9 (reduced sweep).
    schedulers : sequence of {'serial', 'local'}
        Ways to run the sweep (``fingersim.sweep.run_sweep``); each is timed
        into its own folder ``sweep_<scheduler>/``, all results must be
        identical, and the results of the last one are reported.
    benchmark_sizes : sequence of int or None, optional
        Task counts of :func:`fingersim.population.sweep_benchmark` (None or
        empty: not run).
    """
    t_start = time.time()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workers = int(workers or os.cpu_count() or 1)
    percentiles = tuple(percentiles)
    pub = noload.published()
    hasser = dict(pub["hasser_max_torque"])
    modes = list(schedulers)
    results, timing, identical = _run_schedulers(out, fmu_dir, workers, percentiles, subjects_per_sex, modes)
    link = population.linkage_results(results[modes[-1]]["linkage"])
    dyn = population.noload_results(results[modes[-1]]["noload"])
    bench = population.sweep_benchmark(fmu_dir, workers=workers, sizes=benchmark_sizes,
                                       fmi_version=FMI_VERSION) if benchmark_sizes else None
    timing.update({"tasks": len(link) + len(dyn), "fmu_runs_per_sweep": len(link) + 2 * len(dyn),
                   "task_cpu": population.task_cpu_comparison(fmu_dir, fmi_version=FMI_VERSION),
                   "benchmark": bench})
    picks = population.crosscheck_tasks(population.noload_tasks(percentiles, subjects_per_sex), percentiles)
    fmus = {"FMI3 CS": fmu_path(fmu_dir, "FingerInverseDynamics", FMI_VERSION),
            "FMI2 CS": fmu_path(fmu_dir, "FingerInverseDynamics", 2)}
    xcheck = population.fmu_vs_casadi(picks, fmus, dyn, hasser)
    xcheck["linkage"] = population.linkage_vs_casadi(link[1:], percentiles[len(percentiles) // 2])
    metrics = _metrics(percentiles, link, dyn, xcheck, hasser)
    metrics.update({"schedulers": modes, "schedulers_identical": identical, "timing": timing})
    _write_files(out, link, dyn, xcheck["cases"])
    _figures(out, link[1:], link[0], dyn, hasser, percentiles)
    metrics["runtime_s"] = time.time() - t_start
    return StudyResult(metrics, _report(metrics, pub))


def _run_schedulers(out, fmu_dir, workers, percentiles, subjects_per_sex, modes):
    """Run the sweep with each scheduler into ``sweep_<scheduler>/``; the results must agree bitwise.

    Returns the results per scheduler, the timing metrics of the runs and which agree with the first.
    """
    wall, results = {}, {}
    load_before = load_average()
    for mode in modes:
        t0 = time.perf_counter()
        results[mode] = population.run_population_sweep(
            out / f"sweep_{mode}", fmu_dir, scheduler=None if mode == "local" else mode, workers=workers,
            percentiles=percentiles, subjects_per_sex=subjects_per_sex, restart=True, fmi_version=FMI_VERSION)
        wall[mode] = time.perf_counter() - t0
    load_after = load_average()
    identical = {m: population.sweeps_identical(results[modes[0]], results[m]) for m in modes[1:]}
    if not all(identical.values()):
        raise RuntimeError(f"the schedulers disagree: {identical}")
    timing = {f"{m}_s": wall[m] for m in modes}
    if "serial" in wall:
        for m in modes:
            if m != "serial":
                timing[f"speedup_{m}"] = wall["serial"] / wall[m]
    timing["workers"] = workers
    timing["cpu_count"] = os.cpu_count()
    timing["machine_load"] = machine_load(load_before, load_after, os.cpu_count())
    sp = {m: timing[f"speedup_{m}"] for m in modes if f"speedup_{m}" in timing}
    timing["interpretation"] = (speedup_sentences(sp, workers, timing["machine_load"]["loaded"])
                                + ([faster_sentence({m: wall[m] for m in modes})] if len(modes) > 1 else []))
    return results, timing, identical


def _metrics(percentiles, link, dyn, xcheck, hasser):
    """The study's metrics from the sweep's results and the cross-checks (the timings are added by main)."""
    subj = population.subject_cases(dyn)
    dist, _ = population.noload_distribution(dyn)
    rows = xcheck["cases"]
    return {
        "swept": {"percentiles": list(percentiles), "sexes": [s for s, _ in SEXES],
                  "subjects_per_sex": {name: len({m["subject"] for m in subj if m["sex"] == sex})
                                       for sex, name in SEXES},
                  "linkage_hands": len(link) - 1, "noload_cases": len(dyn),
                  "fmu": f"FMI {FMI_VERSION} {INTERFACE}", "samples_per_cycle": SAMPLES},
        "linkage": {"cases": [c["metrics"] for c in link],
                    "scaling_law": population.scaling_law_deviation(link[1:], link[0])},
        "noload": {"cases": dyn, "distribution": dist,
                   "closest_to_limits": {rd: population.closest_to_limits(dyn, rd) for rd in READINGS},
                   "size_effect_P_lo_to_P_hi_pct": population.size_effect(dyn, percentiles, READING_DYN),
                   "hasser_limit_N_mm": hasser,
                   "reading_torques_powers": READING_DYN, "reading_speeds": READING_SPEED},
        "fmu_vs_casadi": {"cases": rows, "linkage": xcheck["linkage"],
                          "max_rel_deviation_series": max(x["max_rel_deviation_series"] for x in rows),
                          "max_rel_deviation_numbers": max(x["max_rel_deviation_numbers"] for x in rows),
                          "sweep_numbers_max_rel_deviation": xcheck["sweep_numbers_max_rel_deviation"]},
    }


def _write_files(out, link, dyn, xcheck_rows):
    """The CSV files: per hand, the tip speeds, every no-load case, the distribution, the cross-check."""
    link_rows = [c["metrics"] for c in link]
    write_rows(out / "linkage_hands.csv", link_rows, list(link_rows[0]))
    cols = {"time_s": link[0]["series"]["time"]}
    for c in link:
        cols[f"V3_{c['metrics']['key']}_mm_s"] = 1e3 * c["series"]["V3"]
    write_csv(out / "linkage_tip_speed.csv", cols, fmt="%.12g")
    flat = [population.flat_noload_row(m) for m in dyn]
    write_rows(out / "noload_cases.csv", flat, list(flat[0]))
    _, dist_rows = population.noload_distribution(dyn)
    write_rows(out / "noload_distribution.csv", dist_rows, list(dist_rows[0]))
    write_rows(out / "fmu_vs_casadi.csv", xcheck_rows, list(xcheck_rows[0]))


# ------------------------------------------------------------------------------ figures
def _pyplot():
    # deferred: matplotlib is a heavy import, needed only when the figures are drawn
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _colour(cmap, percentile):
    """The colour of a percentile (mid-scale for one off the standard grid)."""
    return cmap(PERCENTILES.index(percentile) / (len(PERCENTILES) - 1) if percentile in PERCENTILES else 0.5)


def _figures(out, link, ref_link, dyn_cases, hasser, percentiles):
    subj = population.subject_cases(dyn_cases)
    _figure_linkage(out, link, ref_link)
    _figure_peak_torque(out, subj, hasser, percentiles)
    _figure_boxplots(out, subj)


def _figure_linkage(out, link, ref_link):
    """Tip speed of every hand and the design run; the tip paths."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("viridis")
    for c in link:
        m = c["metrics"]
        col = _colour(cmap, m["percentile"])
        ls = "-" if m["sex"] == "M" else "--"
        axes[0].plot(c["series"]["time"], 1e3 * c["series"]["V3"], ls, color=col,
                     label=f"{m['sex']} P{m['percentile']} (s = {m['scale']:.4f})")
        axes[1].plot(1e3 * c["series"]["X3"], 1e3 * c["series"]["Y3"], ls, color=col)
    axes[0].plot(ref_link["series"]["time"], 1e3 * ref_link["series"]["V3"], "k:", label="design, 80 mm")
    axes[1].plot(1e3 * ref_link["series"]["X3"], 1e3 * ref_link["series"]["Y3"], "k:")
    axes[0].set_xlabel("time (s)")
    axes[0].set_ylabel("tip speed V3 (mm/s)")
    axes[0].set_title("linkage tip speed, DIN 33402-2 hands (solid men, dashed women)")
    axes[0].legend(fontsize=6, ncol=2)
    axes[1].set_xlabel("X3 (mm)")
    axes[1].set_ylabel("Y3 (mm)")
    axes[1].set_aspect("equal")
    axes[1].set_title("tip paths (A at the origin)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig_linkage_tip_speed.png", dpi=120)
    plt.close(fig)


def _figure_peak_torque(out, subj, hasser, percentiles):
    """Peak torque (% of Hasser's limit) against the subject's cycles, per joint."""
    plt = _pyplot()
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=False)
    for ax, j in zip(axes, JOINTS):
        for sex, mk in (("M", "o"), ("F", "s")):
            for p in percentiles:
                pts = [c for c in subj if c["sex"] == sex and c["percentile"] == p]
                if not pts:
                    continue
                ax.scatter([c["cycles"] + (0.15 if sex == "F" else -0.15) for c in pts],
                           [c[READING_DYN][f"peak_tau_{j}_pct_hasser"] for c in pts], marker=mk, s=18,
                           color=_colour(cmap, p), label=f"{sex} P{p}", alpha=0.8)
        ax.set_xlabel("cycles in 10 s (subject's N, Table 9)")
        ax.set_ylabel(f"peak |C_m| {j.upper()} (% of Hasser's {hasser[j]:g} N mm)")
        ax.set_title(f"{j.upper()}, reading {READING_DYN}")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "fig_peak_torque_vs_cycles.png", dpi=120)
    plt.close(fig)


def _figure_boxplots(out, subj):
    """Box plots per joint and sex: peak torque, max and mean joint power."""
    plt = _pyplot()
    groups = [("peak_tau_{j}_pct_hasser", "peak |C_m| (% of Hasser's limit)"),
              ("max_P_{j}_W", "max joint power max_t P_j (W)"),
              ("mean_P_{j}_W", "mean joint power (W)")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    for ax, (pat, lab) in zip(axes, groups):
        data, labels = [], []
        for j in JOINTS:
            for sex, _ in SEXES:
                data.append([c[READING_DYN][pat.format(j=j)] for c in subj if c["sex"] == sex])
                labels.append(f"{j.upper()}\n{sex}")
        bp = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(labels) + 1), labels)
        for i, b in enumerate(bp["boxes"]):
            b.set_facecolor("C0" if i % 2 == 0 else "C3")
            b.set_alpha(0.5)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[1].set_title(f"no-load test across the population (reading {READING_DYN}; sizes P5-P95 x Table 9 subjects)")
    fig.tight_layout()
    fig.savefig(out / "fig_population_boxplots.png", dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------------------- report
def _report(m, pub):
    return "\n".join(_report_intro(m) + _report_linkage(m) + _report_distribution(m)
                     + _report_noload_findings(m, pub) + _report_crosscheck(m) + _report_runtime(m)
                     + _report_files(m))


def _report_intro(m):
    """The title and what was swept."""
    sw, nl = m["swept"], m["noload"]
    pcts = sw["percentiles"]
    L = ["# Study population_sweep", "",
         "The prosthetic linkage of Soriano-Heras et al. (2024) and the no-load test of Chen Chen et al. "
         "(2013) over a population of hands: men and women at the DIN 33402-2 percentiles "
         + ", ".join(f"P{p:g}" for p in pcts) + f", run through the FMUs ({sw['fmu']}) as independent "
         "sweep tasks on dask.distributed (`fingersim.population`, `fingersim.sweep`).", "",
         "## What was swept and how the models are scaled", "",
         "- **Sizes.** DIN 33402-2 (Soriano-Heras et al. 2024, Table 1) prints the hand dimensions at the 5th, "
         "50th and 95th percentiles only. P25 and P75 are interpolated by `fingersim.anthropometry.din33402` "
         "linearly in the standard-normal quantile z (piecewise between P5-P50 and P50-P95; exact at the printed "
         "points), i.e. as if each dimension were normally distributed between the printed points.",
         "- **Linkage** (`linkage_scale`): every length and pivot coordinate `XA YA XD YD L1 L2 L12 L13 L23` of the "
         "geometry identified from Table 2 times s = DIN middle-finger length / 80 mm (the design length, the "
         "mean of the men's 83 mm and women's 77 mm P50 middle finger); `alpha0` and omega unchanged (the "
         "paper's crank run, 1.658 -> 0.6988 rad in 2.4 s).",
         "- **Finger** (`finger_parameters`, index finger): Table 11 scaled by geometric similarity with "
         "s = DIN index length / 7.2 cm (7.2 cm = mean of the men's and women's P50 index finger, the hand "
         "Table 11 is taken to describe): L_i, b_i, e_i ~ s, m_i ~ s^3 (constant density), I_i ~ s^5 "
         "(Winter 2009, ch. 4: segment mass and radius of gyration in fixed proportion); stiffness k_i and "
         "damping c_i kept at Table 11 (the paper extrapolated them from Hajian and Howe without any size "
         "dependence, and no table gives one); g = 9.81 m/s^2.",
         "- **Speed.** Each subject of Table 9 (`noload_cycles.csv`, 10 men, 10 women) with his or her own cycle "
         "count N. The subjects' hand sizes are not published, so every subject is combined with every size of "
         "the same sex (a full factorial, " + ", ".join(f"{v} {k}" for k, v in sw["subjects_per_sex"].items())
         + " per size); in addition each size at the Table 9 mean N (26.1 men, 26 women) and the Table 11 "
         "reference hand at N = 26.1 (the finger_dynamics study's case).",
         f"- **Readings** (see `fingersim.noload`): torques and powers with reading {nl['reading_torques_powers']} "
         "(w = pi N / 10, the law as printed, which reproduces Table 10 and the powers, as the paper did); "
         f"speeds omega max with reading {nl['reading_speeds']} (pi D N / 10, which reproduces Table 9). The "
         f"reading-B torques and powers (the measured speed) are computed too and reported beside.",
         f"- **Measures** (one cycle, {sw['samples_per_cycle']} samples, as `noload`): peak |C_m| per joint "
         "against Hasser's limits (" + ", ".join(f"{k.upper()} {v:g}" for k, v in nl["hasser_limit_N_mm"].items())
         + " N mm; " + noload.HASSER_UNIT_NOTE + "); mean joint power = cycle mean of P_j = C_mj omega_j; mean power = cycle mean of sum_j P_j "
         "(the paper's 1.3 W); max joint power = max_t P_j (the paper's 1.24, 1.94, 0.86 W).",
         "- The distribution tables weight every (size, subject) pair equally: the five percentiles are a grid "
         "over the population, not a random sample of it, so sd/min/max describe the grid (the spread is "
         "dominated by the subjects' N, see below).", ""]

    return L


def _report_linkage(m):
    """Section 1: the linkage table and the scaling-law check."""
    lk = m["linkage"]
    law = lk["scaling_law"]
    L = ["## 1. Prosthetic linkage across the population", "",
         "| hand | middle finger (mm) | scale | tip speed start (mm/s) | end (mm/s) | drop (%) | tip path (mm) | "
         "peak tip acceleration (mm/s2) |", "|---|---|---|---|---|---|---|---|"]
    for c in lk["cases"]:
        name = "design (80 mm)" if c["key"] == "design" else f"{'man' if c['sex'] == 'M' else 'woman'} P{c['percentile']:g}"
        L.append(f"| {name} | {c['middle_finger_mm']:.2f} | {c['scale']:.5f} | {c['tip_speed_start_mm_s']:.3f} | "
                 f"{c['tip_speed_end_mm_s']:.3f} | {c['tip_speed_drop_pct']:.3f} | {c['tip_path_length_mm']:.3f} | "
                 f"{c['peak_tip_acceleration_mm_s2']:.3f} |")
    L += ["", "**Scaling-law check.** With every length times s and the same crank law alpha(t), the linkage is "
          "geometrically similar: each position, velocity, acceleration and J3 of the hand must equal s times the "
          "design (80 mm) run, and alpha must be identical, so the drop in percent is the same for every hand. "
          f"Over all {len(lk['cases']) - 1} hands and the 22 length-carrying outputs at every 1 ms sample, "
          f"max_t |y(s) - s y(1)| / max_t |s y(1)| is at most **{law['max_rel_deviation']:.2e}** "
          f"({law['worst_hand']}, {law['worst_output']}); alpha deviates by at most "
          f"{law['alpha_max_abs_deviation_rad']:.1e} rad. The law holds "
          + ("to 1e-9 (the FMU's Newton tolerance reads in metres, 1e-13 m)." if law["max_rel_deviation"] < 1e-9
             else "NOT to 1e-9: see metrics.json.")
          + " The drop is " + (f"{lk['cases'][0]['tip_speed_drop_pct']:.3f} % for every hand"
                               if max(c["tip_speed_drop_pct"] for c in lk["cases"])
                               - min(c["tip_speed_drop_pct"] for c in lk["cases"]) < 1e-6 else "not constant (!)")
          + " (paper: 16.4 %, 40.23 -> 33.63 mm/s for the design hand).", ""]

    return L


def _report_distribution(m):
    """Section 2, first part: the distribution tables per sex."""
    nl = m["noload"]
    pcts = m["swept"]["percentiles"]
    rd, rb = nl["reading_torques_powers"], nl["reading_speeds"]
    L = ["## 2. No-load test across the population", "",
         f"Per sex over the {len(pcts)} sizes x the subjects' N (reading {rd} unless stated; "
         "mean / sd / min / max):", ""]
    labels = {**{f"peak_tau_{j}_N_mm": f"peak abs(C_m) {j.upper()} (N mm)" for j in JOINTS},
              **{f"peak_tau_{j}_pct_hasser": f"peak abs(C_m) {j.upper()} (% of Hasser)" for j in JOINTS},
              **{f"mean_P_{j}_W": f"mean P {j.upper()} (W)" for j in JOINTS},
              "mean_power_W": "mean power sum_j P_j (W)",
              **{f"max_P_{j}_W": f"max P {j.upper()} (W)" for j in JOINTS},
              **{f"omega_max_{j}_rad_s": f"omega max {j.upper()} (rad/s)" for j in JOINTS}}
    for name, d in nl["distribution"].items():
        L += [f"### {name}", "", "| quantity | mean | sd | min | max |", "|---|---|---|---|---|"]
        for q in DIST_KEYS:
            use = rb if q.startswith("omega") else rd
            s = d[use][q]
            tag = f" [reading {use}]" if q.startswith("omega") else ""
            L.append(f"| {labels[q]}{tag} | {s['mean']:.4g} | {s['sd']:.3g} | {s['min']:.4g} | {s['max']:.4g} |")
        s = d[rb]
        L += ["", f"With reading {rb} (the measured speed, twice reading {rd}'s w): peak |C_m| "
              + ", ".join(f"{j.upper()} {s[f'peak_tau_{j}_N_mm']['mean']:.0f} ({s[f'peak_tau_{j}_N_mm']['min']:.0f}-"
                          f"{s[f'peak_tau_{j}_N_mm']['max']:.0f})" for j in JOINTS)
              + " N mm, mean power " + f"{s['mean_power_W']['mean']:.3f} ({s['mean_power_W']['min']:.3f}-"
              f"{s['mean_power_W']['max']:.3f}) W.", ""]
    return L


def _report_noload_findings(m, pub):
    """Section 2, second part: closest to the limits, size against speed, the reference hand."""
    nl = m["noload"]
    pcts = m["swept"]["percentiles"]
    rd = nl["reading_torques_powers"]
    L = ["**Closest to the limits.**"]
    for r, c in nl["closest_to_limits"].items():
        L.append(f"- reading {r}: {'man' if c['sex'] == 'M' else 'woman'} P{c['percentile']:g} with subject "
                 f"{c['subject']}'s N = {c['cycles']:g}: {c['joint'].upper()} peak {c['peak_tau_N_mm']:.1f} N mm = "
                 f"{c['pct_of_limit']:.2f} % of Hasser's limit.")
    L.append("")
    if nl["size_effect_P_lo_to_P_hi_pct"]:
        L += [f"**Size against speed.** At fixed N (the Table 9 mean), going from P{pcts[0]:g} to P{pcts[-1]:g} "
              "changes the numbers by"]
        for name, e in nl["size_effect_P_lo_to_P_hi_pct"].items():
            L.append(f"- {name}: peak |C_m| " + ", ".join(f"{j.upper()} {e[f'peak_tau_{j}_N_mm']:+.2f} %" for j in JOINTS)
                     + "; max P " + ", ".join(f"{j.upper()} {e[f'max_P_{j}_W']:+.2f} %" for j in JOINTS)
                     + f"; mean power {e['mean_power_W']:+.2f} %")
        ns = [c["cycles"] for c in nl["cases"] if c["subject"] not in ("mean", "Table 11")]
        L += ["", "The stiffness and damping torques (k theta, c omega; f_k + f_c = 96 % of C_m at the MCP and over "
              "99 % at PIP and DIP in Table 10) do not depend on the size under these scaling assumptions (k, c "
              "kept); only the dynamic part (inertia ~ s^5, gravity ~ s^4) does, and at the MCP it works against "
              "the stiffness and damping peak, so a larger finger has a slightly *smaller* MCP peak. The mean power "
              "is the damping loss mean_t sum_j c_j omega_j^2: independent of the size and proportional to N^2. "
              f"The population spread of the torques and powers is therefore set by the subjects' speed N "
              f"({min(ns):g} to {max(ns):g} cycles in 10 s), not by the hand size.", ""]
    ref = next((c for c in nl["cases"] if c["key"] == "Table11_mean_men"), None)
    if ref:
        a = ref[rd]
        L += [f"Reference hand (Table 11, N = 26.1, reading {rd}): mean power {a['mean_power_W']:.4f} W (paper 1.3), max "
              "joint power " + ", ".join(f"{a[f'max_P_{j}_W']:.4f}" for j in JOINTS) + " W (paper "
              + ", ".join(f"{pub['max_power'][j]:g}" for j in JOINTS) + "), peak |C_m| "
              + ", ".join(f"{a[f'peak_tau_{j}_N_mm']:.2f}" for j in JOINTS)
              + " N mm: the finger_dynamics study's numbers.", ""]

    return L


def _report_crosscheck(m):
    """Section 3: FMU against CasADi."""
    x = m["fmu_vs_casadi"]
    L = ["## 3. FMU against CasADi", "",
         "For a few hands both readings were evaluated with `noload.inverse_dynamics_along_law` (the CasADi "
         "model) and with the FingerInverseDynamics FMUs (FMI 3 and FMI 2 CS, the CS rows aligned as in the "
         "finger_dynamics study). Deviation of the series: max over the 15 outputs of "
         "max_t |y_FMU - y_CasADi| / max_t |y_CasADi|; of the numbers: max relative difference of the scalar "
         "results above.", "",
         "| case | reading | FMU | series | numbers |", "|---|---|---|---|---|"]
    for c in x["cases"]:
        L.append(f"| {c['key']} | {c['reading']} | {c['fmu']} | {c['max_rel_deviation_series']:.2e} | "
                 f"{c['max_rel_deviation_numbers']:.2e} |")
    L += ["", f"Largest: {x['max_rel_deviation_series']:.2e} (series), {x['max_rel_deviation_numbers']:.2e} (numbers); "
          f"the sweep's own numbers for these hands (computed in the dask workers) differ from CasADi by at most "
          f"{x['sweep_numbers_max_rel_deviation']:.2e}."
          + (" The FMUs' generated C and the CasADi virtual machine evaluate the same expression graph: "
             "bit-identical on this grid." if x["max_rel_deviation_series"] == 0 else ""), ""]
    if x["linkage"]:
        L += ["Linkage FMU (FMI 3 CS) against the CasADi model (`fingersim.simulate`, CVODES and Newton) at 1 ms, "
              "max over the 22 length-carrying outputs of max_t |y_FMU - y_CasADi| / max_t |y_CasADi|: "
              + "; ".join(f"{c['key']} (s = {c['scale']:.4f}) {c['max_rel_deviation']:.1e} ({c['worst_output']}), "
                          f"CasADi tip speed {c['tip_speed_start_mm_s_casadi']:.3f} -> "
                          f"{c['tip_speed_end_mm_s_casadi']:.3f} mm/s" for c in x["linkage"]) + ".", ""]

    return L


def _report_runtime(m):
    """Runtime and parallel speed-up."""
    t = m["timing"]
    L = ["## Runtime and parallel speed-up", "",
         f"{t['tasks']} tasks ({t['fmu_runs_per_sweep']} FMU runs: one linkage run per hand, two inverse-dynamics "
         f"runs per no-load case), run by `fingersim.sweep.run_sweep` serially in this process and on a "
         f"dask.distributed LocalCluster of {t['workers']} single-threaded worker processes, on a machine with "
         f"{t['cpu_count']} CPUs. The FMUs go to the workers once as bytes; every task runs them through the "
         "fast runner (`fingersim.cosim.simulate_cs`) and its row is written to `sweep_<scheduler>/` as it "
         "finishes. The LocalCluster time includes starting the cluster.", "",
         "| scheduler | wall time (s) | speed-up vs serial |", "|---|---|---|"]
    for mode in m["schedulers"]:
        sp = t.get(f"speedup_{mode}", 1.0 if mode == "serial" else None)
        L.append(f"| {mode} | {t[mode + '_s']:.2f} | " + (f"{sp:.2f} |" if sp is not None else "- |"))
    c = t["task_cpu"]
    L += ["", f"**CPU time per task.** One no-load task (the Table 11 hand, readings A and B: two runs of "
          f"{SAMPLES} steps) takes {1e3 * c['fmpy_cpu_s']:.1f} ms of thread CPU time through fmpy's "
          f"`simulate_fmu` (the law as an input signal interpolated by fmpy at every step) and "
          f"{1e3 * c['fast_cpu_s']:.1f} ms through the fast runner: {c['ratio']:.2f}x less, with numbers that "
          f"differ by at most {c['max_rel_difference']:.1e} (relative)."]
    b = t.get("benchmark")
    if b:
        L += ["", "**Cost against the number of tasks** (`fingersim.population.sweep_benchmark`: the first N "
              "no-load tasks, serially and on a LocalCluster started once and warmed up, one after the other; "
              f"starting the cluster took {b['cluster_start_s']:.2f} s):", "",
              "| tasks | serial (s) | LocalCluster (s) | speed-up | CPUs used, serial | CPUs used, LocalCluster |",
              "|---|---|---|---|---|---|"]
        for n in b["sizes"]:
            u = b["cores_used"][n]
            L.append(f"| {n} | {b['serial_s'][n]:.2f} | {b['distributed_s'][n]:.2f} | {b['speedup'][n]:.2f} | "
                     f"{u['serial']:.2f} | {u['distributed']:.2f} |")
        L += ["", "CPUs used: the tasks' thread CPU time summed over the wall time, i.e. how much of the "
              "machine each run got; a speed-up near the worker count needs the workers to get a CPU each."]
        sf, df = b["serial_fit"], b["distributed_fit"]
        if sf["fixed_s"] is not None:
            L += ["", f"Straight lines through these times: serial {sf['fixed_s']:.2f} s + {1e3 * sf['per_task_s']:.1f} ms "
                  f"per task, LocalCluster {df['fixed_s']:.2f} s + {1e3 * df['per_task_s']:.1f} ms per task (the "
                  f"workers' median task CPU time is {1e3 * b['task_cpu_s']:.1f} ms): the cost grows linearly with "
                  f"the number of tasks, and {b['workers']} workers cut the cost per task by "
                  f"{sf['per_task_s'] / df['per_task_s']:.2f}x. {b['machine_load']['sentence']}"]
    L += ["", "What this run measured (the sentences are generated from its timings): "
          + t["machine_load"]["sentence"] + " " + " ".join(t["interpretation"])]
    return L


def _report_files(m):
    """The schedulers' agreement, the runtime, the figures and the data files."""
    L = ["", "All schedulers gave bit-identical results: " + ", ".join(f"{k} = serial: {v}" for k, v in
                                                                        m["schedulers_identical"].items()) + ".",
          "", f"Total runtime of the study: {m['runtime_s']:.1f} s.", "",
          "## Figures", "",
          "- `fig_linkage_tip_speed.png`: tip speed and tip path of every DIN hand",
          "- `fig_peak_torque_vs_cycles.png`: peak |C_m| (% of Hasser's limit) against the subject's N, per size",
          "- `fig_population_boxplots.png`: peak torque, max and mean joint power per joint and sex", "",
          "## Data", "",
          "`linkage_hands.csv` (per hand), `linkage_tip_speed.csv` (V3 of every hand, 1 ms), `noload_cases.csv` "
          "(every case, both readings), `noload_distribution.csv`, `fmu_vs_casadi.csv`, `metrics.json`; "
          "`sweep_<scheduler>/linkage/` and `sweep_<scheduler>/noload/`: each sweep's folder (`results.csv` with "
          "one row per task, `series/` with the linkage runs, `sweep.json`).", ""]
    return L
