"""fingersim.hand_analysis: workspaces, IK round trips, grasp postures, the paper's equations and
the FMU check of the HandKinematics model (bounds and hand computations written here)."""

import math

import numpy as np
import pytest

from fingersim import hand
from fingersim import hand_analysis as ha
from fingersim.models import hand_kinematics as hk

P = hk.default_parameters(("M", 50))


def test_straight_digits_reach_their_chain_length():
    pts = ha.joint_points({}, P)
    tips = hk.fk({}, P)
    for d in hk.DIGITS:
        base = np.array([P[f"{d}_base_{k}"] for k in "xyz"])
        assert len(pts[d]) == (4 if d == "thumb" else 5)       # base, joints, tip (coincident frames once)
        assert np.linalg.norm(pts[d][-1] - tips[d]) < 1e-15
        assert np.linalg.norm(pts[d][-1] - base) == pytest.approx(ha.chain_length(d, P), rel=1e-12)
    assert ha.chain_length("middle", P) == pytest.approx(sum(P[f"middle_{s}"] for s in
                                                             ("L_meta", "L_prox", "L_mid", "L_dist")), rel=1e-15)


def test_workspace_postures_are_coupled_and_in_range():
    Q = ha.workspace_postures("index")
    g = ha.WORKSPACE_GRID
    assert Q.shape == (g["cmc"] * g["mcp_abd"] * g["mcp"] * g["pip"], 24)
    col = {n: i for i, n in enumerate(hk.JOINT_NAMES)}
    assert np.allclose(Q[:, col["index_dip"]], 2 / 3 * Q[:, col["index_pip"]], rtol=0, atol=1e-15)
    R = hk.static_ranges()
    for n in hk.joint_names("index"):
        assert Q[:, col[n]].min() >= R[n][0] - 1e-12 and Q[:, col[n]].max() <= R[n][1] + 1e-12
    assert not Q[:, [col[n] for n in hk.joint_names("ring")]].any()     # the other digits stay at 0
    assert ha.workspace_postures("thumb").shape == (g["tmc_abd"] * g["tmc"] * g["thumb_mcp"], 24)


def test_fingertips_batch_equals_fk():
    Q = ha.workspace_postures("thumb")[::97]
    T = ha.fingertips(Q, P)
    for k in range(len(Q)):
        ref = hk.fk(dict(zip(hk.JOINT_NAMES, Q[k])), P)
        for d in hk.DIGITS:
            assert np.allclose(T[d][k], ref[d], rtol=0, atol=1e-15)


def test_workspace_reach_is_bounded_by_the_chain():
    w, pts = ha.workspace(P)
    assert w["index"]["n_postures"] == 2520 and w["thumb"]["n_postures"] == 840
    for d in hk.DIGITS:
        assert pts[d].shape == (w[d]["n_postures"], 3)
        assert w[d]["max_reach_mm"] <= w[d]["chain_length_mm"] + 1e-9
        assert w[d]["max_reach_mm"] >= 0.999 * w[d]["chain_length_mm"]        # the straight digit is sampled
        assert max(w[d]["extent_mm"]) <= 2 * w[d]["chain_length_mm"]
        assert w[d]["convex_hull_volume_cm3"] > 0
        assert w[d]["bbox_max_mm"][0] == pytest.approx(1e3 * pts[d][:, 0].max(), rel=1e-15)


def test_random_digit_posture_is_reachable():
    rng = np.random.default_rng(1)
    R = hk.static_ranges()
    for d in hk.DIGITS:
        q = ha.random_digit_posture(d, rng)
        assert set(q) >= set(hk.joint_names(d))
        assert all(R[n][0] <= q[n] <= R[n][1] for n in hk.joint_names(d))
        if d == "thumb":
            assert q["thumb_ip"] == pytest.approx(0.5 * q["thumb_mcp"], rel=1e-15)
        else:
            assert q[d + "_dip"] == pytest.approx(2 / 3 * q[d + "_pip"], rel=1e-15)


def test_ik_round_trips_are_exact():
    s = ha.ik_round_trips(P, np.random.default_rng(5), n=4)
    for d in hk.DIGITS:
        assert s[d]["n"] == 4 and s[d]["max_position_error_m"] < 1e-9
        assert s[d]["max_joint_angle_error_rad"] < 1e-6 and s[d]["roots_found"] == [1]
        assert s[d]["rms_position_error_m"] <= s[d]["max_position_error_m"]


def test_grasp_postures_follow_their_tables():
    out, postures = ha.grasp_postures(P)
    assert set(postures) == {(g, c) for g in ("circular", "prismatic") for c in (0.5, 1.0)}
    for g in ("circular", "prismatic"):
        assert out[g]["max_grasp_residual_rad"] < 1e-12 and out[g]["static_violations"] == 0
        assert out[g]["free_joints"] == list(hand.grasp_free_joints(g))
        full, half = postures[(g, 1.0)], postures[(g, 0.5)]
        for j, v in out[g]["closure_1"]["free_joints_deg"].items():
            assert v == pytest.approx(math.degrees(hand.grasp_max_closure(g, j)), rel=1e-12)
            assert half[j] == pytest.approx(0.5 * full[j], rel=1e-12)
        tips = hk.fk(full, P)
        assert out[g]["closure_1"]["thumb_to_tip_mm"]["index"] == pytest.approx(
            1e3 * np.linalg.norm(tips["index"] - tips["thumb"]), rel=1e-12)


def test_paper_equation_checks_by_hand():
    c = ha.paper_equation_checks(P, np.random.default_rng(7), n=1)
    assert c["eq10_max_angle_error_rad_random_poses"] < 1e-9
    assert c["eq21_max_angle_error_rad_random_poses"] < 1e-12
    # eq. 10 is 0/0 at zero abduction
    assert max(abs(x) for x in c["eq10_Q13_Q33_at_zero_abduction"]) < 1e-15
    # eq. 14 swaps y and z: |L0 (cos c, sin c, 0) - L0 (cos c, 0, sin c)| = sqrt(2) L0 |sin c|
    q = ha.random_posture(np.random.default_rng(7))
    by_hand = max(math.sqrt(2) * P[f + "_L_meta"] * abs(math.sin(q[f + "_cmc"])) for f in hk.FINGERS)
    assert c["eq14_max_distance_mm_from_table7_MCP"] == pytest.approx(1e3 * by_hand, rel=1e-9)


def test_fmu_agrees_with_casadi(fmu_dir):
    poses = [{n: 0.0 for n in hk.JOINT_NAMES}, ha.random_posture(np.random.default_rng(3))]
    r = ha.fmu_vs_casadi(P, poses, fmu_dir)
    assert r["n_poses"] == 2 and len(r["per_interface_max_abs_deviation_m"]) == 4
    assert r["max_abs_deviation_m"] < 1e-12


def test_radius_equation_is_monotonic():
    mono = ha.radial_monotonicity(P)
    assert all(v["strictly_monotonic"] for v in mono.values())
    # the little finger's 135 deg PIP range brings it close to a second singularity
    assert mono["little"]["range_deg"] == pytest.approx([-135.0, 0.0], abs=1e-12)
    assert mono["little"]["dr_da_at_flexed_end_mm_per_rad"] < 10 < mono["index"]["dr_da_at_flexed_end_mm_per_rad"]
