"""Study exoskeleton_velocity_control: stable designs, claimed tracking, SSP = master, FMU = Python.

The study runs one cycle of the fast no-load profile into a temporary folder
(the claims it makes are checked from its metrics and recomputed from its
CSVs); the controller FMU with feedforward is driven independently of the
co-simulation and compared with the Python controller. The study's SSP
archives also run in libcosim and in an fmucontainer (issue 9).
"""

import csv
import json
import math
from pathlib import Path

import fmpy
import numpy as np
import pytest

import importers as interop
from fingersim import control as fc
from fingersim import designs as presets
from fingersim import noload
from fingersim.control.metrics import tracking_errors
from fingersim.cosim import ssp as ssp_mod
from fingersim.runner import load_study, run_study

#: these tests run a whole study
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
JOINTS = ("mcp", "pip", "dip")
CASES = ("feedback", "feedforward", "feedback_refstate", "feedforward_refstate")
HASSER_N_MM = {"mcp": 4630.0, "pip": 2280.0, "dip": 775.0}
#: the tracking claims (max RMS, max peak error in % of omega max per joint), written here
CLAIMS = {"feedback": (40.0, 50.0), "feedforward": (25.0, 35.0), "feedback_refstate": (30.0, 40.0),
          "feedforward_refstate": (3.0, 6.0)}
#: feedforward_refstate removes at least this fraction of feedback's RMS error, every joint
CLAIM_REDUCTION = 0.9
FIGURES = ("fig_joint_rates.png", "fig_errors.png", "fig_torques.png", "fig_design.png", "fig_poles.png",
           "fig_ssp_vs_master.png")


@pytest.fixture(scope="module")
def study(fmu_dir, tmp_path_factory):
    mod = load_study("exoskeleton_velocity_control")
    out = tmp_path_factory.mktemp("results") / "exoskeleton_velocity_control"
    returned = run_study("exoskeleton_velocity_control", out, fmu_dir=fmu_dir, cycles=1).metrics
    metrics = json.loads((out / "metrics.json").read_text())
    return mod, out, metrics, returned


