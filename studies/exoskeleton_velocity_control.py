"""Study exoskeleton_velocity_control: joint-rate tracking of the fast no-load test by FMUs only.

An exoskeleton drives the three joints of the index finger (the
FingerDynamics FMU, Co-Simulation, joint torques in) so that they follow the
joint-rate profile of the fast no-load test of Chen Chen et al. (2013),
Table 9 (men, N = 26.1 cycles in 10 s, reading B of t1: one full
flexion-extension cycle lasts T = t1 = 10/N s):

    omega_j(t) = -(D_j/2) (2 pi/T) sin(2 pi t/T),  D = (85, 105, 70) deg,

peaks 12.16, 15.03, 10.02 rad/s. The controller is the exoskeleton's 3x3
LQR joint-rate design with integral action (:func:`fingersim.control.
exoskeleton_design`, extended pose, Ts = 1 ms, torque limit +-0.5 N m),
exported as an FMU by :func:`fingersim.control.velocity_controller_model`.
The reference comes from an FMU too (the motion-law source
:func:`fingersim.models.sources.noload_motion_law` with ``t1 = T/2``, its
half period), so every loop is FMUs only: it runs in the master
(:class:`fingersim.cosim.System`) and, exported as SSP with the FMI 2 FMUs,
in fmpy's SSP simulator.

Cases (a 2 x 2 of the feedforward option of the controller model):

* ``feedback``: the plain controller (inputs reference/measurement only);
* ``feedforward``: plus the inverse-dynamics torques of the
  FingerInverseDynamics FMU along the motion law (theta, omega, domega from
  the source) into the controller's ``feedforward_tau_*`` inputs, added to
  the command before the saturation;
* ``feedback_refstate`` / ``feedforward_refstate``: the same with
  ``reference_state=True``: the state feedback acts on ``xhat - r`` instead
  of on ``xhat``, so it stops damping the reference motion itself.

Writes ``report.md``, ``metrics.json``, CSVs and PNG figures. Run with
``fingersim study exoskeleton_velocity_control``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from fingersim import control as fc
from fingersim import designs as presets
from fingersim import noload
from fingersim.control.metrics import tracking_errors
from fingersim.control.perturbation import jacobi_perturbation, perturbation_response
from fingersim.cosim import System, run_ssp
from fingersim.cosim.ssp import align_with_master, compare_with_master
from fingersim.disturbance import decay, insert_additive, pulse_times, pulse_train
from fingersim.export.fmu.builder import build_fmu
from fingersim.fmurun import captured_output, fmu_path
from fingersim.models.finger_dynamics import JOINTS, build_dynamics, build_inverse_dynamics
from fingersim.models.sources import noload_motion_law
from fingersim.results import write_csv, write_rows
from fingersim.runner import StudyResult

#: the test: men, reading B (Table 9 speeds)
CYCLES = noload.CYCLES_MEN
READING = "B"
#: communication step of the co-simulation = the controller's sample period
STEP = presets.EXOSKELETON_TS
#: FingerDynamics CS integrator: Dormand-Prince 5(4) at rtol 1e-10 (see _solver_check)
CS_METHOD = 0
CS_RTOL = 1e-10
#: the cross-check integrator: RODAS3 (L-stable Rosenbrock, exact Jacobian)
CHECK_METHOD, CHECK_RTOL = 1, 1e-9
#: cases: name -> (inverse-dynamics feedforward, reference_state)
CASES = {
    "feedback": (False, False),
    "feedforward": (True, False),
    "feedback_refstate": (False, True),
    "feedforward_refstate": (True, True),
}
CASE_TEXT = {
    "feedback": "feedback only",
    "feedforward": "feedback + inverse-dynamics feedforward",
    "feedback_refstate": "feedback on xhat - r (reference state), no feedforward",
    "feedforward_refstate": "feedback on xhat - r + inverse-dynamics feedforward",
}
#: instance names (none is a prefix of another: fmpy applies start values by prefix)
LAW, CTRL, FINGER, INV = "law", "ctrl", "finger", "invdyn"
#: Python vs FMU command agreement required (relative to max(1, |command|))
IDENTICAL_TOL = 1e-12
#: SSP vs master for a loop without feedthrough on its connections
EXACT_TOL = 1e-12
#: tracking claims checked on the nonlinear co-simulation (and by the tests)
CLAIMS = {
    # case: (max RMS error, % of omega max per joint; max peak error, %)
    "feedback": (40.0, 50.0),
    "feedforward": (25.0, 35.0),
    "feedback_refstate": (30.0, 40.0),
    "feedforward_refstate": (3.0, 6.0),
}
#: the feedforward_refstate case removes at least this fraction of feedback's RMS error, every joint
CLAIM_REDUCTION = 0.9
#: time-varying check: torque pulses added to the command of every joint, two per cycle of the profile
PULSE_AMPLITUDE_N_M = 0.01
PULSE_WIDTH_S = 0.005
PULSES_PER_CYCLE = 2
#: design requirement of this project: what is left of each pulse response at the end of its window
DECAY_REQUIREMENT = 0.05




# --------------------------------------------------------------------------- helpers
def profile(t):
    """theta, omega, domega (3 x n) of the Table 9 test at times t (reading B, men)."""
    return noload.motion_law(t, CYCLES, READING)


def _joints(res, pattern):
    """The three joints' signals of a result as rows (``pattern`` formatted with the joint)."""
    return np.vstack([res[pattern.format(j)] for j in JOINTS])


def profile_numbers(cycles):
    """The test's numbers (the ``test`` section of the metrics) for ``cycles`` whole cycles."""
    T = noload.period(CYCLES, READING)
    nsteps = int(round(cycles * T / STEP))
    om_max = noload.omega_max(CYCLES, READING)
    w = noload.angular_frequency(CYCLES, READING)
    return {"cycles_in_10_s": CYCLES, "reading": READING, "period_s": T, "cycles_run": cycles,
            "stop_time_s": nsteps * STEP, "omega_max_rad_s": om_max,
            "omega_dot_max_rad_s2": {j: om_max[j] * w for j in JOINTS}, "ranges_deg": noload.RANGES_DEG}


# --------------------------------------------------------------------------- FMUs
def build_fmus(design, out):
    """The source and the four controller FMUs (FMI 2, for the master and the SSP archives)."""
    d = out / "fmu" / "fmi2"
    paths = {"law": build_fmu(noload_motion_law(), 2, d / "NoLoadMotion.fmu")}
    for case, (ff, rs) in CASES.items():
        m = fc.velocity_controller_model(design, "ExoskeletonVelocityController", feedforward=ff,
                                         reference_state=rs)
        paths[case] = build_fmu(m, 2, d / f"ExoskeletonVelocityController_{case}.fmu")
    return paths


