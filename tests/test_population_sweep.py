"""Study population_sweep: a reduced sweep (P5 and P50, 3 subjects per sex) into a temporary folder.

Checks real values: the linkage scaling law to 1e-9 (relative), the P50 man's
and the Table 11 hand's no-load numbers against fingersim.noload (CasADi) and
the finger_dynamics study's published-beside values, the FMU/CasADi
agreement, the distribution tables against the cases, and that dask's
LocalCluster (dask.distributed) returns exactly the serial result.
"""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fingersim import noload
from fingersim.anthropometry import finger_parameters, linkage_scale
from fingersim.runner import load_study, run_study

#: these tests run a whole study
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
JOINTS = ("mcp", "pip", "dip")
PCTS = (5, 50)
SUBJECTS = 3
HASSER = {"mcp": 4630.0, "pip": 2280.0, "dip": 775.0}
FILES = ("report.md", "metrics.json", "linkage_hands.csv", "linkage_tip_speed.csv", "noload_cases.csv",
         "noload_distribution.csv", "fmu_vs_casadi.csv", "fig_linkage_tip_speed.png",
         "fig_peak_torque_vs_cycles.png", "fig_population_boxplots.png")


@pytest.fixture(scope="module")
def study(fmu_dir, tmp_path_factory):
    mod = load_study("population_sweep")
    out = tmp_path_factory.mktemp("results") / "population_sweep"
    returned = run_study("population_sweep", out, fmu_dir=fmu_dir, workers=2, percentiles=PCTS,
                         subjects_per_sex=SUBJECTS, schedulers=("serial", "local"),
                         benchmark_sizes=(4, 8)).metrics
    metrics = json.loads((out / "metrics.json").read_text())
    return mod, out, metrics, returned


def _case(metrics, key):
    return next(c for c in metrics["noload"]["cases"] if c["key"] == key)


def test_outputs_written(study):
    _, out, metrics, returned = study
    for f in FILES:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert metrics["swept"]["percentiles"] == list(PCTS)
    # 2 sexes x 2 sizes x (3 subjects + the mean N) + the Table 11 hand
    assert metrics["swept"]["noload_cases"] == 2 * 2 * (SUBJECTS + 1) + 1
    assert metrics["swept"]["linkage_hands"] == 4
    report = (out / "report.md").read_text()
    assert "Scaling-law check" in report and "speed-up" in report


def test_linkage_scaling_law(study):
    _, out, metrics, _ = study
    law = metrics["linkage"]["scaling_law"]
    assert law["max_rel_deviation"] < 1e-9
    assert law["alpha_max_abs_deviation_rad"] < 1e-12
    # independently, from the written tip speeds: V3(s) = s V3(design)
    with open(out / "linkage_tip_speed.csv") as fh:
        rows = list(csv.DictReader(fh))
    v = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    design = v["V3_design_mm_s"]
    assert len(design) == 2401 and design[0] == pytest.approx(40.223, abs=1e-3)   # linkage_kinematics
    hands = {c["key"]: c for c in metrics["linkage"]["cases"]}
    for sex in ("M", "F"):
        for p in PCTS:
            key = f"{sex}_P{p}"
            s = linkage_scale(sex, p)
            assert hands[key]["scale"] == s
            law_v = s * design
            # the CSV carries 12 significant digits
            assert np.max(np.abs(v[f"V3_{key}_mm_s"] - law_v)) / np.max(law_v) < 1e-9
            assert hands[key]["tip_speed_drop_pct"] == pytest.approx(hands["design"]["tip_speed_drop_pct"], rel=1e-9)
            assert hands[key]["tip_path_length_mm"] == pytest.approx(s * hands["design"]["tip_path_length_mm"],
                                                                     rel=1e-9)
            assert hands[key]["peak_tip_acceleration_mm_s2"] == pytest.approx(
                s * hands["design"]["peak_tip_acceleration_mm_s2"], rel=1e-9)
    assert hands["M_P50"]["scale"] == pytest.approx(83 / 80, rel=1e-15)
    assert hands["F_P50"]["middle_finger_mm"] == pytest.approx(77.0, rel=1e-12)
    assert hands["design"]["tip_speed_drop_pct"] == pytest.approx(16.4, abs=0.05)        # paper 16.4 %
    for c in metrics["fmu_vs_casadi"]["linkage"]:
        assert c["max_rel_deviation"] < 1e-9


def _noload_numbers(cycles, reading, params):
    r = noload.inverse_dynamics_along_law(cycles, reading, params, 4000)
    tq = noload.torque_peaks(r)
    pw = noload.power_candidates(r)
    out = {}
    for j in JOINTS:
        out[f"peak_tau_{j}_N_mm"] = 1e3 * tq["peak"][j]
        out[f"peak_tau_{j}_pct_hasser"] = 1e5 * tq["peak"][j] / HASSER[j]
        out[f"mean_P_{j}_W"] = float(np.mean(r["P_" + j]))
        out[f"max_P_{j}_W"] = pw["max"]["max_P"][j]
    out["mean_power_W"] = pw["mean"]["mean_net_sum"]
    return out


@pytest.mark.parametrize("reading", ["A", "B"])
def test_p50_man_equals_noload(study, reading):
    _, _, metrics, _ = study
    case = _case(metrics, "M_P50_mean")
    assert case["cycles"] == noload.CYCLES_MEN
    assert case["L_total_mm"] == pytest.approx(1e3 * sum(finger_parameters("M", 50)[k] for k in ("L1", "L2", "L3")),
                                               rel=1e-12)
    ref = _noload_numbers(noload.CYCLES_MEN, reading, finger_parameters("M", 50))
    for k, v in ref.items():
        assert case[reading][k] == pytest.approx(v, rel=1e-12, abs=0), k


