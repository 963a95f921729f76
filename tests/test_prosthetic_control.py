"""Study prosthetic_velocity_control: stability, the claimed tracking numbers, co-simulation vs
monolithic simulation, and the controller FMUs against the Python controller.

(a) every designed closed loop is stable (discrete poles inside the unit circle, linear model);
(b) the study runs into a temporary folder and every case meets the numbers the report claims,
    read from metrics.json and recomputed here from the case CSVs;
(c) the co-simulation (FMUs, communication step h = Ts/m, controller sampled every Ts) agrees with a
    monolithic simulation of the same loop composed from the model definitions (tests/test_loops.py
    checks that one against a hand-written loop with the Python controller) within
    the a-priori coupling bound h/2 * (total variation of the crank rate), and the difference
    shrinks in proportion to h;
(d) the controller FMUs (fixed, scheduled; FMI 2 and 3; and the shipped VelocityController)
    give the Python controller's commands to 1e-12 on the same inputs.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fingersim import control as fc
from fingersim import designs as presets
from fingersim.models import linkage
from fingersim.runner import load_study, run_study

#: these tests run a whole study
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
CASES = [f"{d}_{s}" for s in ("paper", "M50", "F50") for d in ("fixed", "scheduled")]
#: the claims of the study, written here (the study may not loosen them without this test failing)
CLAIMS = {
    "rms_error_approach_max_mm_s": 2.5,
    "rms_error_contact_max_mm_s": 0.8,
    "contact_speed_error_max_mm_s": 0.1,
    "overshoot_max_pct": 1.0,
    "settling_time_max_s": 0.20,
    "peak_command_max_V": 1.0,
}
FIGURES = ("fig_time_responses.png", "fig_tracking_error.png", "fig_bode_loop_gains.png",
           "fig_step_responses.png", "fig_tip_speed_gain.png", "fig_cosim_convergence.png")


@pytest.fixture(scope="module")
def mod():
    return load_study("prosthetic_velocity_control")


@pytest.fixture(scope="module")
def study(mod, fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("results") / "prosthetic_velocity_control"
    returned = run_study("prosthetic_velocity_control", out, fmu_dir=fmu_dir).metrics
    metrics = json.loads((out / "metrics.json").read_text())
    return out, metrics, returned


@pytest.fixture(scope="module")
def designs(mod):
    return mod.make_designs()


def _read_csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    return {n: data[:, i] for i, n in enumerate(head)}


# ------------------------------------------------------------------ (a) stability
def test_all_designed_closed_loops_are_stable(mod, designs):
    grid = np.linspace(mod.ALPHA_CONTACT, mod.ALPHA_START, 13)
    assert set(designs) == {"fixed", "scheduled_paper", "scheduled_M50", "scheduled_F50"}
    for key, d in designs.items():
        assert d.Ts == pytest.approx(1e-3) and d.command_max == [6.0] and d.command_min == [-6.0]
        for pt in d.points:
            sys = fc.closed_loop(d, schedule=pt.value)
            assert sys.isdtime(strict=True)
            assert np.max(np.abs(sys.poles())) < 1.0
        if d.scheduled:
            assert len(d.points) == 9
            assert max(r for _, r in d.settings["midpoint_pole_radius"]) < 1.0
        sizes = list(mod.SIZES) if key == "fixed" else [key.split("_")[1]]
        for size in sizes:     # plants linearised independently of the design, over the stroke
            finger = fc.Linearizer(linkage.build(scale=mod.SIZES[size][1]))
            for a in grid:
                plant = presets.prosthetic_plant(a, finger=finger)
                sys = fc.closed_loop(d, plant, schedule=a if d.scheduled else None)
                assert np.max(np.abs(sys.poles())) < 1.0, (key, size, a)


def test_metrics_record_the_poles(study):
    _, m, _ = study
    assert 0.9 < m["closed_loop_poles_max_abs"] < 1.0
    worst = 0.0
    for key, e in m["closed_loop_poles"].items():
        for k, v in e.items():
            worst = max(worst, max(r for _, r in v))
    assert worst == pytest.approx(m["closed_loop_poles_max_abs"], rel=1e-12)
    assert all(r["gain_margin_dB"] > 6 and r["phase_margin_deg"] > 45 for r in m["stability_margins"])


# ------------------------------------------------------------------ (b) the study's claims
def test_outputs_written(study):
    out, m, returned = study
    for f in FIGURES + ("report.md", "metrics.json", "cosim_vs_monolithic.csv", "stability_margins.csv"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for c in CASES:
        assert (out / f"case_{c}.csv").is_file()
    for name in ("VelocityControllerFixed", "VelocityControllerScheduledpaper"):
        for v in (2, 3):
            assert (out / "fmu" / f"fmi{v}" / f"{name}.fmu").is_file()
    assert set(m["rms_tracking_error_mm_s"]) == set(CASES) and set(m["peak_command"]) == set(CASES)


def test_report_states_the_claims(study):
    out, m, _ = study
    text = (out / "report.md").read_text()
    assert m["claims"] == CLAIMS
    for k, bound in CLAIMS.items():
        assert f"<= {bound}" in text, k
    assert "FAILS" not in text and "| NO |" not in text
    assert "| 40 mm/s" not in text and "**40 mm/s**" in text and "**15 mm/s**" in text


@pytest.mark.parametrize("case", CASES)
def test_claims_hold_in_metrics(study, case):
    _, m, _ = study
    c = m["cases"][case]
    for k, entry in c["claims"].items():
        assert entry["bound"] == CLAIMS[k]
        assert entry["ok"] and entry["value"] <= entry["bound"], (case, k, entry)
    assert m["all_claims_hold"]
    assert c["peak_command_V"] < 6.0


def _settling(t, y, final, t_from, t_to, band=0.02):
    sel = (t >= t_from) & (t <= t_to)
    ts, ys = t[sel], y[sel]
    bad = np.flatnonzero(np.abs(ys - final) > band * final)
    return 0.0 if not len(bad) else ts[bad[-1] + 1] - t_from


@pytest.mark.parametrize("case", CASES)
def test_claims_hold_recomputed_from_csv(study, case):
    out, m, _ = study
    c, claims = m["cases"][case], CLAIMS
    d = _read_csv(out / f"case_{case}.csv")
    t, r, y, u, a = d["time_s"], d["reference_m_s"], d["V3_m_s"], d["command_V"], d["alpha_rad"]
    assert np.allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12)
    # flexion only: the reference stays positive, the crank angle decreases, the run ends at contact
    assert np.all(r[1:] > 0) and np.all(np.diff(a) <= 0) and np.all(d["crank_rate_rad_s"] <= 0)
    assert np.all(np.diff(a)[5:] < 0) and np.all(d["crank_rate_rad_s"][5:] < 0)   # after the sample delays
    assert a[-1] <= 0.70 < a[-2]
    w = (a[-2] - 0.70) / (a[-2] - a[-1])
    t_c, v_c = t[-2] + w * (t[-1] - t[-2]), y[-2] + w * (y[-1] - y[-2])
    assert t_c == pytest.approx(c["t_contact_s"], abs=1e-12)
    e = (r - y) * 1e3
    t1, t2 = c["t1_s"], c["t_contact_phase_s"]
    app, con = t < t1, (t >= t2) & (t <= t_c)
    rms_app, rms_con = math.sqrt(np.mean(e[app] ** 2)), math.sqrt(np.mean(e[con] ** 2))
    assert rms_app == pytest.approx(c["rms_tracking_error_mm_s"]["approach"], rel=1e-9)
    assert rms_con == pytest.approx(c["rms_tracking_error_mm_s"]["contact"], rel=1e-9)
    assert rms_app <= claims["rms_error_approach_max_mm_s"]
    assert rms_con <= claims["rms_error_contact_max_mm_s"]
    assert abs(v_c * 1e3 - 15.0) <= claims["contact_speed_error_max_mm_s"]
    assert abs(np.mean(y[con]) * 1e3 - 15.0) < 0.5
    over = max(0.0, (y[app].max() - 0.040) / 0.040 * 100)
    under = max(0.0, (0.015 - y[t >= t1].min()) / 0.025 * 100)
    assert max(over, under) <= claims["overshoot_max_pct"]
    ts_up = _settling(t, y, 0.040, 0.0, t1)
    ts_tr = _settling(t, y, 0.015, t1, t_c)
    assert ts_up == pytest.approx(c["settling_time_s"]["ramp_up"], abs=1e-12)
    assert ts_tr == pytest.approx(c["settling_time_s"]["transition"], abs=1e-12)
    assert 0.1 < max(ts_up, ts_tr) <= claims["settling_time_max_s"]
    assert np.max(np.abs(u)) == pytest.approx(c["peak_command_V"], rel=1e-12)
    assert np.max(np.abs(u)) <= claims["peak_command_max_V"] < 6.0
    # the contact phase is long enough to be a phase: at least 0.4 s of slow speed
    assert t_c - t2 > 0.4


def test_fixed_and_scheduled_are_nearly_equal(study):
    """The report's conclusion: scheduling changes the tracking by little (|J3| varies by 16 %)."""
    _, m, _ = study
    for s in ("paper", "M50", "F50"):
        f, g = m["cases"][f"fixed_{s}"], m["cases"][f"scheduled_{s}"]
        for ph in ("approach", "contact"):
            ratio = f["rms_tracking_error_mm_s"][ph] / g["rms_tracking_error_mm_s"][ph]
            assert 0.8 < ratio < 1.25
        assert abs(g["contact_speed_mm_s"] - 15) <= abs(f["contact_speed_mm_s"] - 15)
    gain = m["tip_speed_gain_mm_rad"]["paper"]
    assert gain["start"] == pytest.approx(100.64, abs=0.01) and gain["contact"] == pytest.approx(84.16, abs=0.01)


