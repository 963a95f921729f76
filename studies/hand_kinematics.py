"""Study hand_kinematics: the MDH hand model of Chen Chen et al. (2013),
Sections 3-4 -- fingertip workspaces, inverse-kinematics round trips, the
circular and prismatic grasp postures of Tables 4-5, and the agreement of
the HandKinematics FMUs with the CasADi model.

Writes ``report.md``, ``metrics.json``, CSVs and PNG figures to the output
folder. Run with ``fingersim study hand_kinematics``. The computations are
those of :mod:`fingersim.hand_analysis`, :mod:`fingersim.hand` and
:mod:`fingersim.models.hand_kinematics`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fingersim import anthropometry, hand
from fingersim import hand_analysis as ha
from fingersim.models import hand_kinematics as hk
from fingersim.results import write_rows
from fingersim.runner import StudyResult

HANDS = {"M50": ("M", 50), "F50": ("F", 50)}
#: grid points per joint of the workspace sampling (the coupled joint is not sampled)
GRID = ha.WORKSPACE_GRID
N_IK = 60
SEED = 2013
COLORS = {"thumb": "C3", "index": "C0", "middle": "C1", "ring": "C2", "little": "C4"}


def _pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib   # deferred: matplotlib is heavy and only the figures need it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # deferred with matplotlib
    return plt


# ------------------------------------------------------------------ computations
def _buchholz_metrics(params):
    """The segment coefficients attributed to Buchholz et al. (1992) and what rests on them."""
    return {"verified_against_paper": hk.BUCHHOLZ_1992_VERIFIED,
            "coefficients": {d: list(v) for d, v in hk.BUCHHOLZ_1992.items()},
            "previous_proximal_coefficients": dict(hk.PREVIOUS_PROXIMAL_1992),
            "metacarpal_cmc_to_mcp_coefficients": {d: hk.metacarpal_coefficient(d)[0] for d in hk.DIGITS},
            "reach_effect": {h: hk.reach_effect(spec) for h, spec in HANDS.items()},
            "middle_proximal_mm": {"habib_kamal": 1e3 * params["M50"]["middle_L_prox"],
                                   "buchholz": 1e3 * hk.default_parameters(HANDS["M50"], "buchholz")["middle_L_prox"]}}


def _fmu_poses(rng, postures):
    """The poses of the FMU check: zero, 3 random, the full circular and the half prismatic grasp."""
    return ([{n: 0.0 for n in hk.JOINT_NAMES}] + [ha.random_posture(rng) for _ in range(3)]
            + [postures[("circular", 1.0)], postures[("prismatic", 0.5)]])


def _write_workspaces(path, ws_pts):
    rows = ({"hand": h, "digit": d, "x_m": x[0], "y_m": x[1], "z_m": x[2]}
            for h, dd in ws_pts.items() for d, T in dd.items() for x in T)
    write_rows(path, rows, ["hand", "digit", "x_m", "y_m", "z_m"], float_format=".9g")


def _write_grasps(path, postures, params):
    tips = [(f"{d}_tip_{a}", d, i) for d in hk.DIGITS for i, a in enumerate("xyz")]
    rows = []
    for (g, c), q in postures.items():
        t = hk.fk(q, params)
        # the closure as Python prints it (0.5, 1.0), not as a number format would
        rows.append({"grasp": g, "closure": str(c)} | {n: q[n] for n in hk.JOINT_NAMES}
                    | {k: t[d][i] for k, d, i in tips})
    write_rows(path, rows, ["grasp", "closure", *hk.JOINT_NAMES, *(k for k, _, _ in tips)], float_format=".12g")


def main(out_dir, fmu_dir="fmu"):
    """Run the study and write its results to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    params = {h: hk.default_parameters(spec) for h, spec in HANDS.items()}
    metrics = {"hands": {h: {"sex": s, "percentile": pc} for h, (s, pc) in HANDS.items()},
               "parameters": {h: params[h] for h in HANDS},
               "static_ranges_deg": hk.static_ranges_deg(), "workspace": {}, "ik_round_trip": {}}
    ws_pts = {}
    for h in HANDS:
        metrics["workspace"][h], ws_pts[h] = ha.workspace(params[h], GRID)
        metrics["ik_round_trip"][h] = ha.ik_round_trips(params[h], rng, N_IK)
    metrics["grasps"], postures = ha.grasp_postures(params["M50"])
    metrics["buchholz_1992"] = _buchholz_metrics(params)
    metrics["grasp_claims"] = hand.grasp_claims()
    metrics["hand_length_table2_vs_table3"] = anthropometry.hand_length_table2_vs_table3()
    metrics["paper_equation_checks"] = ha.paper_equation_checks(params["M50"], rng)
    metrics["fmu_vs_casadi"] = ha.fmu_vs_casadi(params["M50"], _fmu_poses(rng, postures), fmu_dir)
    metrics["ik_radius_monotonicity"] = {h: ha.radial_monotonicity(params[h]) for h in HANDS}
    _write_workspaces(out / "workspaces.csv", ws_pts)
    _write_grasps(out / "grasp_postures.csv", postures, params["M50"])
    _figures(out, ws_pts, params, postures)
    return StudyResult(metrics, _report(metrics, hk.parameter_info(HANDS["M50"])))


