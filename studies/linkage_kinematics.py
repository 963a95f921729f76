"""Study linkage_kinematics: reproduce Tables 2-4 and Figs. 7-9 of
Soriano-Heras, Rubio and Barber (2024) with the CasADi model and every FMU.

Writes ``report.md``, ``metrics.json``, CSVs and PNG figures to the output
folder. Run with ``fingersim study linkage_kinematics``. The computations
are those of :mod:`fingersim.linkage_tables` and :mod:`fingersim.models.linkage`.
"""

from __future__ import annotations

import math
from pathlib import Path

from fingersim import linkage_tables as lt
from fingersim.models import linkage
from fingersim.results import write_csv
from fingersim.runner import StudyResult

#: the hands the linkage is scaled to: (sex, label in file names and the report)
DIN_HANDS = (("M", "man"), ("F", "woman"))


def _pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib   # deferred: matplotlib is heavy and only the figures need it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # deferred with matplotlib
    return plt


# ------------------------------------------------------------------ computations
def _source_metrics(results, tables, grid):
    """Per-source table errors (under ``sources`` and again at the top level) and the table values."""
    errors, values = lt.source_errors(results, grid[::100], tables=tables)
    metrics = {"sources": errors}
    metrics.update({src: v for src, v in errors.items()})
    return metrics, values


def _geometry_metrics(tables):
    """The identified and the stated geometry, the loop closure of both, the paper's equations."""
    ident, rms = linkage.identify_geometry(tables[2][1])
    stated = lt.stated_geometry_error()
    m = {"identified_geometry_mm": ident, "identified_geometry_rms_residual_mm": rms,
         "paper_stated_geometry_mm": dict(linkage.PAPER_STATED_GEOMETRY_MM),
         "stated_geometry_max_abs_error_table2_mm": stated["max_abs_error_table2_mm"],
         "stated_geometry_loop_closure": linkage.loop_closure(linkage.PAPER_STATED_GEOMETRY_MM),
         "identified_geometry_loop_closure": linkage.loop_closure(ident),
         "paper_equations_vs_ad": linkage.paper_equation_check(),
         "tip_distance_from_A_at_start_mm": float(math.hypot(tables[2][1]["X3"][0], tables[2][1]["Y3"][0])),
         # the crank angle implied by point 1 of each table row, beside the printed alpha
         "alpha_implied_by_point1_rad": [float(a) for a in lt.implied_crank_angles(tables[2][1], ident)]}
    return m, stated


def _din_scaled(out, grid):
    """The identified linkage scaled to the DIN P50 man and woman: runs (for the figure), summaries, CSVs."""
    scaled, din = {}, {}
    for sex, label in DIN_HANDS:
        s, r, din[label] = lt.din_scaled_run(sex, 50, grid)
        scaled[f"DIN 33402-2 {label} P50 (scale {s:.4f})"] = r
        write_csv(out / f"din_{label}_p50.csv", r, ["time", "alpha", "X3", "Y3", "V3", "A3"])
    return scaled, din