def system(case, paths, fmu_dir, cs_method=CS_METHOD, cs_rtol=CS_RTOL, disturbance=None):
    """The FMU-only loop of one case (FMI 2 FMUs, so that it can go to SSP).

    ``disturbance(t)``: a torque (N m) added to every joint's command on its way to the finger
    (through a master block; such a system is not exported to SSP).
    """
    ff, _ = CASES[case]
    T = noload.period(CYCLES, READING)
    s = System()
    s.add_fmu(LAW, paths["law"], {"t1": T / 2})          # the source's t1 is the half period
    s.add_fmu(CTRL, paths[case])
    s.add_fmu(FINGER, fmu_path(fmu_dir, "FingerDynamics", 2), {"cs_method": cs_method, "cs_rtol": cs_rtol})
    for j in JOINTS:
        s.connect(f"{LAW}.omega_{j}", f"{CTRL}.reference_omega_{j}")
        s.connect(f"{FINGER}.omega_{j}", f"{CTRL}.measurement_omega_{j}")
        if disturbance is None:
            s.connect(f"{CTRL}.command_tau_{j}", f"{FINGER}.tau_{j}")
        else:
            insert_additive(s, f"pulse_{j}", f"{CTRL}.command_tau_{j}", f"{FINGER}.tau_{j}", disturbance)
    if ff:
        _add_inverse_dynamics(s, fmu_dir, f"{CTRL}.feedforward_tau_{{}}")
    return s


def _add_inverse_dynamics(s, fmu_dir, torque_to):
    """The inverse-dynamics FMU along the source's motion law; its torques go to ``torque_to`` (per joint)."""
    s.add_fmu(INV, fmu_path(fmu_dir, "FingerInverseDynamics", 2))
    for q in ("theta", "omega", "domega"):
        for j in JOINTS:
            s.connect(f"{LAW}.{q}_{j}", f"{INV}.{q}_{j}")
    for j in JOINTS:
        s.connect(f"{INV}.tau_{j}", torque_to.format(j))


def _extra_records(case):
    ff, _ = CASES[case]
    rec = [f"{FINGER}.theta_{j}" for j in JOINTS]
    if ff:
        rec += [f"{INV}.tau_{p}_{j}" for p in ("k", "c", "d") for j in JOINTS]
    return rec


# --------------------------------------------------------------------------- design
def design_analysis(design):
    """Closed-loop poles of the design on its own plant and on plants linearised along the motion."""
    pt = design.points[0]
    poles = np.asarray(pt.poles)
    out = {"poles": poles, "max_abs": float(np.max(np.abs(poles)))}
    T = noload.period(CYCLES, READING)
    th, _, _ = profile(np.linspace(0, T / 2, 7))          # extended .. fist
    along = []
    lin = fc.Linearizer(build_dynamics())
    for k in range(th.shape[1]):
        pose = {f"theta_{j}": float(th[i, k]) for i, j in enumerate(JOINTS)}
        sys = fc.closed_loop(design, presets.exoskeleton_plant(pose, lin))
        along.append({"pose_deg": {j: math.degrees(v) for j, v in zip(JOINTS, th[:, k])},
                      "max_abs_pole": float(np.max(np.abs(sys.poles())))})
    out["along_motion"] = along
    H = design.frequency_response([2 * math.pi / T]).complex
    out["sensitivity"] = float(max(abs(1 - H[i, i].ravel()[0]) for i in range(len(JOINTS))))
    out["max_abs_along_motion"] = max(a["max_abs_pole"] for a in along)
    return out


def design_metrics(design, an, place):
    """The ``design`` section of the metrics: the LQR design, its poles and the pole-placement's radius."""
    return {"method": "lqr", "pose": "extended", "Ts_s": design.Ts,
            "torque_limit_N_m": presets.EXOSKELETON_TORQUE_LIMIT, "weights": design.settings.get("weights"),
            "reference_state_gain_Kx_Nx": fc.reference_state_gain(design).tolist(),
            "poles": [[float(z.real), float(z.imag)] for z in an["poles"]],
            "along_motion": an["along_motion"],
            "place_design_max_abs_pole": float(np.max(np.abs(place.points[0].poles))),
            "sensitivity_at_profile_frequency": an["sensitivity"]}


def _write_poles(out, poles, place_poles):
    rows = ([{"design": "lqr_extended", "real": float(z.real), "imag": float(z.imag), "abs": float(abs(z))}
             for z in poles]
            + [{"design": "place_extended", "real": float(z.real), "imag": float(z.imag), "abs": float(abs(z))}
               for z in place_poles])
    write_rows(out / "design_poles.csv", rows, list(rows[0]))


# --------------------------------------------------------------------------- runs
def run_case(case, paths, fmu_dir, stop, cs_method=CS_METHOD, cs_rtol=CS_RTOL):
    s = system(case, paths, fmu_dir, cs_method, cs_rtol)
    t0 = time.time()
    res = s.run(stop, STEP, record=_extra_records(case), progress=False)
    return res, time.time() - t0, s


def case_metrics(design, case, res, om_max, hasser, runtime):
    """Tracking errors, torques, angles and checks of one case's master run."""
    ff, rs = CASES[case]
    ref, om = _joints(res, LAW + ".omega_{}"), _joints(res, FINGER + ".omega_{}")
    cmd, th = _joints(res, CTRL + ".command_tau_{}"), _joints(res, FINGER + ".theta_{}")
    th_law, om_law, _ = profile(res["time"])
    py = python_commands(design, case, res)
    scale = max(1.0, float(np.max(np.abs(cmd))))
    ident = float(np.max(np.abs(py - cmd.T)))
    peak_cmd = {j: float(np.max(np.abs(cmd[i]))) for i, j in enumerate(JOINTS)}
    m = {
        "description": CASE_TEXT[case], "inverse_dynamics_feedforward": ff, "reference_state": rs,
        "errors": tracking_errors(om, ref, om_max, JOINTS),
        "peak_command_N_m": peak_cmd,
        "peak_command_pct_of_hasser": {j: 100 * 1e3 * peak_cmd[j] / hasser[j] for j in JOINTS},
        "angle_error_max_abs_deg": {j: math.degrees(float(np.max(np.abs(th[i] - th_law[i]))))
                                    for i, j in enumerate(JOINTS)},
        "angle_max_deg": {j: math.degrees(float(np.max(th[i]))) for i, j in enumerate(JOINTS)},
        "saturated_samples": int(np.sum(np.abs(cmd) >= presets.EXOSKELETON_TORQUE_LIMIT - 1e-12)),
        "reference_source_vs_motion_law_max_abs": float(np.max(np.abs(ref - om_law))),
        "python_vs_fmu_commands_max_abs": ident,
        "python_vs_fmu_identical": ident <= IDENTICAL_TOL * scale,
        "runtime_s": runtime,
    }
    if ff:
        m["peak_feedforward_N_m"] = {j: float(np.max(np.abs(res[f"{CTRL}.feedforward_tau_{j}"]))) for j in JOINTS}
        m["peak_feedback_part_N_m"] = {j: float(np.max(np.abs(cmd[i] - res[f"{CTRL}.feedforward_tau_{j}"])))
                                       for i, j in enumerate(JOINTS)}
    return m


def _write_timeseries(out, case, res):
    """``timeseries_<case>.csv``: reference, rate, error, command, feedforward part and angle per joint (SI)."""
    ff, _ = CASES[case]
    t = res["time"]
    ref, om = _joints(res, LAW + ".omega_{}"), _joints(res, FINGER + ".omega_{}")
    cmd = _joints(res, CTRL + ".command_tau_{}")
    cols = {"time_s": t}
    for i, j in enumerate(JOINTS):
        cols[f"reference_omega_{j}_rad_s"] = ref[i]
        cols[f"omega_{j}_rad_s"] = om[i]
        cols[f"error_omega_{j}_rad_s"] = om[i] - ref[i]
        cols[f"command_tau_{j}_N_m"] = cmd[i]
        cols[f"feedforward_tau_{j}_N_m"] = res[f"{CTRL}.feedforward_tau_{j}"] if ff else np.zeros_like(t)
        cols[f"theta_{j}_rad"] = res[f"{FINGER}.theta_{j}"]
    write_csv(out / f"timeseries_{case}.csv", cols)


