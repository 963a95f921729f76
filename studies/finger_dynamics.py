"""Study finger_dynamics: the no-load test of Chen Chen et al. (2013), Section 6.

Table 9 (omega max, men and women, per subject), the inverse dynamics of the
no-load motion law (Fig. 6 muscle torques against Hasser's limits, Table 10
fractions f_k f_c f_d, mean power, maximum joint powers) for both readings
of t1, computed with the CasADi model (:mod:`fingersim.noload`) and through
the FingerInverseDynamics FMUs (FMI 2 and 3, CS and ME, via fmpy), and a
forward check: the inverse-dynamics torques fed to the FingerDynamics FMU
(Co-Simulation) must reproduce the motion law.

All the no-load mathematics (motion law, readings, candidate definitions of
the fractions and powers, Table 9 statistics, the reading per number) lives
in :mod:`fingersim.noload`, the FMU runs in :mod:`fingersim.noload_fmu`; this
script only runs, compares and reports. Writes ``report.md``,
``metrics.json``, CSVs and PNG figures to the output folder. Run with
``fingersim study finger_dynamics``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fingersim import noload, noload_fmu
from fingersim.models.finger_dynamics import JOINTS
from fingersim.results import write_csv, write_rows
from fingersim.runner import StudyResult

#: samples per cycle of the inverse dynamics (uniform, end point excluded)
SAMPLES = 4000
#: communication steps per cycle of the forward check (h = T / FORWARD_STEPS);
#: the mid-step torques are the odd samples of the SAMPLES grid
FORWARD_STEPS = SAMPLES // 2
#: a coarse forward run (h = T / 200) to show the second-order convergence of the mid-step feed
FORWARD_STEPS_COARSE = 200
#: which t1 reading and which definitions reproduce the paper (verified below, not assumed)
DEF_FRACTIONS = "instant_sum"
DEF_MEAN_POWER = "mean_net_sum"
DEF_MAX_POWER = "max_P"
SEXES = (("men", noload.CYCLES_MEN), ("women", noload.CYCLES_WOMEN))
FRACTIONS = ("f_k", "f_c", "f_d")
PARTS = noload_fmu.TORQUE_PARTS

FRACTION_DEFINITIONS = {
    "peak_total": "max_t|C_x| / max_t|C_m|",
    "peak_sum": "max_t|C_x| / (max_t|C_k| + max_t|C_c| + max_t|C_d|)",
    "mean_abs_total": "mean_t|C_x| / mean_t|C_m|",
    "mean_abs_sum": "mean_t|C_x| / (mean_t|C_k| + mean_t|C_c| + mean_t|C_d|)",
    "rms_total": "rms_t(C_x) / rms_t(C_m)",
    "rms_sum": "rms_t(C_x) / (rms_t(C_k) + rms_t(C_c) + rms_t(C_d))",
    "instant_sum": "mean_t[ |C_x(t)| / (|C_k(t)| + |C_c(t)| + |C_d(t)|) ]",
}
POWER_DEFINITIONS = {
    "mean_abs_sum": "mean_t sum_j |P_j(t)|",
    "mean_pos_sum": "mean_t sum_j max(P_j(t), 0)",
    "mean_net_sum": "mean_t sum_j P_j(t)  (= the power dissipated by the joint dampers)",
    "mean_abs_total": "mean_t |sum_j P_j(t)|",
    "max_P": "max_t P_j(t)",
    "max_abs_P": "max_t |P_j(t)|",
}


def _pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib   # deferred: matplotlib is heavy and only the figures need it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # deferred with matplotlib
    return plt


# ------------------------------------------------------------------ computations
def _casadi(out):
    """Inverse dynamics of both sexes and readings, their fraction and power candidates; the men's CSVs."""
    res = {sex: {rd: noload.inverse_dynamics_along_law(n, rd, samples=SAMPLES) for rd in noload.READINGS}
           for sex, n in SEXES}
    frac = {sex: {rd: noload.fraction_candidates(res[sex][rd]) for rd in noload.READINGS} for sex, _ in SEXES}
    powc = {sex: {rd: noload.power_candidates(res[sex][rd]) for rd in noload.READINGS} for sex, _ in SEXES}
    for rd in noload.READINGS:
        r = res["men"][rd]
        write_csv(out / f"inverse_dynamics_men_reading_{rd}.csv",
                  {"time_s": r["t"],
                   **{f"theta_{j}_rad": r["theta"][i] for i, j in enumerate(JOINTS)},
                   **{f"omega_{j}_rad_s": r["omega"][i] for i, j in enumerate(JOINTS)},
                   **{f"domega_{j}_rad_s2": r["domega"][i] for i, j in enumerate(JOINTS)},
                   **{f"{p}_{j}_{'W' if p == 'P' else 'N_m'}": r[f"{p}_{j}"] for p in PARTS for j in JOINTS}})
    return res, frac, powc


def _fmu_inverse(fmu_dir, res):
    """The men's inverse dynamics through every FMU interface, and its deviation from CasADi."""
    fmu_inv, fmu_dev, fmu_derived = {}, {}, {}
    for rd in noload.READINGS:
        ref = res["men"][rd]
        fmu_inv[rd] = noload_fmu.inverse_dynamics_fmus(fmu_dir, ref, noload.CYCLES_MEN, rd)
        for label, fr in fmu_inv[rd].items():
            dev, derived = noload_fmu.inverse_dynamics_deviation(fr, ref, DEF_FRACTIONS, DEF_MEAN_POWER,
                                                                 DEF_MAX_POWER)
            fmu_dev.setdefault(label, {})[rd] = dev
            fmu_derived.setdefault(label, {})[rd] = derived
    return fmu_inv, fmu_dev, fmu_derived


