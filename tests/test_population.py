"""The population sweep's library functions (fingersim.population): results, statistics, cross-checks.

Light tests on a reduced sweep (P50, one subject per sex) and on small hand-made
cases with known answers; the whole study runs in test_population_sweep.py.
"""

import math

import numpy as np
import pytest

from fingersim import noload, population
from fingersim.anthropometry import finger_parameters, linkage_scale
from fingersim.fmurun import fmu_path

JOINTS = ("mcp", "pip", "dip")


@pytest.fixture(scope="module")
def reduced(fmu_dir, tmp_path_factory):
    """One serial run of the reduced sweep and one more into a second folder."""
    out = tmp_path_factory.mktemp("population")
    runs = [population.run_population_sweep(out / name, fmu_dir, scheduler="serial", percentiles=(50,),
                                            subjects_per_sex=1, progress=False)
            for name in ("a", "b")]
    return runs


def test_results_of_a_reduced_sweep(reduced):
    link = population.linkage_results(reduced[0]["linkage"])
    assert [c["metrics"]["key"] for c in link] == ["design", "M_P50", "F_P50"]
    m50 = link[1]["metrics"]
    assert m50["scale"] == linkage_scale("M", 50) == pytest.approx(83 / 80, rel=1e-15)
    assert not {"task_cpu_s", "task_wall_s", "worker", "id", "task"} & set(m50)
    assert len(link[0]["series"]["time"]) == 2401 and link[0]["series"]["V3"][0] == pytest.approx(0.040223, abs=1e-6)
    dyn = population.noload_results(reduced[0]["noload"])
    # 2 sexes x 1 size x (1 subject + the mean N) + the Table 11 hand
    assert len(dyn) == 5 and dyn[-1]["key"] == "Table11_mean_men"
    ref = dyn[-1]
    assert set(ref) == {"key", "sex", "percentile", "subject", "cycles", "L_total_mm", "A", "B"}
    # the finger_dynamics study's numbers for the Table 11 hand (reading A) and Table 9's omega max (B)
    assert ref["A"]["mean_power_W"] == pytest.approx(1.3335, abs=1e-4)
    for j, v in zip(JOINTS, (12.164, 15.026, 10.018)):
        assert ref["B"][f"omega_max_{j}_rad_s"] == pytest.approx(v, abs=5e-4)
    assert ref["A"]["period_s"] == pytest.approx(noload.period(noload.CYCLES_MEN, "A"), rel=1e-15)
    m = next(c for c in dyn if c["key"] == "M_P50_mean")
    assert m["L_total_mm"] == pytest.approx(1e3 * sum(finger_parameters("M", 50)[k] for k in ("L1", "L2", "L3")),
                                            rel=1e-12)
    flat = population.flat_noload_row(ref)
    assert flat["mean_power_W_A"] == ref["A"]["mean_power_W"] and flat["period_s_B"] == ref["B"]["period_s"]
    assert list(flat)[:6] == ["key", "sex", "percentile", "subject", "cycles", "L_total_mm"]


def test_sweeps_identical(reduced):
    a, b = reduced
    assert population.sweeps_identical(a, b)
    b["noload"].rows[0] = dict(b["noload"].rows[0], mean_power_W_A=b["noload"].rows[0]["mean_power_W_A"] + 1e-15)
    try:
        assert not population.sweeps_identical(a, b)
    finally:
        b["noload"].rows[0] = a["noload"].rows[0]


def test_summary_statistics():
    s = population.summary_statistics([1.0, 2.0, 3.0, 4.0])
    assert s == {"n": 4, "mean": 2.5, "sd": pytest.approx(math.sqrt(5 / 3), rel=1e-15), "min": 1.0, "max": 4.0}
    assert population.summary_statistics([7.0]) == {"n": 1, "mean": 7.0, "sd": 0.0, "min": 7.0, "max": 7.0}


def _run(key, scale, t, bump=0.0):
    series = {"time": t, "alpha": 1.658 - 0.4 * t}
    for i, k in enumerate(population.LENGTH_OUTPUTS):
        series[k] = scale * (i + 1.0) * np.cos(t + i)
    series["V3"] = series["V3"] * (1.0 + bump)
    return {"metrics": {"key": key, "scale": scale}, "series": series}


def test_scaling_law_deviation():
    t = np.linspace(0.0, 2.4, 241)
    ref = _run("design", 1.0, t)
    hands = [_run("exact", 1.1, t), _run("off", 0.9, t, bump=3e-7)]
    law = population.scaling_law_deviation(hands, ref)
    assert law["per_hand"]["exact"]["max_rel_deviation"] < 1e-15
    assert law["max_rel_deviation"] == pytest.approx(3e-7, rel=1e-6)
    assert (law["worst_hand"], law["worst_output"]) == ("off", "V3")
    assert law["alpha_max_abs_deviation_rad"] == 0.0


def _case(key, sex, p, subject, cycles, peaks, power):
    nums = {f"peak_tau_{j}_N_mm": v for j, v in zip(JOINTS, peaks)}
    nums.update({f"peak_tau_{j}_pct_hasser": 100 * v / h for j, v, h in zip(JOINTS, peaks, (4630, 2280, 775))})
    nums.update({f"mean_P_{j}_W": power / 3 for j in JOINTS})
    nums.update({f"max_P_{j}_W": power for j in JOINTS})
    nums.update({f"omega_max_{j}_rad_s": cycles for j in JOINTS})
    nums["mean_power_W"] = power
    return {"key": key, "sex": sex, "percentile": p, "subject": subject, "cycles": cycles, "L_total_mm": 80.0,
            "A": dict(nums), "B": {k: 2 * v for k, v in nums.items()}}


