"""Study prosthetic_grasp: its claims asserted from its metrics against bounds written here (issue 8)."""

import json

import numpy as np
import pytest

from fingersim.runner import run_study

#: the design goal of issue 8 (not read from the study)
OVERSHOOT_MAX_PCT = 5.0
STEADY_ERROR_MAX = {"grasp_sensor": 0.02, "grasp_sensorless": 0.10}      # fraction of the target
KEYS = {"target_force_N", "peak_contact_force_N", "force_overshoot_pct", "force_settling_time_s",
        "steady_force_error_N", "time_to_contact_s", "peak_voltage_V", "peak_current_A", "damage_margin_min_N"}


@pytest.fixture(scope="module")
def study(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("prosthetic_grasp") / "run"
    returned = run_study("prosthetic_grasp", out, fmu_dir=fmu_dir)
    return out, json.loads((out / "metrics.json").read_text()), returned


def _cases(m):
    for size, per in m["sizes"].items():
        for obj, cc in per.items():
            for ctl, v in cc.items():
                yield size, obj, ctl, v


def test_every_case_has_exactly_the_issue_keys(study):
    _, m, _ = study
    cases = list(_cases(m))
    assert {c[0] for c in cases} == {"M50", "F50"}
    assert {c[1] for c in cases} == {"rigid", "medium", "delicate"}
    assert {c[2] for c in cases} == {"velocity_only", "grasp_sensor", "grasp_sensorless"}
    assert len(cases) == 18
    for *_, v in cases:
        assert set(v) == KEYS


def test_objects_span_100x_and_the_delicate_one_breaks_at_a_few_newtons(study):
    _, m, _ = study
    k = {n: o["k_eff_N_m"] for n, o in m["objects"].items()}
    assert k["rigid"] / k["delicate"] >= 100 * (1 - 1e-9)
    assert 1.0 <= m["objects"]["delicate"]["F_damage"] <= 5.0


@pytest.mark.parametrize("ctl", ["grasp_sensor", "grasp_sensorless"])
def test_design_goal_of_the_grasp_controllers(study, ctl):
    _, m, _ = study
    for size, obj, c, v in _cases(m):
        if c != ctl:
            continue
        target = v["target_force_N"]
        assert v["force_overshoot_pct"] <= OVERSHOOT_MAX_PCT, (size, obj, v)
        assert abs(v["steady_force_error_N"]) <= STEADY_ERROR_MAX[ctl] * target, (size, obj, v)
        assert v["force_settling_time_s"] is not None and v["force_settling_time_s"] < 1.0, (size, obj, v)
        assert v["time_to_contact_s"] is not None
        assert v["peak_voltage_V"] <= 6.0 + 1e-12
        if obj == "delicate":
            assert v["damage_margin_min_N"] > 0, (size, v)


def test_velocity_only_control_damages_the_delicate_object(study):
    _, m, _ = study
    for size, per in m["sizes"].items():
        v = per["delicate"]["velocity_only"]
        assert v["damage_margin_min_N"] < 0 and v["peak_contact_force_N"] > m["objects"]["delicate"]["F_damage"]
        # and every grasp controller stays below the velocity-only peak on every object
        for obj, cc in per.items():
            for ctl in ("grasp_sensor", "grasp_sensorless"):
                assert cc[ctl]["peak_contact_force_N"] < cc["velocity_only"]["peak_contact_force_N"]


def test_metrics_recomputed_from_the_run_csv(study):
    out, m, _ = study
    for size, obj, ctl, v in _cases(m):
        data = np.genfromtxt(out / f"run_{size}_{obj}_{ctl}.csv", delimiter=",", names=True, deletechars="")
        F, t = data["object.F_normal"], data["time"]
        assert np.max(F) == pytest.approx(v["peak_contact_force_N"], rel=1e-12)
        assert t[np.flatnonzero(F > 0)[0]] == pytest.approx(v["time_to_contact_s"], abs=1e-12)
        assert np.max(np.abs(data["ctrl.command"])) == pytest.approx(v["peak_voltage_V"], rel=1e-12)
        assert np.min(data["object.damage_margin"]) == pytest.approx(v["damage_margin_min_N"], abs=1e-12)
        # the object's own law: damage margin = F_damage - F_normal at every row
        assert np.allclose(data["object.damage_margin"], m["objects"][obj]["F_damage"] - F, rtol=0, atol=1e-9)


def test_loop_break_is_harmless_and_the_cosimulation_converges(study):
    _, m, _ = study
    c = m["coupling"]
    assert max(c["inertia_ratio"].values()) < 0.1
    rows = c["step_halving"]
    target = m["design"]["force_target_N"]
    # the metrics the study reports change by less than 0.5 % of the target when h is halved
    for r in rows:
        assert r["metric_change_peak_contact_force_N"] < 0.005 * target, r
        assert r["metric_change_steady_force_error_N"] < 0.005 * target, r
    # pointwise (dominated by the impact instant) the difference shrinks at about first order
    assert rows[0]["object.F_normal"] < 0.1 * target
    assert rows[-1]["order_object.F_normal"] > 0.7


def test_ssp_run_agrees_with_the_master_within_the_derived_bound(study):
    out, m, _ = study
    s = m["ssp"]
    assert (out / "prosthetic_grasp.ssp").is_file()
    for f in ("object.F_normal", "finger.alpha"):
        assert s[f]["max_difference"] <= s[f]["bound"], (f, s[f])
    assert s["object.F_normal"]["bound"] < 0.05 * m["design"]["force_target_N"]


def test_outputs_and_report(study):
    out, m, returned = study
    for f in returned.files + ["report.md", "metrics.json"]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert len(m["figures"]) == 5
    text = (out / "report.md").read_text()
    for size, ok in m["design_goal_met"].items():
        assert (f"The design goal is met in every check for the {m['size_labels'][size]}" in text) == ok
        # the statement follows the checks, each of which has a bound of its own
        checks = m["design_goal"][size]
        assert ok == all(c["met"] for c in checks.values())
    # no partial folder is left next to the results
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]