def main(out_dir, fmu_dir="fmu"):
    """Run the study and write its results to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tables = lt.paper_tables()
    grid = lt.paper_grid()
    model = linkage.build()
    results = lt.run_sources(fmu_dir, lt.STEP, model)
    ref = results["CasADi"]
    write_csv(out / "casadi_model.csv", ref, ["time", "alpha"] + [v.name for v in model.outputs])
    metrics, values = _source_metrics(results, tables, grid)
    geometry, stated = _geometry_metrics(tables)
    metrics.update(geometry)
    metrics["tip_speed_mm_s"] = lt.tip_speed_drop(ref)
    metrics["omega_rad_s"] = linkage.OMEGA_PAPER
    metrics["sweep_deg"] = linkage.sweep_degrees()
    scaled, metrics["din_scaled"] = _din_scaled(out, grid)
    _figures(out, ref, tables, scaled)
    return StudyResult(metrics, _report(metrics, tables, values, ref, stated))


# ----------------------------------------------------------------------- figures
def _fig7(plt, out, res, tables):
    """Fig. 7: trajectories of the points, with the linkage drawn at the table instants."""
    times, t2 = tables[2]
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    g = linkage.identified_geometry_mm()
    for p, style in (("1", "C0"), ("2", "C1"), ("3", "C2")):
        ax.plot(res["X" + p] * 1e3, res["Y" + p] * 1e3, style, label=f"point {p} (model)")
        ax.plot(t2["X" + p], t2["Y" + p], style + "o", mfc="none", label=f"point {p} (paper Table 2)")
    for i in lt.sample_indices(res, times):
        X = {k: res[k][i] * 1e3 for k in lt.POINTS}
        ax.plot([0, X["X1"]], [0, X["Y1"]], "k-", lw=0.8)
        ax.plot([g["XD"], X["X2"]], [g["YD"], X["Y2"]], "k-", lw=0.8)
        ax.fill([X["X1"], X["X2"], X["X3"]], [X["Y1"], X["Y2"], X["Y3"]], color="0.8", alpha=0.5)
    ax.plot([0, g["XD"]], [0, g["YD"]], "ks", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_title("Fig. 7: trajectories of points 1, 2, 3 (A at the origin)")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "fig7_trajectories.png", dpi=120)
    plt.close(fig)


def _fig_tip(plt, out, res, tables, number, fname, title, ylab):
    """Figs. 8 and 9: a tip quantity of the model against Table 3 or 4."""
    times, tab = tables[number]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for c, col in zip(lt.TABLE_COLUMNS[number], ("C0", "C1", "C2")):
        ax.plot(res["time"], res[c] * 1e3, col, label=f"{c} (model)")
        ax.plot(times, tab[c], col + "o", mfc="none", label=f"{c} (paper Table {number})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylab)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / fname, dpi=120)
    plt.close(fig)


def _fig_din(plt, out, scaled):
    """The tip speed of the DIN-scaled linkages."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, r in scaled.items():
        ax.plot(r["time"], r["V3"] * 1e3, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tip speed V3 (mm/s)")
    ax.set_title("Tip speed of the linkage scaled to DIN 33402-2 fingers")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig_din_scaled_tip_speed.png", dpi=120)
    plt.close(fig)


def _figures(out, res, tables, scaled):
    plt = _pyplot()
    _fig7(plt, out, res, tables)
    _fig_tip(plt, out, res, tables, 3, "fig8_tip_velocity.png", "Fig. 8: velocity of the fingertip (point 3)",
             "mm/s")
    _fig_tip(plt, out, res, tables, 4, "fig9_tip_acceleration.png", "Fig. 9: acceleration of the fingertip",
             "mm/s$^2$")
    _fig_din(plt, out, scaled)


# ------------------------------------------------------------------------ report
def _fmt(x, nd=4):
    return f"{x:.{nd}f}"


def _intro():
    return ["# Study linkage_kinematics", "",
            "Reproduction of the kinematic results of Soriano-Heras, Rubio and Barber (2024), "
            "*Mathematical analysis of underactuated fingers for prosthetic hands*, Tables 2-4 and "
            "Figs. 7-9, with the CasADi model (`fingersim.simulate`, CVODES and Newton) and with "
            "each FMU in each interface through fmpy (CS at a 1 ms communication step; ME with "
            "CVode, rtol 1e-10).", "",
            f"Run: alpha from {linkage.ALPHA0} rad to {linkage.ALPHA_END} rad in {linkage.DURATION} s at "
            f"constant omega = {linkage.OMEGA_PAPER:.7f} rad/s ({linkage.sweep_degrees():.2f} deg sweep), "
            "omega_dot = 0.", ""]


def _stated_note(stated):
    """What simulating the stated dimensions gives (a sentence)."""
    if stated["failure"] is None:
        return (f"Simulated with the stated dimensions, the points miss Table 2 by up to "
                f"{stated['max_abs_error_table2_mm']:.1f} mm.")
    return ("The stated dimensions cannot even be simulated: "
            + ("L12 + L23 = L13, so the 'triangle' 1-2-3 is a straight line, and "
               if stated["collinear_triangle"] else "")
            + "Newton continuation from the Table 2 configuration fails to assemble it "
            + f"({stated['failure'].split('constraint ', 1)[-1]}).")


def _geometry_section(m, stated):
    ident, rms, sg = m["identified_geometry_mm"], m["identified_geometry_rms_residual_mm"], \
        linkage.PAPER_STATED_GEOMETRY_MM
    L = ["## Geometry", "",
         "The dimensions stated in Section 4 of the paper do not reproduce its Table 2. The "
         "distances between the points of Table 2 are constant in time (rigid links), so they "
         "define the geometry that was simulated; A is at the origin. Each length is the "
         "least-squares fit of its five sampled distances, and D the least-squares centre of the "
         "circle traced by point 2.", "",
         "| parameter | stated in the paper (mm) | identified from Table 2 (mm) | RMS residual (mm) |",
         "|---|---|---|---|"]
    for k in linkage.GEOMETRY_NAMES:
        L.append(f"| {k} | {sg[k]:g} | {ident[k]:.4f} | {rms.get(k, float('nan')):.1e} |" if k in rms else
                 f"| {k} | {sg[k]:g} | {ident[k]:.4f} | - |")
    L += ["", "The identified values are, to the print precision of Table 2, D = (-4, 5) mm, "
          "L1 = 48.17, L2 = 60.02, L12 = 19.42, L13 = 34.80, L23 = 15.85 mm: a different (larger) "
          "phalanx triangle and a different pivot offset than the text's L12 = 10, L13 = 20, "
          "L23 = 10 mm and 5/5 mm offset. With the identified geometry the fingertip starts "
          f"{m['tip_distance_from_A_at_start_mm']:.2f} mm from the crank pivot A, the 80 mm base-to-tip length "
          f"the paper designs for; with the stated lengths the tip can be at most L1 + L13 = 70 mm from A. "
          + _stated_note(stated), ""]
    return L


def _stated_reasons_section(m):
    closure, ic, sg = m["stated_geometry_loop_closure"], m["identified_geometry_loop_closure"], \
        linkage.PAPER_STATED_GEOMETRY_MM
    return ["### Why the stated dimensions cannot work", "",
            "Three independent reasons, each enough on its own:", "",
            f"1. **The phalanx is not a triangle**: L12 + L23 - L13 = "
            f"{closure['triangle_defect_L12_plus_L23_minus_L13_mm']:g} mm, so points 1, 2, 3 are collinear.",
            f"2. **The loop A-1-2-D never closes**: point 2 must be L2 = {sg['L2']:g} mm from D and L12 = "
            f"{sg['L12']:g} mm from point 1, which requires "
            f"{closure['lower_bound_L2_minus_L12_mm']:g} mm = L2 - L12 <= |1 - D| <= L2 + L12 = "
            f"{closure['upper_bound_L2_plus_L12_mm']:g} mm. Over the whole sweep "
            f"({linkage.ALPHA_END}-{linkage.ALPHA0} rad) the distance from point 1 to D stays between "
            f"{closure['distance_1_D_min_mm']:.2f} mm (alpha = {closure['alpha_at_min_rad']:.3f} rad) and "
            f"{closure['distance_1_D_max_mm']:.2f} mm (alpha = {closure['alpha_at_max_rad']:.3f} rad): at least "
            f"{closure['shortfall_min_mm']:.2f} mm short of L2 - L12 at every crank angle "
            f"(closes at some angle: {'yes' if closure['closes_somewhere'] else 'no'}). With the identified "
            f"geometry |1 - D| runs from {ic['distance_1_D_min_mm']:.2f} to {ic['distance_1_D_max_mm']:.2f} mm "
            f"inside [{ic['lower_bound_L2_minus_L12_mm']:.2f}, {ic['upper_bound_L2_plus_L12_mm']:.2f}] mm.",
            "3. **Newton fails** to assemble it from the Table 2 configuration (above), as it must after 1 and 2.",
            ""]


def _equations_section(m):
    eqs = m["paper_equations_vs_ad"]
    return ["## The paper's wrong equations, avoided by AD", "",
            "The model never uses the paper's printed Jacobian or acceleration terms: CasADi differentiates "
            "the constraint vector (five distances and the driving constraint) for Phi_q, Phi_t and "
            "gamma = -(d/dt Phi_q) qdot - Phi_tt. Evaluated at the first row of Table 2 (identified geometry, "
            f"mm, alpha = {eqs['alpha_rad']} rad), the AD terms beside what the paper prints:", "",
            "| equation | entry | AD | as printed | error in print |", "|---|---|---|---|---|",
            f"| 13 and 14 | row 1, column Y1: 2 (Y1 - YA) | {eqs['eq13_14_row1_col_Y1']['ad']:.4f} | "
            f"{eqs['eq13_14_row1_col_Y1']['printed']:g} | the term is missing |",
            f"| 14 | row 3, column X1: -2 (X2 - X1) | {eqs['eq14_row3_col_X1']['ad']:.4f} | "
            f"{eqs['eq14_row3_col_X1']['printed']:.4f} | sign |",
            f"| 14 | row 4, column X1: -2 (X3 - X1) | {eqs['eq14_row4_col_X1']['ad']:.4f} | "
            f"{eqs['eq14_row4_col_X1']['printed']:.4f} | sign |",
            f"| 20 and 21 | right-hand side, row 1: -2 (X1dot^2 + Y1dot^2) (mm/s2 x mm) | "
            f"{eqs['eq20_21_row1_rhs']['ad']:.4f} | {eqs['eq20_21_row1_rhs']['printed']:.4f} | positions "
            "instead of velocities: not quadratic in the velocities (every row of eqs. 20-21) |", "",
            f"Eqs. 17-18 (the velocity right-hand sides) are right: here eq. "
            f"{eqs['eq17_18_rhs_row6']['equation'][2:]} prints {eqs['eq17_18_rhs_row6']['printed']:.6f} mm/s "
            f"in row 6, AD gives {eqs['eq17_18_rhs_row6']['ad']:.6f} mm/s, and rows 1-5 are zero in both "
            f"(AD: max |Phi_t| {eqs['eq17_18_rhs_row6']['rows1_5_ad_max_abs']:g}). The Tables 2-4 "
            "reproduction below (micrometres) is the evidence that the AD terms are the right ones.", ""]


def _tables_summary(m, tables):
    implied, ident = m["alpha_implied_by_point1_rad"], m["identified_geometry_mm"]
    L = ["## Tables 2-4: the paper beside our values", "",
         "The remaining deviations (a few micrometres) are consistent with the print precision "
         "of the paper's crank angle: the angle of point 1 in Table 2 is "
         + ", ".join(f"{a:.5f}" for a in implied)
         + " rad at the five instants, against the printed (and here simulated) "
         + ", ".join(f"{a:.4f}" for a in tables[2][1]["alpha_rad"]) + " rad; an angle error of "
         f"{abs(implied[0] - linkage.ALPHA0) * 1e3:.3f} mrad moves point 1 by "
         f"{abs(implied[0] - linkage.ALPHA0) * ident['L1']:.4f} mm.", "",
         "Largest absolute deviation from the paper per table and source "
         "(the paper prints 4 decimals):", "",
         "| source | Table 2 (mm) | Table 3 (mm/s) | Table 4 (mm/s2) | max deviation from the CasADi model, positions (m) |",
         "|---|---|---|---|---|"]
    K = lt.ERROR_KEYS
    for src, e in m["sources"].items():
        L.append(f"| {src} | {e[K[2]]:.4f} | {e[K[3]]:.4f} | {e[K[4]]:.4f} | "
                 f"{e['max_abs_deviation_from_casadi_positions_m']:.1e} |")
    return L


def _table_block(n, tables, values, ref):
    """Table ``n``: the paper's rows beside the CasADi model's and the FMI 3 CS FMU's."""
    tt, paper = tables[n]
    L = ["", f"### Table {n} ({lt.TABLE_UNITS[n]}), paper / CasADi model / FMI 3 CS", "",
         "| | " + " | ".join(f"{t:g} s" for t in tt) + " |",
         "|---|" + "---|" * len(tt)]
    for c in lt.TABLE_COLUMNS[n]:
        L.append(f"| {c} paper | " + " | ".join(_fmt(v) for v in paper[c]) + " |")
        L.append(f"| {c} CasADi | " + " | ".join(_fmt(v) for v in values["CasADi"][n][c]) + " |")
        L.append(f"| {c} FMI3 CS | " + " | ".join(_fmt(v) for v in values["FMI3 CS"][n][c]) + " |")
    if n == 2:
        alpha_ours = ref["alpha"][lt.sample_indices(ref, tt)]
        L.append("| alpha paper (rad) | " + " | ".join(_fmt(v) for v in paper["alpha_rad"]) + " |")
        L.append("| alpha CasADi (rad) | " + " | ".join(_fmt(v) for v in alpha_ours) + " |")
    return L


def _tip_speed_section(m):
    ts = m["tip_speed_mm_s"]
    return ["", "## Tip speed drop", "",
            f"Paper: 16.4 %, from 40.23 mm/s to 33.63 mm/s. Ours: {ts['drop_percent']:.2f} %, from "
            f"{ts['start']:.2f} mm/s to {ts['end']:.2f} mm/s.", ""]


def _din_section(m):
    L = ["## The linkage scaled to DIN 33402-2 fingers", "",
         "The paper designs the finger for 80 mm from base to tip: the mean of the 50th-percentile "
         "middle-finger lengths of men (83 mm) and women (77 mm) in DIN 33402-2 (its Table 1). "
         "We scale every length and pivot coordinate of the identified linkage by the ratio of "
         "the chosen hand's middle-finger length to 80 mm (geometric similarity; angles and "
         "omega unchanged, so positions and speeds scale by the same factor and accelerations "
         "too).", "",
         "| hand | scale | tip speed start (mm/s) | tip speed end (mm/s) | tip path (mm) | max tip acceleration (mm/s2) |",
         "|---|---|---|---|---|---|"]
    for label, d in m["din_scaled"].items():
        L.append(f"| {label} P50 | {d['scale']:.4f} | {d['tip_speed_start_mm_s']:.2f} | "
                 f"{d['tip_speed_end_mm_s']:.2f} | {d['tip_path_length_mm']:.2f} | "
                 f"{d['max_tip_acceleration_mm_s2']:.2f} |")
    return L


def _files_section():
    return ["", "## Figures", "",
            "- `fig7_trajectories.png`: paths of points 1, 2, 3 with the linkage at the five table instants",
            "- `fig8_tip_velocity.png`: Vx3, Vy3, V3 against Table 3",
            "- `fig9_tip_acceleration.png`: Ax3, Ay3, A3 against Table 4",
            "- `fig_din_scaled_tip_speed.png`: tip speed of the DIN-scaled linkages", "",
            "## Data", "",
            "`casadi_model.csv` (every output at 1 ms, SI units), `din_man_p50.csv`, "
            "`din_woman_p50.csv`, `metrics.json`.", ""]


def _report(m, tables, values, ref, stated):
    L = _intro() + _geometry_section(m, stated) + _stated_reasons_section(m) + _equations_section(m)
    L += _tables_summary(m, tables)
    for n in (2, 3, 4):
        L += _table_block(n, tables, values, ref)
    L += _tip_speed_section(m) + _din_section(m) + _files_section()
    return "\n".join(L)
