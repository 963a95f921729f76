"""Anthropometric tables and the scaling of the finger models."""

import numpy as np
import pytest

from fingersim import anthropometry as an
from fingersim.models.finger_dynamics import build_inverse_dynamics, default_parameters


def test_din33402_published_numbers():
    # Soriano-Heras et al. (2024), Table 1 (cm)
    assert an.din33402("length", "middle", "M", 50) == 8.3
    assert an.din33402("length", "middle", "F", 50) == 7.7
    assert an.din33402("length", "index", "M", 5) == 6.8
    assert an.din33402("length", "index", "F", 95) == 7.6
    assert an.din33402("total hand length", "hand", "M", 95) == 20.1
    assert an.din33402("palm length", "hand", "F", 5) == 9.1
    # the odd row, kept as printed: men's 5th percentile above the 50th
    assert an.din33402("width at the palm", "little", "M", 5) == 1.8
    assert an.din33402("width at the palm", "little", "M", 50) == 1.7


def test_din33402_interpolation_between_percentiles():
    lo, mid, hi = (an.din33402("length", "index", "M", p) for p in (5, 50, 95))
    v25, v75 = an.din33402("length", "index", "M", 25), an.din33402("length", "index", "M", 75)
    assert lo < v25 < mid < v75 < hi
    # linear in z: z(75) = 0.6745, z(95) = 1.6449
    assert v75 == pytest.approx(mid + (hi - mid) * 0.6744897501960817 / 1.6448536269514722, rel=1e-12)
    for bad in (1, 99):
        with pytest.raises(an.AnthropometryError):
            an.din33402("length", "index", "M", bad)
    with pytest.raises(an.AnthropometryError):
        an.din33402("length", "index", "X", 50)


def test_garrett_and_habib_kamal_published_numbers():
    # Chen Chen et al. (2013), Tables 1-3 (cm)
    assert an.garrett_finger_length("M", "index") == 7.53
    assert an.garrett_finger_length("F", "middle", "wrist_crease_to_tip", "p95") == 19.05
    assert an.garrett_finger_length("F", "ring", "wrist_crease_to_tip", "sd") == 8.94  # as printed
    assert an.garrett_hand("hand length", "M") == 19.72
    assert an.garrett_hand("hand depth", "F") == 5.17
    hk = an.habib_kamal_phalanges("M", "index")
    assert (hk["proximal"], hk["middle"], hk["distal"], hk["hand_length"]) == (2.65, 2.37, 2.32, 19.29)
    hk = an.habib_kamal_phalanges("F", "little", "left")
    assert (hk["proximal"], hk["middle"], hk["distal"]) == (2.26, 1.77, 1.77)
    with pytest.raises(an.AnthropometryError):
        an.habib_kamal_phalanges("M", "thumb")


def test_linkage_scale():
    assert an.linkage_scale("M", 50) == 83 / 80
    assert an.linkage_scale("F", 50) == 77 / 80
    assert an.linkage_scale("M", 95) == 92 / 80
    # the design length is the mean of the two 50th percentiles
    assert (an.linkage_scale("M", 50) + an.linkage_scale("F", 50)) / 2 == pytest.approx(1.0, rel=1e-15)


def test_finger_parameters_50th_percentile_man():
    s = 7.5 / 7.2  # DIN index length of the 50th-percentile man / mean of M50 and F50
    p, d = an.finger_parameters("M", 50), default_parameters()
    assert an.finger_length_factors("M", 50) == pytest.approx((s, s, s), rel=1e-15)
    # the documented numbers (docstring of finger_parameters)
    assert [p["L1"] * 1e3, p["L2"] * 1e3, p["L3"] * 1e3] == pytest.approx([52.083, 20.833, 26.042], abs=5e-4)
    assert [p["m1"] * 1e3, p["m2"] * 1e3, p["m3"] * 1e3] == pytest.approx([7.9685, 4.4872, 3.0518], abs=5e-5)
    assert [p["I1"] * 1e9, p["I2"] * 1e9, p["I3"] * 1e9] == pytest.approx([1226.43, 294.34, 147.17], abs=5e-3)
    for i in "123":
        assert p["L" + i] == pytest.approx(d["L" + i] * s, rel=1e-15)
        assert p["m" + i] == pytest.approx(d["m" + i] * s ** 3, rel=1e-15)
        assert p["I" + i] == pytest.approx(d["I" + i] * s ** 5, rel=1e-15)
        for c in "xy":
            assert p[f"b{i}{c}"] == pytest.approx(d[f"b{i}{c}"] * s, rel=1e-15)
            assert p[f"e{i}{c}"] == pytest.approx(d[f"e{i}{c}"] * s, rel=1e-15)
        assert p["k" + i] == d["k" + i] and p["c" + i] == d["c" + i]
    assert p["g"] == d["g"]
    assert an.finger_length_factors("F", 50) == pytest.approx((6.9 / 7.2,) * 3, rel=1e-15)


def test_other_digit_keeps_total_length_and_habib_kamal_ratios():
    d = default_parameters()
    s = an.din33402("length", "ring", "F", 95) / 7.2
    p = an.finger_parameters("F", 95, "ring")
    total = sum(p["L" + i] for i in "123")
    assert total == pytest.approx(s * sum(d["L" + i] for i in "123"), rel=1e-14)
    hr, hi = an.habib_kamal_phalanges("F", "ring"), an.habib_kamal_phalanges("F", "index")
    f = [p["L" + i] / d["L" + i] for i in "123"]
    q = [hr[k] / hi[k] for k in ("proximal", "middle", "distal")]
    assert np.array(f) / f[0] == pytest.approx(np.array(q) / q[0], rel=1e-14)
    with pytest.raises(an.AnthropometryError):
        an.finger_parameters("M", 50, "thumb")


def test_scaled_model_obeys_similarity():
    """Through the model: with g = 0 the dynamic torque of a uniformly scaled finger is s^5 times."""
    s = an.finger_length_factors("M", 95)[0]
    base, scaled = default_parameters(), an.finger_parameters("M", 95)
    base["g"] = scaled["g"] = 0.0
    u = np.array([-0.4, -0.6, -0.3, 5.0, -7.0, 9.0, 100.0, -150.0, 80.0])
    out = []
    for p in (base, scaled):
        m = build_inverse_dynamics(p)
        y = np.array(m.functions()["out"](0, np.zeros(0), u, np.array(m.defaults()["p"]), np.zeros(0), np.zeros(0))).ravel()
        names = [v.name for v in m.outputs]
        out.append(np.array([y[names.index(f"tau_d_{j}")] for j in ("mcp", "pip", "dip")]))
    assert out[1] == pytest.approx(s ** 5 * out[0], rel=1e-12)
