"""The CasADi linkage model against the paper's tables and an independent implementation."""

import math

import numpy as np
import pytest

from fingersim.models import linkage
from fingersim.simulate import Simulator, SimulationError, simulate

from linkage_reference import branches_for, kinematics
from linkage_cases import GEOMETRY_2, omega_dot_fn, omega_fn

POINTS = ("X1", "Y1", "X2", "Y2", "X3", "Y3")
GRID = np.round(np.arange(0.0, 2.4 + 5e-4, 1e-3), 12)


@pytest.fixture(scope="module")
def paper_run():
    return simulate(linkage.build(), GRID)


def _at(res, times):
    return [int(round(t / 1e-3)) for t in times]


@pytest.mark.parametrize("number,cols,bound", [
    (2, POINTS, 0.02), (3, ("Vx3", "Vy3", "V3"), 0.02), (4, ("Ax3", "Ay3", "A3"), 0.02)])
def test_reproduces_paper_tables(paper_run, number, cols, bound):
    times, tab = linkage.paper_table(number)
    idx = _at(paper_run, times)
    for c in cols:
        ours = paper_run[c][idx] * 1e3
        assert np.max(np.abs(ours - tab[c])) < bound, (c, ours, tab[c])
    # better than the bound: the tables are rounded to 4 decimals
    worst = max(np.max(np.abs(paper_run[c][idx] * 1e3 - tab[c])) for c in cols)
    assert worst < 0.01


def test_alpha_and_tip_speed_drop(paper_run):
    times, tab = linkage.paper_table(2)
    assert np.allclose(paper_run["alpha"][_at(paper_run, times)], tab["alpha_rad"], atol=1e-12)
    v0, v1 = paper_run["V3"][0] * 1e3, paper_run["V3"][-1] * 1e3
    assert v0 == pytest.approx(40.23, abs=0.01)
    assert v1 == pytest.approx(33.63, abs=0.01)
    assert 100 * (v0 - v1) / v0 == pytest.approx(16.4, abs=0.05)


def test_identified_geometry():
    g = linkage.identified_geometry_mm()
    expected = {"XA": 0, "YA": 0, "XD": -4.0, "YD": 5.0, "L1": 48.17, "L2": 60.02, "L12": 19.42,
                "L13": 34.80, "L23": 15.85}
    for k, v in expected.items():
        assert g[k] == pytest.approx(v, abs=2e-3), k
    # the distances of Table 2 are constant to print precision
    _, rms = linkage.identify_geometry(linkage.paper_table(2)[1])
    assert max(rms.values()) < 5e-4


def _reference(geom_mm, times, omega_fn, omega_dot_fn, q_guess_mm):
    """Independent reference: alpha by exact integration of the held (piecewise
    constant) omega, kinematics in closed form."""
    g = {k: v * 1e-3 for k, v in geom_mm.items()}
    alpha = linkage.ALPHA0
    br = branches_for(alpha, g, np.asarray(q_guess_mm) * 1e-3)
    rows = []
    for k, t in enumerate(times):
        w, wd = omega_fn(t), omega_dot_fn(t)
        q, v, a, J = kinematics(alpha, w, wd, g, br)
        rows.append(np.concatenate([[alpha], q, v, a, J[4:6]]))
        if k + 1 < len(times):
            alpha += w * (times[k + 1] - t)
    return np.array(rows)


def _compare(res, ref, rel=1e-6):
    names = ["alpha"] + list(POINTS) + ["V" + c[0].lower() + c[1] for c in POINTS] + \
            ["A" + c[0].lower() + c[1] for c in POINTS] + ["J3x", "J3y"]
    worst = 0.0
    for j, n in enumerate(names):
        scale = np.max(np.abs(ref[:, j]))
        err = np.max(np.abs(res[n] - ref[:, j]))
        worst = max(worst, err / scale)
        assert err <= rel * scale, f"{n}: max error {err:.3g} vs scale {scale:.3g}"
    return worst


def test_second_geometry_time_varying_omega_matches_independent_reference():
    _, t2 = linkage.paper_table(2)
    model = linkage.build(geometry_mm=GEOMETRY_2)
    times = GRID[::10]
    res = simulate(model, times, inputs={"omega": omega_fn, "omega_dot": omega_dot_fn})
    guess = [t2[k][0] for k in POINTS]
    ref = _reference(GEOMETRY_2, times, omega_fn, omega_dot_fn, guess)
    # measured ~1e-8: the reference's finite-difference acceleration limits it
    assert _compare(res, ref) < 1e-7


def test_paper_geometry_matches_independent_reference(paper_run):
    _, t2 = linkage.paper_table(2)
    ref = _reference(linkage.identified_geometry_mm(), GRID[::10],
                     lambda t: linkage.OMEGA_PAPER, lambda t: 0.0, [t2[k][0] for k in POINTS])
    assert _compare(paper_run[::10], ref) < 1e-7


def test_continuous_across_driving_constraint_switch():
    """Both driving constraints hold at the solution: no jump where the model switches."""
    m = linkage.build()
    sim = Simulator(m)
    names = [v.name for v in m.outputs]
    a = math.pi / 4
    sim.evaluate(0.0, np.array([a + 0.01]), np.array([linkage.OMEGA_PAPER, 0.3, 0.0, 0.0]))
    lo = sim.evaluate(0.0, np.array([a - 1e-12]), np.array([linkage.OMEGA_PAPER, 0.3, 0.0, 0.0]))[0]
    hi = sim.evaluate(0.0, np.array([a + 1e-12]), np.array([linkage.OMEGA_PAPER, 0.3, 0.0, 0.0]))[0]
    for n, l, h in zip(names, lo, hi):
        assert abs(l - h) < 1e-9 * max(1.0, abs(l)), n


def test_geometry_that_cannot_assemble_names_the_constraint():
    g = dict(linkage.identified_geometry_mm(), L2=200.0)
    with pytest.raises(ValueError, match="does not assemble.*constraint"):
        linkage.build(geometry_mm=g)
    # the same geometry set as parameters of the default model: the solver says which residual fails
    with pytest.raises(SimulationError, match="Newton failed at t = 0: residual '.*\\(L"):
        simulate(linkage.build(), [0.0, 0.1], parameters={"L2": 0.2})


def test_din_scaling_scales_positions_and_speeds():
    base = simulate(linkage.build(), [0.0, 1.2])
    s = 83.0 / 80.0
    big = simulate(linkage.build(scale=s), [0.0, 1.2])
    for n in ("X3", "Y3", "V3", "A3", "J3x"):
        assert np.allclose(big[n], s * base[n], rtol=1e-10, atol=1e-15), n