def _csv(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    names = rows[0]
    data = np.array(rows[1:], dtype=float)
    return {n: data[:, i] for i, n in enumerate(names)}


# ------------------------------------------------------------------ designs
@pytest.mark.parametrize("method", ["lqr", "place"])
@pytest.mark.parametrize("pose", ["extended", "flexed"])
def test_designed_loops_are_stable(method, pose):
    d = presets.exoskeleton_design(method, pose)
    sys = fc.closed_loop(d)
    assert sys.isdtime(strict=True) and sys.dt == presets.EXOSKELETON_TS == 1e-3
    assert np.max(np.abs(sys.poles())) < 1.0
    assert np.max(np.abs(d.points[0].poles)) < 1.0


def test_study_design_stable_on_its_plant_and_along_the_motion(study):
    _, _, m, _ = study
    assert 0 < m["closed_loop_poles_max_abs"] < 1.0
    assert m["closed_loop_poles_max_abs_along_motion"] < 1.0
    assert len(m["design"]["along_motion"]) == 7
    assert m["controller_sample_period_s"] == 1e-3
    # the recorded poles are the design's, recomputed on the linear model
    d = presets.exoskeleton_design("lqr", "extended")
    assert np.max(np.abs(fc.closed_loop(d).poles())) == pytest.approx(m["closed_loop_poles_max_abs"], rel=1e-12)


# ------------------------------------------------------------------ outputs
def test_outputs_written(study):
    _, out, m, returned = study
    files = FIGURES + ("report.md", "metrics.json", "summary.csv", "design_poles.csv", "design_lqr_extended.json")
    files += tuple(f"timeseries_{c}.csv" for c in CASES) + tuple(f"ssp_vs_master_{c}.csv" for c in CASES)
    for f in files:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for key in ("closed_loop_poles_max_abs", "rms_tracking_error", "peak_command"):
        assert key in m
    assert set(m["rms_tracking_error"]) == set(CASES) and set(m["peak_command"]) == set(CASES)
    assert m["test"]["cycles_run"] == 1 and m["test"]["reading"] == "B"
    report = (out / "report.md").read_text()
    assert "Hasser" in report and "SSP" in report and "| NO |" not in report


def test_profile_is_table9_reading_B(study):
    _, out, m, _ = study
    om = m["test"]["omega_max_rad_s"]
    for j, v in {"mcp": 12.164, "pip": 15.026, "dip": 10.018}.items():
        assert om[j] == pytest.approx(v, abs=5e-4)
    assert m["test"]["period_s"] == pytest.approx(10 / 26.1, rel=1e-14)
    ts = _csv(out / "timeseries_feedback.csv")
    T = 10 / 26.1
    D = {"mcp": 85.0, "pip": 105.0, "dip": 70.0}
    for j in JOINTS:
        law = -(math.radians(D[j]) / 2) * (2 * math.pi / T) * np.sin(2 * math.pi * ts["time_s"] / T)
        assert np.max(np.abs(ts[f"reference_omega_{j}_rad_s"] - law)) < 1e-9


# ------------------------------------------------------------------ tracking claims
def test_claims_hold_in_the_metrics(study):
    _, _, m, _ = study
    assert m["claims"] and m["claims_hold"]
    bad = [c for c in m["claims"] if not c["holds"]]
    assert not bad, bad


def test_claims_recomputed_from_the_csvs(study):
    _, out, m, _ = study
    om = m["test"]["omega_max_rad_s"]
    lim = {case: {"rms": r, "peak": p} for case, (r, p) in CLAIMS.items()}
    assert m["claim_limits"]["per_case_pct"] == lim and m["claim_limits"]["reduction"] == CLAIM_REDUCTION
    rms = {}
    for case in CASES:
        ts = _csv(out / f"timeseries_{case}.csv")
        for j in JOINTS:
            e = ts[f"omega_{j}_rad_s"] - ts[f"reference_omega_{j}_rad_s"]
            assert np.allclose(e, ts[f"error_omega_{j}_rad_s"], atol=1e-12)
            r, pk = float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))
            rms[case, j] = r
            assert r == pytest.approx(m["rms_tracking_error"][case][j], rel=1e-9, abs=1e-12)
            assert pk == pytest.approx(m["peak_tracking_error"][case][j], rel=1e-9, abs=1e-12)
            assert 100 * r / om[j] <= lim[case]["rms"]
            assert 100 * pk / om[j] <= lim[case]["peak"]
            tau = float(np.max(np.abs(ts[f"command_tau_{j}_N_m"])))
            assert tau == pytest.approx(m["peak_command"][case][j], rel=1e-9)
            assert 1e3 * tau < HASSER_N_MM[j]
            assert tau <= presets.EXOSKELETON_TORQUE_LIMIT + 1e-12
    for j in JOINTS:
        assert 1 - rms["feedforward_refstate", j] / rms["feedback", j] >= CLAIM_REDUCTION
        # the inverse-dynamics feedforward never makes the tracking worse
        assert rms["feedforward", j] < rms["feedback", j]
        assert rms["feedforward_refstate", j] < rms["feedback_refstate", j]


def test_feedforward_column_is_the_inverse_dynamics_along_the_law(study):
    _, out, _, _ = study
    ts = _csv(out / "timeseries_feedforward.csv")
    res = noload.inverse_dynamics_along_law(noload.CYCLES_MEN, "B", samples=4000)
    # the law sampled at the co-simulation's times, inverse dynamics by CasADi
    from fingersim.models.finger_dynamics import build_inverse_dynamics
    m = build_inverse_dynamics()
    fun = m.functions()["out"]
    names = [v.name for v in m.outputs]
    th, om, dom = noload.motion_law(ts["time_s"][::50], noload.CYCLES_MEN, "B")
    p = m.defaults()["p"]
    for k, t in enumerate(ts["time_s"][::50]):
        u = np.concatenate([th[:, k], om[:, k], dom[:, k]])
        y = np.array(fun(t, np.zeros(0), u, p, np.zeros(0), np.zeros(0))).ravel()
        for j in JOINTS:
            assert ts[f"feedforward_tau_{j}_N_m"][50 * k] == pytest.approx(y[names.index(f"tau_{j}")], abs=1e-10)
    assert max(np.max(np.abs(res["tau_" + j])) for j in JOINTS) < presets.EXOSKELETON_TORQUE_LIMIT