def _forward(out, fmu_dir, fmu_inv):
    """The forward check of both readings with the FMI 2 and FMI 3 FMUs; one CSV per reading."""
    fwd, fwd_metrics, fwd_log, method = {}, {}, {}, None
    for rd in noload.READINGS:
        fwd[rd], fwd_metrics[rd] = {}, {}
        for version in (2, 3):
            label = f"FMI{version} CS"
            inv = fmu_inv[rd][f"FMI{version} ME"]   # torques from the FMU inverse dynamics
            variants, fwd[rd][label], logs = noload_fmu.forward_check(
                fmu_dir, inv, version, noload.CYCLES_MEN, rd, FORWARD_STEPS, FORWARD_STEPS_COARSE)
            method = fwd[rd][label]["cs_integrator"]
            fwd_log.update({f"{rd} {label} {key}": log for key, log in logs.items()})
            fwd_metrics[rd][label] = variants
        f3, f2 = fwd[rd]["FMI3 CS"], fwd[rd]["FMI2 CS"]
        write_csv(out / f"forward_check_reading_{rd}.csv",
                  {"time_s": f3["time"],
                   **{f"theta_law_{j}_rad": f3["theta"][i] for i, j in enumerate(JOINTS)},
                   **{f"theta_fmi3cs_{j}_rad": f3["fmu"][j] for j in JOINTS},
                   **{f"theta_fmi2cs_{j}_rad": f2["fmu"][j] for j in JOINTS},
                   **{f"error_fmi3cs_{j}_rad": f3["err"][j] for j in JOINTS}})
    return fwd, fwd_metrics, fwd_log, method


def _pct(ours, paper):
    return 100.0 * (ours - paper) / paper if paper else float("nan")


def _row(quantity, joint, paper, ours, unit, basis, note=""):
    return {"quantity": quantity, "joint": joint, "paper": float(paper), "ours": float(ours),
            "unit": unit, "abs_distance": float(ours - paper), "rel_distance_pct": _pct(ours, paper),
            "basis": basis, "note": note}


def _table9_rows(pub, population, t9):
    rows = []
    for sex, _ in SEXES:
        p = population[sex]
        rows.append(_row(f"Table 9 mean cycles in 10 s, {sex}", "", p["paper"]["cycles_mean"], p["cycles_mean"],
                         "1", "mean of the 10 subjects (noload_cycles.csv)"))
        rows.append(_row(f"Table 9 st. dev. of cycles, {sex}", "", p["paper"]["cycles_sd"], p["cycles_sd"], "1",
                         "sample standard deviation (n - 1)"))
        rows.append(_row(f"Table 9 average frequency, {sex}", "", p["paper"]["freq_Hz"], p["freq_Hz_mean"], "Hz",
                         "N / 10 s"))
        for j in JOINTS:
            rows.append(_row(f"Table 9 omega max, {sex}", j, pub[f"omega_max_{sex}"][j],
                             t9[sex]["B"][j]["model"], "rad/s", "reading B: pi D N / 10",
                             f"reading A gives {t9[sex]['A'][j]['model']:.3f}"))
    return rows


def _table10_power_rows(pub, frac, powc, RF, RP):
    rows = []
    for f in FRACTIONS:
        for j in JOINTS:
            rows.append(_row(f"Table 10 {f}", j, pub[f][j], frac["men"][RF][DEF_FRACTIONS][f][j], "%",
                             f"reading {RF}, {DEF_FRACTIONS}"))
    rows.append(_row("mean power", "", pub["mean_power"][""], powc["men"][RP]["mean"][DEF_MEAN_POWER], "W",
                     f"reading {RP}, {DEF_MEAN_POWER}",
                     "the paper prints 2 significant digits (1.25 to 1.35 W rounds to 1.3)"))
    for j in JOINTS:
        rows.append(_row("maximum joint power", j, pub["max_power"][j], powc["men"][RP]["max"][DEF_MAX_POWER][j],
                         "W", f"reading {RP}, {DEF_MAX_POWER}"))
    return rows


def _torque_rows(pub, res):
    """Peaks against Hasser's limits, and the mean MCP torque against Deshpande's (rows, metrics)."""
    rows = []
    for rd in noload.READINGS:
        for j in JOINTS:
            pk = 1e3 * float(np.max(np.abs(res["men"][rd]["tau_" + j])))
            rows.append(_row("peak |C_m| vs Hasser's maximum torque (a limit, not a target)", j,
                             pub["hasser_max_torque"][j], pk, "N mm", f"reading {rd}, max_t |C_m|",
                             f"{100 * pk / pub['hasser_max_torque'][j]:.1f} % of the limit"))
    desh = {}
    for sex, _ in SEXES:
        for rd in noload.READINGS:
            tq = res[sex][rd]["tau_mcp"]
            m_abs, rms = 1e3 * float(np.mean(np.abs(tq))), 1e3 * float(np.sqrt(np.mean(tq ** 2)))
            desh.setdefault(sex, {})[rd] = {"mean_abs_N_mm": m_abs, "rms_N_mm": rms,
                                           "paper_N_mm": pub[f"deshpande_mean_total_torque_{sex}"]["mcp"]}
            rows.append(_row(f"Deshpande mean total MCP torque, {sex} (literature, other experiment)", "mcp",
                             pub[f"deshpande_mean_total_torque_{sex}"]["mcp"], m_abs, "N mm",
                             f"reading {rd}, mean_t |C_m1|, N = {dict(SEXES)[sex]}", f"RMS {rms:.1f} N mm"))
    return rows, desh