# ----------------------------------------------------------------------- figures
def _relaxed():
    """A relaxed hand: fingers slightly flexed with their couplings."""
    return hand.coupled({f + "_mcp": -0.35 for f in hk.FINGERS} | {f + "_pip": -0.45 for f in hk.FINGERS}
                        | {"thumb_mcp": -0.3, "thumb_tmc": -0.2})


def _fig_workspaces_3d(plt, out, ws_pts, p):
    """3D workspaces with the relaxed hand."""
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for d, T in ws_pts["M50"].items():
        ax.scatter(T[:, 0] * 1e3, T[:, 1] * 1e3, T[:, 2] * 1e3, s=1, alpha=0.15, color=COLORS[d], label=d)
    for d, pts in ha.joint_points(_relaxed(), p).items():
        ax.plot(pts[:, 0] * 1e3, pts[:, 1] * 1e3, pts[:, 2] * 1e3, "k-o", ms=2, lw=1.5)
    ax.set_xlabel("x distal (mm)")
    ax.set_ylabel("y radial (mm)")
    ax.set_zlabel("z dorsal (mm)")
    ax.set_title("Fingertip workspaces (Table 6 ranges, DIP = 2/3 PIP, IP = 1/2 MCP), male P50")
    ax.legend(markerscale=8, fontsize=8)
    ax.set_box_aspect((1, 1, 0.8))
    fig.tight_layout()
    fig.savefig(out / "fig_workspaces_3d.png", dpi=120)
    plt.close(fig)