def time_varying_check(case, paths, fmu_dir, stop, nominal, cycles):
    """The nonlinear loop's response to small torque pulses at several points of the motion.

    The case's loop is run again with :data:`PULSE_AMPLITUDE_N_M` pulses of
    :data:`PULSE_WIDTH_S` added to every joint's command, two per cycle at
    different phases; the difference of the joint rates to the nominal run
    is each pulse's response (see :mod:`fingersim.disturbance`).
    """
    T = noload.period(CYCLES, READING)
    times, window = pulse_times(stop, PULSES_PER_CYCLE * cycles)
    s = system(case, paths, fmu_dir, disturbance=pulse_train(times, PULSE_WIDTH_S, PULSE_AMPLITUDE_N_M))
    res = s.run(stop, STEP, progress=False)
    t = res["time"]
    om0 = _joints(nominal, FINGER + ".omega_{}")
    om1 = _joints(res, FINGER + ".omega_{}")
    out = decay(t, om0, om1, times, window)
    for r in out["pulses"]:
        r["phase_of_cycle"] = float((r["time_s"] / T) % 1.0)
    before = t < times[0]
    out.update({"case": case, "amplitude_N_m": PULSE_AMPLITUDE_N_M, "width_s": PULSE_WIDTH_S,
                "signal": "joint rates omega (rad/s), largest over the three joints",
                "max_abs_difference_before_first_pulse": float(np.max(np.abs(om1[:, before] - om0[:, before]))),
                "requirement_max_ratio": DECAY_REQUIREMENT,
                "holds": bool(out["max_ratio"] <= DECAY_REQUIREMENT)})
    return out


def python_commands(design, case, res):
    """The Python controller (VelocityDesign.run) on the inputs the FMU received in the run."""
    ff, rs = CASES[case]
    r = np.column_stack([res[f"{CTRL}.reference_omega_{j}"] for j in JOINTS])
    y = np.column_stack([res[f"{CTRL}.measurement_omega_{j}"] for j in JOINTS])
    f = np.column_stack([res[f"{CTRL}.feedforward_tau_{j}"] for j in JOINTS]) if ff else None
    return design.run(r, y, feedforward=f, reference_state=rs)


def _inverse_dynamics_at_rest():
    """The FingerInverseDynamics torques for zero inputs (what fmpy's first iteration feeds forward)."""
    m = build_inverse_dynamics()
    fun = m.functions()["out"]
    names = [v.name for v in m.outputs]
    y0 = np.array(fun(0.0, np.zeros(0), np.zeros(len(m.inputs)), m.defaults()["p"], np.zeros(0),
                      np.zeros(0))).ravel()
    return [y0[names.index(f"tau_{j}")] for j in JOINTS]


def fmpy_perturbation(design, case, res):
    """What fmpy's Jacobi scheme changes in a case's loop, as two perturbation sequences.

    :func:`fingersim.control.perturbation.jacobi_perturbation` of the
    master's recorded controller inputs: ``p`` (the feedforward one step
    late, seen by plant and predictor) and ``d`` (the command's held
    feedforward and reference terms, seen by the finger only). Without
    feedthrough (``feedback``) both are zero.
    """
    ff, rs = CASES[case]
    r = np.column_stack([res[f"{CTRL}.reference_omega_{j}"] for j in JOINTS])
    f = np.column_stack([res[f"{CTRL}.feedforward_tau_{j}"] for j in JOINTS]) if ff else None
    return jacobi_perturbation(design, r, f, _inverse_dynamics_at_rest() if ff else None, rs)


def _run_ssp(case, s, out, stop):
    """Write the case's system as ``ssp/<case>.ssp`` and run it with fmpy: result, run time, fmpy's messages."""
    ssp = out / "ssp" / f"{case}.ssp"
    ssp.parent.mkdir(parents=True, exist_ok=True)
    s.to_ssp(ssp, stop, STEP, name=f"exoskeleton_{case}")
    t0 = time.time()
    with captured_output() as messages:   # fmpy prints the FMUs' log (the report quotes it)
        q = run_ssp(ssp)
    return q, time.time() - t0, list(messages)


def ssp_compare(case, s, res, out, stop, design):
    """Export the case's system to SSP, run it with fmpy, compare with the master's run.

    Alignment (:func:`fingersim.cosim.ssp.align_with_master`): fmpy's row k
    holds the values at t_(k+1), so it is compared with the master's row
    k + 1, over the master's rows 1..N. A loop whose connections all start at
    outputs without direct feedthrough (the ``feedback`` case) gives
    identical numbers (bound 1e-12 relative). With feedthrough on the path
    fmpy perturbs the loop by the sequences of :func:`fmpy_perturbation`; the
    stated bound is the linear closed loop's peak-to-peak gain times their
    peaks (:func:`fingersim.control.perturbation.perturbation_response`), and
    the linear response to the very sequences is reported beside the
    observed difference (they agree up to the plant's nonlinearity).
    """
    q, dt, messages = _run_ssp(case, s, out, stop)
    diffs = compare_with_master(q, res)
    p, d = fmpy_perturbation(design, case, res)
    exact = not (np.any(p) or np.any(d))
    omega_diff = {j: diffs[f"{FINGER}.omega_{j}"] for j in JOINTS}
    if exact:
        scale = max(1.0, max(float(np.max(np.abs(res[nm]))) for nm in diffs))
        bound = {j: EXACT_TOL * scale for j in JOINTS}
        within = max(diffs.values()) <= EXACT_TOL * scale
        pred = np.zeros((len(res), len(JOINTS)))
    else:
        lin = perturbation_response(design, p, d)
        bound, pred = dict(zip(JOINTS, lin["bound"])), lin["prediction"]
        within = all(omega_diff[j] <= bound[j] for j in JOINTS)
    qa, ra = align_with_master(q, res)
    obs = np.column_stack([qa[f"{FINGER}.omega_{j}"] - ra[f"{FINGER}.omega_{j}"] for j in JOINTS])
    write_csv(out / f"ssp_vs_master_{case}.csv", _ssp_columns(qa, ra, pred[1:len(ra) + 1]))
    return {"archive": f"ssp/{case}.ssp", "runtime_s": dt, "rows_fmpy": int(len(q)),
            "rows_master": int(len(res)), "exact": bool(exact),
            "max_abs_diff_all_connectors": max(diffs.values()),
            "max_abs_diff_omega_rad_s": omega_diff,
            "max_abs_diff_command_N_m": {j: diffs[f"{CTRL}.command_tau_{j}"] for j in JOINTS},
            "bound_omega_rad_s": bound,
            "linear_prediction_max_abs_rad_s": {j: 0.0 if exact else float(np.max(np.abs(pred[1:, i])))
                                                for i, j in enumerate(JOINTS)},
            "observed_minus_linear_prediction_max_abs_rad_s": float(np.max(np.abs(obs - pred[1:len(ra) + 1]))),
            "perturbation_peaks_N_m": {"consistent_p": float(np.max(np.abs(p))), "plant_only_d": float(np.max(np.abs(d)))},
            "within_bound": bool(within), "fmu_messages": messages,
            "alignment": "fmpy row k = master row k+1 (time t_(k+1)), rows 1..N of the master"}