# ------------------------------------------------------------------ SSP
def test_ssp_equals_the_master_within_the_stated_bound(study):
    _, out, m, _ = study
    assert m["ssp_within_bound"]
    fb = m["ssp"]["feedback"]
    assert fb["exact"] and fb["max_abs_diff_all_connectors"] <= 1e-12
    for case in CASES:
        v = m["ssp"][case]
        data = _csv(out / f"ssp_vs_master_{case}.csv")
        assert len(data["time_s"]) == v["rows_master"] - 1
        for j in JOINTS:
            d = float(np.max(np.abs(data[f"omega_{j}_ssp"] - data[f"omega_{j}_master"])))
            assert d == pytest.approx(v["max_abs_diff_omega_rad_s"][j], abs=1e-15)
            assert d <= v["bound_omega_rad_s"][j]
            if case != "feedback":
                # the explanation: the linear response to fmpy's perturbations is the observed difference
                obs = data[f"omega_{j}_ssp"] - data[f"omega_{j}_master"]
                assert np.max(np.abs(obs - data[f"d_omega_{j}_linear_prediction"])) <= 0.1 * np.max(np.abs(obs))


def test_ssp_feedback_case_is_identical_row_by_row(study):
    _, out, _, _ = study
    data = _csv(out / "ssp_vs_master_feedback.csv")
    for j in JOINTS:
        assert np.array_equal(data[f"omega_{j}_ssp"], data[f"omega_{j}_master"])
        assert np.array_equal(data[f"command_tau_{j}_ssp"], data[f"command_tau_{j}_master"])


# ------------------------------------------------------------------ FMU = Python
def test_python_and_fmu_commands_identical_in_the_runs(study):
    _, _, m, _ = study
    assert m["python_vs_fmu_identical"]
    for case in CASES:
        assert m["cases"][case]["python_vs_fmu_commands_max_abs"] <= 1e-12