def _fig_workspaces_projected(plt, out, ws_pts, params):
    """Projected workspaces, both hands."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    for row, h in enumerate(HANDS):
        for col, (i, j, lab) in enumerate(((0, 1, "top view x-y"), (0, 2, "side view x-z"))):
            ax = axes[row, col]
            for d, T in ws_pts[h].items():
                ax.scatter(T[:, i] * 1e3, T[:, j] * 1e3, s=1, alpha=0.2, color=COLORS[d], label=d)
            for d, pts in ha.joint_points({}, params[h]).items():
                ax.plot(pts[:, i] * 1e3, pts[:, j] * 1e3, "k-o", ms=2, lw=1)
            ax.set_aspect("equal")
            ax.set_title(f"{h}: {lab} (flat hand drawn)")
            ax.set_xlabel("x (mm)")
            ax.set_ylabel(("y" if j == 1 else "z") + " (mm)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(markerscale=8, fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig_workspaces_projected.png", dpi=110)
    plt.close(fig)


def _fig_hand_poses(plt, out, p, postures):
    """Whole-hand poses: flat, relaxed, circular and prismatic grasps."""
    poses = {"flat (all zero)": {}, "relaxed": _relaxed(),
             "circular grasp, full closure": postures[("circular", 1.0)],
             "prismatic grasp, full closure": postures[("prismatic", 1.0)]}
    fig = plt.figure(figsize=(12, 10))
    for k, (title, q) in enumerate(poses.items()):
        ax = fig.add_subplot(2, 2, k + 1, projection="3d")
        for d, pts in ha.joint_points(q, p).items():
            ax.plot(pts[:, 0] * 1e3, pts[:, 1] * 1e3, pts[:, 2] * 1e3, "-o", ms=3, lw=2, color=COLORS[d])
        ax.set_title(title)
        ax.set_xlim(-30, 160)
        ax.set_ylim(-80, 110)
        ax.set_zlim(-110, 40)
        ax.set_box_aspect((190, 190, 150))
        ax.view_init(elev=20, azim=-60)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
    fig.tight_layout()
    fig.savefig(out / "fig_hand_poses.png", dpi=110)
    plt.close(fig)


def _figures(out, ws_pts, params, postures):
    plt = _pyplot()
    _fig_workspaces_3d(plt, out, ws_pts, params["M50"])
    _fig_workspaces_projected(plt, out, ws_pts, params)
    _fig_hand_poses(plt, out, params["M50"], postures)


# ------------------------------------------------------------------------ report
def _defaults_section(info):
    """Title, the model, and every default parameter with its source."""
    L = ["# Study hand_kinematics", "",
         "The kinematic hand model of Chen Chen et al. (2013), *Constraint study for a hand exoskeleton: "
         "human hand kinematics and dynamics*, Sections 3-4: modified Denavit-Hartenberg chains of "
         "Table 7 (index, middle, ring, little: CMC f/e, MCP ab/ad, MCP f/e, PIP, DIP) and Table 8 "
         "(thumb: TMC ab/ad, TMC f/e, MCP, IP), 24 joint angles, composed symbolically in CasADi "
         "from the primitive link transform Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d). "
         "The paper's expanded matrices (eqs. 8-9, Appendix A) are not used. Flexion is negative; "
         "hand frame: origin at the middle-finger CMC, x distal, y radial, z dorsal (right hand). "
         "SI inside; mm and degrees here.", "",
         "## Chosen defaults and their sources", "",
         "The paper gives the phalanx lengths (Table 3) but neither the metacarpal lengths nor the "
         "base transforms that fan the fingers out. Every default, male 50th percentile "
         "(female values in metrics.json):", "",
         "| parameter | value | source |", "|---|---|---|"]
    for n, (v, desc) in info.items():
        ang = n.endswith(("yaw", "pitch", "roll"))
        L.append(f"| {n} | {math.degrees(v):.3f} deg | {desc} |" if ang else f"| {n} | {v * 1e3:.3f} mm | {desc} |")
    return L


def _buchholz_section(m):
    """The Table 3 caveat and the unverified Buchholz (1992) coefficients."""
    L = ["", "Caveat on Table 3: Habib and Kamal's phalanx lengths are surface (crease) lengths that sum "
         "to about Garrett's crotch-to-tip finger length (Table 1: e.g. middle 8.18 vs 8.57 cm male), "
         "not joint-centre distances; the paper notes this itself (Section 2). The joint-centre "
         "alternative of Buchholz et al. (1992, coefficients unverified, see below) is available with "
         "`build(phalanges='buchholz')` (middle proximal phalanx "
         f"{m['buchholz_1992']['middle_proximal_mm']['buchholz']:.1f} mm instead of "
         f"{m['buchholz_1992']['middle_proximal_mm']['habib_kamal']:.1f} mm for the male hand).", "",
         "### Segment-length coefficients attributed to Buchholz et al. (1992): unverified", "",
         "The coefficients (fractions of hand length) attributed to Buchholz, Armstrong and Goldstein "
         "(1992), *Ergonomics* 35(3):261-273, are **unverified against the paper**: the original table "
         "(its number and page included) could not be consulted. The values used are those on which public "
         "hand models citing the paper agree. Corrected in issue 14: the proximal phalanges of the fingers "
         "were " + "/".join(f"{v:g}" for v in m["buchholz_1992"]["previous_proximal_coefficients"].values())
         + " (An et al. 1979 proximal/middle ratios applied to Buchholz's middle phalanges, not Buchholz's "
         "values), now " + "/".join(f"{m['buchholz_1992']['coefficients'][d][1]:g}" for d in hk.FINGERS)
         + " (index/middle/ring/little). Buchholz's finger 'metacarpal' coefficients ("
         + "/".join(f"{m['buchholz_1992']['coefficients'][d][0]:g}" for d in hk.FINGERS)
         + ") run from the wrist joint to the MCP; the model's CMC-to-MCP metacarpals are derived instead "
         "(MCP axial position from the wrist crease minus the thumb CMC position 0.073, an assumption): "
         + ", ".join(f"{d} {c:.3f}" for d, c in m["buchholz_1992"]["metacarpal_cmc_to_mcp_coefficients"].items())
         + ". Every default metacarpal (all five digits) and the thumb's phalanx split rest on these "
         "unverified numbers (the split shapes the thumb's workspace but not its largest reach).", "",
         "Their effect on the workspace: the largest reach of a tip from its digit's base equals the chain "
         "length (straight digit). Per digit, the part of it that rests on unverified coefficients, and the "
         "chain length under the alternatives:", "",
         "| hand | digit | max reach = chain (mm) | unverified part (mm) | share | Buchholz phalanges, corrected (mm) "
         "| Buchholz phalanges, previous proximal (mm) | finger metacarpal = wrist-to-MCP coefficient (mm) |",
         "|---|---|---|---|---|---|---|---|"]
    for h, eff in m["buchholz_1992"]["reach_effect"].items():
        for d, r in eff["digits"].items():
            prev = r.get("chain_length_buchholz_previous_proximal_mm")
            wr = r.get("chain_length_wrist_metacarpal_mm")
            L.append(f"| {h} | {d} | {r['chain_length_mm']:.2f} | {r['unverified_part_mm']:.2f} | "
                     f"{100 * r['unverified_share']:.0f} % | {r['chain_length_buchholz_phalanges_mm']:.2f} | "
                     + ("-" if prev is None else f"{prev:.2f}") + " | " + ("-" if wr is None else f"{wr:.2f}") + " |")
    return L


def _ranges_section(m):
    """The Table 6 static ranges as FMI min/max."""
    L = ["",
         "Static ranges (Table 6) as FMI min/max, flexion negative, the outer end of each printed range, "
         "abduction/adduction read as a total range split symmetrically:", "",
         "| joint | min (deg) | max (deg) |", "|---|---|---|"]
    for n, (lo, hi) in m["static_ranges_deg"].items():
        L.append(f"| {n} | {lo:g} | {hi:g} |")
    return L


def _workspace_section(m):
    L = ["", "## Fingertip workspaces", "",
         "Each digit over its Table 6 range on a grid (CMC x abduction x MCP x PIP = "
         f"{GRID['cmc']} x {GRID['mcp_abd']} x {GRID['mcp']} x {GRID['pip']}; thumb TMC ab x TMC f/e x MCP "
         f"= {GRID['tmc_abd']} x {GRID['tmc']} x {GRID['thumb_mcp']}) with the couplings DIP = 2/3 PIP "
         "(eq. 1) and IP = 1/2 MCP (eq. 2). Reach = distance from the digit's base (CMC / TMC joint); "
         "chain length = metacarpal + phalanges (the metacarpals rest on the unverified Buchholz coefficients, "
         "see above).", "",
         "| hand | digit | postures | chain length (mm) | max reach (mm) | min reach (mm) | extent x, y, z (mm) | convex hull (cm3) |",
         "|---|---|---|---|---|---|---|---|"]
    for h, dd in m["workspace"].items():
        for d, w in dd.items():
            L.append(f"| {h} | {d} | {w['n_postures']} | {w['chain_length_mm']:.2f} | {w['max_reach_mm']:.2f} | "
                     f"{w['min_reach_mm']:.2f} | " + ", ".join(f"{e:.1f}" for e in w["extent_mm"])
                     + f" | {w['convex_hull_volume_cm3']:.1f} |")
    return L


def _ik_section(m):
    """The IK round trips and the uniqueness of the radius equation."""
    L = ["", "## Inverse kinematics: FK(IK(pose)) round trips", "",
         "Long fingers: tip position given, CMC and abduction fixed, DIP = 2/3 PIP; MCP and PIP found "
         "(the tip distance from the MCP in the flexion plane fixes PIP through a scalar monotonic "
         "equation solved by safeguarded Newton with CasADi AD; MCP by atan2). Thumb: tip position "
         "given, IP = 1/2 MCP (eq. 2); TMC ab/ad from the plane of the thumb (both TMC axes meet at "
         "the base), MCP from the distance, TMC f/e by atan2. Random reachable poses drawn uniformly "
         f"in the Table 6 ranges (seed {SEED}).", "",
         "| hand | digit | poses | max position error (m) | RMS (m) | max joint-angle error (rad) | roots on the range | ms per IK |",
         "|---|---|---|---|---|---|---|---|"]
    for h, dd in m["ik_round_trip"].items():
        for d, s in dd.items():
            L.append(f"| {h} | {d} | {s['n']} | {s['max_position_error_m']:.2e} | {s['rms_position_error_m']:.2e} | "
                     f"{s['max_joint_angle_error_rad']:.2e} | {s['roots_found']} | {s['mean_time_per_ik_ms']:.2f} |")
    mono = m["ik_radius_monotonicity"]
    L += ["", "Uniqueness: the tip distance is strictly monotonic in the in-plane unknown over the whole "
          "range for every digit of both hands ("
          + ", ".join(f"{h} {d}: {v['strictly_monotonic']}" for h, dd in mono.items() for d, v in dd.items())
          + "). Its slope d|v|/d(angle) vanishes at the straight digit (PIP = 0 or thumb MCP = 0), where "
          "the angle is ill-conditioned (the position is still exact). At the flexed end of the range the "
          "slope is " + ", ".join(f"{d} {v['dr_da_at_flexed_end_mm_per_rad']:.2f}" for d, v in mono["M50"].items())
          + " mm/rad (M50): the little finger, whose 135 deg PIP range puts the coupled distal phalanx "
          "(5/3 PIP = 225 deg from the proximal one) past the fold-back, is close to a second singularity "
          "there; with longer distal phalanges or a wider range the radius equation would lose its "
          "uniqueness (the IK then takes the root nearest the straight finger and reports n_roots).", ""]
    return L


def _grasp_section(m):
    """The grasp postures of Tables 4-5 at two closures, male P50."""
    L = ["## Grasp postures (Tables 4-5), male P50", "",
         "Independent joints of each grasp (all others follow from the table): "
         + "; ".join(f"{g}: {', '.join(v['free_joints'])}" for g, v in m["grasps"].items())
         + ". Chosen independent angles: every free DIP (and the thumb IP, and the little CMC) at a "
         "fraction (closure 0.5 and 1) of the largest flexion that keeps all its dependents inside "
         "Table 6; free abductions (index, little, thumb TMC) at 0.", ""]
    for g, gd in m["grasps"].items():
        for c in ("closure_0.5", "closure_1"):
            v = gd[c]
            L += [f"### {g}, {c.replace('_', ' ')}", "",
                  "Free: " + ", ".join(f"{k} = {x:.2f} deg" for k, x in v["free_joints_deg"].items()), "",
                  "| digit | angles (deg) | tip x, y, z (mm) | distance to thumb tip (mm) |", "|---|---|---|---|"]
            for d in hk.DIGITS:
                ang = ", ".join(f"{n.split('_', 1)[1]} {v['angles_deg'][n]:.1f}" for n in hk.joint_names(d))
                dist = "-" if d == "thumb" else f"{v['thumb_to_tip_mm'][d]:.1f}"
                L.append(f"| {d} | {ang} | " + ", ".join(f"{x:.1f}" for x in v["tips_mm"][d]) + f" | {dist} |")
            worst = max(v["eq1_eq2_residuals_deg"].items(), key=lambda kv: abs(kv[1]))
            L += ["", f"Grasp-table residual {v['max_grasp_residual_rad']:.1e} rad; Table 6 violations "
                  f"{v['static_violations']}; eq. 6 inequality violations {v['interfinger_limit_violations']}; "
                  f"largest deviation from the free-motion couplings eq. 1-2: {worst[0]} by {worst[1]:.1f} deg.", ""]
    return L


def _claims_section(m):
    """The paper's claims of Sections 2 and 3.1."""
    gc, hl = m["grasp_claims"], m["hand_length_table2_vs_table3"]
    L = ["## Paper claims checked (Sections 2 and 3.1)", "",
         f"- **\"A maximum difference of 2.18 %\" between Tables 2 and 3.** The hand length is the only "
         "dimension in both tables; difference in percent of the Table 2 (Garrett) value of the same sex: "
         + "; ".join(f"{g} {v['table3_cm']:g} vs {v['table2_cm']:g} cm: {v['percent_of_table2']:.2f} %"
                     for g, v in hl["groups"].items())
         + f". Maximum {hl['max_percent']:.2f} % ({hl['max_group']}; paper {hl['paper_percent']:g} %): "
         + ("reproduced" if abs(hl["max_percent"] - hl["paper_percent"]) < 0.005 else "not reproduced")
         + f". Per sex: men {hl['max_percent_by_sex']['male']:.2f} %, women "
         f"{hl['max_percent_by_sex']['female']:.2f} %. (In percent of the Table 3 value the men's right "
         f"hand differs by {hl['groups']['male right']['percent_of_table3']:.2f} %.)",
         "- **DoF per digit under the grasp tables** (joints of the Table 7/8 chain minus the relations "
         "whose dependent joint is in the digit): "
         + "; ".join(f"{g}: " + ", ".join(f"{d} {n}" for d, n in gc[g]["per_digit"].items())
                     + f" (total {gc[g]['total']})" for g in ("circular", "prismatic"))
         + ". Paper, for both: " + ", ".join(f"{d} {n}" for d, n in gc["paper_dof"].items()) + ": "
         + ("reproduced for both grasps." if all(gc["dof_match"].values()) else
            "NOT reproduced (" + ", ".join(g for g, ok in gc["dof_match"].items() if not ok) + ")."),
         "- **\"Comparing the circular grasping and the prismatic one, the latter presents fewer constraints "
         "among fingers.\"** Table 4 (circular) has "
         f"{gc['circular']['relations']} relations ({gc['circular']['interfinger_relations']} between "
         f"different digits), Table 5 (prismatic) {gc['prismatic']['relations']} "
         f"({gc['prismatic']['interfinger_relations']} between digits); "
         + ("the two tables relate the same pairs of joints and differ only in the factors. "
            if gc["same_joint_pairs"] else "the two tables relate different pairs of joints. ")
         + ("The claim holds." if gc["prismatic_fewer_constraints"] or gc["prismatic_fewer_interfinger"] else
            "By count the claim does not hold: the prismatic grasp has as many constraints, in total and "
            "among fingers, as the circular one."), ""]
    return L


