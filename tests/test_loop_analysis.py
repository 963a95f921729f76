"""Closed-loop metrics (fingersim.control.metrics), fmpy's Jacobi perturbations and their l1 bound
(fingersim.control.perturbation), and the SSP/master alignment (fingersim.cosim.ssp)."""

import math

import numpy as np
import pytest

from fingersim import control as fc
from fingersim import designs as presets
from fingersim.control.metrics import tracking_errors
from fingersim.control.perturbation import (jacobi_perturbation, l1_norms, perturbation_response, perturbed_loop,
                                            simulate_linear)
from fingersim.cosim.ssp import align_with_master, compare_with_master


def test_tracking_errors():
    e = tracking_errors([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, -2.0]], [[1.0, 1.0, 1.0, 1.0], [0.0] * 4],
                        {"a": 6.0, "b": 4.0}, ["a", "b"])
    assert e["a"] == {"rms_rad_s": pytest.approx(math.sqrt(14 / 4), rel=1e-15), "peak_rad_s": 3.0,
                      "rms_pct": pytest.approx(100 * math.sqrt(14 / 4) / 6, rel=1e-15), "peak_pct": 50.0}
    assert e["b"]["rms_rad_s"] == 1.0 and e["b"]["peak_pct"] == 50.0
    assert set(tracking_errors([[1.0]], [[0.0]], {"v": 1.0}, ["v"], unit="mm_s")["v"]) == {
        "rms_mm_s", "peak_mm_s", "rms_pct", "peak_pct"}


def test_simulate_linear_and_l1_norms():
    y = simulate_linear(np.array([[0.5]]), np.array([[1.0]]), np.array([[2.0]]), np.array([[1.0], [0.0], [0.0]]))
    assert y.ravel().tolist() == [0.0, 2.0, 1.0]
    assert float(l1_norms([[0.5]], [[1.0]], [[1.0]], horizon=60)[0, 0]) == 2.0
    # an alternating impulse response counts with its absolute values: 1 + 1/2 + 1/4 + ... again
    assert float(l1_norms([[-0.5]], [[1.0]], [[1.0]], horizon=60)[0, 0]) == 2.0
    assert l1_norms(np.eye(2) * 0.5, np.eye(2), np.ones((1, 2)), horizon=60).tolist() == [[2.0, 2.0]]


@pytest.fixture(scope="module")
def design():
    return presets.exoskeleton_design("lqr", "extended")


def test_jacobi_perturbation(design):
    rng = np.random.default_rng(1)
    n, nu = 6, 3
    r, f, f1 = rng.normal(size=(n, nu)), rng.normal(size=(n, nu)), rng.normal(size=nu)
    # no feedthrough: nothing changes
    p, d = jacobi_perturbation(design, r)
    assert not p.any() and not d.any()
    # feedforward: held one step (f'_0 = 0, f'_1 = the source at rest, f'_k = f_(k-1))
    p, d = jacobi_perturbation(design, r, f, f1)
    np.testing.assert_array_equal(p[0], -f[0])
    np.testing.assert_array_equal(p[1], f1 - f[1])
    np.testing.assert_array_equal(p[2:], f[1:-1] - f[2:])
    held = np.vstack([np.zeros(nu), f1, f[1:-1]])
    np.testing.assert_array_equal(d[1:], held[:-1] - held[1:])
    assert not d[0].any()
    # reference state: the command's term Kx Nx r is handed on one step late (r'_0 = 0)
    R = fc.reference_state_gain(design)
    _, d = jacobi_perturbation(design, r, reference_state=True)
    e = np.vstack([np.zeros(nu), r[1:]]) @ R.T
    np.testing.assert_allclose(d[1:], e[:-1] - e[1:], rtol=0, atol=1e-15)


def test_perturbation_response_is_bounded_by_the_l1_gain(design):
    A, B, C = perturbed_loop(design)
    pt = design.points[0]
    nx, nu, ny = pt.Ad.shape[0], pt.Bd.shape[1], pt.Cd.shape[0]
    assert B.shape == (A.shape[0], 2 * nu) and C.shape == (ny, A.shape[0])
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
    np.testing.assert_array_equal(B[:nx, :nu], pt.Bd)      # p reaches the plant ...
    np.testing.assert_array_equal(B[:nx, nu:], pt.Bd)      # ... and so does d
    assert not B[nx:, nu:].any()                            # d does not reach the controller
    rng = np.random.default_rng(2)
    p, d = 1e-3 * rng.normal(size=(400, nu)), 1e-3 * rng.normal(size=(400, nu))
    out = perturbation_response(design, p, d)
    np.testing.assert_array_equal(out["prediction"], simulate_linear(A, B, C, np.hstack([p, d])))
    peaks = np.max(np.abs(np.hstack([p, d])), axis=0)
    for j in range(ny):
        assert np.max(np.abs(out["prediction"][:, j])) <= out["bound"][j]
        assert out["bound"][j] == pytest.approx(float(l1_norms(A, B, C)[j] @ peaks), rel=1e-15)


def _result(names, rows):
    a = np.zeros(len(rows), dtype=[(n, float) for n in names])
    for i, r in enumerate(rows):
        a[i] = r
    return a


def test_ssp_rows_aligned_with_the_master():
    master = _result(["time", "x", "y"], [(0, 10, 0), (1, 11, 1), (2, 12, 2), (3, 13, 3)])
    # fmpy: row k holds t_(k+1), one extra row from its accumulated time, a parameter connector
    ssp = _result(["time", "x", "y", "p"], [(0, 11, 1, 0), (1, 12, 2.25, 0), (2, 13.5, 3, 0), (3, 99, 99, 0)])
    q, r = align_with_master(ssp, master)
    assert r["time"].tolist() == [1, 2, 3] and q["x"].tolist() == [11, 12, 13.5]
    assert compare_with_master(ssp, master) == {"x": 0.5, "y": 0.25}