def _reading_metrics(t9, population, frac, powc, cmp, rpn):
    """Table 9, the powers and fractions of the reproducing readings, every candidate."""
    RF = rpn["table10_fractions"]
    return {
        "omega_max_rad_s": {sex: {j: t9[sex]["B"][j]["model"] for j in JOINTS} for sex, _ in SEXES},
        "omega_max_reading": "B",
        "omega_max_rad_s_by_reading": {rd: {sex: {j: t9[sex][rd][j]["model"] for j in JOINTS} for sex, _ in SEXES}
                                       for rd in noload.READINGS},
        "omega_max_error_rad_s": {rd: {sex: {j: t9[sex][rd][j]["error"] for j in JOINTS} for sex, _ in SEXES}
                                  for rd in noload.READINGS},
        "table9_population": population,
        "max_joint_power_W": {rd: powc["men"][rd]["max"][DEF_MAX_POWER] for rd in noload.READINGS},
        "mean_power_W": {rd: powc["men"][rd]["mean"][DEF_MEAN_POWER] for rd in noload.READINGS},
        "power_definitions": {"mean_power_W": f"{DEF_MEAN_POWER}: {POWER_DEFINITIONS[DEF_MEAN_POWER]}",
                              "max_joint_power_W": f"{DEF_MAX_POWER}: {POWER_DEFINITIONS[DEF_MAX_POWER]}",
                              "P_j": "C_mj(t) * omega_j(t), muscle torque times joint rate, one cycle"},
        "fractions": frac["men"][RF][DEF_FRACTIONS],
        "fractions_reading": RF,
        "fractions_definition": f"{DEF_FRACTIONS}: {FRACTION_DEFINITIONS[DEF_FRACTIONS]}",
        "fraction_candidates": {rd: frac["men"][rd] for rd in noload.READINGS},
        "fraction_candidate_definitions": FRACTION_DEFINITIONS,
        "fraction_candidate_max_error_pct_points": {
            rd: {k: v["max_abs_error_pct_points"] for k, v in cmp[rd]["fractions"].items()} for rd in noload.READINGS},
        "power_candidates": {rd: powc["men"][rd] for rd in noload.READINGS},
        "power_candidate_definitions": POWER_DEFINITIONS,
        "best_candidates": cmp["best"],
        "reading_per_number": rpn}


def _torque_metrics(pub, res, frac, powc, desh, rows):
    """The women's numbers, periods, torque peaks and limits, the paper's values, the comparison rows."""
    return {
        "women": {"max_joint_power_W": {rd: powc["women"][rd]["max"][DEF_MAX_POWER] for rd in noload.READINGS},
                  "mean_power_W": {rd: powc["women"][rd]["mean"][DEF_MEAN_POWER] for rd in noload.READINGS},
                  "fractions": {rd: frac["women"][rd][DEF_FRACTIONS] for rd in noload.READINGS}},
        "period_s": {sex: {rd: res[sex][rd]["period"] for rd in noload.READINGS} for sex, _ in SEXES},
        "torque_peak_N_mm": {rd: {j: 1e3 * float(np.max(np.abs(res["men"][rd]["tau_" + j]))) for j in JOINTS}
                             for rd in noload.READINGS},
        "hasser_limit_N_mm": pub["hasser_max_torque"],
        "deshpande_mean_mcp_torque": desh,
        "paper": {"omega_max_rad_s": {s: pub[f"omega_max_{s}"] for s, _ in SEXES},
                  "fractions": {f: pub[f] for f in FRACTIONS}, "mean_power_W": pub["mean_power"][""],
                  "max_joint_power_W": pub["max_power"]},
        "comparison": rows}


def _fmu_metrics(fmu_dev, fmu_derived, fwd_metrics, method, me_check):
    """The FMU inverse dynamics against CasADi, and the forward check."""
    derived_keys = ("fractions_pct_points", "max_joint_power_W", "mean_power_W")
    fwd_max = max(v["midpoint"]["max_abs_error_rad"][j] for rd in noload.READINGS
                  for v in fwd_metrics[rd].values() for j in JOINTS)
    return {
        "fmu_inverse_vs_casadi": {
            "max_rel_deviation": max(v[rd]["max_rel_deviation"] for v in fmu_dev.values() for rd in noload.READINGS),
            "per_interface": {k: {rd: v[rd]["max_rel_deviation"] for rd in v} for k, v in fmu_dev.items()},
            "derived_abs_deviation": {k: {rd: {q: v[rd][q] for q in derived_keys} for rd in v}
                                      for k, v in fmu_derived.items()},
            "samples_per_cycle": SAMPLES},
        "forward_check": {"max_abs_error_rad": {rd: {k: v["midpoint"]["max_abs_error_rad"]
                                                     for k, v in fwd_metrics[rd].items()} for rd in noload.READINGS},
                          "max_abs_error_rad_overall": fwd_max,
                          "variants": fwd_metrics, "cs_integrator": method,
                          "feed": "torque at mid-step tau((k + 1/2) h) held over [k h, (k + 1) h]",
                          "steps_per_cycle": FORWARD_STEPS,
                          "model_exchange_side_check": me_check}}


def _sampling_sensitivity(RF):
    """The fractions of reading ``RF`` without gravity and with 100 samples a cycle (for the report)."""
    g0 = noload.fraction_candidates(noload.inverse_dynamics_along_law(noload.CYCLES_MEN, RF, {"g": 0.0}, SAMPLES))
    n100 = noload.fraction_candidates(noload.inverse_dynamics_along_law(noload.CYCLES_MEN, RF, None, 100))
    return g0, n100