def _fmu_section(m):
    f = m["fmu_vs_casadi"]
    L = ["## FMU vs CasADi", "",
         f"The HandKinematics FMUs (fmpy, {f['n_poses']} poses: zero, 3 random, 2 grasps; inputs set as "
         "start values): largest deviation of any fingertip coordinate from the CasADi model:", "",
         "| interface | max abs deviation (m) |", "|---|---|"]
    for k, v in f["per_interface_max_abs_deviation_m"].items():
        L.append(f"| {k} | {v:.1e} |")
    return L


def _equations_section(m):
    """What the paper's equations give beside the model's."""
    pc = m["paper_equation_checks"]
    L = ["", "## The paper's equations", "",
         f"- Eq. 10 (CMC and abduction from the orientation Q of the fingertip) agrees with Table 7 "
         f"once the base transform is removed from Q (max error {pc['eq10_max_angle_error_rad_random_poses']:.1e} rad "
         "on random poses), but it is 0/0 at zero abduction (Q13 = Q33 = "
         f"{pc['eq10_Q13_Q33_at_zero_abduction'][0]:.1e}, {pc['eq10_Q13_Q33_at_zero_abduction'][1]:.1e}): "
         "the CMC angle cannot be recovered from the orientation there. Eq. 8 includes the fan-out "
         "transform in Q, which eq. 10 silently ignores.",
         f"- Eq. 21 (thumb TMC ab/ad = atan(Q13 / -Q23)) agrees with Table 8 in the thumb base frame "
         f"(max error {pc['eq21_max_angle_error_rad_random_poses']:.1e} rad).",
         f"- Eq. 14 puts the MCP joint at L0 (cos CMC, sin CMC, 0); with Table 7 the CMC axis is -y of "
         "the finger base frame and the MCP lies at L0 (cos CMC, 0, sin CMC): taken in the finger base "
         f"frame, the printed vector misses the Table 7 MCP by up to {pc['eq14_max_distance_mm_from_table7_MCP']:.2f} mm "
         "on random CMC angles (y and z swapped). It is presumably meant in the planar sketch frame of "
         "Fig. 3, which the text does not define.",
         "- Eq. 12 subtracts the distal length along the base x axis (H = F - L31 i); that is the DIP "
         "joint only when the distal phalanx is parallel to x. The correct offset is along x5, known "
         "from the orientation; our IK avoids it by using the coupling instead of the orientation.",
         "- Eqs. 11 (epsilon_1, epsilon_2, m, n), 17 (r1, r2 missing), 23 (s3, r_s, gamma_2 with "
         "L20 r3 in the denominator but s3 in the numerator) and 25 (A31, mu) are garbled in the "
         "extraction and are not used; eqs. 18-20 return angle magnitudes (pi - ...), positive, while "
         "the paper's flexion is negative (Section 6).",
         "- Eq. 1 is printed as one run-on relation; read as DIP = 2/3 PIP and PIP = 3/4 MCP. The "
         "circular-grasp Table 4 (MCP = 4/3 PIP, PIP = 3/2 DIP) is consistent with it; the prismatic "
         "Table 5 (3/2, 2) is not, and the thumb rows of Tables 4-5 (MCP = 4/5 or 6/5 IP, TMC = "
         "11/10 MCP) contradict eq. 2 (IP = 1/2 MCP, MCP = 5/4 TMC). They describe different tasks, "
         "so each is kept for its own use.",
         "- Table 4's CMC chain (index = middle = 1/2 ring = 1/3 little) maps the little CMC's 15 deg "
         "exactly onto the Table 6 CMC limits 5, 10, 15 deg.",
         "- Eqs. 3, 4 and 6 are context dependent and mutually inconsistent as unconditional laws (eq. 4: "
         "middle = little; eq. 6: middle = 2/3 x 7/12 little); they are kept as data with their "
         "conditions, checked only on request; the eq. 6 inequalities are read in flexion magnitudes.",
         "- Table 6 prints ranges ('80-90') and a single abduction/adduction value; we take the outer "
         "end and split the abduction value symmetrically (documented choice, `static_ranges_deg`).", ""]
    return L


def _files_section():
    L = ["## Figures", "",
         "- `fig_workspaces_3d.png`: fingertip workspaces of the five digits with a relaxed hand (male P50)",
         "- `fig_workspaces_projected.png`: top and side projections, male and female P50",
         "- `fig_hand_poses.png`: the whole hand flat, relaxed and in the circular and prismatic grasps", "",
         "## Data", "",
         "`workspaces.csv` (every sampled fingertip, m), `grasp_postures.csv` (angles rad, tips m), "
         "`metrics.json`.", ""]
    return L


def _report(m, info):
    return "\n".join(_defaults_section(info) + _buchholz_section(m) + _ranges_section(m)
                     + _workspace_section(m) + _ik_section(m) + _grasp_section(m) + _claims_section(m)
                     + _fmu_section(m) + _equations_section(m) + _files_section())