def test_table11_hand_equals_finger_dynamics_study(study):
    _, _, metrics, _ = study
    case = _case(metrics, "Table11_mean_men")
    a = case["A"]
    ref = _noload_numbers(noload.CYCLES_MEN, "A", None)
    for k, v in ref.items():
        assert a[k] == pytest.approx(v, rel=1e-12, abs=0), k
    # the numbers of the finger_dynamics study / noload docstring (reading A, men, N = 26.1)
    # (noload's docstring prints 1.334; the value is 1.33346)
    assert a["mean_power_W"] == pytest.approx(1.3335, abs=1e-4)
    for j, v in zip(JOINTS, (1.254, 1.955, 0.869)):
        assert a[f"max_P_{j}_W"] == pytest.approx(v, abs=5e-4)
    # Table 9 omega max with reading B
    for j, v in zip(JOINTS, (12.164, 15.026, 10.018)):
        assert case["B"][f"omega_max_{j}_rad_s"] == pytest.approx(v, abs=5e-4)
        assert case["A"][f"omega_max_{j}_rad_s"] == pytest.approx(v / 2, abs=5e-4)


def test_fmu_equals_casadi(study):
    _, _, metrics, _ = study
    x = metrics["fmu_vs_casadi"]
    assert len(x["cases"]) >= 8
    assert x["max_rel_deviation_series"] < 1e-12
    assert x["max_rel_deviation_numbers"] < 1e-12
    assert x["sweep_numbers_max_rel_deviation"] < 1e-12


def test_distribution_and_closest(study):
    _, _, metrics, _ = study
    nl = metrics["noload"]
    subj = [c for c in nl["cases"] if c["subject"] not in ("mean", "Table 11")]
    for sex, name in (("M", "men"), ("F", "women")):
        grp = [c for c in subj if c["sex"] == sex]
        assert len(grp) == len(PCTS) * SUBJECTS
        for q in ("peak_tau_mcp_N_mm", "mean_power_W", "max_P_pip_W"):
            vals = np.array([c["A"][q] for c in grp])
            d = nl["distribution"][name]["A"][q]
            assert d["mean"] == pytest.approx(vals.mean(), rel=1e-12)
            assert d["sd"] == pytest.approx(vals.std(ddof=1), rel=1e-12)
            assert (d["min"], d["max"]) == (vals.min(), vals.max())
        # mean power is the damping loss: independent of the size, ~ N^2
        for c in grp:
            same_n = [o for o in grp if o["subject"] == c["subject"]]
            assert max(o["A"]["mean_power_W"] for o in same_n) == pytest.approx(c["A"]["mean_power_W"], rel=1e-9)
    best = nl["closest_to_limits"]["A"]
    top = max(max(c["A"][f"peak_tau_{j}_pct_hasser"] for j in JOINTS) for c in subj)
    assert best["pct_of_limit"] == top
    assert 0 < top < 100   # far below Hasser's limits in the no-load test


def _rows(path):
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k not in ("task_cpu_s", "task_wall_s", "worker")}
                for r in csv.DictReader(fh)]


def test_dask_equals_serial(study):
    _, out, metrics, _ = study
    assert metrics["schedulers_identical"] == {"local": True}
    t = metrics["timing"]
    assert t["serial_s"] > 0 and t["local_s"] > 0 and t["speedup_local"] == pytest.approx(t["serial_s"] / t["local_s"])
    # independently, from the sweeps' own folders: the same rows and series, every task written
    for part, n in (("linkage", 1 + 2 * len(PCTS)), ("noload", 2 * len(PCTS) * (SUBJECTS + 1) + 1)):
        a, b = _rows(out / "sweep_serial" / part / "results.csv"), _rows(out / "sweep_local" / part / "results.csv")
        assert len(a) == n and sorted(a, key=lambda r: r["task"]) == sorted(b, key=lambda r: r["task"])
    for f in (out / "sweep_serial" / "linkage" / "series").glob("*.csv"):
        assert (out / "sweep_local" / "linkage" / "series" / f.name).read_bytes() == f.read_bytes()
    # the fast runner against fmpy's simulate_fmu on the same task: the same numbers
    c = t["task_cpu"]
    assert c["max_rel_difference"] <= 1e-12 and c["fmpy_cpu_s"] > 0 and c["fast_cpu_s"] > 0
    b = t["benchmark"]
    assert b["sizes"] == [4, 8] and set(b["speedup"]) == {"4", "8"}


def test_timing_sentences_follow_the_measurement(study):
    _, out, metrics, _ = study
    t = metrics["timing"]
    load = t["machine_load"]
    assert load["cpu_count"] == t["cpu_count"]
    known = [x for x in (load["before"], load["after"]) if x is not None]
    assert load["loaded"] == (bool(known) and max(known) >= 0.5 * t["cpu_count"])
    s = t["speedup_local"]
    sentence = next(x for x in t["interpretation"] if "local scheduler" in x)
    if s > 1.2:
        assert "parallel gain was measured" in sentence
    elif s < 0.9:
        assert "slower than serial" in sentence
    else:
        assert "no parallel gain was measured" in sentence
    assert f"{s:.2f}x" in sentence
    report = (out / "report.md").read_text()
    assert load["sentence"] in report and sentence in report
    assert "processes do run in parallel" not in report
    assert f"{t['task_cpu']['ratio']:.2f}x less" in report