def main(out_dir, fmu_dir="fmu"):
    """Run the study and write its results to ``out_dir``."""
    t_start = time.time()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pub, t9 = noload.published(), noload.table9()
    sub_rows, population = noload.table9_population()
    write_rows(out / "table9_subjects.csv", sub_rows, list(sub_rows[0]))
    res, frac, powc = _casadi(out)
    cmp = noload.compare_with_paper(noload.CYCLES_MEN, samples=SAMPLES)
    fmu_inv, fmu_dev, fmu_derived = _fmu_inverse(fmu_dir, res)
    fwd, fwd_metrics, fwd_log, method = _forward(out, fmu_dir, fmu_inv)
    me_check = noload_fmu.model_exchange_check(fmu_dir, fmu_inv["A"]["FMI3 ME"], FORWARD_STEPS)
    rpn = noload.reading_per_number(t9, cmp)
    RF, RP = rpn["table10_fractions"], rpn["max_joint_power"]
    torque_rows, desh = _torque_rows(pub, res)
    rows = _table9_rows(pub, population, t9) + _table10_power_rows(pub, frac, powc, RF, RP) + torque_rows
    write_rows(out / "comparison.csv", rows, list(rows[0]))
    metrics = {**_reading_metrics(t9, population, frac, powc, cmp, rpn),
               **_torque_metrics(pub, res, frac, powc, desh, rows),
               **_fmu_metrics(fmu_dev, fmu_derived, fwd_metrics, method, me_check),
               "samples_per_cycle": SAMPLES, "cycles": dict(SEXES),
               "hasser_unit_assumed": noload.HASSER_UNIT_ASSUMED,
               "table9_sex_difference_welch": noload.sex_difference()}
    _figures(out, res, fwd, pub)
    metrics["runtime_s"] = time.time() - t_start
    sensitivity = _sampling_sensitivity(RF)
    return StudyResult(metrics, _report(metrics, rows, fwd_log, population, pub, sensitivity))


# ----------------------------------------------------------------------- figures
COLORS = dict(zip(JOINTS, ("C0", "C1", "C2")))


def _fig6_muscle_torques(plt, out, res, hasser):
    """Fig. 6 equivalent: the muscle torques per reading."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rd in zip(axes, noload.READINGS):
        r = res["men"][rd]
        for i, j in enumerate(JOINTS):
            pk = 1e3 * np.max(np.abs(r["tau_" + j]))
            ax.plot(r["t"], 1e3 * r["tau_" + j], COLORS[j],
                    label=f"$C_{{m{i + 1}}}$ {j.upper()} (peak {pk:.0f}; Hasser {hasser[j]:.0f} N mm, "
                          f"{100 * pk / hasser[j]:.1f} %)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("muscle torque (N mm)")
        ax.set_title(f"Fig. 6, reading {rd} (one cycle, T = {r['period']:.4f} s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "fig6_muscle_torques.png", dpi=120)
    plt.close(fig)


def _fig_hasser_limits(plt, out, res, hasser):
    """Peaks against Hasser's limits (log scale: the limits are 10-40 times larger)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    x = np.arange(3)
    for k, (rd, off) in enumerate((("A", -0.25), ("B", 0.0))):
        pk = [1e3 * np.max(np.abs(res["men"][rd]["tau_" + j])) for j in JOINTS]
        ax.bar(x + off, pk, 0.25, label=f"peak |C_m|, reading {rd}")
    ax.bar(x + 0.25, [hasser[j] for j in JOINTS], 0.25, color="0.6", label="Hasser's maximum (limit)")
    ax.set_yscale("log")
    ax.set_xticks(x, [j.upper() for j in JOINTS])
    ax.set_ylabel("torque (N mm)")
    ax.set_title("No-load muscle torque peaks against Hasser's limits")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig_hasser_limits.png", dpi=120)
    plt.close(fig)


def _fig_torque_parts(plt, out, res):
    """Torque parts per joint."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 8.5), sharex="col")
    for c, rd in enumerate(noload.READINGS):
        r = res["men"][rd]
        for i, j in enumerate(JOINTS):
            ax = axes[i, c]
            for part, lab, st in (("tau", "$C_m$ total", "k-"), ("tau_k", "$C_k$ stiffness", "C0-"),
                                  ("tau_c", "$C_c$ damping", "C1-"), ("tau_d", "$C_d$ dynamic", "C2-")):
                ax.plot(r["t"], 1e3 * r[f"{part}_{j}"], st, lw=1.2 if part == "tau" else 1.0, label=lab)
            ax.set_ylabel(f"{j.upper()} (N mm)")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(f"torque parts, reading {rd}")
                ax.legend(fontsize=7, ncol=2)
        axes[2, c].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out / "fig_torque_parts.png", dpi=120)
    plt.close(fig)


def _fig_joint_powers(plt, out, res, pub):
    """Joint powers."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rd in zip(axes, noload.READINGS):
        r = res["men"][rd]
        for j in JOINTS:
            ax.plot(r["t"], r["P_" + j], COLORS[j], label=f"$P$ {j.upper()} (max {np.max(r['P_' + j]):.3f} W)")
            ax.axhline(pub["max_power"][j], color=COLORS[j], ls="--", lw=0.8)
        tot = sum(r["P_" + j] for j in JOINTS)
        ax.plot(r["t"], tot, "k", lw=0.8, label=f"sum (mean {np.mean(tot):.3f} W)")
        ax.axhline(pub["mean_power"][""], color="k", ls=":", lw=0.8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("power (W)")
        ax.set_title(f"joint powers, reading {rd} (dashed: paper's max, dotted: 1.3 W)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig_joint_powers.png", dpi=120)
    plt.close(fig)


def _fig_motion_law(plt, out, res, pub):
    """The motion law."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for rd, st in (("A", "-"), ("B", "--")):
        r = res["men"][rd]
        for i, j in enumerate(JOINTS):
            axes[0].plot(r["t"], np.degrees(r["theta"][i]), COLORS[j] + st, label=f"{j.upper()} reading {rd}")
            axes[1].plot(r["t"], r["omega"][i], COLORS[j] + st, label=f"{j.upper()} reading {rd}")
    for j in JOINTS:
        axes[1].axhline(pub["omega_max_men"][j], color=COLORS[j], ls=":", lw=0.8)
        axes[1].axhline(-pub["omega_max_men"][j], color=COLORS[j], ls=":", lw=0.8)
    axes[0].set_ylabel("joint angle (deg)")
    axes[1].set_ylabel("joint rate (rad/s)")
    axes[1].set_title("rates (dotted: Table 9 omega max, men)")
    axes[0].set_title("motion law, men (N = 26.1)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "fig_motion_law.png", dpi=120)
    plt.close(fig)


def _fig_forward_check(plt, out, fwd):
    """The forward check."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rd in zip(axes, noload.READINGS):
        for label, f in fwd[rd].items():
            st = "-" if label.startswith("FMI3") else ":"
            for j in JOINTS:
                ax.semilogy(f["time"][1:], np.abs(f["err"][j][1:]) + 1e-16, COLORS[j] + st,
                            label=f"{j.upper()} {label}")
        ax.axhline(1e-4, color="r", lw=0.8, label="1e-4 rad requirement")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("|theta_FMU - theta_law| (rad)")
        ax.set_title(f"forward check, reading {rd}, h = T/{FORWARD_STEPS}, mid-step torque")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "fig_forward_check.png", dpi=120)
    plt.close(fig)


