"""Closed-loop metrics of a grasp run (fingersim.control.metrics) and the prosthetic loop's analysis
helpers (fingersim.designs: tip path, pole radii, margins), on signals and plants with known answers."""

import math

import numpy as np
import pytest

from fingersim import control as fc
from fingersim import designs as presets
from fingersim.control.metrics import cut_at_crossing, settling_time, tip_speed_metrics
from fingersim.errors import ComputationError
from fingersim.models import linkage


def test_settling_time():
    t = np.arange(8) * 0.1
    y = np.array([0.0, 0.5, 0.9, 0.99, 1.0, 1.01, 1.0, 1.0])
    assert settling_time(t, y, 1.0, 0.0, 0.7) == pytest.approx(0.3, abs=1e-15)   # in the 2 % band from t = 0.3
    assert settling_time(t, y, 1.0, 0.0, 0.7, band=0.005) == pytest.approx(0.6, abs=1e-15)  # 1.01 is out
    assert settling_time(t, y, 1.0, 0.35, 0.7) == 0.0
    assert settling_time(t, y, 2.0, 0.0, 0.7) == math.inf                       # never there


def test_cut_at_crossing():
    cols = {"time_s": np.arange(5.0), "alpha": np.array([1.0, 0.9, 0.8, 0.7, 0.6]), "v": np.arange(5.0) * 10}
    cut, t_c, at = cut_at_crossing(cols, "alpha", 0.75)
    assert cut["time_s"].tolist() == [0.0, 1.0, 2.0, 3.0] and len(cut["v"]) == 4
    assert t_c == pytest.approx(2.5, rel=1e-12) and at["v"] == pytest.approx(25.0, rel=1e-12)
    assert at["alpha"] == pytest.approx(0.75, rel=1e-12)
    with pytest.raises(ComputationError, match="alpha did not reach 0.5"):
        cut_at_crossing(cols, "alpha", 0.5)


def test_tip_speed_metrics_of_a_known_run():
    dt = 1e-4
    t = np.arange(int(round(1.0 / dt)) + 1) * dt
    va, vc, t1, t2 = 0.040, 0.015, 0.5, 0.6
    r = np.where(t < t1, va, np.where(t < t2, va + (vc - va) * (t - t1) / (t2 - t1), vc))
    y = r + 0.001 * (t >= t2)              # exact tracking, then 1 mm/s too fast in the contact phase
    c = 0.25 * np.sin(7 * t)
    m = tip_speed_metrics(t, r, y, c, t1, t2, 1.0, va, vc)
    assert m["rms_tracking_error_mm_s"]["approach"] == 0.0 and m["rms_tracking_error_mm_s"]["transition"] == 0.0
    assert m["rms_tracking_error_mm_s"]["contact"] == pytest.approx(1.0, rel=1e-9)
    assert m["max_abs_error_mm_s"] == {"approach": 0.0, "contact": pytest.approx(1.0, rel=1e-9)}
    assert m["contact_phase_mean_speed_mm_s"] == pytest.approx(16.0, rel=1e-9)
    assert m["overshoot_pct"] == {"ramp_up": 0.0, "transition": 0.0}
    assert m["settling_time_s"]["ramp_up"] == 0.0
    assert m["settling_time_s"]["transition"] == math.inf          # 1 mm/s is outside 2 % of 15 mm/s
    assert m["max_abs_error_steady_mm_s"] == pytest.approx(1.0, rel=1e-9)
    assert m["peak_command_V"] == pytest.approx(0.25, rel=1e-6)
    # travel: 40 mm/s for 0.5 s, the mean 27.5 mm/s for 0.1 s, 16 mm/s for 0.4 s (trapezoids: the step at t2)
    assert m["tip_travel_mm"] == pytest.approx(20.0 + 2.75 + 6.4, abs=1e-3)
    assert m["position_lag_at_contact_mm"] == pytest.approx(-0.4, abs=1e-3)