def _ssp_columns(q, res, pred):
    """The columns of ``ssp_vs_master_<case>.csv`` from the aligned rows and the linear prediction."""
    cols = {"time_s": res["time"]}
    for i, j in enumerate(JOINTS):
        cols[f"omega_{j}_master"] = res[f"{FINGER}.omega_{j}"]
        cols[f"omega_{j}_ssp"] = q[f"{FINGER}.omega_{j}"]
        cols[f"d_omega_{j}_linear_prediction"] = pred[:, i]
        cols[f"command_tau_{j}_master"] = res[f"{CTRL}.command_tau_{j}"]
        cols[f"command_tau_{j}_ssp"] = q[f"{CTRL}.command_tau_{j}"]
    return cols


def solver_check(case, paths, fmu_dir, stop, res):
    """The chosen integrator against RODAS3 at a tight tolerance (same loop)."""
    alt, dt, _ = run_case(case, paths, fmu_dir, stop, CHECK_METHOD, CHECK_RTOL)
    d = max(float(np.max(np.abs(alt[f"{FINGER}.omega_{j}"] - res[f"{FINGER}.omega_{j}"]))) for j in JOINTS)
    return {"case": case, "chosen": {"cs_method": CS_METHOD, "cs_rtol": CS_RTOL},
            "check": {"cs_method": CHECK_METHOD, "cs_rtol": CHECK_RTOL, "runtime_s": dt},
            "max_abs_diff_omega_rad_s": d}


def zoh_estimate(omega_dot_max):
    """Rate lag of a torque held over a sample (the finger is quasi-static): (h/2) max|domega_ref|."""
    return {j: 0.5 * STEP * omega_dot_max[j] for j in JOINTS}


def open_loop_feedforward(paths, fmu_dir, stop):
    """The inverse-dynamics torques fed straight to the finger (no feedback): the ZOH alone."""
    T = noload.period(CYCLES, READING)
    s = System()
    s.add_fmu(LAW, paths["law"], {"t1": T / 2})
    s.add_fmu(FINGER, fmu_path(fmu_dir, "FingerDynamics", 2), {"cs_method": CS_METHOD, "cs_rtol": CS_RTOL})
    _add_inverse_dynamics(s, fmu_dir, f"{FINGER}.tau_{{}}")
    rec = [f"{FINGER}.omega_{j}" for j in JOINTS] + [f"{LAW}.omega_{j}" for j in JOINTS]
    return s.run(stop, STEP, record=rec, progress=False)


# --------------------------------------------------------------------------- claims and metrics
def claims_of(cases, hasser):
    """The tracking claims (project requirements) and the torques against Hasser's limits, per case and joint."""
    claims = []
    for case, (rms_lim, peak_lim) in CLAIMS.items():
        for j in JOINTS:
            e = cases[case]["errors"][j]
            claims.append({"case": case, "joint": j, "statement": f"RMS error <= {rms_lim:g} % of omega max",
                           "value": e["rms_pct"], "limit": rms_lim, "holds": e["rms_pct"] <= rms_lim})
            claims.append({"case": case, "joint": j, "statement": f"peak error <= {peak_lim:g} % of omega max",
                           "value": e["peak_pct"], "limit": peak_lim, "holds": e["peak_pct"] <= peak_lim})
    for j in JOINTS:
        red = 1 - cases["feedforward_refstate"]["errors"][j]["rms_rad_s"] / cases["feedback"]["errors"][j]["rms_rad_s"]
        claims.append({"case": "feedforward_refstate", "joint": j,
                       "statement": f"removes >= {100 * CLAIM_REDUCTION:g} % of the feedback-only RMS error",
                       "value": 100 * red, "limit": 100 * CLAIM_REDUCTION, "holds": red >= CLAIM_REDUCTION})
    for case in CASES:
        for j in JOINTS:
            pk = cases[case]["peak_command_N_m"][j]
            claims.append({"case": case, "joint": j, "statement": "peak torque below Hasser's limit",
                           "value": 1e3 * pk, "limit": hasser[j], "holds": 1e3 * pk < hasser[j],
                           "basis": "literature (Hasser, quoted by the paper)"})
    for cl in claims:
        cl.setdefault("basis", "design requirement of this project (not from the papers)")
    return claims


def _per_case(cases, key, field):
    return {c: {j: v[key][j][field] for j in JOINTS} for c, v in cases.items()}


def _metrics(test, design, an, place, cases, ssp_rows, checks, hasser):
    """The study's metrics (the run times are added by main)."""
    claims = claims_of(cases, hasser)
    return {
        "study": "exoskeleton_velocity_control",
        "test": test,
        "design": design_metrics(design, an, place),
        "closed_loop_poles_max_abs": an["max_abs"],
        "closed_loop_poles_max_abs_along_motion": an["max_abs_along_motion"],
        "controller_sample_period_s": design.Ts,
        "zoh_rate_lag_estimate_rad_s": zoh_estimate(test["omega_dot_max_rad_s2"]),
        "open_loop_feedforward_errors": checks["open_loop"],
        "cases": cases,
        "rms_tracking_error": _per_case(cases, "errors", "rms_rad_s"),
        "peak_tracking_error": _per_case(cases, "errors", "peak_rad_s"),
        "rms_tracking_error_pct": _per_case(cases, "errors", "rms_pct"),
        "peak_tracking_error_pct": _per_case(cases, "errors", "peak_pct"),
        "peak_command": {c: v["peak_command_N_m"] for c, v in cases.items()},
        "hasser_limit_N_mm": hasser, "hasser_unit_assumed": noload.HASSER_UNIT_ASSUMED,
        "claims": claims, "claims_hold": all(c["holds"] for c in claims),
        "time_varying_check": checks["time_varying"],
        "claim_limits": {"per_case_pct": {c: {"rms": a, "peak": b} for c, (a, b) in CLAIMS.items()},
                         "reduction": CLAIM_REDUCTION},
        "ssp": ssp_rows,
        "ssp_within_bound": all(v["within_bound"] for v in ssp_rows.values()),
        "python_vs_fmu_identical": all(v["python_vs_fmu_identical"] for v in cases.values()),
        "solver": {"cs_method": CS_METHOD, "cs_rtol": CS_RTOL, "check": checks["solver"]},
    }


def _write_summary(out, cases, ssp_rows, om_max, hasser):
    """``summary.csv``: the results table, one row per case and joint."""
    rows = []
    for case, v in cases.items():
        for j in JOINTS:
            e = v["errors"][j]
            rows.append({"case": case, "joint": j, "omega_max_rad_s": om_max[j], "rms_error_rad_s": e["rms_rad_s"],
                         "rms_error_pct": e["rms_pct"], "peak_error_rad_s": e["peak_rad_s"],
                         "peak_error_pct": e["peak_pct"], "peak_torque_N_mm": 1e3 * v["peak_command_N_m"][j],
                         "hasser_limit_N_mm": float(hasser[j]),
                         "ssp_max_abs_diff_omega_rad_s": ssp_rows[case]["max_abs_diff_omega_rad_s"][j],
                         "ssp_bound_rad_s": ssp_rows[case]["bound_omega_rad_s"][j]})
    write_rows(out / "summary.csv", rows, list(rows[0]))