CASES = [
    _case("M_P5_1", "M", 5, "1", 20.0, (100.0, 200.0, 300.0), 1.0),
    _case("M_P95_1", "M", 95, "1", 20.0, (110.0, 190.0, 310.0), 1.0),
    _case("M_P5_2", "M", 5, "2", 30.0, (150.0, 250.0, 387.5), 2.0),        # DIP at 50 % of 775
    _case("F_P5_1", "F", 5, "1", 25.0, (90.0, 180.0, 200.0), 1.5),
    _case("M_P5_mean", "M", 5, "mean", 26.1, (120.0, 210.0, 320.0), 1.2),
    _case("M_P95_mean", "M", 95, "mean", 26.1, (132.0, 189.0, 320.0), 1.2),
    _case("Table11_mean_men", "ref", 0, "Table 11", 26.1, (4000.0, 2000.0, 700.0), 9.0),   # not a subject
]


def test_distribution_closest_and_size_effect():
    assert [c["key"] for c in population.subject_cases(CASES)] == ["M_P5_1", "M_P95_1", "M_P5_2", "F_P5_1"]
    dist, rows = population.noload_distribution(CASES)
    assert set(dist) == {"men", "women"} and set(dist["men"]) == {"A", "B"}
    men = dist["men"]["A"]["peak_tau_mcp_N_mm"]
    assert (men["n"], men["mean"], men["min"], men["max"]) == (3, 120.0, 100.0, 150.0)
    assert men["sd"] == pytest.approx(np.std([100.0, 110.0, 150.0], ddof=1), rel=1e-15)
    assert dist["women"]["B"]["mean_power_W"] == {"n": 1, "mean": 3.0, "sd": 0.0, "min": 3.0, "max": 3.0}
    assert len(rows) == 2 * 2 * len(population.DIST_KEYS)
    assert rows[0] == {"sex": "men", "reading": "A", "quantity": "peak_tau_mcp_N_mm", **men}
    best = population.closest_to_limits(CASES, "A")
    assert (best["key"], best["joint"], best["peak_tau_N_mm"]) == ("M_P5_2", "dip", 387.5)
    assert best["pct_of_limit"] == pytest.approx(50.0, rel=1e-15)
    eff = population.size_effect(CASES, (5, 95))
    assert set(eff) == {"men"} and not any(k.startswith("omega") for k in eff["men"])
    assert eff["men"]["peak_tau_mcp_N_mm"] == pytest.approx(10.0, rel=1e-12)
    assert eff["men"]["peak_tau_pip_N_mm"] == pytest.approx(-10.0, rel=1e-12)
    assert eff["men"]["mean_power_W"] == 0.0


def test_crosscheck_tasks():
    tasks = population.noload_tasks((5, 50, 95), subjects_per_sex=2)
    picks = population.crosscheck_tasks(tasks, (5, 50, 95))
    ids = [p["id"] for p in picks]
    assert ids[:4] == ["Table11_mean_men", "M_P50_mean", "F_P5_mean", "M_P95_mean"]
    fastest = max(population.subject_cases(tasks), key=lambda s: s["cycles"])["cycles"]
    slowest = min(population.subject_cases(tasks), key=lambda s: s["cycles"])["cycles"]
    assert picks[4]["cycles"] == fastest and picks[4]["percentile"] == 95   # the ties: the largest hand
    assert picks[5]["cycles"] == slowest and picks[5]["percentile"] == 95   # the ties: the largest hand
    assert len(set(ids)) == len(ids)


def test_fmu_vs_casadi(fmu_dir):
    spec = next(t for t in population.noload_tasks((50,), 0) if t["hand"] == "table11")
    fmus = {"FMI3 CS": fmu_path(fmu_dir, "FingerInverseDynamics", 3)}
    row = population.noload_task(spec, {"inverse": fmus["FMI3 CS"]})
    case = {"key": spec["id"], **{rd: {k[:-2]: v for k, v in row.items() if k.endswith("_" + rd)} for rd in "AB"}}
    x = population.fmu_vs_casadi([spec], fmus, [case])
    assert [(c["reading"], c["fmu"]) for c in x["cases"]] == [("A", "FMI3 CS"), ("B", "FMI3 CS")]
    for c in x["cases"]:
        assert c["max_rel_deviation_series"] < 1e-12 and c["max_rel_deviation_numbers"] < 1e-12
    assert x["cases"][0]["mean_power_W_casadi"] == pytest.approx(1.3335, abs=1e-4)
    assert x["sweep_numbers_max_rel_deviation"] < 1e-12


def test_linkage_vs_casadi(fmu_dir):
    spec = {"id": "M_P50", "sex": "M", "percentile": 50, "scale": linkage_scale("M", 50)}
    r = population.linkage_task(spec, {"linkage": fmu_path(fmu_dir, "UnderactuatedFinger", 3)})
    hand = {"metrics": {"key": "M_P50", "percentile": 50, "scale": spec["scale"]}, "series": r["series"]}
    other = {"metrics": {"key": "M_P5", "percentile": 5, "scale": 1.0}, "series": r["series"]}
    rows = population.linkage_vs_casadi([hand, other], 50)
    assert [x["key"] for x in rows] == ["M_P50"]
    assert rows[0]["max_rel_deviation"] < 1e-9 and rows[0]["worst_output"] in population.LENGTH_OUTPUTS
    # CasADi's tip speed at the start: the design's 40.223 mm/s times the scale
    assert rows[0]["tip_speed_start_mm_s_casadi"] == pytest.approx(40.223 * spec["scale"], abs=2e-3)
