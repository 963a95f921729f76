"""fingersim.linkage_tables: the paper's Tables 2-4 against runs of the linkage, and the numbers
derived from them (bounds and hand computations written here)."""

import math

import numpy as np
import pytest

from fingersim import linkage_tables as lt
from fingersim.errors import UserError
from fingersim.fmurun import INTERFACES
from fingersim.models import linkage
from fingersim.simulate import simulate


@pytest.fixture(scope="module")
def casadi_run():
    return simulate(linkage.build(), lt.paper_grid())


def test_grid_and_sample_indices(casadi_run):
    grid = lt.paper_grid()
    assert len(grid) == 2401 and grid[0] == 0.0 and grid[-1] == 2.4 and grid[1] == 1e-3
    times, _ = linkage.paper_table(2)
    assert lt.sample_indices(casadi_run, times) == [int(round(t * 1000)) for t in times] == [0, 600, 1200, 1800, 2400]
    with pytest.raises(UserError, match="no sample at t = 0.0005"):
        lt.sample_indices(casadi_run, [0.0005])


def test_casadi_run_reproduces_tables_to_micrometres(casadi_run):
    errors, values = lt.table_errors(casadi_run)
    # the paper prints 4 decimals and a crank angle rounded to 0.1 mrad: a few micrometres remain
    assert set(errors) == set(lt.ERROR_KEYS.values())
    assert 1e-3 < errors["max_abs_error_table2_mm"] < 0.01
    assert errors["max_abs_error_table3_mm_s"] < 0.01 and errors["max_abs_error_table4_mm_s2"] < 0.01
    # the values are the model's outputs at the table instants, in mm
    assert values[2]["X3"][0] == pytest.approx(casadi_run["X3"][0] * 1e3, rel=1e-15)
    assert values[3]["V3"][-1] == pytest.approx(casadi_run["V3"][2400] * 1e3, rel=1e-15)
    assert set(values) == {2, 3, 4} and set(values[4]) == {"Ax3", "Ay3", "A3"}


def test_source_errors_measure_the_deviation_from_the_reference(casadi_run):
    shifted = casadi_run.copy()
    shifted["Y2"] = shifted["Y2"] + 2e-6                    # 2 micrometres on one coordinate
    errors, values = lt.source_errors({"CasADi": casadi_run, "shifted": shifted}, lt.paper_grid()[::100])
    assert errors["CasADi"]["max_abs_deviation_from_casadi_positions_m"] == 0.0
    assert errors["shifted"]["max_abs_deviation_from_casadi_positions_m"] == pytest.approx(2e-6, rel=1e-9)
    # Table 2 now misses by up to 2 um more on Y2; the velocity table is untouched
    assert errors["shifted"]["max_abs_error_table3_mm_s"] == errors["CasADi"]["max_abs_error_table3_mm_s"]
    assert np.allclose(values["shifted"][2]["Y2"] - values["CasADi"][2]["Y2"], 2e-3, rtol=1e-6)


def test_every_fmu_source_reproduces_the_tables(fmu_dir):
    results = lt.run_sources(fmu_dir)
    assert list(results) == ["CasADi"] + [label for label, _, _ in INTERFACES]
    errors, _ = lt.source_errors(results, lt.paper_grid()[::100])
    for src, e in errors.items():
        assert e["max_abs_error_table2_mm"] < 0.01, src
        assert e["max_abs_deviation_from_casadi_positions_m"] < 1e-9, src


def test_stated_geometry_cannot_be_assembled():
    r = lt.stated_geometry_error()
    assert r["max_abs_error_table2_mm"] is None
    assert r["collinear_triangle"]                        # 10 + 10 = 20 mm
    assert isinstance(r["failure"], str) and r["failure"]


def test_implied_crank_angles_by_hand():
    _, t2 = linkage.paper_table(2)
    a = lt.implied_crank_angles(t2, {"XA": 0.0, "YA": 0.0})
    assert a[0] == pytest.approx(math.atan2(t2["Y1"][0], t2["X1"][0]), rel=1e-15)
    # within the print precision of the printed crank angles (4 decimals)
    assert np.max(np.abs(a - t2["alpha_rad"])) < 1e-4


def test_tip_speed_drop_is_the_papers(casadi_run):
    ts = lt.tip_speed_drop(casadi_run)
    assert abs(ts["start"] - 40.23) < 0.01 and abs(ts["end"] - 33.63) < 0.01
    assert abs(ts["drop_percent"] - 16.4) < 0.01
    assert ts["drop_percent"] == pytest.approx(100 * (ts["start"] - ts["end"]) / ts["start"], rel=1e-15)


def test_din_scaled_run_scales_speeds_geometrically(casadi_run):
    s, r, summary = lt.din_scaled_run("M", 50)
    assert s == pytest.approx(83 / 80, rel=1e-12) and summary["scale"] == s
    # geometric similarity at the same omega: speeds and path lengths scale by s
    assert summary["tip_speed_start_mm_s"] == pytest.approx(s * casadi_run["V3"][0] * 1e3, rel=1e-9)
    assert summary["tip_speed_end_mm_s"] == pytest.approx(s * casadi_run["V3"][-1] * 1e3, rel=1e-9)
    path = np.sum(np.hypot(np.diff(casadi_run["X3"]), np.diff(casadi_run["Y3"]))) * 1e3
    assert summary["tip_path_length_mm"] == pytest.approx(s * path, rel=1e-9)
    assert summary["max_tip_acceleration_mm_s2"] == pytest.approx(s * np.max(casadi_run["A3"]) * 1e3, rel=1e-9)
    assert len(r) == 2401