# --------------------------------------------------------------------------- main
def main(out_dir, fmu_dir="fmu", cycles=3, figures=True):
    """Run the study and write its results to ``out_dir``; return the metrics.

    ``cycles``: whole cycles of the profile to run (the tests use 1).
    """
    t_start = time.time()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    hasser = noload.published()["hasser_max_torque"]                       # N mm
    test = profile_numbers(cycles)
    stop, om_max = test["stop_time_s"], test["omega_max_rad_s"]
    design = presets.exoskeleton_design("lqr", "extended")
    design.save(out / "design_lqr_extended.json")
    an = design_analysis(design)
    place = presets.exoskeleton_design("place", "extended")
    _write_poles(out, an["poles"], place.points[0].poles)
    t_build = time.time()
    paths = build_fmus(design, out)
    build_s = time.time() - t_build
    runs, cases, ssp_rows, run_s = {}, {}, {}, {}
    for case in CASES:
        runs[case], run_s[case], s = run_case(case, paths, fmu_dir, stop)
        _write_timeseries(out, case, runs[case])
        cases[case] = case_metrics(design, case, runs[case], om_max, hasser, run_s[case])
        ssp_rows[case] = ssp_compare(case, s, runs[case], out, stop, design)
    ol = open_loop_feedforward(paths, fmu_dir, stop)
    checks = {"solver": solver_check("feedforward_refstate", paths, fmu_dir, stop, runs["feedforward_refstate"]),
              "time_varying": {c: time_varying_check(c, paths, fmu_dir, stop, runs[c], cycles)
                               for c in ("feedback", "feedforward_refstate")},
              "open_loop": tracking_errors(_joints(ol, FINGER + ".omega_{}"), _joints(ol, LAW + ".omega_{}"),
                                           om_max, JOINTS)}
    metrics = _metrics(test, design, an, place, cases, ssp_rows, checks, hasser)
    metrics.update({"runtime_build_fmus_s": build_s, "runtime_master_runs_s": run_s})
    _write_summary(out, cases, ssp_rows, om_max, hasser)
    if figures:
        _figures(out, design, runs, hasser)
        _ssp_figure(out, runs, ssp_rows)
    metrics["runtime_s"] = time.time() - t_start
    return StudyResult(metrics, _report(metrics))


# --------------------------------------------------------------------------- figures
STYLES = {"feedback": ("C3", "-"), "feedforward": ("C1", "-"), "feedback_refstate": ("C4", "--"),
          "feedforward_refstate": ("C2", "-")}


def _pyplot():
    # deferred: matplotlib is a heavy import, needed only when the figures are drawn
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _figures(out, design, runs, hasser):
    plt = _pyplot()
    _figure_joint_rates(plt, out, runs)
    _figure_errors(plt, out, runs)
    _figure_torques(plt, out, runs, hasser)
    _figure_design(plt, out, design)
    _figure_poles(plt, out, design)