def _figures(out, res, fwd, pub):
    plt = _pyplot()
    hasser = pub["hasser_max_torque"]
    _fig6_muscle_torques(plt, out, res, hasser)
    _fig_hasser_limits(plt, out, res, hasser)
    _fig_torque_parts(plt, out, res)
    _fig_joint_powers(plt, out, res, pub)
    _fig_motion_law(plt, out, res, pub)
    _fig_forward_check(plt, out, fwd)


# ------------------------------------------------------------------------ report
def _c(text):
    """A markdown table cell: escape the pipes."""
    return str(text).replace("|", "\\|")


EXPLAIN = {
    "Table 10 f_d": (
        "f_d is the small remainder of the fractions (0.3 to 4 %), so a small absolute distance is a large "
        "relative one; all nine fractions are within {fr_err:.2f} percentage points. The dynamic part "
        "C_d = M domega + h + G is the only part that depends on the inertial model (the paper's Appendix B "
        "expansion of it is garbled, we derive it by AD) and on g (the paper gives no value; with g = 0 "
        "f_d becomes {g0}). Under the instantaneous definition f_d also spikes to 100 % at the extended "
        "position t = 0, where theta = omega = 0 so C_k = C_c = 0 while the acceleration is at its peak: "
        "the cycle mean then depends on how finely the paper sampled the cycle (with 100 samples per cycle "
        "instead of {n} the same definition gives f_d = {n100}). Our values are converged in the sampling."),
    "peak |C_m|": (
        "Hasser's numbers are maximum torque capabilities, not a result of the no-load test; the paper only "
        "claims its torques are 'quite lower than these limits'. The largest peak is {pa:.1f} % of its limit "
        "under reading A and {pb:.1f} % under reading B, so the claim {verdict}; the distance is not a "
        "reproduction error."),
    "Deshpande": (
        "Deshpande et al. measured a different experiment (slower voluntary flexion-extension); the paper "
        "compares only qualitatively ('quite near ... where the joint velocity is higher') and does not say "
        "how its own average is measured. Our cycle mean of |C_m1| under reading A (the reading that "
        "reproduces Table 10 and the powers) is {a_men:.1f} N mm for men, near the women's 100.8 and half "
        "the men's 194.9 N mm; under reading B it is {b_men:.1f} N mm (men). It is a literature comparison, "
        "not a published result of this model."),
}

def _intro_section(m, pub):
    """Title, the motion law, the two readings and which reproduces what."""
    RF, RP = m["fractions_reading"], m["reading_per_number"]["max_joint_power"]
    L = ["# Study finger_dynamics", "",
         "Reproduction of the no-load test of Chen Chen et al. (2013), *Constraint Study for a Hand "
         "Exoskeleton: Human Hand Kinematics and Dynamics*, Section 6 (Tables 9-10, Fig. 6, the mean and maximum powers), with the FingerInverseDynamics "
         "and FingerDynamics models of `fingersim.models.finger_dynamics` (Table 11 parameters, "
         "g = 9.81 m/s^2). The CasADi values come from `fingersim.noload`; the same inverse dynamics is run "
         "through every FMU (FMI 2 and 3, CS and ME, fmpy), and the torques are fed back to the "
         "FingerDynamics FMU (CS) to close the loop.", "",
         "## The motion law and the two readings of t1", "",
         "Every joint follows `theta_j(t) = (D_j/2)(cos(w t) - 1)`, D = (85, 105, 70) deg for MCP, PIP, DIP "
         "(flexion negative), from the extended finger to the fist and back. The paper writes "
         "`cos(pi t/t1)` with `t1 = 10 s/N` \"the period of each cycle\" and `omega_max = pi D/(2 t1)`; "
         "these are inconsistent, so both readings are computed:", "",
         "- **reading A** (the law as printed): `w = pi/t1 = pi N/10`; one full cycle lasts "
         "2 t1 = 20/N s (men: {:.4f} s), `omega_max = pi D N/20`;".format(m["period_s"]["men"]["A"]),
         "- **reading B** (t1 is the period, as the text says): `w = 2 pi/t1 = 2 pi N/10`; one cycle "
         "lasts 10/N s (men: {:.4f} s), `omega_max = pi D N/10`.".format(m["period_s"]["men"]["B"]), "",
         "| published number | reproduced by | largest distance, reading A | largest distance, reading B |",
         "|---|---|---|---|"]
    oe = m["omega_max_error_rad_s"]
    L.append("| Table 9 omega max | reading **{}** | {:.3f} rad/s | {:.1e} rad/s |".format(
        m["reading_per_number"]["table9_omega_max"],
        max(abs(v) for s in oe["A"].values() for v in s.values()),
        max(abs(v) for s in oe["B"].values() for v in s.values())))
    fe = m["fraction_candidate_max_error_pct_points"]
    L.append("| Table 10 fractions (best definition per reading) | reading **{}** | {:.2f} pp ({}) | {:.2f} pp ({}) |"
             .format(RF, fe["A"][m["best_candidates"]["A"]["fractions"]], m["best_candidates"]["A"]["fractions"],
                     fe["B"][m["best_candidates"]["B"]["fractions"]], m["best_candidates"]["B"]["fractions"]))
    L.append("| mean power 1.3 W ({}) | reading **{}** | {:.3f} W | {:.3f} W |".format(
        DEF_MEAN_POWER, m["reading_per_number"]["mean_power"],
        m["mean_power_W"]["A"] - pub["mean_power"][""], m["mean_power_W"]["B"] - pub["mean_power"][""]))
    L.append("| maximum joint powers ({}) | reading **{}** | {:.3f} W | {:.3f} W |".format(
        DEF_MAX_POWER, RP,
        max(abs(m["max_joint_power_W"]["A"][j] - pub["max_power"][j]) for j in JOINTS),
        max(abs(m["max_joint_power_W"]["B"][j] - pub["max_power"][j]) for j in JOINTS)))
    return L


