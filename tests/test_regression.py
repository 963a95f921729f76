"""fingersim.regression: per-signal comparison of results (synthetic results with known answers)."""

import math

import numpy as np
import pytest
from fmpy.util import write_csv

from fingersim.errors import UserError
from fingersim.regression import (DEFAULT_SCALE_FRACTION, SCALE_FLOOR, Tolerance, compare, default_tolerances,
                                  read_tolerances, write_tolerances)


def _result(t, **signals):
    arr = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in signals])
    arr["time"] = t
    for n, y in signals.items():
        arr[n] = y
    return arr


T = np.linspace(0.0, 2.0, 201)
REF = _result(T, x=np.sin(T), y=10.0 + 0.0 * T, z=1e-3 * T)


def test_identical_results_pass_with_zero_deviation():
    c = compare(REF, REF)
    assert c.passed and bool(c)
    assert all(s.deviation == 0.0 and s.ratio == 0.0 for s in c.signals)
    assert [s.name for s in c.signals] and {s.name for s in c.signals} == {"x", "y", "z"}


def test_default_tolerance_is_a_fraction_of_the_range_or_the_nominal():
    tol = default_tolerances(REF, nominals={"y": 4.0})
    assert tol["x"].atol == pytest.approx(DEFAULT_SCALE_FRACTION * (np.max(np.sin(T)) - np.min(np.sin(T))))
    assert tol["z"].atol == pytest.approx(DEFAULT_SCALE_FRACTION * 2e-3)
    # constant: a fraction of its size (noise of 1e-14 on it must not count as its range)
    assert tol["y"].atol == pytest.approx(DEFAULT_SCALE_FRACTION * SCALE_FLOOR * 10.0)
    noisy = _result(T, y=10.0 + 1e-14 * np.sin(50 * T))
    assert default_tolerances(noisy)["y"].atol == pytest.approx(tol["y"].atol)
    zero = _result(T, w=0.0 * T)
    assert default_tolerances(zero, nominals={"w": 4.0})["w"].atol == pytest.approx(DEFAULT_SCALE_FRACTION * 4.0)
    assert default_tolerances(zero)["w"].atol == pytest.approx(DEFAULT_SCALE_FRACTION)
    assert all(t.rtol == 0.0 for t in tol.values())


def test_a_deviation_just_beyond_the_tolerance_fails_and_is_located():
    atol = default_tolerances(REF)["x"].atol
    bumped = REF.copy()
    k = 137
    bumped["x"][k] += 1.5 * atol
    c = compare(bumped, REF)
    assert not c.passed
    worst = c.signals[0]
    assert worst.name == "x" and worst.ratio == pytest.approx(1.5) and worst.failed_points == 1
    assert worst.time == T[k] and worst.value == bumped["x"][k] and worst.reference_value == REF["x"][k]
    assert [s.name for s in c.failed] == ["x"]
    assert "FAIL: 1 of 3 signals" in c.report() and "x" in c.report().splitlines()[2]
    bumped["x"][k] = REF["x"][k] + 0.5 * atol
    assert compare(bumped, REF).passed


def test_rtol_and_atol_replace_their_part():
    shifted = _result(T, x=np.sin(T) * (1 + 1e-6), y=REF["y"], z=REF["z"])
    assert compare(shifted, REF).passed   # 1e-6 relative is far below 1e-4 of the range
    assert not compare(shifted, REF, atol=0.0).passed
    assert compare(shifted, REF, atol=0.0, rtol=1.01e-6).passed
    assert not compare(shifted, REF, atol=0.0, rtol=0.99e-6).passed


def test_other_time_points_are_interpolated_to_the_reference():
    t = np.linspace(0.0, 2.0, 2001)   # a finer grid: linear interpolation error below 1e-6
    fine = _result(t, x=np.sin(t), y=10.0 + 0.0 * t, z=1e-3 * t)
    assert compare(fine, REF).passed
    coarse = _result(T[::20], x=np.sin(T[::20]), y=REF["y"][::20], z=REF["z"][::20])
    c = compare(coarse, REF)   # interpolating sin over 0.2 s misses by up to 5e-3
    assert not c.passed and c.signals[0].name == "x"
    assert c.signals[0].deviation == pytest.approx(0.2 ** 2 / 8 * np.max(np.abs(np.sin(T))), rel=0.05)


def test_events_compare_left_and_right_limits():
    t = np.array([0.0, 0.5, 1.0, 1.0, 1.5, 2.0])
    step = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    ref = _result(t, s=step)
    assert compare(ref, ref).passed
    late = _result(np.array([0.0, 0.5, 1.0, 1.5, 1.5, 2.0]), s=np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0]))
    c = compare(late, ref)
    # the reference's right limit at 1.0 is 1, the late result's 0; at 1.5 the result's right
    # limit matches the reference
    assert not c.passed and c.signals[0].time == 1.0 and c.signals[0].failed_points == 1
    assert c.signals[0].value == 0.0 and c.signals[0].reference_value == 1.0


def test_missing_signal_and_non_finite_values_fail():
    c = compare(_result(T, x=np.sin(T), y=REF["y"]), REF)
    assert not c.passed and c.signals[0].name == "z" and c.signals[0].missing
    assert "missing" in c.report()
    bad = REF.copy()
    bad["y"][3] = math.nan
    c = compare(bad, REF)
    assert not c.passed and c.signals[0].name == "y" and c.signals[0].ratio == math.inf
    extra = _result(T, x=np.sin(T), y=REF["y"], z=REF["z"], w=T)
    assert compare(extra, REF).passed and compare(extra, REF).extra == ["w"]


def test_result_must_cover_the_reference():
    with pytest.raises(UserError, match="does not cover"):
        compare(REF[:100], REF)


def test_csv_files_and_tolerance_files(tmp_path):
    ref_csv, res_csv, tol_csv = tmp_path / "ref.csv", tmp_path / "res.csv", tmp_path / "tol.csv"
    write_csv(str(ref_csv), REF)
    bumped = REF.copy()
    bumped["z"] += 1e-6   # 5e-4 of z's range: fails by default
    write_csv(str(res_csv), bumped)
    assert not compare(res_csv, ref_csv).passed
    write_tolerances(tol_csv, {"z": Tolerance(2e-6, 0.0)})
    assert read_tolerances(tol_csv) == {"z": Tolerance(2e-6, 0.0)}
    assert compare(res_csv, ref_csv, tolerances=tol_csv).passed
    tol_csv.write_text('"name","atol"\n"z",1\n')
    with pytest.raises(UserError, match="header"):
        read_tolerances(tol_csv)
    tol_csv.write_text('"name","atol","rtol"\n"z",-1,0\n')
    with pytest.raises(UserError, match=">= 0"):
        read_tolerances(tol_csv)
    with pytest.raises(UserError, match="no such file"):
        compare(tmp_path / "nothing.csv", ref_csv)
    (tmp_path / "junk.csv").write_text("not,a\nresult\n")
    with pytest.raises(UserError):
        compare(tmp_path / "junk.csv", ref_csv)


def test_plot_writes_an_image(tmp_path):
    bumped = REF.copy()
    bumped["x"] += 1e-3
    out = compare(bumped, REF).plot(tmp_path / "worst.png")
    assert out.stat().st_size > 10000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_public_api():
    import fingersim
    from fingersim import references, regression
    assert fingersim.compare is regression.compare and fingersim.Comparison is regression.Comparison
    assert fingersim.compare_with_reference is references.compare_with_reference