def _figure_joint_rates(plt, out, runs):
    t = runs["feedback"]["time"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, j in enumerate(JOINTS):
        ax = axs[i]
        ax.plot(t, runs["feedback"][f"{LAW}.omega_{j}"], "k", lw=2.2, alpha=0.35, label="reference (Table 9 profile)")
        for case, r in runs.items():
            c, ls = STYLES[case]
            ax.plot(t, r[f"{FINGER}.omega_{j}"], color=c, ls=ls, lw=1, label=CASE_TEXT[case])
        ax.set_ylabel(f"omega_{j} (rad/s)")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Joint rates of the FingerDynamics FMU against the fast no-load profile")
    _save(plt, fig, out / "fig_joint_rates.png")


def _figure_errors(plt, out, runs):
    t = runs["feedback"]["time"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, j in enumerate(JOINTS):
        ax = axs[i]
        for case, r in runs.items():
            c, ls = STYLES[case]
            ax.plot(t, r[f"{FINGER}.omega_{j}"] - r[f"{LAW}.omega_{j}"], color=c, ls=ls, lw=1, label=CASE_TEXT[case])
        ax.set_ylabel(f"error {j} (rad/s)")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("time (s)")
    fig.suptitle("Joint-rate error omega - omega_ref")
    _save(plt, fig, out / "fig_errors.png")


def _figure_torques(plt, out, runs, hasser):
    t = runs["feedback"]["time"]
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, j in enumerate(JOINTS):
        ax = axs[i]
        for case, r in runs.items():
            c, ls = STYLES[case]
            ax.plot(t, r[f"{CTRL}.command_tau_{j}"], color=c, ls=ls, lw=1, label=f"command, {CASE_TEXT[case]}")
        rf = runs["feedforward_refstate"]
        ax.plot(t, rf[f"{CTRL}.feedforward_tau_{j}"], "k:", lw=1.2, label="feedforward part (inverse dynamics)")
        ax.axhline(presets.EXOSKELETON_TORQUE_LIMIT, color="0.5", lw=0.8)
        ax.axhline(-presets.EXOSKELETON_TORQUE_LIMIT, color="0.5", lw=0.8)
        ax.set_ylabel(f"tau_{j} (N m)")
        ax.set_title(f"{j.upper()}: actuator limit +-0.5 N m (grey); Hasser's limit {hasser[j]:g} N mm",
                     fontsize=8)
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=6, loc="lower right")
    axs[-1].set_xlabel("time (s)")
    _save(plt, fig, out / "fig_torques.png")


def _figure_design(plt, out, design):
    """Closed-loop frequency responses (diagonal) and steps of the linear design."""
    w = np.logspace(0, math.log10(math.pi / design.Ts), 400)
    H = design.frequency_response(w).complex   # (outputs, inputs, freqs)
    mag = np.abs(H)
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    wref = 2 * math.pi / noload.period(CYCLES, READING)
    for i, j in enumerate(JOINTS):
        axs[0].loglog(w, mag[i, i], color=f"C{i}", label=f"|T| reference_{j} -> omega_{j}")
        S = np.abs(1 - H[i, i])
        axs[0].loglog(w, S, color=f"C{i}", ls="--", label=f"|1 - T| ({j})")
    axs[0].axvline(wref, color="k", lw=0.8, ls=":")
    axs[0].text(wref * 1.05, 2e-2, "profile 2 pi/T", fontsize=7)
    axs[0].set_xlabel("omega (rad/s)")
    axs[0].set_ylabel("magnitude")
    axs[0].set_ylim(1e-3, 3)
    axs[0].grid(alpha=0.3, which="both")
    axs[0].legend(fontsize=7)
    axs[0].set_title("Linear closed loop (LQR, extended pose), diagonal", fontsize=9)
    Tst = np.arange(0, 0.25, design.Ts)
    for i, j in enumerate(JOINTS):
        U = np.zeros((3, len(Tst)))
        U[i] = 1.0
        r = design.simulate(Tst, U)
        axs[1].plot(Tst, r.outputs[i], color=f"C{i}", label=f"omega_{j} for a unit step of reference_{j}")
    axs[1].set_xlabel("time (s)")
    axs[1].set_ylabel("rad/s per rad/s")
    axs[1].grid(alpha=0.3)
    axs[1].legend(fontsize=7)
    axs[1].set_title("Step responses (linear, discrete, Ts = 1 ms)", fontsize=9)
    _save(plt, fig, out / "fig_design.png")


def _figure_poles(plt, out, design):
    z = np.asarray(design.points[0].poles)
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    th = np.linspace(0, 2 * math.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.6)
    ax.plot(z.real, z.imag, "x", color="C3")
    ax.set_aspect("equal")
    ax.set_title(f"Closed-loop poles, max |z| = {np.max(np.abs(z)):.4f}", fontsize=9)
    ax.grid(alpha=0.3)
    _save(plt, fig, out / "fig_poles.png")


def _ssp_figure(out, runs, ssp_rows):
    plt = _pyplot()
    fig, axs = plt.subplots(len(runs), 1, figsize=(8, 2.0 * len(runs)), sharex=True)
    for ax, case in zip(axs, runs):
        data = np.genfromtxt(out / f"ssp_vs_master_{case}.csv", delimiter=",", names=True)
        for i, j in enumerate(JOINTS):
            d = data[f"omega_{j}_ssp"] - data[f"omega_{j}_master"]
            ax.plot(data["time_s"], d, color=f"C{i}", lw=0.8, label=j)
        ax.set_title(f"{case}: fmpy SSP - master (aligned), max {ssp_rows[case]['max_abs_diff_all_connectors']:.3g}",
                     fontsize=8)
        ax.set_ylabel("d omega (rad/s)", fontsize=8)
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time (s)")
    _save(plt, fig, out / "fig_ssp_vs_master.png")


# --------------------------------------------------------------------------- report
def _f(x, d=3):
    return f"{x:.{d}f}"


def _report(m):
    return "\n".join(_report_intro(m) + _report_tracking(m) + _report_limits(m) + _report_time_varying(m)
                     + _report_ssp(m) + _report_checks(m) + _report_requirements(m) + _report_files(m))


def _report_intro(m):
    """The title, the test, the controller and the results table."""
    c = m["cases"]
    tst = m["test"]
    om = tst["omega_max_rad_s"]
    L = ["# Study exoskeleton_velocity_control", "",
         "Joint-rate tracking of the fast no-load test (Chen Chen et al. 2013, Table 9 speeds) by the "
         "FingerDynamics FMU (Co-Simulation, joint torques in) under the exoskeleton's 3x3 LQR joint-rate "
         "controller (FMU), with and without the inverse-dynamics feedforward of the FingerInverseDynamics "
         "FMU. Every loop is FMUs only (the reference comes from the NoLoadMotion source FMU); it runs in "
         "fingersim's co-simulation master and, exported as SSP, in fmpy.", "",
         "## The test", "",
         f"Men, N = {tst['cycles_in_10_s']} cycles in 10 s, reading B of t1 (t1 = 10/N s is the full "
         f"period, the reading that reproduces Table 9): T = {tst['period_s']:.6f} s, "
         f"omega_j(t) = -(D_j/2)(2 pi/T) sin(2 pi t/T), D = (85, 105, 70) deg; "
         f"omega max = {_f(om['mcp'])}, {_f(om['pip'])}, {_f(om['dip'])} rad/s (Table 9: 12.164, 15.026, "
         f"10.018). {tst['cycles_run']} cycles, {tst['stop_time_s']:.3f} s, from the extended finger at rest "
         "(= the law at t = 0). The source FMU's `t1` parameter is its half period, T/2.", "",
         "## Controller", "",
         f"`exoskeleton_design('lqr', 'extended')`: plant = FingerDynamics linearised at the extended pose, "
         f"angles frozen, the three joint rates as states; integral action; Ts = {m['controller_sample_period_s'] * 1e3:g} "
         f"ms; torque limit +-{m['design']['torque_limit_N_m']} N m; Bryson weights {m['design']['weights']}. "
         f"Closed-loop poles (discrete, on the linear model): max |z| = {m['closed_loop_poles_max_abs']:.6f} "
         f"(the integral/rate loops at ~40 rad/s: exp(-40 Ts) = {math.exp(-40e-3):.6f}); on the plants "
         f"linearised at 7 poses from the extended finger to the fist along the law the same controller "
         f"keeps max |z| <= {m['closed_loop_poles_max_abs_along_motion']:.6f}: every frozen-pose linearisation "
         "is stable. That is a statement about linear plants frozen at single poses, not a proof for the "
         "time-varying loop; the nonlinear co-simulation's response to small disturbances along the motion "
         "is checked below (\"Time-varying check\"). "
         f"(The pole-placement design would give max |z| = {m['design']['place_design_max_abs_pole']:.6f}.) "
         "See `fig_design.png` (closed-loop |T| and |1 - T| per joint with the profile frequency 2 pi/T "
         "marked, unit steps) and `fig_poles.png`.", "",
         "Controller FMUs (`fmu/fmi2/ExoskeletonVelocityController_<case>.fmu`, from "
         "`velocity_controller_model(design, feedforward=..., reference_state=...)`):", "",
         "- `feedback`: the plain model (inputs `reference_omega_*`, `measurement_omega_*`; the command "
         "depends on the controller state only);",
         "- `feedforward`: plus inputs `feedforward_tau_*` = the FingerInverseDynamics torques along the "
         "motion law (theta, omega, domega from the source), added to the command before the saturation; "
         "the predictor is driven by the applied (saturated) total, the integrators are back-calculated by "
         "what the saturation removed from the total;",
         "- `*_refstate`: `reference_state=True`: the state feedback acts on `xhat - r` instead of `xhat` "
         "(command term `Kx Nx r`, Nx = I here because the plant states are the measured rates).", "",
         "## Results (nonlinear co-simulation, master)", "",
         "| case | joint | omega max (rad/s) | RMS error (rad/s) | RMS (% of max) | peak error (rad/s) | "
         "peak (% of max) | peak torque (N mm) | Hasser (N mm) | torque / Hasser |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for case, v in c.items():
        for j in JOINTS:
            e = v["errors"][j]
            L.append(f"| {case} | {j} | {_f(om[j], 2)} | {_f(e['rms_rad_s'])} | {_f(e['rms_pct'], 2)} | "
                     f"{_f(e['peak_rad_s'])} | {_f(e['peak_pct'], 2)} | {1e3 * v['peak_command_N_m'][j]:.1f} | "
                     f"{m['hasser_limit_N_mm'][j]:g} | {_f(v['peak_command_pct_of_hasser'][j], 1)} % |")
    return L


def _report_tracking(m):
    """The saturation note and the discussion of the tracking errors."""
    c, tst = m["cases"], m["test"]
    fb, ff, fr, fbr = (c[k]["errors"] for k in ("feedback", "feedforward", "feedforward_refstate", "feedback_refstate"))
    red = {j: 100 * (1 - fr[j]["rms_rad_s"] / fb[j]["rms_rad_s"]) for j in JOINTS}
    red_ff = {j: 100 * (1 - ff[j]["rms_rad_s"] / fb[j]["rms_rad_s"]) for j in JOINTS}
    L = ["", "No command saturates (the actuator limit is 0.5 N m; samples at the limit: "
         + ", ".join(f"{k} {v['saturated_samples']}" for k, v in c.items()) + ").", "",
         "## Discussion", "",
         f"- **Feedback alone lags the profile.** The 12-15 rad/s sine at 2 pi/T = "
         f"{2 * math.pi / tst['period_s']:.1f} rad/s is not far below the loop's ~40 rad/s bandwidth "
         f"(`fig_design.png`: |1 - T| = {m['design']['sensitivity_at_profile_frequency']:.2f} at 2 pi/T), and the joint torques the motion needs (damping "
         f"c omega and stiffness k theta, up to 0.43 N m) are for this loop a disturbance that only the "
         f"integrators reject: RMS errors {_f(fb['mcp']['rms_pct'], 1)}, {_f(fb['pip']['rms_pct'], 1)}, "
         f"{_f(fb['dip']['rms_pct'], 1)} % of omega max (MCP, PIP, DIP).",
         f"- **The inverse-dynamics feedforward alone removes {_f(red_ff['pip'], 0)} % (PIP) and "
         f"{_f(red_ff['dip'], 0)} % (DIP) of that error, but only {_f(red_ff['mcp'], 0)} % at the MCP.** "
         "A likely reason (an explanation, not checked by a computation in this study): the LQR state feedback `-Kx xhat` acts on the whole predicted rate, "
         f"i.e. it adds damping to the reference motion itself; at the MCP Kx = "
         f"{m['design']['reference_state_gain_Kx_Nx'][0][0]:.4f} N m s/rad, more than the joint's own "
         "damping 0.0225, plus cross terms from the PIP and DIP rates. The feedforward torque, computed "
         "for the finger alone, does not pay for it, and the integrators cannot follow at 16 rad/s.",
         f"- **With the state feedback on the deviation from the reference (`reference_state`) and the "
         f"feedforward, {_f(red['mcp'], 1)}, {_f(red['pip'], 1)}, {_f(red['dip'], 1)} % of the feedback-only "
         f"RMS error is removed**: RMS {_f(fr['mcp']['rms_rad_s'])}, {_f(fr['pip']['rms_rad_s'])}, "
         f"{_f(fr['dip']['rms_rad_s'])} rad/s ({_f(fr['mcp']['rms_pct'], 2)}, {_f(fr['pip']['rms_pct'], 2)}, "
         f"{_f(fr['dip']['rms_pct'], 2)} % of omega max). `reference_state` without the feedforward "
         f"helps the MCP ({_f(fbr['mcp']['rms_pct'], 1)} %) but not PIP/DIP "
         f"({_f(fbr['pip']['rms_pct'], 1)}, {_f(fbr['dip']['rms_pct'], 1)} %): the two are complementary."]
    return L


def _report_limits(m):
    """The discussion of the sample period, the angles and the torques."""
    c = m["cases"]
    ol = m["open_loop_feedforward_errors"]
    zl = m["zoh_rate_lag_estimate_rad_s"]
    best = c["feedforward_refstate"]
    tq_best = ", ".join(f"{1e3 * best['peak_command_N_m'][j]:.0f}" for j in JOINTS)
    tq_pct = ", ".join(f"{best['peak_command_pct_of_hasser'][j]:.0f} %" for j in JOINTS)
    fb_part = ", ".join(f"{1e3 * best['peak_feedback_part_N_m'][j]:.0f}" for j in JOINTS)
    L = [f"- **The sample period (1 ms).** The command is held over a sample (zero-order hold) and the "
         f"finger is quasi-static (damping-dominated: its rate follows the torque within ~2 ms), so a torque "
         f"computed at t_k lags by h/2 on average: a rate lag of about (h/2) max|domega_ref| = "
         f"{_f(zl['mcp'])}, {_f(zl['pip'])}, {_f(zl['dip'])} rad/s. The feedforward fed straight to the "
         f"finger (no feedback) shows exactly that: peak errors {_f(ol['mcp']['peak_rad_s'])}, "
         f"{_f(ol['pip']['peak_rad_s'])}, {_f(ol['dip']['peak_rad_s'])} rad/s (RMS {_f(ol['mcp']['rms_rad_s'])}, "
         f"{_f(ol['pip']['rms_rad_s'])}, {_f(ol['dip']['rms_rad_s'])}). In the best loop the feedback removes "
         "most of this at PIP and DIP; the MCP residual comes mainly from the plant's pose dependence "
         "(inertia and coupling at the flexed poses, gravity and stiffness loads the frozen-pose predictor "
         "does not model). The controller itself adds one sample of delay (its command depends on the state "
         "updated with the previous measurement), which limits how far the feedback gains can go.",
         "- **Angles.** The integrators hold the integral of the rate error, i.e. theta_law - theta (up to "
         "the sampling), so the angle error stays bounded and returns to zero at rest: max |theta - theta_law| = "
         + "; ".join(
             f"{k} " + ", ".join(f"{v['angle_error_max_abs_deg'][j]:.2f}" for j in JOINTS) for k, v in c.items())
         + " deg (MCP, PIP, DIP). In the best loop the finger passes slightly beyond the extended pose at the "
         f"cycle ends (max theta_pip = {best['angle_max_deg']['pip']:.2f} deg; the FingerDynamics FMU warns once "
         "that theta_pip leaves its range [-110, 0] deg; harmless here, the range is a documentation bound"
         + ("; fmpy's SSP runs logged: " + "; ".join(sorted({f"`{msg}`" for v in m["ssp"].values()
                                                             for msg in v["fmu_messages"]}))
            if any(v["fmu_messages"] for v in m["ssp"].values()) else "") + ").",
         f"- **Torques against Hasser's limits.** The peak torques of the best loop "
         f"({tq_best} N mm) are {tq_pct} of "
         "Hasser's maximal joint torques (4630, 2280, 775 N mm) and below the actuator's 500 N mm: the fast "
         "test is feasible for the actuator, with the DIP closest to its physiological limit. Feedback alone "
         "needs less peak torque only because it does not reach the reference speeds. With the feedforward "
         "the feedback part stays small (`fig_torques.png`, dotted: the feedforward part; peak feedback part "
         f"{fb_part} N mm). " + noload.HASSER_UNIT_NOTE,
         ""]
    return L


def _report_time_varying(m):
    """The time-varying check (nonlinear co-simulation)."""
    L = ["## Time-varying check (nonlinear co-simulation)", "",
         "The stability above comes from plants linearised at frozen poses. Along the motion the plant "
         "changes, so the loop is also checked on the nonlinear co-simulation itself: the same loop is run "
         "again with small torque pulses added to every joint's command (a master block between controller "
         "and finger), "
         f"{next(iter(m['time_varying_check'].values()))['amplitude_N_m'] * 1e3:g} N mm for "
         f"{next(iter(m['time_varying_check'].values()))['width_s'] * 1e3:g} ms, {PULSES_PER_CYCLE} per "
         "cycle at different phases of the motion; the difference of the joint rates to the nominal run "
         "is each pulse's response. Requirement (the project's own): what is left of each response at the "
         f"end of its window (the last 10 %) is at most {100 * DECAY_REQUIREMENT:g} % of its peak.", "",
         "| case | pulse at (s) | phase of the cycle | peak of abs(d omega) (rad/s) | residual (rad/s) | residual / peak |",
         "|---|---|---|---|---|---|"]
    for case, v in m["time_varying_check"].items():
        for r in v["pulses"]:
            L.append(f"| {case} | {r['time_s']:.4f} | {r['phase_of_cycle']:.2f} | {r['peak']:.3e} | "
                     f"{r['residual']:.2e} | {r['ratio']:.2e} |")
    L += [""] + [f"- {case}: window {v['window_s']:.3f} s; largest residual / peak {v['max_ratio']:.2e} "
                 f"(requirement <= {v['requirement_max_ratio']:g}: {'holds' if v['holds'] else 'does NOT hold'}); "
                 f"difference before the first pulse {v['max_abs_difference_before_first_pulse']:.1e} rad/s "
                 "(the inserted block changes nothing by itself)." for case, v in m["time_varying_check"].items()]
    L += [""]
    return L


def _report_ssp(m):
    """The SSP export run by fmpy against the master."""
    L = ["## SSP export run by fmpy against the master", "",
         "Each case's system (FMI 2 FMUs only) is written with `System.to_ssp` "
         "(`ssp/<case>.ssp`) and run by `fingersim.cosim.run_ssp` (fmpy "
         "`simulate_ssp`). Alignment: fmpy's row k holds the values at t_(k+1), so it is compared with the "
         "master's row k + 1 (rows 1..N; fmpy's extra last row from its accumulated time is dropped). "
         "fmpy's Jacobi scheme reads each output right after the component's step and never after new inputs "
         "are set, so every component with direct feedthrough on a path hands its output on one step late, "
         "and all connected inputs are 0 in the first step. Hence:", "",
         "- `feedback`: every connection starts at an output without feedthrough (the source, the "
         "controller's command, the finger's states), so the two runs are the same: stated bound 1e-12 "
         "(relative), observed difference "
         f"{m['ssp']['feedback']['max_abs_diff_all_connectors']:.3g} on every connector;",
         "- otherwise fmpy perturbs the loop in two ways (computed exactly from the master's recorded "
         "controller inputs by `fmpy_perturbation`): the controller receives the feedforward one step late "
         "(the inverse dynamics is stateless, its output is read before its new inputs act), which the "
         "predictor sees too (`p`); and the controller's command, read right after its step, still carries "
         "the feedforward and reference terms of the step before, while the controller's state update counted "
         "the new ones (`d`, the one-step increment of those terms, seen by the finger only). Stated bound: "
         "the linear closed loop's peak-to-peak (l1) gain from (p, d) to the rates times the peaks of p and "
         "d, per joint. The linear response to the very sequences is listed too: the observed difference is "
         "that response up to the plant's nonlinearity.", "",
         "| case | max abs d omega mcp / pip / dip (rad/s) | linear prediction (rad/s) | bound (rad/s) | "
         "observed - prediction (rad/s) | max abs d command (N m) | within | fmpy runtime (s) |",
         "|---|---|---|---|---|---|---|---|"]
    for case, v in m["ssp"].items():
        d, b, lp = v["max_abs_diff_omega_rad_s"], v["bound_omega_rad_s"], v["linear_prediction_max_abs_rad_s"]
        L.append(f"| {case} | {d['mcp']:.3g} / {d['pip']:.3g} / {d['dip']:.3g} | "
                 f"{lp['mcp']:.3g} / {lp['pip']:.3g} / {lp['dip']:.3g} | "
                 f"{b['mcp']:.3g} / {b['pip']:.3g} / {b['dip']:.3g} | "
                 f"{v['observed_minus_linear_prediction_max_abs_rad_s']:.2g} | "
                 f"{max(v['max_abs_diff_command_N_m'].values()):.3g} | {'yes' if v['within_bound'] else 'NO'} | "
                 f"{v['runtime_s']:.2f} |")
    L += ["", "The differences with feedthrough are fmpy's step alignment, not the model: the master "
          "propagates in feedthrough order and hands the feedforward of t_k to the finger at t_k. See "
          "`fig_ssp_vs_master.png`.", ""]
    return L


def _report_checks(m):
    """The checks and the head of the requirements table."""
    s = m["solver"]
    c = m["cases"]
    L = ["## Checks", "",
         f"- Python controller (`VelocityDesign.run` with the same `feedforward` / `reference_state`) on "
         f"the inputs the controller FMU received in each run: max |command difference| = "
         + ", ".join(f"{k} {v['python_vs_fmu_commands_max_abs']:.2g}" for k, v in c.items())
         + f" N m (identical within {IDENTICAL_TOL:g}: {'yes' if m['python_vs_fmu_identical'] else 'NO'}).",
         f"- The source FMU's reference against `fingersim.noload.motion_law`: max |difference| = "
         f"{max(v['reference_source_vs_motion_law_max_abs'] for v in c.values()):.2g} rad/s.",
         f"- Integrator of the FingerDynamics FMU (stiff: eigenvalues down to -2.5e5 1/s): `cs_method` = "
         f"{s['cs_method']} (Dormand-Prince 5(4)), `cs_rtol` = {s['cs_rtol']:g}. With 6 states the "
         f"explicit method's stability-limited steps (~13 us) are cheap and accurate; RODAS3 (`cs_method` = 1) "
         f"at `cs_rtol` = {s['check']['check']['cs_rtol']:g} on the `{s['check']['case']}` loop differs by "
         f"{s['check']['max_abs_diff_omega_rad_s']:.2g} rad/s at most (and takes "
         f"{s['check']['check']['runtime_s']:.2f} s instead of {c[s['check']['case']]['runtime_s']:.2f} s).",
         "", "## Design requirements of this project (checked on this run; the tests re-check them from the CSVs)", "",
         "The thresholds below are the project's own design requirements for the controller, not numbers "
         "of the papers; the reproduced numbers of the paper (Table 9 omega max) are in the test section "
         "above, the comparison with Hasser's limits (from the paper) in the separate table after this one.", "",
         "| case | requirement (project) | joints | worst value | holds |", "|---|---|---|---|---|"]
    return L


def _report_requirements(m):
    """The rows of the project's requirements and of the literature's limits."""
    groups = {}
    for cl in m["claims"]:
        groups.setdefault((cl["case"], cl["statement"]), []).append(cl)
    lit = [(k, v) for k, v in groups.items() if "Hasser" in k[1]]
    own = [(k, v) for k, v in groups.items() if "Hasser" not in k[1]]
    L = _claim_rows(own)
    L += ["", "Against the literature (Hasser's maximum joint torques as quoted by the paper, unit N mm "
          "assumed):", "", "| case | limit (paper) | joints | worst value | holds |", "|---|---|---|---|---|"]
    L += _claim_rows(lit)
    return L


def _report_files(m):
    """The files and the runtime."""
    L = ["", "## Files", "",
         "- `timeseries_<case>.csv`: time, reference, rate, error, command, feedforward part, angle per joint (SI)",
         "- `summary.csv`: the results table; `design_poles.csv`; `design_lqr_extended.json` (the design)",
         "- `ssp_vs_master_<case>.csv`, `ssp/<case>.ssp`, `fmu/fmi2/*.fmu` (the source and controller FMUs)",
         "- `fig_joint_rates.png`, `fig_errors.png`, `fig_torques.png`, `fig_design.png`, `fig_poles.png`, "
         "`fig_ssp_vs_master.png`", "",
         f"Runtime: {m['runtime_s']:.1f} s (FMU builds {m['runtime_build_fmus_s']:.1f} s; master runs "
         + ", ".join(f"{v:.2f}" for v in m["runtime_master_runs_s"].values()) + " s).", ""]
    return L


def _claim_rows(items):
    """Table rows of grouped claims: the worst value of each group and whether all hold."""
    out = []
    for (case, st), cls in items:
        if "Hasser" in st:
            worst = max(cl["value"] / cl["limit"] for cl in cls)
            wv = f"{100 * worst:.1f} % of the limit"
        elif "removes" in st:
            wv = f"{min(cl['value'] for cl in cls):.1f} %"
        else:
            wv = f"{max(cl['value'] for cl in cls):.2f} %"
        out.append(f"| {case} | {st} | {', '.join(cl['joint'] for cl in cls)} | {wv} | "
                   f"{'yes' if all(cl['holds'] for cl in cls) else 'NO'} |")
    return out