def test_tip_speed_metrics_overshoot_and_settling():
    dt = 1e-4
    t = np.arange(int(round(1.0 / dt)) + 1) * dt
    va, vc, t1, t2, tau = 0.040, 0.015, 0.5, 0.6, 0.02
    y = va * (1 - np.exp(-t / tau)) * (1 + 0.01 * (t > 0.2))      # settles as exp(-t/tau), later 1 % over
    r = np.full_like(t, va)
    m = tip_speed_metrics(t, r, y, 0 * t, t1, t2, 1.0, va, vc)
    # into the 2 % band when exp(-t/tau) = 0.02, i.e. t = tau ln 50 (the next sample of the grid)
    assert m["settling_time_s"]["ramp_up"] == pytest.approx(tau * math.log(50), abs=1.5 * dt)
    assert m["overshoot_pct"]["ramp_up"] == pytest.approx(1.0, rel=1e-6)


@pytest.fixture(scope="module")
def finger():
    return fc.Linearizer(linkage.build())


def test_tip_path_length_is_the_arc_length_of_the_tip(finger):
    a0, a1 = 0.70, linkage.ALPHA0
    length = presets.tip_path_length(a0, a1, finger)
    # independently: the polyline through the tip positions X3, Y3 (the kinematics, not the Jacobian)
    names = [o.name for o in finger.model.outputs]
    pts, z = [], None
    for a in np.linspace(a0, a1, 2001):
        x, u, p, xd = finger.vectors({"alpha": a}, {"omega": 0.0})
        _, y, z = finger.evaluate(x, u, p, xd, z_guess=z)
        pts.append((y[names.index("X3")], y[names.index("Y3")]))
    pts = np.array(pts)
    assert length == pytest.approx(float(np.sum(np.hypot(*np.diff(pts, axis=0).T))), rel=1e-6)
    # a finger s times larger has an s times longer path
    big = presets.tip_path_length(a0, a1, linkage.build(scale=1.1))
    assert big == pytest.approx(1.1 * length, rel=1e-12)


def test_prosthetic_pole_radii_and_margins(finger):
    fixed = presets.prosthetic_design("lqr", alphas=[0.5 * (linkage.ALPHA0 + linkage.ALPHA_END)])
    a_fix = fixed.points[0].value if fixed.points[0].value is not None else 0.5 * (linkage.ALPHA0 + linkage.ALPHA_END)
    # at its own design point the loop has the design's poles
    (a, radius), = presets.prosthetic_pole_radii(fixed, [a_fix], finger)
    assert a == a_fix and radius == pytest.approx(float(np.max(np.abs(fixed.points[0].poles))), rel=1e-9)
    rows = presets.prosthetic_pole_radii(fixed, np.linspace(0.7, linkage.ALPHA0, 5), finger)
    assert [r[0] for r in rows] == pytest.approx(np.linspace(0.7, linkage.ALPHA0, 5).tolist())
    assert all(0 < r[1] < 1 for r in rows)
    m = presets.prosthetic_margins(fixed, 0.7, finger)
    assert list(m)[0] == "tip_speed_gain_mm_rad" and list(m)[-1] == "ramp_lag_ms"
    assert m["tip_speed_gain_mm_rad"] == pytest.approx(1e3 * presets.tip_speed_gain(0.7, finger), rel=1e-15)
    plant = presets.prosthetic_plant(0.7, finger=finger)
    assert {k: m[k] for k in fixed.margins(plant, 0.7)} == fixed.margins(plant, 0.7)
    assert m["gain_margin_dB"] > 6 and m["phase_margin_deg"] > 45
    # the ramp lag: the area between 1 and the unit step response; with a longer look the same (settled)
    assert m["ramp_lag_ms"] == pytest.approx(presets.prosthetic_margins(fixed, 0.7, finger, horizon=1.0)["ramp_lag_ms"],
                                             rel=1e-6)
    # for a first-order loop y+ = z y + (1 - z) r the area is Ts z / (1 - z); the dominant pole bounds it below
    zmax = float(np.max(np.abs(fixed.points[0].poles)))
    assert m["ramp_lag_ms"] > 1e3 * fixed.Ts * zmax / (1 - zmax) * 0.5