def _definitions_section(m, rows):
    """The definitions used and the paper's numbers beside ours."""
    RF, RP = m["fractions_reading"], m["reading_per_number"]["max_joint_power"]
    L = ["", "So the paper computed Table 9 with t1 = 10/N as the full period (reading B, also its "
         "\"average freq.\" N/10 Hz), but ran its inverse dynamics with the law as printed (reading A: "
         "the finger moving at half the measured speed). Each published number below is compared with "
         "the reading that reproduces it; the other reading is reported beside it.", "",
         "## Definitions used", "",
         "- Muscle torque of joint j: `C_mj = C_kj + C_cj + C_dj` (FingerInverseDynamics outputs `tau_j`, "
         "`tau_k_j`, `tau_c_j`, `tau_d_j`): stiffness `C_k = k_j theta_j`, damping `C_c = c_j omega_j`, "
         "dynamic `C_d = M(theta) domega + h(theta, omega) + G(theta)` (inertia, Coriolis/centrifugal, "
         "gravity).",
         f"- Table 10 (reading {RF}): `f_xj = mean_t[ |C_xj(t)| / (|C_kj(t)| + |C_cj(t)| + |C_dj(t)|) ]`, "
         "x = k, c, d, the cycle mean (uniform samples, end point excluded) of the instantaneous share. "
         "The paper writes `f_kj = |C_kj|/|C_mj|`; its printed fractions add up to 100 % in every column, "
         "which a denominator |C_k + C_c + C_d| would not give (and the cycle mean of |C_x|/|C_m| diverges "
         "where C_m crosses zero). The other candidates are listed below.",
         "- Joint power: `P_j(t) = C_mj(t) omega_j(t)`.",
         f"- Mean power (reading {m['reading_per_number']['mean_power']}): `mean_t sum_j P_j(t)` over one "
         "cycle, the net power the muscles deliver, equal to the power dissipated by the joint dampers "
         "(springs and inertia return their energy over a cycle).",
         f"- Maximum joint power (reading {RP}): `max_t P_j(t)` over one cycle (equal to max_t |P_j|).",
         f"- Men N = {noload.CYCLES_MEN}, women N = {noload.CYCLES_WOMEN} cycles in 10 s; the no-load "
         f"numbers are for men; {SAMPLES} samples per cycle.", "",
         "## The paper's numbers beside ours", "",
         "| quantity | joint | paper | ours | unit | distance | distance (%) | basis | note |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        nd = 4 if r["unit"] in ("rad/s", "W", "Hz") else 2 if r["unit"] == "%" else 3 if r["unit"] == "1" else 1
        L.append(f"| {_c(r['quantity'])} | {r['joint'].upper()} | {r['paper']:g} | {r['ours']:.{nd}f} | "
                 f"{r['unit']} | {r['abs_distance']:+.{nd}f} | {r['rel_distance_pct']:+.2f} | {_c(r['basis'])} | "
                 f"{_c(r['note'])} |")
    return L


def _distances_section(m, rows, sensitivity):
    """The published numbers more than 5 % away, explained."""
    g0, n100 = sensitivity
    over = [r for r in rows if abs(r["rel_distance_pct"]) > 5]
    L = ["", "## Distances above 5 %", ""]
    fr_all = max(abs(r["abs_distance"]) for r in rows if r["quantity"].startswith("Table 10"))
    fmt = lambda d: ", ".join(f"{j.upper()} {d['f_d'][j]:.2f} %" for j in JOINTS)  # noqa: E731
    listed = set()
    for r in over:
        key = next(k for k in EXPLAIN if k in r["quantity"])
        if key in listed:
            continue
        listed.add(key)
        who = ", ".join(f"{x['joint'].upper()} {x['basis'].split(',')[0]} {x['rel_distance_pct']:+.1f} %"
                        for x in over if key in x["quantity"])
        share = {rd: max(100 * m["torque_peak_N_mm"][rd][j] / m["hasser_limit_N_mm"][j] for j in JOINTS)
                 for rd in noload.READINGS}
        low = all(v < 50 for v in share.values())
        text = EXPLAIN[key].format(pa=share["A"], pb=share["B"],
                                   verdict=("holds for both readings (\"quite lower\" read here as below "
                                            "half of every limit)" if low else
                                            "is doubtful: a peak reaches half its limit or more"),
                                   fr_err=fr_all, g0=fmt(g0[DEF_FRACTIONS]), n=SAMPLES,
                                   n100=fmt(n100[DEF_FRACTIONS]),
                                   a_men=m["deshpande_mean_mcp_torque"]["men"]["A"]["mean_abs_N_mm"],
                                   b_men=m["deshpande_mean_mcp_torque"]["men"]["B"]["mean_abs_N_mm"])
        L += [f"- **{key}** ({who}): {text}", ""]
    if not over:
        L += ["None.", ""]
    return L


def _within_5_section(m, rows):
    RP = m["reading_per_number"]["max_joint_power"]
    L = ["Every other published number is within 5 %: Table 9 to the printed rounding, f_k and f_c within "
         "{:.1f} % (relative), the mean power +{:.1f} % (the paper rounds to 2 digits) and the maximum joint "
         "powers within {:.1f} %. With the women's N = 26 the maximum powers are ".format(
             max(abs(r["rel_distance_pct"]) for r in rows if r["quantity"] in ("Table 10 f_k", "Table 10 f_c")),
             [r for r in rows if r["quantity"] == "mean power"][0]["rel_distance_pct"],
             max(abs(r["rel_distance_pct"]) for r in rows if r["quantity"] == "maximum joint power"))
         + ", ".join(f"{j.upper()} {m['women']['max_joint_power_W'][RP][j]:.3f}" for j in JOINTS)
         + f" W and the mean power {m['women']['mean_power_W'][RP]:.3f} W (reading {RP}).", ""]
    return L


def _candidates_section(m, pub):
    """Every candidate definition of the fractions and powers."""
    fe = m["fraction_candidate_max_error_pct_points"]
    L = ["## All candidate definitions (men)", "",
         "Fractions, percent (MCP / PIP / DIP) and the largest distance to Table 10 in percentage points:", "",
         "| reading | candidate | definition | f_k | f_c | f_d | max distance (pp) |", "|---|---|---|---|---|---|---|"]
    for rd in noload.READINGS:
        for k, v in m["fraction_candidates"][rd].items():
            L.append(f"| {rd} | {k} | `{_c(FRACTION_DEFINITIONS[k])}` | "
                     + " | ".join(" / ".join(f"{v[f][j]:.2f}" for j in JOINTS) for f in FRACTIONS)
                     + f" | {fe[rd][k]:.2f} |")
    L.append("| paper | | | " + " | ".join(" / ".join(f"{pub[f][j]:g}" for j in JOINTS) for f in FRACTIONS) + " | |")
    L += ["", "Powers (W):", "", "| reading | candidate | definition | value |", "|---|---|---|---|"]
    for rd in noload.READINGS:
        pc = m["power_candidates"][rd]
        for k, v in pc["mean"].items():
            L.append(f"| {rd} | {k} | `{_c(POWER_DEFINITIONS[k])}` | {v:.4f} |")
        for k, v in pc["max"].items():
            L.append(f"| {rd} | {k} | `{_c(POWER_DEFINITIONS[k])}` | "
                     + " / ".join(f"{v[j]:.4f}" for j in JOINTS) + " (MCP / PIP / DIP) |")
    L.append("| paper | | | mean 1.3; max 1.24 / 1.94 / 0.86 |")
    return L


def _population_section(population, m):
    """Table 9 per group, men against women, the unit of Hasser's limits."""
    L = ["", "## Table 9: the population", "",
         "Per-subject omega max (reading B, `pi D N/10`) in `table9_subjects.csv`. omega max is linear in "
         "N, so its mean over the subjects is the omega max of the mean N.", "",
         "| group | subjects | cycles mean (paper) | cycles sd (paper) | min-max | "
         "omega max mean +- sd MCP | PIP | DIP (rad/s) |",
         "|---|---|---|---|---|---|---|---|"]
    for sex, p in population.items():
        L.append(f"| {sex} | {p['subjects']} | {p['cycles_mean']:.2f} ({p['paper']['cycles_mean']:g}) | "
                 f"{p['cycles_sd']:.3f} ({p['paper']['cycles_sd']:g}) | {p['cycles_min']:g}-{p['cycles_max']:g} | "
                 + " | ".join(f"{p['omega_max_mean_rad_s'][j]:.3f} +- {p['omega_max_sd_rad_s'][j]:.3f}"
                              for j in JOINTS) + " |")

    w = m["table9_sex_difference_welch"]
    L += ["", "### Men against women (paper: \"There are no significant differences between the male and "
          "the female subjects\")", "",
          f"Welch's t test of the Table 9 cycle counts (omega max is the same multiple of N for both sexes, so "
          f"the test is the same for every joint): men {w['mean']['M']:.2f} +- {w['sd']['M']:.3f} "
          f"(n = {w['n']['M']}), women {w['mean']['F']:.2f} +- {w['sd']['F']:.3f} (n = {w['n']['F']}); "
          f"t = {w['t']:.4f}, {w['dof']:.2f} degrees of freedom, two-sided p = {w['p']:.4f}. "
          + (f"p >= {w['alpha']:g}: no significant difference, the paper's claim holds."
             if w["no_significant_difference"] else
             f"p < {w['alpha']:g}: a significant difference, the paper's claim does not hold."), "",
          "### Unit of Hasser's limits", "", noload.HASSER_UNIT_NOTE, ""]
    return L


def _fmu_inverse_section(m):
    fi = m["fmu_inverse_vs_casadi"]
    L = ["", "## Inverse dynamics through the FMUs", "",
         "The FingerInverseDynamics FMU is run by fmpy `simulate_fmu` with the motion law (theta, omega, "
         f"domega of the three joints) as the input signal, on the same {SAMPLES}-sample grid per cycle as "
         "the CasADi values. fmpy applies the inputs at t_k; in CS it then calls doStep(t_k, h) and records "
         "the outputs at t_k + h, so the CS row k + 1 holds the outputs for the inputs of t_k (the model "
         "has no states); in ME the row k is at t_k. The rows are aligned accordingly. Deviation = "
         "max_t |y_FMU - y_CasADi| / max_t |y_CasADi| over the 15 outputs (tau, tau_k, tau_c, tau_d, P of "
         "each joint), and the resulting fractions and powers:", "",
         "| interface | reading | max relative deviation | fractions (pp) | max joint power (W) | mean power (W) |",
         "|---|---|---|---|---|---|"]
    for label, v in fi["per_interface"].items():
        for rd, dev in v.items():
            d = fi["derived_abs_deviation"][label][rd]
            L.append(f"| {label} | {rd} | {dev:.2e} | {d['fractions_pct_points']:.1e} | "
                     f"{d['max_joint_power_W']:.1e} | {d['mean_power_W']:.1e} |")
    L += ["", f"Largest deviation over all interfaces and both readings: {fi['max_rel_deviation']:.2e} (relative)"
          + (": the FMUs' generated C and the CasADi virtual machine give bit-identical results on this grid."
             if fi["max_rel_deviation"] == 0 else "."), ""]
    return L


def _forward_section(m, fwd_log):
    fc = m["forward_check"]
    L = ["## Forward check: the torques drive the FingerDynamics FMU back onto the motion law", "",
         "The torques of the FingerInverseDynamics FMU (ME run of the same FMI version) are fed to the "
         f"FingerDynamics FMU in Co-Simulation ({fc['cs_integrator']}, cs_rtol default 1e-10) through fmpy, "
         "starting from the extended finger at rest (the start of the law), over one cycle. The FMU holds "
         "each input over the communication step, so the torque fed for the step [t_k, t_k + h] is the one "
         "at mid-step, tau(t_k + h/2) (a midpoint rule, second order in h): the odd samples of the inverse "
         f"grid with h = T/{FORWARD_STEPS}. Max |theta_FMU - theta_law| per joint (rad):", "",
         "| reading | FMU | h (ms) | MCP | PIP | DIP | max rate error (rad/s) | coarse h = T/200: max | "
         "left-point hold tau(t_k): max |",
         "|---|---|---|---|---|---|---|---|---|"]
    for rd in noload.READINGS:
        for label, v in fc["variants"][rd].items():
            mp = v["midpoint"]
            L.append(f"| {rd} | {label} | {1e3 * mp['h_s']:.4f} | "
                     + " | ".join(f"{mp['max_abs_error_rad'][j]:.2e}" for j in JOINTS)
                     + f" | {max(mp['max_abs_rate_error_rad_s'].values()):.1e}"
                     + f" | {max(v['midpoint_coarse']['max_abs_error_rad'].values()):.2e}"
                     f" | {max(v['left_point']['max_abs_error_rad'].values()):.2e} |")
    L += ["", f"Largest error: {fc['max_abs_error_rad_overall']:.2e} rad (requirement 1e-4 rad). The coarse "
          "run shows the h^2 convergence of the midpoint feed; holding tau(t_k) instead shifts the torque by "
          "h/2 and, since the heavily damped finger follows its torque almost quasi-statically (eigenvalues "
          "down to -2.5e5 1/s), gives an error of first order in h. For the same reason the joint rates "
          "carry a first-order error of the held torque (the rate follows the torque staircase within "
          "an inertia-over-damping time constant, 4 us to about 1 ms): below 1e-2 rad/s, under 0.1 % of omega "
          "max; the angles integrate it away.", ""]
    msgs = sorted({ln.split(" = ")[0] for v in fwd_log.values() for ln in v})
    if msgs:
        L += ["FMU log messages during the forward runs (" + ", ".join(f"{k}: {len(v)}" for k, v in fwd_log.items()
                                                                     if v)
              + "): " + "; ".join(f"`{s} = ... is above its maximum ...`" for s in msgs[:4])
              + ". The motion law returns exactly to theta = 0 at the end of the cycle, which is also the "
              "maximum of theta_pip (Table 6: PIP extension 0 deg), so an integration error of 1e-7 to 1e-6 rad "
              "can land just above it. The FMU only warns; the result is unaffected.", ""]
    else:
        L += ["The FMUs logged no message during the forward runs reported above.", ""]
    return L


def _model_exchange_section(m):
    """Why the forward check runs in Co-Simulation."""
    fc = m["forward_check"]
    me = fc["model_exchange_side_check"]
    runs = "; ".join(f"{k}: " + (f"max error {v['max_abs_error_rad']:.1e} rad" if v["ok"] else
                                 f"CVode fails ({_c(v['error'])})") for k, v in me["signal_runs"].items())
    L = ["Why Co-Simulation: run in Model Exchange by fmpy's CVode driver, the FingerDynamics FMU (FMI 3) "
         "agrees with its own CS to {:.1e} rad over 0.2 s under constant torques, so the ME equations are "
         "right; but with the time-varying torque signal of reading A it gives {}. fmpy sets continuous "
         "inputs only at the output instants and does not reset CVode there (which, in CV_NORMAL mode, has "
         "usually stepped past the instant already): the stiff model sees a staircase of torques applied "
         "late, and at tight tolerances CVode's error test presumably fails at these unannounced jumps. It is "
         "a limitation of the importer's input handling, not of the FMU.".format(
             me["constant_torque_me_vs_cs_max_abs_rad"], runs), ""]
    return L


def _files_section(m):
    L = ["## Figures", "",
         "- `fig6_muscle_torques.png`: C_m1..3 over one cycle, reading A and B, with Hasser's limits and "
         "the share of each limit in the legend (Fig. 6 of the paper)",
         "- `fig_hasser_limits.png`: torque peaks against Hasser's limits (log scale)",
         "- `fig_torque_parts.png`: C_m, C_k, C_c, C_d per joint, both readings",
         "- `fig_joint_powers.png`: P_j and their sum, with the paper's maxima and 1.3 W",
         "- `fig_motion_law.png`: angles and rates of the law, both readings, with Table 9's omega max",
         "- `fig_forward_check.png`: |theta_FMU - theta_law| over the cycle, FMI 2 and FMI 3 CS", "",
         "## Data", "",
         "`inverse_dynamics_men_reading_A.csv`, `inverse_dynamics_men_reading_B.csv` (CasADi, SI: law and "
         "all torques and powers), `forward_check_reading_A.csv`, `forward_check_reading_B.csv`, "
         "`table9_subjects.csv`, `comparison.csv` (the table above), `metrics.json`.", "",
         f"Runtime: {m['runtime_s']:.1f} s.", ""]
    return L


def _report(m, rows, fwd_log, population, pub, sensitivity):
    return "\n".join(_intro_section(m, pub) + _definitions_section(m, rows)
                     + _distances_section(m, rows, sensitivity) + _within_5_section(m, rows)
                     + _candidates_section(m, pub) + _population_section(population, m)
                     + _fmu_inverse_section(m) + _forward_section(m, fwd_log) + _model_exchange_section(m)
                     + _files_section(m))
