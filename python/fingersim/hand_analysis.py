"""Analyses of the HandKinematics model (Chen Chen et al. 2013, Sections 3-4):
fingertip workspaces, inverse-kinematics round trips, the grasp postures of
Tables 4-5, checks of the paper's equations 10, 14 and 21, and the
agreement of the FMUs with the CasADi model.

Joint angles are dicts ``name -> rad`` with the input names of
HandKinematics (:data:`fingersim.models.hand_kinematics.JOINT_NAMES`);
parameters are dicts as :func:`fingersim.models.hand_kinematics.default_parameters`
returns them. The constraints and the IK themselves are in :mod:`fingersim.hand`.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from scipy.spatial import ConvexHull

from . import hand
from .fmurun import INTERFACES, fmu_path, run_fmu
from .models import hand_kinematics as hk

__all__ = ["WORKSPACE_GRID", "segment_names", "chain_length", "random_posture", "random_digit_posture",
           "workspace_postures", "fingertips", "joint_points", "workspace", "ik_round_trips", "grasp_postures",
           "paper_equation_checks", "fmu_vs_casadi", "radial_monotonicity"]

#: grid points per joint of the workspace sampling (the coupled joint is not sampled)
WORKSPACE_GRID = {"cmc": 3, "mcp_abd": 5, "mcp": 14, "pip": 12, "tmc_abd": 7, "tmc": 12, "thumb_mcp": 10}


def _pvec(params):
    return [params[n] for n in hk.PARAMETER_NAMES]


def segment_names(digit: str) -> tuple[str, ...]:
    """The segments of a digit's chain, metacarpal first (``L_meta``, ..., ``L_dist``)."""
    return ("L_meta", "L_prox", "L_dist") if digit == "thumb" else ("L_meta", "L_prox", "L_mid", "L_dist")


def chain_length(digit: str, params: Mapping[str, float]) -> float:
    """Metacarpal plus phalanges of ``digit`` (m): the reach of the straight digit from its base."""
    return sum(params[f"{digit}_{s}"] for s in segment_names(digit))


def random_posture(rng: np.random.Generator, ranges: Mapping | None = None) -> dict[str, float]:
    """Every joint drawn uniformly in its Table 6 range (``ranges``, default ``static_ranges()``)."""
    R = hk.static_ranges() if ranges is None else ranges
    return {n: rng.uniform(*R[n]) for n in hk.JOINT_NAMES}


def random_digit_posture(digit: str, rng: np.random.Generator) -> dict[str, float]:
    """The joints of ``digit`` drawn uniformly in Table 6, coupled (DIP = 2/3 PIP; thumb IP = 1/2 MCP).

    The in-plane unknown (PIP, thumb MCP) is drawn in the range that keeps its
    coupled joint inside Table 6 too: a reachable pose of the digit's IK.
    """
    R = hk.static_ranges()
    q = {n: rng.uniform(*R[n]) for n in hk.joint_names(digit)}
    ratio = hand._ratio(digit, None)
    a = "thumb_mcp" if digit == "thumb" else digit + "_pip"
    q[a] = rng.uniform(*hand._interval(digit, ratio))
    return hand.coupled(q)


def workspace_postures(digit: str, grid: Mapping[str, int] = WORKSPACE_GRID) -> np.ndarray:
    """A grid over the Table 6 range of ``digit`` with its couplings, one posture (24 angles) a row.

    Parameters
    ----------
    digit : str
        One of :data:`fingersim.models.hand_kinematics.DIGITS`.
    grid : mapping
        Points per sampled joint (:data:`WORKSPACE_GRID`); the coupled joint
        (DIP = 2/3 PIP, thumb IP = 1/2 MCP) follows.

    Returns
    -------
    numpy.ndarray
        Shape ``(n, 24)``, columns in the order of ``JOINT_NAMES``.
    """
    R = hk.static_ranges()
    if digit == "thumb":
        lo, hi = hand._interval("thumb", hand.IP_MCP_RATIO)
        axes = {"thumb_tmc_abd": np.linspace(*R["thumb_tmc_abd"], grid["tmc_abd"]),
                "thumb_tmc": np.linspace(*R["thumb_tmc"], grid["tmc"]),
                "thumb_mcp": np.linspace(lo, hi, grid["thumb_mcp"])}
    else:
        lo, hi = hand._interval(digit, hand.DIP_PIP_RATIO)
        axes = {digit + "_cmc": np.linspace(*R[digit + "_cmc"], grid["cmc"]),
                digit + "_mcp_abd": np.linspace(*R[digit + "_mcp_abd"], grid["mcp_abd"]),
                digit + "_mcp": np.linspace(*R[digit + "_mcp"], grid["mcp"]),
                digit + "_pip": np.linspace(lo, hi, grid["pip"])}
    names = list(axes)
    rows = []
    for combo in itertools.product(*axes.values()):
        q = hand.coupled(dict(zip(names, combo)))
        rows.append([q[n] for n in hk.JOINT_NAMES])
    return np.array(rows)


