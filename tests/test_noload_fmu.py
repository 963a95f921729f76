"""fingersim.noload_fmu (the no-load test through the FMUs) and the Table 9 population and the
reading per number of fingersim.noload (bounds written here, from the paper and by hand)."""

import math

import numpy as np
import pytest

from fingersim import noload, noload_fmu
from fingersim.fmurun import INTERFACES, fmu_path
from fingersim.models.finger_dynamics import JOINTS


def test_table9_population_is_the_printed_table():
    rows, pop = noload.table9_population()
    assert len(rows) == 20 and {r["sex"] for r in rows} == {"men", "women"}
    for sex, (mean, sd) in (("men", (26.1, 3.843)), ("women", (26.0, 4.784))):
        p = pop[sex]
        assert p["subjects"] == 10
        assert p["cycles_mean"] == pytest.approx(mean, abs=1e-9) and abs(p["cycles_sd"] - sd) < 5e-4
        assert p["freq_Hz_mean"] == pytest.approx(mean / 10, rel=1e-12)
        assert p["paper"]["cycles_mean"] == mean and p["paper"]["cycles_sd"] == sd
        for j in JOINTS:
            # omega max is linear in N: its mean is the omega max of the mean count (reading B: pi D N / 10)
            d = math.radians(noload.RANGES_DEG[j])
            assert p["omega_max_mean_rad_s"][j] == pytest.approx(math.pi * d * mean / 10, rel=1e-12)
    r = rows[0]
    assert r["omega_max_mcp_A_rad_s"] == pytest.approx(r["omega_max_mcp_B_rad_s"] / 2, rel=1e-12)
    assert r["freq_Hz"] == pytest.approx(r["cycles_in_10_s"] / 10, rel=1e-15)
    with pytest.raises(noload.ReadingError):
        noload.table9_population("C")


def test_reading_per_number_table9_b_the_rest_a():
    # Table 9 matches t1 as the full period; the inverse dynamics the law as printed
    assert noload.reading_per_number() == {"table9_omega_max": "B", "table10_fractions": "A",
                                           "mean_power": "A", "max_joint_power": "A"}


def test_cs_method_selects_the_stiff_integrator(fmu_dir):
    start, text = noload_fmu.cs_method(fmu_path(fmu_dir, "FingerDynamics", 3))
    assert start == {"cs_method": 1} and "Rosenbrock" in text


def test_held_torque_signal_midpoint_and_left_point():
    inv = {"t": np.arange(8.0), "period": 8.0, **{f"tau_{j}": np.arange(8.0) + 10 * k for k, j in enumerate(JOINTS)}}
    mid = noload_fmu.held_torque_signal(inv, 2)
    assert list(mid["time"]) == [0.0, 4.0, 8.0]
    assert list(mid["tau_mcp"]) == [2.0, 6.0, 6.0] and list(mid["tau_pip"]) == [12.0, 16.0, 16.0]
    assert not mid["F1x"].any()
    left = noload_fmu.held_torque_signal(inv, 2, midpoint=False)
    assert list(left["tau_dip"]) == [20.0, 24.0, 24.0]
    with pytest.raises(ValueError):
        noload_fmu.held_torque_signal(inv, 8)          # one sample a step: no mid-step sample
    with pytest.raises(ValueError):
        noload_fmu.held_torque_signal(inv, 3)          # 8 samples do not split into 3 steps


@pytest.fixture(scope="module")
def reading_a():
    return noload.inverse_dynamics_along_law(noload.CYCLES_MEN, "A", samples=400)


def test_fmu_inverse_dynamics_equals_casadi(fmu_dir, reading_a):
    runs = noload_fmu.inverse_dynamics_fmus(fmu_dir, reading_a, noload.CYCLES_MEN, "A")
    assert list(runs) == [label for label, _, _ in INTERFACES]
    for label, r in runs.items():
        assert r["tau_mcp"].shape == reading_a["tau_mcp"].shape
        dev, derived = noload_fmu.inverse_dynamics_deviation(r, reading_a)
        assert dev["max_rel_deviation"] < 1e-8, label
        assert set(dev["per_output"]) == set(noload_fmu.OUTPUT_NAMES)
        assert derived["fractions_pct_points"] < 1e-6 and derived["max_joint_power_W"] < 1e-8
        assert derived["mean_power_W_value"] == pytest.approx(noload.power_candidates(reading_a)["mean"]["mean_net_sum"],
                                                              rel=1e-8)


def test_forward_check_orders_of_the_feeds(fmu_dir, reading_a):
    variants, mid, logs = noload_fmu.forward_check(fmu_dir, reading_a, 3, noload.CYCLES_MEN, "A", steps=200,
                                                   coarse_steps=20)
    fine = max(variants["midpoint"]["max_abs_error_rad"].values())
    coarse = max(variants["midpoint_coarse"]["max_abs_error_rad"].values())
    left = max(variants["left_point"]["max_abs_error_rad"].values())
    assert fine < 1e-4                                   # the study's requirement, at h = T/200
    assert coarse / fine > 30                            # second order: 10 times the step, ~100 times the error
    assert left > 10 * fine                              # the left-point hold is first order
    assert variants["midpoint"]["h_s"] == pytest.approx(reading_a["period"] / 200, rel=1e-15)
    assert mid["cs_integrator"].startswith("cs_method = 1") and set(logs) == set(variants)
    assert np.max(np.abs(mid["err"]["mcp"])) == variants["midpoint"]["max_abs_error_rad"]["mcp"]
    th, _, _ = noload.motion_law(mid["time"], noload.CYCLES_MEN, "A")
    assert np.array_equal(mid["theta"], th)


def test_model_exchange_check(fmu_dir, reading_a):
    r = noload_fmu.model_exchange_check(fmu_dir, reading_a, steps=200)
    # the ME equations agree with CS under constant torques
    assert r["constant_torque_me_vs_cs_max_abs_rad"] < 1e-8
    assert set(r["signal_runs"]) == {"rtol=1e-06", "rtol=1e-10"}
    for v in r["signal_runs"].values():
        assert ("max_abs_error_rad" in v) if v["ok"] else v["error"]