# ------------------------------------------------------------------ (c) co-simulation vs monolithic
@pytest.mark.parametrize("key", ["fixed", "scheduled_paper"])
def test_cosim_agrees_with_monolithic_and_the_difference_shrinks_with_h(mod, study, fmu_dir, designs, key):
    out, m, _ = study
    d = designs[key]
    ctrl = out / "fmu" / "fmi2" / f"{mod._model_name(key)}.fmu"
    rows, mono = mod.convergence(fmu_dir, d, ctrl, 1.0, divisors=(1, 2, 4, 8))
    # a-priori bound of the coupling error: the finger integrates alpha with the crank rate held over
    # each step (a left Riemann sum), off by at most h/2 * total variation of the crank rate
    tv = float(np.sum(np.abs(np.diff(mono["crank_rate"]))))
    assert 0.3 < tv < 2.0
    for r in rows:
        assert r["alpha"] <= 1.1 * 0.5 * r["h"] * tv, r
    for q in ("alpha", "V3", "command"):
        e = [r[q] for r in rows]
        assert all(b < a for a, b in zip(e, e[1:])), (q, e)          # shrinks monotonically
        assert e[0] / e[-1] > 5.0, (q, e)                              # ~first order: 8 for h / 8
    for r in rows[1:]:
        assert 0.85 < r["order_alpha"] < 1.2, rows                     # first order, step by step
    assert rows[0]["V3"] < 1e-6 and rows[0]["command"] < 1e-4         # at h = Ts: 1 um/s, 0.1 mV
    # the study's own table says the same
    assert [r["alpha"] for r in m["cosim_vs_monolithic"][key]] == pytest.approx([r["alpha"] for r in rows],
                                                                                rel=1e-6)


