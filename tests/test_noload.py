"""The no-load test of Chen Chen et al. (2013), Section 6: Tables 9-10 and the powers."""

import math

import numpy as np
import pytest

from fingersim import noload
from fingersim.data import read_table
from fingersim.models.finger_dynamics import default_parameters

JOINTS = ("mcp", "pip", "dip")
D_RAD = {"mcp": math.radians(85), "pip": math.radians(105), "dip": math.radians(70)}


def _pub():
    out = {}
    for r in read_table("noload_results"):
        out[(r["quantity"], r["joint"] if isinstance(r["joint"], str) else "")] = r["value"]
    return out


def test_cycle_means_of_table9():
    rows = read_table("noload_cycles")
    for sex, mean in (("M", noload.CYCLES_MEN), ("F", noload.CYCLES_WOMEN)):
        n = [r["cycles_in_10_s"] for r in rows if r["sex"] == sex]
        assert len(n) == 10 and np.mean(n) == pytest.approx(mean, abs=1e-12)
    assert np.std([r["cycles_in_10_s"] for r in rows if r["sex"] == "M"], ddof=1) == pytest.approx(3.843, abs=5e-4)
    assert np.std([r["cycles_in_10_s"] for r in rows if r["sex"] == "F"], ddof=1) == pytest.approx(4.784, abs=5e-4)


@pytest.mark.parametrize("reading,full_period", [("A", 20.0), ("B", 10.0)])
def test_motion_law_definition(reading, full_period):
    n = 26.1
    T = noload.period(n, reading)
    assert T == pytest.approx(full_period / n, rel=1e-15)
    th, om, dom = noload.motion_law([0.0, T / 2, T], n, reading)
    D = np.array([D_RAD[j] for j in JOINTS])
    assert np.allclose(th[:, 0], 0) and np.allclose(th[:, 2], 0, atol=1e-15)
    assert np.allclose(th[:, 1], -D, rtol=1e-15)  # the fist at half period, flexion negative
    # rates and accelerations are the derivatives of the angles (central differences)
    t = np.linspace(0.01, T - 0.01, 7)
    h = 1e-6
    tp, tm = noload.motion_law(t + h, n, reading), noload.motion_law(t - h, n, reading)
    th, om, dom = noload.motion_law(t, n, reading)
    assert np.allclose((tp[0] - tm[0]) / (2 * h), om, rtol=1e-8, atol=1e-7)
    assert np.allclose((tp[1] - tm[1]) / (2 * h), dom, rtol=1e-7, atol=1e-5)


def test_table9_omega_max_reading_B():
    """Reading B (t1 = 10 s/N is the full period) reproduces Table 9 to 0.01 rad/s."""
    pub = _pub()
    res = noload.table9()
    for sex, n in (("men", 26.1), ("women", 26.0)):
        for j in JOINTS:
            expected = math.pi * D_RAD[j] * n / 10.0  # independent: D w / 2, w = 2 pi N / 10
            assert res[sex]["B"][j]["model"] == pytest.approx(expected, rel=1e-14)
            assert abs(res[sex]["B"][j]["model"] - pub[("omega_max_" + sex, j)]) < 0.01
            # in fact to the printed rounding (5e-4)
            assert abs(res[sex]["B"][j]["error"]) < 5e-4
            # the printed law (reading A) gives exactly half
            assert res[sex]["A"][j]["model"] == pytest.approx(0.5 * expected, rel=1e-14)
            assert abs(res[sex]["A"][j]["error"]) > 4.9
    # omega_max is also the max |omega| of the sampled law
    t = np.linspace(0, noload.period(26.1, "B"), 100001)
    _, om, _ = noload.motion_law(t, 26.1, "B")
    assert np.max(np.abs(om), axis=1) == pytest.approx([noload.omega_max(26.1, "B")[j] for j in JOINTS],
                                                       rel=1e-9)


@pytest.fixture(scope="module")
def along():
    return {rd: noload.inverse_dynamics_along_law(26.1, rd, samples=4000) for rd in "AB"}


def test_inverse_parts_along_law(along):
    p = default_parameters()
    for rd, res in along.items():
        for i, j in enumerate(JOINTS):
            assert np.allclose(res[f"tau_k_{j}"], p[f"k{i + 1}"] * res["theta"][i], rtol=1e-14, atol=1e-17)
            assert np.allclose(res[f"tau_c_{j}"], p[f"c{i + 1}"] * res["omega"][i], rtol=1e-14, atol=1e-17)
            total = res[f"tau_k_{j}"] + res[f"tau_c_{j}"] + res[f"tau_d_{j}"]
            assert np.allclose(res[f"tau_{j}"], total, rtol=1e-13, atol=1e-16)
            assert np.allclose(res[f"P_{j}"], res[f"tau_{j}"] * res["omega"][i], rtol=1e-13, atol=1e-16)
        # over a cycle the conservative parts do no net work: mean net power = damping loss
        w = res["w"]
        diss = sum(p[f"c{i + 1}"] * (D_RAD[j] * w / 2) ** 2 / 2 for i, j in enumerate(JOINTS))
        net = np.mean(sum(res[f"P_{j}"] for j in JOINTS))
        assert net == pytest.approx(diss, rel=1e-10)


