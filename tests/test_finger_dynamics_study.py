"""Study finger_dynamics: run it into a temporary folder and check its numbers against the paper.

The bounds are the ones the published numbers support: Table 9 to 0.01 rad/s
(printed to 3 decimals), the maximum joint powers within 2 %, the mean power
within the rounding of the printed 1.3 W, the Table 10 fractions within 2
percentage points; FMU and CasADi inverse dynamics within 1e-8 (relative);
the forward check within 1e-4 rad.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from fingersim.models.finger_dynamics import default_parameters
from fingersim.runner import run_study

#: these tests run a whole study
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
JOINTS = ("mcp", "pip", "dip")
D_RAD = {"mcp": math.radians(85), "pip": math.radians(105), "dip": math.radians(70)}
PAPER = {
    "omega_max": {"men": {"mcp": 12.164, "pip": 15.026, "dip": 10.018},
                  "women": {"mcp": 12.118, "pip": 14.969, "dip": 9.979}},
    "cycles": {"men": (26.1, 3.843), "women": (26.0, 4.784)},
    "f_k": {"mcp": 38.05, "pip": 38.48, "dip": 38.58},
    "f_c": {"mcp": 57.58, "pip": 60.59, "dip": 61.0},
    "f_d": {"mcp": 4.37, "pip": 0.93, "dip": 0.42},
    "mean_power": 1.3,
    "max_power": {"mcp": 1.24, "pip": 1.94, "dip": 0.86},
    "hasser": {"mcp": 4630.0, "pip": 2280.0, "dip": 775.0},
}
FIGURES = ("fig6_muscle_torques.png", "fig_hasser_limits.png", "fig_torque_parts.png", "fig_joint_powers.png",
           "fig_motion_law.png", "fig_forward_check.png")
CSVS = ("inverse_dynamics_men_reading_A.csv", "inverse_dynamics_men_reading_B.csv", "forward_check_reading_A.csv",
        "forward_check_reading_B.csv", "table9_subjects.csv", "comparison.csv")


@pytest.fixture(scope="module")
def study(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("results") / "finger_dynamics"
    returned = run_study("finger_dynamics", out, fmu_dir=fmu_dir).metrics
    metrics = json.loads((out / "metrics.json").read_text())
    return out, metrics, returned


def test_outputs_written(study):
    out, metrics, returned = study
    for f in FIGURES + CSVS + ("report.md", "metrics.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f


def test_table9_omega_max_reading_B(study):
    _, m, _ = study
    assert m["omega_max_reading"] == "B" and m["reading_per_number"]["table9_omega_max"] == "B"
    for sex, n in (("men", 26.1), ("women", 26.0)):
        for j in JOINTS:
            ours = m["omega_max_rad_s"][sex][j]
            assert ours == pytest.approx(math.pi * D_RAD[j] * n / 10.0, rel=1e-12)   # D w / 2, w = 2 pi N/10
            assert abs(ours - PAPER["omega_max"][sex][j]) < 0.01
            # reading A (the law as printed) gives half: it is not the one of Table 9
            assert m["omega_max_rad_s_by_reading"]["A"][sex][j] == pytest.approx(ours / 2, rel=1e-12)


def test_table9_population(study):
    out, m, _ = study
    with open(out / "table9_subjects.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 20
    for sex, (mean, sd) in PAPER["cycles"].items():
        p = m["table9_population"][sex]
        n = np.array([float(r["cycles_in_10_s"]) for r in rows if r["sex"] == sex])
        assert p["subjects"] == 10 == len(n)
        assert p["cycles_mean"] == pytest.approx(mean, abs=1e-9)
        assert p["cycles_sd"] == pytest.approx(sd, abs=5e-4)
        for j in JOINTS:
            om = np.array([float(r[f"omega_max_{j}_B_rad_s"]) for r in rows if r["sex"] == sex])
            assert np.allclose(om, math.pi * D_RAD[j] * n / 10.0, rtol=1e-9)
            assert p["omega_max_mean_rad_s"][j] == pytest.approx(PAPER["omega_max"][sex][j], abs=0.01)
            assert p["omega_max_sd_rad_s"][j] == pytest.approx(np.std(om, ddof=1), rel=1e-9)


def test_powers_match_reading_A(study):
    _, m, _ = study
    for key in ("mean_power", "max_joint_power"):
        assert m["reading_per_number"][key] == "A"
    for j in JOINTS:
        a = m["max_joint_power_W"]["A"][j]
        assert abs(a - PAPER["max_power"][j]) / PAPER["max_power"][j] < 0.02
        # reading B (twice the speed) is about 3.3 times larger: clearly not the paper's
        assert m["max_joint_power_W"]["B"][j] > 3 * PAPER["max_power"][j]
    # the paper prints 1.3 W: two significant digits
    assert 1.25 <= m["mean_power_W"]["A"] < 1.35
    assert m["mean_power_W"]["B"] > 4.0
    assert "mean_net_sum" in m["power_definitions"]["mean_power_W"]
    assert "max_P" in m["power_definitions"]["max_joint_power_W"]


def test_mean_power_is_the_damping_loss(study):
    """Independent check of the mean-power definition from the CSV: mean sum P = mean sum c omega^2."""
    out, m, _ = study
    data = np.genfromtxt(out / "inverse_dynamics_men_reading_A.csv", delimiter=",", names=True)
    assert len(data) == m["samples_per_cycle"]
    P = sum(data[f"P_{j}_W"] for j in JOINTS)
    c = default_parameters()          # the model's joint damping c1..c3 (N m s/rad)
    damping = sum(c[f"c{k + 1}"] * data[f"omega_{j}_rad_s"] ** 2 for k, j in enumerate(JOINTS))
    assert np.mean(P) == pytest.approx(m["mean_power_W"]["A"], rel=1e-10)
    assert np.mean(P) == pytest.approx(np.mean(damping), rel=1e-9)
    for j in JOINTS:
        assert np.allclose(data[f"P_{j}_W"], data[f"tau_{j}_N_m"] * data[f"omega_{j}_rad_s"], rtol=1e-9, atol=1e-15)
        assert np.max(data[f"P_{j}_W"]) == pytest.approx(m["max_joint_power_W"]["A"][j], rel=1e-10)


def test_table10_fractions(study):
    _, m, _ = study
    assert m["fractions_reading"] == "A" and m["reading_per_number"]["table10_fractions"] == "A"
    assert m["fractions_definition"].startswith("instant_sum")
    for j in JOINTS:
        assert sum(m["fractions"][f][j] for f in ("f_k", "f_c", "f_d")) == pytest.approx(100.0, abs=1e-9)
        for f in ("f_k", "f_c", "f_d"):
            assert abs(m["fractions"][f][j] - PAPER[f][j]) < 2.0, (f, j)
        assert abs(m["fractions"]["f_d"][j] - PAPER["f_d"][j]) < 0.5
    # every reading-B candidate misses Table 10 by more than 5 percentage points
    assert min(m["fraction_candidate_max_error_pct_points"]["B"].values()) > 5.0
    assert set(m["fraction_candidates"]["A"]) == set(m["fraction_candidate_definitions"])


def test_hasser_limits_not_exceeded(study):
    _, m, _ = study
    for rd in ("A", "B"):
        for j in JOINTS:
            assert 0 < m["torque_peak_N_mm"][rd][j] < 0.5 * PAPER["hasser"][j]


def test_fmu_inverse_dynamics_equals_casadi(study):
    _, m, _ = study
    fi = m["fmu_inverse_vs_casadi"]
    assert set(fi["per_interface"]) == {"FMI2 CS", "FMI2 ME", "FMI3 CS", "FMI3 ME"}
    for label, v in fi["per_interface"].items():
        assert set(v) == {"A", "B"}
        for rd, dev in v.items():
            assert dev <= 1e-8, (label, rd, dev)
            d = fi["derived_abs_deviation"][label][rd]
            assert d["fractions_pct_points"] < 1e-6 and d["max_joint_power_W"] < 1e-8 and d["mean_power_W"] < 1e-8
    assert fi["max_rel_deviation"] <= 1e-8


def test_forward_check_reproduces_motion_law(study):
    _, m, _ = study
    fc = m["forward_check"]
    for rd in ("A", "B"):
        for label in ("FMI2 CS", "FMI3 CS"):
            errs = fc["max_abs_error_rad"][rd][label]
            assert set(errs) == set(JOINTS)
            assert max(errs.values()) < 1e-4, (rd, label, errs)
            v = fc["variants"][rd][label]
            # the mid-step feed is second order: 10 x coarser step, about 100 x larger error
            ratio = max(v["midpoint_coarse"]["max_abs_error_rad"].values()) / max(errs.values())
            assert 30 < ratio < 300
            # holding tau(t_k) is first order and misses the requirement at the same step
            assert max(v["left_point"]["max_abs_error_rad"].values()) > 1e-4
    assert fc["max_abs_error_rad_overall"] < 1e-4
    # the ME equations agree with CS under constant torques
    assert fc["model_exchange_side_check"]["constant_torque_me_vs_cs_max_abs_rad"] < 1e-7


def test_report_states_readings_definitions_and_distances(study):
    out, m, _ = study
    text = (out / "report.md").read_text()
    for phrase in ("reading **B**", "reading **A**", "mean_t[ |C_xj(t)| / (|C_kj(t)|",
                   "`max_t P_j(t)`", "mean_t sum_j P_j(t)", "## Distances above 5 %", "Hasser", "Deshpande"):
        assert phrase in text, phrase
    rows = m["comparison"]
    # every published number of the no-load test is reported with its distance
    for q in ("Table 9 omega max, men", "Table 9 omega max, women", "Table 10 f_k", "Table 10 f_c", "Table 10 f_d",
              "maximum joint power"):
        assert sum(r["quantity"] == q for r in rows) == 3, q
    assert sum(r["quantity"] == "mean power" for r in rows) == 1
    for r in rows:
        assert r["abs_distance"] == pytest.approx(r["ours"] - r["paper"], abs=1e-12)
    # each distance above 5 % is explained in the report
    section = text.split("## Distances above 5 %")[1].split("\n## ")[0]
    for r in rows:
        if abs(r["rel_distance_pct"]) > 5:
            key = "Table 10 f_d" if r["quantity"].startswith("Table 10") else \
                "Deshpande" if "Deshpande" in r["quantity"] else "peak |C_m|"
            assert f"**{key}**" in section, r["quantity"]


def test_paper_claims_in_the_report(study):
    out, metrics, _ = study
    text = (out / "report.md").read_text()
    # Welch's t test of Table 9 (issue 14): computed, in metrics and report
    w = metrics["table9_sex_difference_welch"]
    assert abs(w["t"] - 0.0515) < 5e-4 and w["p"] > 0.95
    assert f"t = {w['t']:.4f}" in text and f"p = {w['p']:.4f}" in text
    # the torque peaks against Hasser's limits, generated from the run
    share_a = max(100 * metrics["torque_peak_N_mm"]["A"][j] / metrics["hasser_limit_N_mm"][j]
                  for j in ("mcp", "pip", "dip"))
    assert 15.0 < share_a < 35.0
    assert f"{share_a:.1f} % of its limit under reading A" in text
    assert metrics["hasser_unit_assumed"] == "N mm" and "N mm is assumed" in text