@pytest.mark.parametrize("refstate", [False, True])
def test_controller_fmu_with_feedforward_gives_the_python_commands(study, refstate, tmp_path):
    """The study's controller FMU on its own, driven with saturating random inputs."""
    from fmi_driver import Driver

    _, out, _, _ = study
    d = presets.exoskeleton_design("lqr", "extended")
    case = "feedforward_refstate" if refstate else "feedforward"
    path = out / "fmu" / "fmi2" / f"ExoskeletonVelocityController_{case}.fmu"
    n = 400
    rng = np.random.default_rng(3)
    r = np.repeat(rng.uniform(-1, 1, (n // 40 + 1, 3)), 40, axis=0)[:n] * 20.0
    y = 0.5 * r + 0.05 * rng.normal(size=(n, 3))
    f = np.repeat(rng.uniform(-0.6, 0.6, (n // 25 + 1, 3)), 25, axis=0)[:n]
    expected = d.run(r, y, feedforward=f, reference_state=refstate)
    assert np.any(np.abs(expected) >= 0.5 - 1e-12), "exercise the saturation"
    drv = Driver(path, "CS")
    try:
        drv.init(0.0)
        got = []
        for k in range(n):
            drv.set(**dict(zip(d.reference_names + d.measurement_names + d.feedforward_names,
                               np.r_[r[k], y[k], f[k]])))
            got.append(drv.get(*d.command_names))
            drv.step(k * d.Ts, d.Ts)
    finally:
        drv.free()
    assert np.max(np.abs(np.array(got) - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))


def test_time_varying_check_on_the_nonlinear_loop(study):
    _, out, metrics, _ = study
    tv = metrics["time_varying_check"]
    assert set(tv) == {"feedback", "feedforward_refstate"}
    for case, v in tv.items():
        assert len(v["pulses"]) == 2                       # one cycle in the tests: two pulses
        assert v["max_abs_difference_before_first_pulse"] == 0.0
        for r in v["pulses"]:
            # the pulse is felt (a 10 N mm, 5 ms kick moves the rates by tenths of rad/s) ...
            assert 0.05 < r["peak"] < 2.0
            # ... and has died out to 5 % of its peak at the end of its window (the project's requirement)
            assert r["ratio"] < 0.05
    report = (out / "report.md").read_text()
    assert "Time-varying check" in report and "frozen-pose linearisation" in report
    assert "exact discrete inverse" not in report
    assert "Design requirements of this project" in report


# ------------------------------------------------------------------ the archives in other importers (issue 9)
def _other_importers(mod, out, case, tmp_path):
    """The case's own archive (ssp/<case>.ssp) run by libcosim and as an fmucontainer (fmpy
    runs the container); rows 1..n of each (libcosim observes after each step)."""
    arc = out / "ssp" / f"{case}.ssp"
    _, stop, h = ssp_mod._experiment(arc)
    rec = [f"{mod.FINGER}.omega_{j}" for j in JOINTS] + [f"{mod.LAW}.omega_{j}" for j in JOINTS] \
        + [f"{mod.CTRL}.command_tau_{j}" for j in JOINTS]
    rc, err, lc = interop.libcosim({"step": h, "stop": stop, "ssp": str(arc), "record": rec}, tmp_path)
    assert rc == 0, err
    cont = interop.container(arc, tmp_path / "container", h, ssp_mod.bound_start_values(arc))
    fc_ = fmpy.simulate_fmu(str(cont), stop_time=stop, step_size=h, output_interval=h, output=rec)
    n = len(lc["time"]) - 1
    assert len(fc_) >= n + 1
    return ({k: np.asarray(lc[k][1:n + 1]) for k in rec}, {k: np.asarray(fc_[k][1:n + 1]) for k in rec},
            lc["time"][1:n + 1])


@pytest.mark.parametrize("case", CASES)
def test_study_archives_run_in_libcosim_and_fmucontainer(study, case, tmp_path):
    """The study's own SSP archives in libcosim and in fmu-manipulation-toolbox's fmucontainer,
    compared with the master's run (ssp_vs_master_<case>.csv, rows 1..n).

    - The two importers couple the FMUs the same way (Jacobi: every input takes its source's
      value after the previous step): they agree to 1e-10 of each signal's range (libcosim
      passes doStep the step as a difference of integer-nanosecond times, so the adaptive
      finger integrator, rtol 1e-10, takes other internal steps).
    - The ``feedback`` loop has no direct feedthrough on any connection, so the scheme does not
      matter: the container gives the master's numbers bit for bit, libcosim to 1e-10 of the
      range.
    - With feedthrough on the loop (inverse-dynamics feedforward, reference-state feedback) the
      Jacobi scheme delays it by a step, unlike the master; the runs then differ from the
      master's by about 1e-2 of the range (printed), and the designed controller must still meet
      the study's tracking claims (RMS and peak error per joint) in both importers.
    """
    mod, out, _, _ = study
    lc, cont, t = _other_importers(mod, out, case, tmp_path)
    master = _csv(out / f"ssp_vs_master_{case}.csv")
    n = len(master["time_s"])
    assert len(t) == n and np.allclose(t, master["time_s"], rtol=0, atol=1e-9)
    between = max(interop.deviation(lc[k], cont[k]) for k in lc)
    vs_master = {}
    for name, run in (("libcosim", lc), ("fmucontainer", cont)):
        vs_master[name] = max(interop.deviation(run[f"{mod.FINGER}.omega_{j}"], master[f"omega_{j}_master"])
                              for j in JOINTS)
    print(f"{case}: libcosim vs fmucontainer {between:.1e}; vs the master: libcosim "
          f"{vs_master['libcosim']:.1e}, fmucontainer {vs_master['fmucontainer']:.1e} of the range")
    assert between <= 1e-10
    if case == "feedback":
        for j in JOINTS:
            np.testing.assert_array_equal(cont[f"{mod.FINGER}.omega_{j}"], master[f"omega_{j}_master"])
            np.testing.assert_array_equal(cont[f"{mod.CTRL}.command_tau_{j}"], master[f"command_tau_{j}_master"])
        assert vs_master["libcosim"] <= 1e-10
    om_max = noload.omega_max(mod.CYCLES, mod.READING)
    rms_lim, peak_lim = CLAIMS[case]
    for run in (lc, cont):
        stats = tracking_errors(np.vstack([run[f"{mod.FINGER}.omega_{j}"] for j in JOINTS]),
                                np.vstack([run[f"{mod.LAW}.omega_{j}"] for j in JOINTS]), om_max, JOINTS)
        for j in JOINTS:
            assert stats[j]["rms_pct"] <= rms_lim and stats[j]["peak_pct"] <= peak_lim, (case, j, stats[j])