def fingertips(Q: np.ndarray, params: Mapping[str, float]) -> dict[str, np.ndarray]:
    """The fingertips of many postures at once (CasADi map of the FK).

    Parameters
    ----------
    Q : numpy.ndarray
        Postures, shape ``(n, 24)`` (columns in the order of ``JOINT_NAMES``).
    params : mapping
        Hand parameters.

    Returns
    -------
    dict
        Digit -> tips in the hand frame, shape ``(n, 3)``, m.
    """
    f = hk.fk_function().map(Q.shape[0])
    pv = np.array(_pvec(params))
    T = np.asarray(f(Q.T, np.tile(pv[:, None], (1, Q.shape[0]))))
    return {d: T[3 * i:3 * i + 3].T for i, d in enumerate(hk.DIGITS)}


def joint_points(q: Mapping[str, float], params: Mapping[str, float]) -> dict[str, np.ndarray]:
    """Joint centres and tip of every digit in the hand frame (for drawing the hand).

    Coincident frames (the base and the first joint, the double TMC and MCP
    joints) appear once. Returns digit -> array of shape ``(k, 3)``, m.
    """
    out = {}
    for d in hk.DIGITS:
        M = np.asarray(hk.frames_function(d)([q.get(n, 0.0) for n in hk.JOINT_NAMES], _pvec(params)))
        pts = [M[:3, 4 * i + 3] for i in range(M.shape[1] // 4)]
        uniq = [pts[0]]
        for x in pts[1:]:
            if np.linalg.norm(x - uniq[-1]) > 1e-12:
                uniq.append(x)
        out[d] = np.array(uniq)
    return out


def _hull_volume(T):
    try:
        return float(ConvexHull(T).volume)
    except Exception:   # noqa: BLE001 (degenerate hull: qhull raises its own error class)
        return float("nan")


def workspace(params: Mapping[str, float], grid: Mapping[str, int] = WORKSPACE_GRID) -> tuple[dict, dict]:
    """The fingertip workspace of every digit on :func:`workspace_postures`.

    Returns
    -------
    summary : dict
        Digit -> ``n_postures``, bounding box and extent (mm), largest and
        smallest reach from the digit's base (mm), ``chain_length_mm`` and the
        volume of the convex hull of the tips (cm^3; NaN if degenerate).
    points : dict
        Digit -> tips, shape ``(n, 3)``, m.
    """
    res, pts = {}, {}
    for d in hk.DIGITS:
        Q = workspace_postures(d, grid)
        T = fingertips(Q, params)[d]
        base = np.array([params[f"{d}_base_{k}"] for k in "xyz"])
        reach = np.linalg.norm(T - base, axis=1)
        res[d] = {"n_postures": int(len(Q)), "bbox_min_mm": list(map(float, T.min(0) * 1e3)),
                  "bbox_max_mm": list(map(float, T.max(0) * 1e3)),
                  "extent_mm": list(map(float, (T.max(0) - T.min(0)) * 1e3)),
                  "max_reach_mm": float(reach.max() * 1e3), "min_reach_mm": float(reach.min() * 1e3),
                  "chain_length_mm": float(chain_length(d, params) * 1e3),
                  "convex_hull_volume_cm3": _hull_volume(T) * 1e6}
        pts[d] = T
    return res, pts


def _ik_round_trip(d, q, params):
    """IK of the tip of ``q`` (the digit's other inputs as in ``q``): (solution, tip error m)."""
    tip = hk.fk(q, params)[d]
    if d == "thumb":
        s = hand.ik_thumb(tip, params)
    else:
        s = hand.ik_finger(d, tip, params, cmc=q[d + "_cmc"], abd=q[d + "_mcp_abd"])
    sol = {k: v for k, v in s.items() if k in hk.JOINT_NAMES}
    return s, sol, float(np.linalg.norm(hk.fk(dict(q, **sol), params)[d] - tip))


def ik_round_trips(params: Mapping[str, float], rng: np.random.Generator, n: int = 60) -> dict[str, dict]:
    """FK(IK(pose)) on ``n`` random reachable poses per digit (:func:`random_digit_posture`).

    Returns
    -------
    dict
        Digit -> ``n``, ``max_position_error_m``, ``rms_position_error_m``,
        ``max_joint_angle_error_rad``, ``roots_found`` (the root counts the
        IK reported) and ``mean_time_per_ik_ms`` (wall clock, FK included).
    """
    out = {}
    for d in hk.DIGITS:
        perr, aerr, roots, t0 = [], [], set(), time.perf_counter()
        for _ in range(n):
            q = random_digit_posture(d, rng)
            s, sol, e = _ik_round_trip(d, q, params)
            roots.add(s["n_roots"])
            perr.append(e)
            aerr.append(max(abs(sol[j] - q[j]) for j in hk.joint_names(d)))
        dt = (time.perf_counter() - t0) / n
        out[d] = {"n": n, "max_position_error_m": max(perr),
                  "rms_position_error_m": float(np.sqrt(np.mean(np.square(perr)))),
                  "max_joint_angle_error_rad": max(aerr), "roots_found": sorted(roots),
                  "mean_time_per_ik_ms": 1e3 * dt}
    return out


def _free_angles(grasp, closure):
    """Every free DIP (and thumb IP, little CMC) at ``closure`` of its largest flexion; the rest 0."""
    return {j: closure * hand.grasp_max_closure(grasp, j) for j in hand.grasp_free_joints(grasp)
            if j.endswith(("_dip", "_ip")) or j == "little_cmc"}


def _grasp_summary(q, free, params, grasp):
    tips = hk.fk(q, params)
    res = hand.relation_residuals(q, hand.grasp_relations(grasp))
    eq1 = hand.relation_residuals(q, hand.INTRAFINGER)
    return {"free_joints_deg": {k: math.degrees(v) for k, v in free.items()},
            "angles_deg": {k: math.degrees(v) for k, v in q.items()},
            "tips_mm": {d: list(map(float, t * 1e3)) for d, t in tips.items()},
            "thumb_to_tip_mm": {d: float(np.linalg.norm(tips[d] - tips["thumb"]) * 1e3) for d in hk.FINGERS},
            "max_grasp_residual_rad": max(abs(v) for v in res.values()),
            "static_violations": len(hand.check_static(q)),
            "eq1_eq2_residuals_deg": {k: math.degrees(v) for k, v in eq1.items()},
            "interfinger_limit_violations": len(hand.check_interfinger_limits(q))}


def grasp_postures(params: Mapping[str, float], closures: Sequence[float] = (0.5, 1.0),
                   grasps: Iterable[str] = ("circular", "prismatic")) -> tuple[dict, dict]:
    """The circular and prismatic grasp postures (Tables 4-5) at fractions of full closure.

    Each free DIP (and the thumb IP, and the little CMC) is set to ``closure``
    times the largest flexion that keeps all its dependents inside Table 6;
    free abductions are 0; every other joint follows from the grasp table.

    Returns
    -------
    summary : dict
        Grasp -> ``closure_<c>`` -> free angles, all angles (deg), tips (mm),
        thumb-to-tip distances (mm), the largest grasp-table residual (rad),
        the Table 6 and eq. 6 violations and the residuals of eqs. 1-2 (deg);
        plus per grasp the largest residual, the total Table 6 violations and
        the free joints.
    postures : dict
        ``(grasp, closure)`` -> joint angles (rad).
    """
    out, postures = {}, {}
    for g in grasps:
        gd = {}
        for closure in closures:
            free = _free_angles(g, closure)
            q = hand.grasp_posture(g, free)
            gd[f"closure_{closure:g}"] = _grasp_summary(q, free, params, g)
            postures[(g, closure)] = q
        gd["max_grasp_residual_rad"] = max(v["max_grasp_residual_rad"] for v in gd.values())
        gd["static_violations"] = sum(v["static_violations"] for k, v in gd.items() if k.startswith("closure"))
        gd["free_joints"] = list(hand.grasp_free_joints(g))
        out[g] = gd
    return out, postures


def _tip_orientation(d, q, params):
    """Frames of ``d`` at ``q`` and the fingertip transform in the digit's base frame."""
    M = np.asarray(hk.frames_function(d)([q[n] for n in hk.JOINT_NAMES], _pvec(params)))
    return M, np.linalg.solve(M[:, :4], M[:, -4:])


def _finger_eq_errors(d, q, params):
    """Eq. 10 angle error (rad) and eq. 14 MCP distance (m) of finger ``d`` at ``q``."""
    M, Q = _tip_orientation(d, q, params)
    cmc = math.atan(Q[2, 2] / Q[0, 2])
    abd = math.atan(Q[0, 2] / (-Q[1, 2] * math.cos(cmc)))
    e10 = max(abs(cmc - q[d + "_cmc"]), abs(abd - q[d + "_mcp_abd"]))
    T2 = np.linalg.solve(M[:, :4], M[:, 8:12])        # ^{0i}T_2: origin = MCP joint
    L0, c = params[d + "_L_meta"], q[d + "_cmc"]
    eq14 = np.array([L0 * math.cos(c), L0 * math.sin(c), 0.0])
    return e10, float(np.linalg.norm(T2[:3, 3] - eq14))


def paper_equation_checks(params: Mapping[str, float], rng: np.random.Generator, n: int = 50) -> dict:
    """Eqs. 10 and 21 (angles from the fingertip orientation Q) and eq. 14 against the FK.

    On ``n`` random poses (:func:`random_posture`): eq. 10 (CMC and
    abduction of each finger from Q, the base transform removed), eq. 21
    (thumb TMC ab/ad = atan(Q13 / -Q23)) and eq. 14 (the MCP joint at
    L0 (cos CMC, sin CMC, 0)); and Q13, Q33 of the index at zero abduction,
    where eq. 10 is 0/0.

    Returns
    -------
    dict
        ``eq10_max_angle_error_rad_random_poses``, ``eq10_Q13_Q33_at_zero_abduction``,
        ``eq21_max_angle_error_rad_random_poses``, ``eq14_max_distance_mm_from_table7_MCP``.
    """
    e10, e21, e14 = [], [], []
    for _ in range(n):
        q = random_posture(rng)
        for d in hk.FINGERS:
            a, b = _finger_eq_errors(d, q, params)
            e10.append(a)
            e14.append(b)
        _, Q = _tip_orientation("thumb", q, params)
        e21.append(abs(math.atan(Q[0, 2] / -Q[1, 2]) - q["thumb_tmc_abd"]))
    q0 = {n: 0.0 for n in hk.JOINT_NAMES}
    q0["index_cmc"] = -0.05
    _, Q = _tip_orientation("index", q0, params)
    return {"eq10_max_angle_error_rad_random_poses": max(e10),
            "eq10_Q13_Q33_at_zero_abduction": [float(Q[0, 2]), float(Q[2, 2])],
            "eq21_max_angle_error_rad_random_poses": max(e21),
            "eq14_max_distance_mm_from_table7_MCP": 1e3 * max(e14)}


def fmu_vs_casadi(params: Mapping[str, float], poses: Sequence[Mapping[str, float]],
                  fmu_dir: str | os.PathLike = "fmu") -> dict:
    """The HandKinematics FMU in each interface against the CasADi FK, on given poses.

    Each pose is set as start values; the FMU runs 0.02 s at a 0.01 s step
    (it has no states). The FMU must have been built with the default
    parameters of the hand ``params`` describes.

    Returns
    -------
    dict
        ``n_poses``, ``per_interface_max_abs_deviation_m`` (label of
        :data:`fingersim.fmurun.INTERFACES` -> largest deviation of any tip
        coordinate, m) and ``max_abs_deviation_m``.
    """
    dev = {}
    for label, version, iface in INTERFACES:
        path = fmu_path(fmu_dir, "HandKinematics", version)
        worst = 0.0
        for q in poses:
            ref = hk.fk(q, params)
            res = run_fmu(path, iface, 0.02, 0.01, start_values=dict(q))
            for d in hk.DIGITS:
                for i, a in enumerate("xyz"):
                    worst = max(worst, float(np.max(np.abs(res[f"{d}_tip_{a}"] - ref[d][i]))))
        dev[label] = worst
    return {"n_poses": len(poses), "per_interface_max_abs_deviation_m": dev,
            "max_abs_deviation_m": max(dev.values())}


def radial_monotonicity(params: Mapping[str, float]) -> dict[str, dict]:
    """Is the IK's radius equation uniquely solvable? (:func:`fingersim.hand.radial_profile` per digit)

    Returns
    -------
    dict
        Digit -> ``strictly_monotonic``, the slope d|v|/d(angle) at the
        flexed end (mm/rad), its minimum excluding the last 5 % of the range
        (next to the straight digit, where it vanishes), and the range (deg).
    """
    out = {}
    for d in hk.DIGITS:
        a, r = hand.radial_profile(d, params)
        dr = np.diff(r) / np.diff(a)
        out[d] = {"strictly_monotonic": bool(np.all(np.diff(r) > 0)),
                  "dr_da_at_flexed_end_mm_per_rad": float(1e3 * dr[0]),
                  "min_dr_da_mm_per_rad_excluding_last_5pct": float(1e3 * dr[:-36].min()),
                  "range_deg": [math.degrees(a[0]), math.degrees(a[-1])]}
    return out