# ------------------------------------------------------------------ (d) FMU vs Python commands
def _sequences(n, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    r = 0.04 * np.clip(t / 0.05, 0, 1) - 0.025 * (t > 0.2)
    y = r + 0.004 * rng.standard_normal(n)
    r[100:180], y[100:180] = 0.3, 0.0         # a stalled finger: the integrator winds up, the command saturates
    y[250:300] = 0.5                          # then a large negative error: the lower limit
    s = np.linspace(1.8, 0.55, n)             # beyond the table at both ends: clamped
    return r, y, s


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("key", ["fixed", "scheduled_paper", "shipped"])
def test_controller_fmu_gives_the_python_commands(mod, study, fmu_dir, designs, key, version):
    from fmi_driver import Driver

    out, _, _ = study
    if key == "shipped":
        d, path = designs["fixed"], Path(fmu_dir) / f"fmi{version}" / "VelocityController.fmu"
    else:
        d, path = designs[key], out / "fmu" / f"fmi{version}" / f"{mod._model_name(key)}.fmu"
    n = 400
    r, y, s = _sequences(n, seed=version)
    expected = d.run(r, y, s if d.scheduled else None)
    assert np.any(expected == 6.0) and np.any(expected == -6.0), "exercise both saturation limits"
    drv = Driver(path, "CS")
    try:
        drv.init(0.0)
        got = []
        for k in range(n):
            vals = {"reference": r[k], "measurement": y[k]}
            if d.scheduled:
                vals["schedule"] = s[k]
            drv.set(**vals)
            got.append(drv.get1("command"))       # the command of sample k (held state)
            drv.step(k * d.Ts, d.Ts)              # performs sample k
    finally:
        drv.free()
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-12


@pytest.mark.parametrize("case", CASES)
def test_python_controller_replays_the_cosimulated_commands(study, case):
    """The controller's recorded inputs in the closed loop give the recorded commands."""
    out, m, _ = study
    key = m["cases"][case]["design"]
    d = fc.load(out / f"design_{key}.json")
    cols = _read_csv(out / f"case_{case}.csv")
    cmd = d.run(cols["reference_m_s"], cols["V3_m_s"], cols["alpha_rad"] if d.scheduled else None)
    assert np.max(np.abs(cmd - cols["command_V"])) <= 1e-12
    assert m["python_controller_replay_max_abs_V"][case] <= 1e-12


def test_time_varying_check_on_the_nonlinear_loop(study):
    out, m, _ = study
    tv = m["time_varying_check"]
    assert set(tv) == {"fixed_paper", "scheduled_paper"}
    for key, v in tv.items():
        assert len(v["pulses"]) == 6 and v["max_abs_difference_before_first_pulse"] == 0.0
        # the pulses are spread over the stroke (alpha falls from about 1.66 to 0.70 rad)
        assert max(v["alpha_at_pulse_rad"]) > 1.5 and min(v["alpha_at_pulse_rad"]) < 0.9
        for r in v["pulses"]:
            assert 0.5e-3 < r["peak"] < 5e-3              # a 0.05 V, 5 ms pulse moves V3 by about 1.5 mm/s
            assert r["ratio"] < 0.05                      # the project's requirement: decays to 5 % of its peak
    text = (out / "report.md").read_text()
    assert "Time-varying check" in text and "frozen" in text and "not modelled in this study" in text
    assert "limits the impact force" not in text