def test_fraction_definitions_on_a_massless_finger():
    """Without inertia and gravity the candidates have closed forms in a = k / (c w)."""
    params = {"g": 0.0, "m1": 1e-15, "m2": 1e-15, "m3": 1e-15, "I1": 1e-21, "I2": 1e-21, "I3": 1e-21}
    res = noload.inverse_dynamics_along_law(26.1, "A", params, samples=20000)
    fr = noload.fraction_candidates(res)
    p = default_parameters()
    a = p["k1"] / (p["c1"] * res["w"])
    # mean |k theta| = k D / 2, mean |c omega| = c w D / pi
    r_mean = (a / 2) / (1 / math.pi)
    # peak |k theta| = k D, peak |c omega| = c w D / 2
    r_peak = 2 * a
    for j in JOINTS:
        assert fr["mean_abs_sum"]["f_k"][j] == pytest.approx(100 * r_mean / (1 + r_mean), rel=1e-6)
        assert fr["peak_sum"]["f_k"][j] == pytest.approx(100 * r_peak / (1 + r_peak), rel=1e-6)
        for name, cand in fr.items():
            if name.endswith("_sum"):
                assert sum(cand[f][j] for f in ("f_k", "f_c", "f_d")) == pytest.approx(100, abs=1e-9)


def test_table10_and_powers_match_reading_A():
    """Reading A with the documented definitions reproduces Table 10 and the powers.

    Measured (men, 26.1 cycles, g = 9.81), paper in brackets:
    f_k 36.74 37.14 37.22 (38.05 38.48 38.58), f_c 59.21 62.14 62.50
    (57.58 60.59 61), f_d 4.05 0.72 0.28 (4.37 0.93 0.42) with the cycle mean
    of the instantaneous |C_x| / (|C_k| + |C_c| + |C_d|); mean power (net,
    summed over joints) 1.334 W (1.3); max P_j 1.254 1.955 0.869 W
    (1.24 1.94 0.86). Reading B is far from every published number.
    """
    pub = _pub()
    cmp = noload.compare_with_paper(26.1)
    assert cmp["best"]["A"]["fractions"] == "instant_sum"
    fr = cmp["A"]["fractions"]["instant_sum"]
    assert fr["max_abs_error_pct_points"] < 2.0
    for f, ref in (("f_k", (36.74, 37.14, 37.22)), ("f_c", (59.21, 62.14, 62.50)), ("f_d", (4.05, 0.72, 0.28))):
        assert [fr["values"][f][j] for j in JOINTS] == pytest.approx(ref, abs=0.01)
    # every candidate of reading B misses Table 10 by more than 8 points
    assert min(v["max_abs_error_pct_points"] for v in cmp["B"]["fractions"].values()) > 8.0
    # powers
    pm = cmp["A"]["power_mean"]["mean_net_sum"]
    assert abs(pm["value"] - pub[("mean_power", "")]) < 0.05
    for j in JOINTS:
        e = cmp["A"]["power_max"]["max_P"][j]
        assert abs(e["error"]) < 0.02 and e["error"] > 0, (j, e)
        assert cmp["B"]["power_max"]["max_P"][j]["value"] > 3 * pub[("max_power", j)]
    assert cmp["B"]["power_mean"]["mean_net_sum"]["value"] > 4 * pub[("mean_power", "")]
    # the torques stay far below Hasser's limits in both readings
    for rd in "AB":
        for j in JOINTS:
            t = cmp[rd]["torque"][j]
            assert t["peak_N_mm"] < 0.4 * t["hasser_limit_N_mm"]


def test_gravity_is_needed_for_mcp_dynamic_fraction():
    """f_d at the MCP is 4.05 % with g = 9.81 and 2.58 % with g = 0 (paper: 4.37 %)."""
    with_g = noload.fraction_candidates(noload.inverse_dynamics_along_law(26.1, "A"))
    without = noload.fraction_candidates(noload.inverse_dynamics_along_law(26.1, "A", {"g": 0.0}))
    assert with_g["instant_sum"]["f_d"]["mcp"] == pytest.approx(4.05, abs=0.01)
    assert without["instant_sum"]["f_d"]["mcp"] == pytest.approx(2.58, abs=0.01)


def test_bad_reading():
    with pytest.raises(noload.ReadingError):
        noload.angular_frequency(26, "C")
