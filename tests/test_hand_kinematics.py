"""HandKinematics: MDH forward kinematics, constraints, inverse kinematics, FMU bounds, study."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fingersim import hand
from fingersim.catalog import MODELS
from fingersim.models import hand_kinematics as hk
from fingersim.runner import run_study

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(20130730)


# ------------------------------------------------- independent numpy MDH chains

def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _link(alpha, a, theta, d):
    return _rx(alpha) @ _tr(a, 0, 0) @ _rz(theta) @ _tr(0, 0, d)


def numpy_tip(digit, q, p):
    """Fingertip in the hand frame from Tables 7/8 written out again with plain 4x4 matrices."""
    g = lambda k: p[f"{digit}_{k}"]  # noqa: E731
    T = _tr(g("base_x"), g("base_y"), g("base_z")) @ _rz(g("base_yaw")) @ _ry(g("base_pitch")) @ _rx(g("base_roll"))
    h = math.pi / 2
    if digit == "thumb":
        rows = [(0, 0, q["thumb_tmc_abd"], 0), (h, 0, q["thumb_tmc"], 0),
                (0, g("L_meta"), q["thumb_mcp"], 0), (0, g("L_prox"), q["thumb_ip"], 0)]
    else:
        rows = [(h, 0, q[digit + "_cmc"], 0), (-h, g("L_meta"), q[digit + "_mcp_abd"], 0),
                (h, 0, q[digit + "_mcp"], 0), (0, g("L_prox"), q[digit + "_pip"], 0),
                (0, g("L_mid"), q[digit + "_dip"], 0)]
    for r in rows:
        T = T @ _link(*r)
    T = T @ _tr(g("L_dist"), 0, 0)
    return T[:3, 3]


def random_posture(coupled=False):
    R = hk.static_ranges()
    q = {n: RNG.uniform(*R[n]) for n in hk.JOINT_NAMES}
    if coupled:
        for d in hk.DIGITS:
            lo, hi = hand._interval(d, hand._ratio(d, None))
            a = "thumb_mcp" if d == "thumb" else d + "_pip"
            q[a] = RNG.uniform(lo, hi)
        q = hand.coupled(q)
    return q


# ------------------------------------------------------------------- FK

def test_registered_and_interface():
    m = MODELS["HandKinematics"]()
    assert m.name == "HandKinematics" and not m.states
    assert [v.name for v in m.inputs] == list(hk.JOINT_NAMES) and len(m.inputs) == 24
    expected = [f"{d}_tip_{a}" for d in ("thumb", "index", "middle", "ring", "little") for a in "xyz"]
    assert [v.name for v in m.outputs] == expected
    assert all(v.unit == "rad" for v in m.inputs) and all(v.unit == "m" for v in m.outputs)
    for f in hk.FINGERS:
        assert {f"{f}_cmc", f"{f}_mcp_abd", f"{f}_mcp", f"{f}_pip", f"{f}_dip"} <= set(hk.JOINT_NAMES)
    assert {"thumb_tmc_abd", "thumb_tmc", "thumb_mcp", "thumb_ip"} <= set(hk.JOINT_NAMES)


@pytest.mark.parametrize("sex", ["M", "F"])
def test_fk_matches_independent_numpy(sex):
    m = hk.build(sex)
    f = m.functions()["out"]
    p = hk.default_parameters(sex)
    pv = [v.start for v in m.parameters]
    assert pv == [p[n] for n in hk.PARAMETER_NAMES]
    worst = 0.0
    for _ in range(40):
        q = random_posture()
        y = np.asarray(f(0, [], [q[n] for n in hk.JOINT_NAMES], pv, [], [])).ravel()
        for i, d in enumerate(hk.DIGITS):
            worst = max(worst, float(np.max(np.abs(y[3 * i:3 * i + 3] - numpy_tip(d, q, p)))))
    assert worst < 1e-12


def test_zero_pose_lengths_and_flexion_sign():
    p = hk.default_parameters("M")
    tips = hk.fk({}, p)
    for d in hk.FINGERS:
        base = np.array([p[f"{d}_base_{k}"] for k in "xyz"])
        L = sum(p[f"{d}_{s}"] for s in ("L_meta", "L_prox", "L_mid", "L_dist"))
        assert abs(np.linalg.norm(tips[d] - base) - L) < 1e-15
        flexed = hk.fk({d + "_mcp": -0.5}, p)[d]
        assert flexed[2] < tips[d][2] - 1e-3          # flexion (negative) moves the tip palmar (-z)
    # fingers side by side: index radial of middle, little ulnar of ring
    assert tips["index"][1] > tips["middle"][1] > tips["ring"][1] > tips["little"][1]


def test_default_lengths_from_table3():
    p = hk.default_parameters("F")
    assert p["middle_L_prox"] == pytest.approx(0.0256)      # Table 3, female right, M3
    assert p["index_L_dist"] == pytest.approx(0.0223)       # I1
    assert p["little_L_mid"] == pytest.approx(0.0174)       # L2
    pm = hk.default_parameters(("M", 95))
    p50 = hk.default_parameters("M")
    assert pm["index_L_prox"] / p50["index_L_prox"] == pytest.approx(20.1 / 18.6)


# ------------------------------------------------------------------- IK

@pytest.mark.parametrize("sex", ["M", "F"])
@pytest.mark.parametrize("digit", hk.DIGITS)
def test_ik_round_trip(sex, digit):
    p = hk.default_parameters(sex)
    for _ in range(25):
        q = random_posture(coupled=True)
        tip = hk.fk(q, p)[digit]
        if digit == "thumb":
            s = hand.ik_thumb(tip, p)
        else:
            s = hand.ik_finger(digit, tip, p, cmc=q[digit + "_cmc"], abd=q[digit + "_mcp_abd"])
        assert s["n_roots"] == 1
        sol = {k: v for k, v in s.items() if k in hk.JOINT_NAMES}
        assert set(sol) == set(hk.joint_names(digit))
        assert hand.check_static(sol) == []
        q2 = dict(q, **sol)
        assert np.linalg.norm(hk.fk(q2, p)[digit] - tip) < 1e-9
        # the coupling holds in the solution
        if digit == "thumb":
            assert sol["thumb_ip"] == pytest.approx(0.5 * sol["thumb_mcp"], abs=1e-15)
        else:
            assert sol[digit + "_dip"] == pytest.approx(2 / 3 * sol[digit + "_pip"], abs=1e-15)


def test_ik_rejects_unreachable():
    p = hk.default_parameters()
    with pytest.raises(hand.IKError):
        hand.ik_finger("index", [1.0, 0.0, 0.0], p)          # far beyond reach (and off the plane)
    tip = hk.fk({"index_mcp_abd": 0.3, "index_mcp": -0.4}, p)["index"]
    with pytest.raises(hand.IKError):
        hand.ik_finger("index", tip, p, abd=0.0)              # not in the flexion plane for abd = 0
    far = hk.fk({}, p)["thumb"] * 3
    with pytest.raises(hand.IKError):
        hand.ik_thumb(far, p)


# ------------------------------------------------------------ constraints

def test_static_ranges_table6():
    R = hk.static_ranges_deg()
    assert R["index_mcp"] == (-90.0, 40.0)
    assert R["little_pip"] == (-135.0, 0.0)
    assert R["ring_cmc"] == (-10.0, 0.0)
    assert R["index_mcp_abd"] == (-30.0, 30.0)
    assert R["thumb_tmc"] == (-90.0, 15.0)
    assert R["thumb_ip"] == (-80.0, 10.0)


def test_table6_bounds_are_fmi_min_max(fmu_dir):
    from fmpy import read_model_description
    R = hk.static_ranges()
    for version in (2, 3):
        md = read_model_description(str(Path(fmu_dir) / f"fmi{version}" / "HandKinematics.fmu"))
        ins = {v.name: v for v in md.modelVariables if v.causality == "input"}
        assert set(ins) == set(hk.JOINT_NAMES)
        for n, (lo, hi) in R.items():
            assert float(ins[n].min) == pytest.approx(lo, abs=1e-15), n
            assert float(ins[n].max) == pytest.approx(hi, abs=1e-15), n
            assert ins[n].unit == "rad"


def test_fmu_agrees_with_casadi(fmu_dir):
    from fingersim.fmurun import run_fmu
    p = hk.default_parameters()
    q = hand.clip_static(random_posture(coupled=True))
    ref = hk.fk(q, p)
    res = run_fmu(Path(fmu_dir) / "fmi3" / "HandKinematics.fmu", "CoSimulation", 0.02, 0.01, start_values=q)
    for d in hk.DIGITS:
        for i, a in enumerate("xyz"):
            assert abs(res[f"{d}_tip_{a}"][-1] - ref[d][i]) < 1e-12


def test_constraint_functions_flag_violations():
    ok = hand.coupled({"index_mcp": -0.6, "index_pip": -0.45, "thumb_mcp": -0.4}, full_eq1=False)
    assert hand.check_static(ok) == []
    assert not [r for r, _ in hand.check_relations(ok, hand.INTRAFINGER) if r.dependent.endswith("dip")]
    bad = dict(ok, index_pip=math.radians(10.0))                  # hyper-extended PIP
    assert [v[0] for v in hand.check_static(bad)] == ["index_pip"]
    bad = dict(ok, index_dip=0.0)                                 # DIP not 2/3 PIP
    viol = hand.check_relations(bad, hand.INTRAFINGER)
    assert any(r.dependent == "index_dip" for r, _ in viol)
    assert hand.check_posture(bad)["intrafinger"]
    # eq. 6 inequalities: little flexed 80 deg, ring extended
    lim = hand.check_interfinger_limits({"little_mcp": math.radians(-80), "ring_mcp": 0.0})
    assert lim and lim[0][0] == "little_mcp"
    # the grasp tables: a generated posture satisfies them, a perturbed one does not
    for g in ("circular", "prismatic"):
        free = {j: -0.3 for j in hand.grasp_free_joints(g) if j.endswith(("_dip", "_ip"))}
        q = hand.grasp_posture(g, free)
        assert hand.check_relations(q, hand.grasp_relations(g), tol=1e-14) == []
        q["middle_mcp"] += 0.2
        assert [r.dependent for r, _ in hand.check_relations(q, hand.grasp_relations(g))] == ["middle_mcp"]
    with pytest.raises(ValueError):
        hand.grasp_posture("circular", {"index_mcp": -0.5})       # a dependent joint


def test_grasp_tables_read_as_printed():
    circ = {r.dependent: (r.factor, r.independent) for r in hand.grasp_relations("circular")}
    assert circ["index_mcp"] == (pytest.approx(4 / 3), "index_pip")
    assert circ["thumb_tmc"] == (pytest.approx(1.1), "thumb_mcp")
    assert circ["ring_mcp_abd"] == (0.5, "little_mcp_abd")
    pris = {r.dependent: (r.factor, r.independent) for r in hand.grasp_relations("prismatic")}
    assert pris["little_pip"] == (2.0, "little_dip")
    # Table 4 CMC ratios chain to exactly the Table 6 CMC limits (5, 10, 15 deg)
    assert math.degrees(hand.grasp_max_closure("circular", "little_cmc")) == pytest.approx(-15.0)
    q = hand.grasp_posture("circular", {"little_cmc": math.radians(-15)})
    assert math.degrees(q["ring_cmc"]) == pytest.approx(-10) and math.degrees(q["index_cmc"]) == pytest.approx(-5)


# ------------------------------------------------------------------ study

@pytest.mark.slow
def test_study_runs_and_is_consistent(fmu_dir, tmp_path):
    tmp_path = tmp_path / "hand_kinematics"
    run_study("hand_kinematics", tmp_path, fmu_dir=fmu_dir)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert (tmp_path / "report.md").is_file()
    assert list(tmp_path.glob("*.png")) and list(tmp_path.glob("*.csv"))
    for h in ("M50", "F50"):
        for d in hk.DIGITS:
            w = m["workspace"][h][d]
            # reach from the digit base never exceeds the chain length and attains it (extended pose)
            assert w["max_reach_mm"] <= w["chain_length_mm"] + 1e-9
            assert w["max_reach_mm"] >= 0.999 * w["chain_length_mm"]
            ext = [w["bbox_max_mm"][i] - w["bbox_min_mm"][i] for i in range(3)]
            assert max(ext) <= 2 * w["chain_length_mm"] + 1e-9
            ik = m["ik_round_trip"][h][d]
            assert ik["max_position_error_m"] < 1e-9 and ik["n"] > 0
    assert m["workspace"]["M50"]["middle"]["chain_length_mm"] > m["workspace"]["F50"]["middle"]["chain_length_mm"]
    assert m["fmu_vs_casadi"]["max_abs_deviation_m"] < 1e-12
    for g in ("circular", "prismatic"):
        assert m["grasps"][g]["max_grasp_residual_rad"] < 1e-12
        assert m["grasps"][g]["static_violations"] == 0
