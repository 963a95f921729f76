"""Study prosthetic_velocity_control: fingertip-speed control of the prosthetic finger (issue 5).

A DCMotor FMU (Co-Simulation) drives the crank of the UnderactuatedFinger
FMU (Co-Simulation) through a sign block (crank rate = -omega: positive
voltage flexes the finger, the crank angle alpha decreases); the finger's
tip speed V3 is the measurement of a VelocityController FMU (sampled at
1 kHz, one sample of computation delay, +-6 V with anti-windup) that tracks
a grasp profile: a smooth ramp to a fast approach speed, then a smooth
transition to a slow contact speed held until the end of the stroke, where
the tip meets the object (the contact instant, alpha = 0.70 rad).

Compared: the fixed-gain LQR design at mid-stroke for the nominal 80 mm
finger (the shipped default VelocityController) and the LQR design
gain-scheduled on alpha (9 points over the stroke, redesigned for each
finger size), on the nominal (paper-size) finger and the DIN 33402-2 P50
man's and woman's fingers (the linkage scaled by
:func:`fingersim.anthropometry.linkage_scale`).

The controller FMUs are built by the study with
:func:`fingersim.export.fmu.builder.build_fmu` into ``<out_dir>/fmu``. The
co-simulation is checked against a monolithic simulation of the same loop
(the model definitions of the FMUs composed into one model by
:func:`fingersim.loops.prosthetic_loop`, integrated by CVODES with the
linkage's position solved inside each step), for communication steps
Ts, Ts/2, Ts/4, Ts/8 (the controller samples every Ts).

Writes ``report.md``, ``metrics.json``, CSVs and PNG figures to the output
folder. Run with ``fingersim study prosthetic_velocity_control``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from fingersim import control as fc
from fingersim import designs as presets
from fingersim import loops
from fingersim.anthropometry import LINKAGE_DESIGN_LENGTH_MM, linkage_scale
from fingersim.control.metrics import cut_at_crossing, tip_speed_metrics
from fingersim.cosim import System
from fingersim.disturbance import decay, insert_additive, pulse_times, pulse_train
from fingersim.export.fmu.builder import build_fmu
from fingersim.fmurun import fmu_path
from fingersim.models import linkage, sources
from fingersim.results import write_csv
from fingersim.runner import StudyResult

# ------------------------------------------------------------------ the numbers
#: controller sample period, s (the designs' Ts)
TS = presets.PROSTHETIC_TS
#: crank angle at the start of the stroke (finger open) and at the contact instant, rad
ALPHA_START = linkage.ALPHA0
ALPHA_CONTACT = 0.70
#: approach and contact tip speeds, m/s
V_APPROACH = 0.040
V_CONTACT = 0.015
#: duration of the smooth ramp 0 -> approach speed and of the transition approach -> contact, s
T_RAMP = 0.10
T_TRANSITION = 0.10
#: planned duration of the contact phase (slow speed held until the contact instant), s
T_CONTACT = 0.50
#: extra time simulated after the planned contact instant (the run is cut at alpha = ALPHA_CONTACT), s
T_MARGIN = 0.15
#: the fixed design's crank angle: mid-stroke of the paper's run (the shipped VelocityController)
ALPHA_FIXED = 0.5 * (linkage.ALPHA0 + linkage.ALPHA_END)
#: the finger sizes: key -> (label, linkage scale)
SIZES = {
    "paper": ("paper size (80 mm)", 1.0),
    "M50": ("DIN 33402-2 man P50 (83 mm)", linkage_scale("M", 50)),
    "F50": ("DIN 33402-2 woman P50 (77 mm)", linkage_scale("F", 50)),
}
DESIGNS = ("fixed", "scheduled")
#: the settling band: 2 % of the final value of each reference change
SETTLING_BAND = 0.02
#: the steady part of a phase begins this long after the start of its reference change, s
STEADY_AFTER = 0.3
#: what the study claims (and the tests check) for every case
CLAIMS = {
    "rms_error_approach_max_mm_s": 2.5,
    "rms_error_contact_max_mm_s": 0.8,
    "contact_speed_error_max_mm_s": 0.1,
    "overshoot_max_pct": 1.0,
    "settling_time_max_s": 0.20,
    "peak_command_max_V": 1.0,
}
#: time-varying check: voltage pulses added to the motor voltage along the stroke (paper-size finger)
PULSE_AMPLITUDE_V = 0.05
PULSE_WIDTH_S = 0.005
PULSES = 6
#: design requirement of this project: what is left of each pulse response at the end of its window
DECAY_REQUIREMENT = 0.05
#: communication steps of the co-simulation vs monolithic comparison (controller at TS)
CONVERGENCE_DIVISORS = (1, 2, 4, 8)
#: the short profile of the comparison: approach starts its transition at 0.25 s, run to 0.5 s
CONVERGENCE_T1 = 0.25
CONVERGENCE_STOP = 0.50
GEOMETRY = linkage.GEOMETRY_NAMES


# ------------------------------------------------------------------ profile
def _smoothstep(s):
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class Profile:
    """The grasp reference: ramp 0 -> V_APPROACH over [0, T_RAMP], hold, transition
    V_APPROACH -> V_CONTACT over [t1, t1 + T_TRANSITION], hold V_CONTACT (positive until the end).

    Both changes are smoothsteps 3 s^2 - 2 s^3 (continuous speed and acceleration
    at the ends, peak tip acceleration 1.5 dv / T = 0.6 m/s^2 on the ramp).
    """

    t1: float
    t_planned_contact: float
    v_approach: float = V_APPROACH
    v_contact: float = V_CONTACT
    t_ramp: float = T_RAMP
    t_transition: float = T_TRANSITION

    def __call__(self, t):
        if t < self.t1:
            return self.v_approach * _smoothstep(t / self.t_ramp)
        return self.v_approach + (self.v_contact - self.v_approach) * _smoothstep((t - self.t1) / self.t_transition)

    @property
    def t_contact_phase(self):
        """Start of the contact phase (end of the transition), s."""
        return self.t1 + self.t_transition


def stroke_length(scale=1.0, n=401):
    """Tip path (m) from ALPHA_START to ALPHA_CONTACT (:func:`fingersim.designs.tip_path_length`)."""
    return presets.tip_path_length(ALPHA_CONTACT, ALPHA_START, linkage.build(scale=scale), n)


def plan_profile(path_length):
    """The profile whose planned tip travel ends at the contact instant after T_CONTACT of slow speed."""
    ramp = 0.5 * V_APPROACH * T_RAMP
    trans = 0.5 * (V_APPROACH + V_CONTACT) * T_TRANSITION
    hold = path_length - ramp - trans - V_CONTACT * T_CONTACT
    if hold <= 0:
        raise ValueError(f"the stroke of {path_length * 1e3:.1f} mm is too short for the profile")
    t1 = T_RAMP + hold / V_APPROACH
    return Profile(t1=t1, t_planned_contact=t1 + T_TRANSITION + T_CONTACT)


# ------------------------------------------------------------------ designs and FMUs
def make_designs():
    """``{'fixed': design, 'scheduled_<size>': design}``: fixed nominal mid-stroke, scheduled per size."""
    out = {"fixed": presets.prosthetic_design("lqr", alphas=[ALPHA_FIXED])}
    for key, (_, s) in SIZES.items():
        out[f"scheduled_{key}"] = presets.prosthetic_design("lqr", finger=fc.Linearizer(linkage.build(scale=s)))
    return out


def _model_name(key):
    return "VelocityControllerFixed" if key == "fixed" else "VelocityControllerScheduled" + key.split("_")[1]


def build_controller_fmus(designs, folder, versions=(2, 3)):
    """Build one controller FMU per design: ``{(key, version): path}``."""
    paths = {}
    for key, d in designs.items():
        model = fc.velocity_controller_model(d, name=_model_name(key))
        for v in versions:
            paths[(key, v)] = build_fmu(model, v, Path(folder) / f"fmi{v}" / f"{model.name}.fmu")
    return paths


def finger_parameters(scale):
    """FMU start values of the linkage geometry scaled by ``scale`` (m)."""
    m = linkage.build(scale=scale)
    return {v.name: float(v.start) for v in m.parameters if v.name in GEOMETRY}


# ------------------------------------------------------------------ co-simulation
def make_system(fmu_dir, controller_fmu, scheduled, scale, profile, version=2, hold=True, disturbance=None):
    """The closed loop as a :class:`fingersim.cosim.System`.

    ``ctrl.command -> dac -> motor.voltage``, ``motor.omega -> sign -> finger.omega``,
    ``finger.V3 -> ctrl.measurement``, ``ref.r -> ctrl.reference`` and, if
    scheduled, ``finger.alpha -> ctrl.schedule``. The block ``dac`` is the
    controller's zero-order hold: it passes the command on at the sample
    instants k Ts and holds it in between (with a communication step h = Ts it
    is a plain pass-through; for h < Ts it keeps the command of sample k over
    the whole sample period -- the controller FMU's output changes right after
    its sample instant, i.e. at t_k + h; ``hold=False`` leaves it out).
    ``disturbance(t)``: a voltage (V) added to the motor voltage (a master block).
    """
    s = System()
    s.add_fmu("motor", fmu_path(fmu_dir, "DCMotor", version), start_values={"voltage": 0.0})
    start = {"omega": 0.0, "omega_dot": 0.0}
    if scale != 1.0:
        start.update(finger_parameters(scale))
    s.add_fmu("finger", fmu_path(fmu_dir, "UnderactuatedFinger", version), start_values=start)
    s.add_fmu("ctrl", controller_fmu)
    s.add_block("ref", lambda t: {"r": profile(t)}, outputs=["r"], feedthrough=False)
    s.add_block("sign", lambda t, u: {"y": -u["u"]}, inputs=["u"], outputs=["y"])
    s.connect("ref.r", "ctrl.reference")
    if hold:
        s.add_hold("dac", TS)
        s.connect("ctrl.command", "dac.u")
        src = "dac.y"
    else:
        src = "ctrl.command"
    if disturbance is None:
        s.connect(src, "motor.voltage")
    else:
        insert_additive(s, "pulse", src, "motor.voltage", disturbance)
    s.connect("motor.omega", "sign.u")
    s.connect("sign.y", "finger.omega")
    s.connect("finger.V3", "ctrl.measurement")
    if scheduled:
        s.connect("finger.alpha", "ctrl.schedule")
    return s


RECORD = ["finger.alpha", "motor.current", "finger.X3", "finger.Y3"]


def cosim(fmu_dir, controller_fmu, scheduled, scale, profile, stop, h=TS, version=2, hold=True, disturbance=None):
    """Run the closed loop; structured result at the communication points."""
    s = make_system(fmu_dir, controller_fmu, scheduled, scale, profile, version, hold, disturbance)
    n = int(round(stop / h))
    return s.run(n * h, h, record=RECORD, progress=False)


def at_samples(res, h=TS):
    """Rows of a result at the sample instants k Ts."""
    step = int(round(TS / h))
    return res[::step]


# ------------------------------------------------------------------ monolithic reference
def monolithic(design, profile, stop, scale=1.0):
    """The same loop simulated as one model (:func:`fingersim.loops.prosthetic_loop`) at the samples.

    The DCMotor, sign, UnderactuatedFinger and controller definitions the FMUs
    are generated from, composed by :func:`fingersim.compose.compose` with the
    zero-order hold between the controller and the motor, integrated by CVODES
    (rtol 1e-12) with the linkage's position solved by Newton inside each
    step. Returns ``time, reference, V3, command, alpha, crank_rate, current``
    (command: the one computed at each sample and held until the next).
    """
    ref = sources.approach_profile(v_approach=profile.v_approach, v_contact=profile.v_contact,
                                   t_ramp=profile.t_ramp, t1=profile.t1, t_transition=profile.t_transition)
    res = loops.simulate_at_samples(loops.prosthetic_loop(design, scale, reference=ref, alpha_start=ALPHA_START),
                                    stop)
    cols = {"time": "time", "reference": "ref_r", "V3": "finger_V3", "command": "ctrl_command",
            "alpha": "finger_alpha", "crank_rate": "sign_y", "current": "motor_current"}
    return {k: np.asarray(res[c]) for k, c in cols.items()}


def convergence(fmu_dir, design, controller_fmu, scale=1.0, divisors=CONVERGENCE_DIVISORS, version=2):
    """Co-simulation at h = Ts / m against the monolithic simulation on the short profile.

    Returns rows ``{h, V3, alpha, command}``: the largest differences at the
    sample instants (m/s, rad, V), and the monolithic result.
    """
    prof = Profile(t1=CONVERGENCE_T1, t_planned_contact=CONVERGENCE_STOP)
    mono = monolithic(design, prof, CONVERGENCE_STOP, scale)
    rows = []
    for m in divisors:
        h = TS / m
        res = at_samples(cosim(fmu_dir, controller_fmu, design.scheduled, scale, prof, CONVERGENCE_STOP, h,
                               version), h)
        rows.append({"divisor": m, "h": h,
                     "V3": float(np.max(np.abs(res["finger.V3"] - mono["V3"]))),
                     "alpha": float(np.max(np.abs(res["finger.alpha"] - mono["alpha"]))),
                     "command": float(np.max(np.abs(res["ctrl.command"] - mono["command"])))})
    for a, b in zip(rows[:-1], rows[1:]):
        b["order_V3"] = math.log2(a["V3"] / b["V3"])
        b["order_alpha"] = math.log2(a["alpha"] / b["alpha"])
    return rows, mono


# ------------------------------------------------------------------ metrics
def case_columns(res):
    """The CSV columns of a case (SI) from a co-simulation result."""
    return {"time_s": res["time"], "reference_m_s": res["ref.r"], "V3_m_s": res["finger.V3"],
            "command_V": res["ctrl.command"], "alpha_rad": res["finger.alpha"],
            "crank_rate_rad_s": res["sign.y"], "motor_current_A": res["motor.current"],
            "X3_m": res["finger.X3"], "Y3_m": res["finger.Y3"]}


def cut_at_contact(cols):
    """Keep the rows up to and including the first with alpha <= ALPHA_CONTACT; contact instant by interpolation."""
    cut, t_c, at = cut_at_crossing(cols, "alpha_rad", ALPHA_CONTACT)
    return cut, t_c, at["V3_m_s"]


def metrics_of(cols, profile, t_contact, v_contact):
    """Tracking metrics of one case (speeds in mm/s) from its CSV columns (:func:`tip_speed_metrics`)."""
    t1, t2 = profile.t1, profile.t_contact_phase
    m = tip_speed_metrics(cols["time_s"], cols["reference_m_s"], cols["V3_m_s"], cols["command_V"], t1, t2,
                          t_contact, V_APPROACH, V_CONTACT, SETTLING_BAND, STEADY_AFTER)
    return {"t1_s": t1, "t_contact_phase_s": t2, "t_planned_contact_s": profile.t_planned_contact,
            "t_contact_s": t_contact, "contact_phase_duration_s": t_contact - t2,
            "contact_speed_mm_s": v_contact * 1e3, **m}


def check_claims(m):
    """The claims of one case's metrics: ``{claim: (value, bound, ok)}``."""
    vals = {
        "rms_error_approach_max_mm_s": m["rms_tracking_error_mm_s"]["approach"],
        "rms_error_contact_max_mm_s": m["rms_tracking_error_mm_s"]["contact"],
        "contact_speed_error_max_mm_s": abs(m["contact_speed_mm_s"] - V_CONTACT * 1e3),
        "overshoot_max_pct": max(m["overshoot_pct"].values()),
        "settling_time_max_s": max(m["settling_time_s"].values()),
        "peak_command_max_V": m["peak_command_V"],
    }
    return {k: (v, CLAIMS[k], bool(v <= CLAIMS[k])) for k, v in vals.items()}


# ------------------------------------------------------------------ linear analysis
def _design_for(designs, design, size):
    return designs["fixed"] if design == "fixed" else designs[f"scheduled_{size}"]


def pole_analysis(designs, fingers):
    """Closed-loop pole radii of every design at its points, midpoints and over the stroke, and the largest."""
    grid = np.linspace(ALPHA_CONTACT, ALPHA_START, 25)
    poles = {}
    worst = 0.0
    for key, d in designs.items():
        entry = {"points": [[pt.value if pt.value is not None else ALPHA_FIXED, float(np.max(np.abs(pt.poles)))]
                            for pt in d.points]}
        if d.scheduled:
            entry["midpoints"] = d.settings["midpoint_pole_radius"]
        sizes = list(SIZES) if key == "fixed" else [key.split("_")[1]]
        for size in sizes:
            entry[f"grid_{size}"] = presets.prosthetic_pole_radii(d, grid, fingers[size])
        worst = max(worst, max(r for _, r in entry["points"]),
                    max((r for _, r in entry.get("midpoints", [])), default=0.0),
                    max(r for k, v in entry.items() if k.startswith("grid_") for _, r in v))
        poles[key] = entry
    return poles, float(worst)


def margin_table(designs, fingers):
    """Stability margins and ramp lag of every design and size at the stroke ends (:func:`prosthetic_margins`)."""
    return [{"size": size, "design": design, "alpha": a,
             **presets.prosthetic_margins(_design_for(designs, design, size), a, fingers[size])}
            for size in SIZES for design in DESIGNS for a in (ALPHA_CONTACT, ALPHA_START)]


# ------------------------------------------------------------------ runs
def _case_key(design, size):
    return f"{design}_{size}"


def _controller_key(design, size):
    return "fixed" if design == "fixed" else f"scheduled_{size}"


def run_cases(out, fmu_dir, fmus):
    """Every design on every finger size up to the contact instant: ``{key: (columns, metrics)}``, profiles."""
    cases, profiles = {}, {}
    for size, (label, s) in SIZES.items():
        L = stroke_length(s)
        prof = plan_profile(L)
        profiles[size] = {"scale": s, "finger_length_mm": s * LINKAGE_DESIGN_LENGTH_MM, "stroke_tip_path_mm": L * 1e3,
                          **asdict(prof)}
        for design in DESIGNS:
            key, dkey = _case_key(design, size), _controller_key(design, size)
            res = cosim(fmu_dir, fmus[(dkey, 2)], design == "scheduled", s, prof, prof.t_planned_contact + T_MARGIN)
            cols, t_c, v_c = cut_at_contact(case_columns(res))
            write_csv(out / f"case_{key}.csv", cols)
            m = metrics_of(cols, prof, t_c, v_c)
            m.update({"design": dkey, "size": size, "scale": s, "controller_fmu": str(fmus[(dkey, 2)].relative_to(out))})
            m["claims"] = {k: {"value": v, "bound": b, "ok": ok} for k, (v, b, ok) in check_claims(m).items()}
            cases[key] = (cols, m)
    return cases, profiles


def _paper_profile(profiles):
    """The paper-size finger's profile, planned again from its recorded stroke."""
    return plan_profile(profiles["paper"]["stroke_tip_path_mm"] * 1e-3)


def time_varying_check(fmu_dir, fmus, cases, profiles, design):
    """The nonlinear loop's response to small voltage pulses along the stroke (paper-size finger)."""
    cols, mk = cases[_case_key(design, "paper")]
    prof = _paper_profile(profiles)
    times, window = pulse_times(mk["t_contact_s"], PULSES)
    rp = cosim(fmu_dir, fmus[(_controller_key(design, "paper"), 2)], design == "scheduled", 1.0, prof,
               prof.t_planned_contact + T_MARGIN, disturbance=pulse_train(times, PULSE_WIDTH_S, PULSE_AMPLITUDE_V))
    n = len(cols["time_s"])
    v = decay(cols["time_s"], cols["V3_m_s"], rp["finger.V3"][:n], times, window)
    before = cols["time_s"] < times[0]
    v.update({"amplitude_V": PULSE_AMPLITUDE_V, "width_s": PULSE_WIDTH_S, "signal": "tip speed V3 (m/s)",
              "alpha_at_pulse_rad": [float(np.interp(r["time_s"], cols["time_s"], cols["alpha_rad"]))
                                     for r in v["pulses"]],
              "max_abs_difference_before_first_pulse": float(np.max(np.abs(rp["finger.V3"][:n][before]
                                                                           - cols["V3_m_s"][before]))),
              "requirement_max_ratio": DECAY_REQUIREMENT, "holds": bool(v["max_ratio"] <= DECAY_REQUIREMENT)})
    return v


def fmi3_check(fmu_dir, fmus, cases, profiles):
    """The scheduled paper-size case with the FMI 3 builds of all three FMUs against the FMI 2 run."""
    prof = _paper_profile(profiles)
    r3 = cosim(fmu_dir, fmus[("scheduled_paper", 3)], True, 1.0, prof, prof.t_planned_contact + T_MARGIN, version=3)
    r2_cols = cases["scheduled_paper"][0]
    n = len(r2_cols["time_s"])
    return {"V3_m_s": float(np.max(np.abs(r3["finger.V3"][:n] - r2_cols["V3_m_s"]))),
            "command_V": float(np.max(np.abs(r3["ctrl.command"][:n] - r2_cols["command_V"])))}


def python_replay(designs, cases):
    """The Python controller on the recorded co-simulation inputs against the FMU's commands (max |difference|)."""
    replay = {}
    for key, (cols, m) in cases.items():
        d = designs[m["design"]]
        cmd = d.run(cols["reference_m_s"], cols["V3_m_s"], cols["alpha_rad"] if d.scheduled else None)
        replay[key] = float(np.max(np.abs(cmd - cols["command_V"])))
    return replay


def monolithic_comparison(fmu_dir, designs, fmus):
    """:func:`convergence` of both paper-size designs, and the loop without the hold block at h = Ts/4."""
    conv, conv_extra = {}, {}
    for dkey in ("fixed", "scheduled_paper"):
        rows, mres = convergence(fmu_dir, designs[dkey], fmus[(dkey, 2)], 1.0)
        conv[dkey] = rows
        # without the DAC hold the controller FMU's command changes at t_k + h: another controller timing
        prof_c = Profile(t1=CONVERGENCE_T1, t_planned_contact=CONVERGENCE_STOP)
        nh = at_samples(cosim(fmu_dir, fmus[(dkey, 2)], designs[dkey].scheduled, 1.0, prof_c, CONVERGENCE_STOP,
                              TS / 4, hold=False), TS / 4)
        conv_extra[dkey] = {"h": TS / 4, "V3": float(np.max(np.abs(nh["finger.V3"] - mres["V3"]))),
                            "alpha": float(np.max(np.abs(nh["finger.alpha"] - mres["alpha"])))}
    return conv, conv_extra


def _write_tables(out, conv, margins):
    """``cosim_vs_monolithic.csv`` and ``stability_margins.csv`` (sizes and designs as their indices)."""
    write_csv(out / "cosim_vs_monolithic.csv",
              {"design_fixed0_scheduled1": [0 if k == "fixed" else 1 for k in conv for _ in conv[k]],
               "h_s": [r["h"] for k in conv for r in conv[k]],
               "max_abs_dV3_m_s": [r["V3"] for k in conv for r in conv[k]],
               "max_abs_dalpha_rad": [r["alpha"] for k in conv for r in conv[k]],
               "max_abs_dcommand_V": [r["command"] for k in conv for r in conv[k]]}, fmt="%.10g")
    write_csv(out / "stability_margins.csv",
              {k: [r[k] if not isinstance(r[k], str) else (list(SIZES).index(r[k]) if k == "size" else
                                                           DESIGNS.index(r[k])) for r in margins]
               for k in margins[0]}, fmt="%.10g")


# ------------------------------------------------------------------ main
def main(out_dir, fmu_dir="fmu"):
    """Run the study and write its results to ``out_dir``; return the metrics."""
    t_start = time.time()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    for name in ("DCMotor", "UnderactuatedFinger"):
        for v in (2, 3):
            fmu_path(fmu_dir, name, v)      # a clear error if not built
    designs = make_designs()
    for key, d in designs.items():
        d.save(out / f"design_{key}.json")
    fmus = build_controller_fmus(designs, out / "fmu")
    fingers = {size: fc.Linearizer(linkage.build(scale=s)) for size, (_, s) in SIZES.items()}
    poles, worst = pole_analysis(designs, fingers)
    margins = margin_table(designs, fingers)
    cases, profiles = run_cases(out, fmu_dir, fmus)
    conv, conv_extra = monolithic_comparison(fmu_dir, designs, fmus)
    _write_tables(out, conv, margins)
    _figures(out, cases, designs, fingers, conv)
    metrics_cases = {k: m for k, (_, m) in cases.items()}
    metrics = {
        "study": "prosthetic_velocity_control",
        "profile": {"v_approach_mm_s": V_APPROACH * 1e3, "v_contact_mm_s": V_CONTACT * 1e3, "t_ramp_s": T_RAMP,
                    "t_transition_s": T_TRANSITION, "t_contact_planned_s": T_CONTACT,
                    "alpha_start_rad": ALPHA_START, "alpha_contact_rad": ALPHA_CONTACT,
                    "settling_band": SETTLING_BAND, "per_size": profiles},
        "time_varying_check": {_case_key(d, "paper"): time_varying_check(fmu_dir, fmus, cases, profiles, d)
                               for d in DESIGNS},
        "claims": CLAIMS, "claims_basis": "design requirements of this project (not from the papers)",
        "all_claims_hold": all(c["ok"] for m in metrics_cases.values() for c in m["claims"].values()),
        "closed_loop_poles_max_abs": worst, "closed_loop_poles": poles, "stability_margins": margins,
        **_tracking_summary(metrics_cases),
        "cases": metrics_cases,
        "cosim_vs_monolithic": conv, "cosim_without_hold_vs_monolithic": conv_extra,
        "fmi3_vs_fmi2_scheduled_paper": fmi3_check(fmu_dir, fmus, cases, profiles),
        "python_controller_replay_max_abs_V": python_replay(designs, cases),
        "tip_speed_gain_mm_rad": _tip_speed_gains(fingers),
    }
    metrics["runtime_s"] = time.time() - t_start
    return StudyResult(metrics, _report(metrics))


def _tracking_summary(cases):
    """The RMS errors (mm/s and, under the key every control study carries, m/s) and peak commands per case."""
    return {"rms_tracking_error_mm_s": {k: m["rms_tracking_error_mm_s"] for k, m in cases.items()},
            "rms_tracking_error": {k: {ph: v * 1e-3 for ph, v in m["rms_tracking_error_mm_s"].items()}
                                   for k, m in cases.items()},
            "peak_command_V": {k: m["peak_command_V"] for k, m in cases.items()},
            "peak_command": {k: m["peak_command_V"] for k, m in cases.items()}}


def _tip_speed_gains(fingers):
    """|J3| (mm/rad) of every finger size at the stroke's start, its contact end and the fixed design point."""
    return {size: {"start": presets.tip_speed_gain(ALPHA_START, fingers[size]) * 1e3,
                   "contact": presets.tip_speed_gain(ALPHA_CONTACT, fingers[size]) * 1e3,
                   "fixed_design_point": presets.tip_speed_gain(ALPHA_FIXED, fingers[size]) * 1e3}
            for size in SIZES}


# ------------------------------------------------------------------ figures
COLORS = {"paper": "C0", "M50": "C1", "F50": "C2"}
STYLES = {"fixed": "--", "scheduled": "-"}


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


def _figures(out, cases, designs, fingers, conv):
    plt = _pyplot()
    _figure_time_responses(plt, out, cases)
    _figure_tracking_error(plt, out, cases)
    _figure_bode(plt, out, designs, fingers)
    _figure_steps(plt, out, designs, fingers)
    _figure_tip_speed_gain(plt, out, designs, fingers)
    _figure_convergence(plt, out, conv)


def _figure_time_responses(plt, out, cases):
    """V3, voltage and crank angle of every case."""
    fig, ax = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for key, (cols, _) in cases.items():
        design, size = key.split("_")
        t = cols["time_s"]
        lab = f"{design}, {SIZES[size][0]}"
        ax[0].plot(t, cols["V3_m_s"] * 1e3, STYLES[design], color=COLORS[size], lw=1, label=lab)
        ax[1].plot(t, cols["command_V"], STYLES[design], color=COLORS[size], lw=1)
        ax[2].plot(t, cols["alpha_rad"], STYLES[design], color=COLORS[size], lw=1)
        if design == "scheduled":
            ax[0].plot(t, cols["reference_m_s"] * 1e3, ":", color="k", lw=0.8)
    ax[0].set_ylabel("tip speed V3 (mm/s)")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[0].set_title("Grasp profile (dotted: references), fixed (dashed) vs scheduled (solid)")
    ax[1].set_ylabel("motor voltage (V)")
    ax[2].set_ylabel("crank angle alpha (rad)")
    ax[2].axhline(ALPHA_CONTACT, color="k", lw=0.5)
    ax[2].set_xlabel("time (s)")
    _save(plt, fig, out / "fig_time_responses.png")


def _figure_tracking_error(plt, out, cases):
    """Tracking errors and the transition to the contact speed."""
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5))
    for key, (cols, m) in cases.items():
        design, size = key.split("_")
        t = cols["time_s"]
        e = (cols["reference_m_s"] - cols["V3_m_s"]) * 1e3
        ax[0].plot(t, e, STYLES[design], color=COLORS[size], lw=1, label=f"{design}, {SIZES[size][0]}")
        sel = t >= m["t1_s"] - 0.05
        ax[1].plot(t[sel] - m["t1_s"], cols["V3_m_s"][sel] * 1e3, STYLES[design], color=COLORS[size], lw=1)
    ax[0].set_ylabel("tracking error r - V3 (mm/s)")
    ax[0].set_xlabel("time (s)")
    ax[0].legend(fontsize=7)
    ax[1].axhspan(V_CONTACT * 1e3 * (1 - SETTLING_BAND), V_CONTACT * 1e3 * (1 + SETTLING_BAND), color="0.85")
    ax[1].set_ylabel("V3 (mm/s)")
    ax[1].set_xlabel("time after the start of the transition t1 (s)")
    ax[1].set_title("Transition to the contact speed (grey: 2 % band) until the contact instant")
    _save(plt, fig, out / "fig_tracking_error.png")


def _figure_bode(plt, out, designs, fingers):
    """Bode of the loop gains at the stroke ends, nominal finger."""
    w = np.logspace(0, math.log10(math.pi / TS), 400)
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for a, col in ((ALPHA_CONTACT, "C3"), (ALPHA_START, "C0")):
        for design in DESIGNS:
            d = _design_for(designs, design, "paper")
            resp = d.frequency_response(w, presets.prosthetic_plant(a, finger=fingers["paper"]), a, loop="open")
            mag, ph = np.abs(resp.complex).ravel(), np.unwrap(np.angle(resp.complex).ravel())
            ax[0].semilogx(w, 20 * np.log10(mag), STYLES[design], color=col, label=f"{design}, alpha = {a:.3f} rad")
            ax[1].semilogx(w, np.degrees(ph), STYLES[design], color=col)
    ax[0].axhline(0, color="k", lw=0.5)
    ax[1].axhline(-180, color="k", lw=0.5)
    ax[0].set_ylabel("|L| (dB)")
    ax[1].set_ylabel("phase (deg)")
    ax[1].set_xlabel("frequency (rad/s)")
    ax[0].set_title("Loop gain at the plant input, paper-size finger, stroke ends")
    ax[0].legend(fontsize=8)
    _save(plt, fig, out / "fig_bode_loop_gains.png")


def _figure_steps(plt, out, designs, fingers):
    """Linear step responses at the stroke ends."""
    T = np.arange(0, 0.2 + TS / 2, TS)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8), sharey=True)
    for i, size in enumerate(("M50", "F50")):
        for a, col in ((ALPHA_CONTACT, "C3"), (ALPHA_START, "C0")):
            for design in DESIGNS:
                d = _design_for(designs, design, size)
                res = d.simulate(T, np.ones_like(T), presets.prosthetic_plant(a, finger=fingers[size]),
                                 schedule=a if d.scheduled else None)
                ax[i].plot(T, res.outputs[0], STYLES[design], color=col, label=f"{design}, alpha = {a:.3f}")
        ax[i].set_title(f"unit step of the reference, {SIZES[size][0]}", fontsize=9)
        ax[i].set_xlabel("time (s)")
    ax[0].set_ylabel("V3 / reference")
    ax[0].legend(fontsize=7)
    _save(plt, fig, out / "fig_step_responses.png")


def _figure_tip_speed_gain(plt, out, designs, fingers):
    """The tip-speed gain along the stroke."""
    fig, ax = plt.subplots(figsize=(6.4, 4))
    a = np.linspace(ALPHA_CONTACT, ALPHA_START, 60)
    for size, (lab, _) in SIZES.items():
        ax.plot(a, [presets.tip_speed_gain(x, fingers[size]) * 1e3 for x in a], color=COLORS[size], label=lab)
    ax.axvline(ALPHA_FIXED, color="k", ls="--", lw=0.8, label="fixed design point")
    for v in designs["scheduled_paper"].values:
        ax.axvline(v, color="0.7", lw=0.5)
    ax.set_xlabel("crank angle alpha (rad)")
    ax.set_ylabel("|J3| (mm/rad)")
    ax.set_title("Tip-speed gain (grey: scheduling points)")
    ax.legend(fontsize=8)
    _save(plt, fig, out / "fig_tip_speed_gain.png")


def _figure_convergence(plt, out, conv):
    """Co-simulation against the monolithic simulation."""
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for name, rows in conv.items():
        h = np.array([r["h"] for r in rows]) * 1e3
        ax.loglog(h, [r["alpha"] for r in rows], "o-", label=f"{name}: max |d alpha| (rad)")
        ax.loglog(h, [r["V3"] for r in rows], "s--", label=f"{name}: max |d V3| (m/s)")
    ax.loglog(h, rows[0]["alpha"] * h / h[0], "k:", lw=0.8, label="first order")
    ax.set_xlabel("communication step h (ms), controller at 1 ms")
    ax.set_ylabel("co-simulation - monolithic")
    ax.legend(fontsize=7)
    _save(plt, fig, out / "fig_cosim_convergence.png")


# ------------------------------------------------------------------ report
def _report(M):
    return "\n".join(_report_intro(M) + _report_designs(M) + _report_time_varying(M) + _report_cases(M)
                     + _report_comparison(M) + _report_monolithic(M) + _report_files(M))


def _report_intro(M):
    """The title and the grasp profile."""
    P = M["profile"]
    L = ["# Study prosthetic_velocity_control", "",
         "Fingertip-speed control of the prosthetic finger (issue 5): the DCMotor FMU drives the "
         "UnderactuatedFinger crank (co-simulation, both FMUs Co-Simulation, FMI 2; crank rate = -omega "
         "through a sign block); a VelocityController FMU (LQR with integral action, Ts = 1 ms, one sample "
         "of computation delay, +-6 V with anti-windup) tracks a grasp profile of the tip speed V3.", "",
         "## The grasp profile (chosen numbers)", "",
         f"- Approach at **{P['v_approach_mm_s']:.0f} mm/s**, reached by a smoothstep ramp (3s^2 - 2s^3, "
         f"continuous acceleration) over {P['t_ramp_s']:.2f} s from rest. 40 mm/s closes the "
         f"{M['profile']['per_size']['paper']['stroke_tip_path_mm']:.1f} mm tip stroke of the paper-size "
         "finger in about 2.5 s, the pace of the paper's own run (1.658 -> 0.699 rad in 2.4 s at a constant "
         "0.40 rad/s, i.e. 34-40 mm/s), and needs a crank rate of 0.40-0.48 rad/s, about a tenth of the motor's "
         "no-load output speed at 6 V (4.58 rad/s).",
         f"- Contact speed **{P['v_contact_mm_s']:.0f} mm/s**, reached by a smoothstep transition over "
         f"{P['t_transition_s']:.2f} s and held for the last {P['t_contact_planned_s']:.2f} s "
         f"({P['v_contact_mm_s'] * P['t_contact_planned_s']:.1f} mm of tip travel) before the contact "
         "instant, which leaves the controller time to settle at the new speed (the loop's dominant pole is "
         "at ~50 rad/s, 2 % settling of a step ~0.08 s). A slow contact speed is meant to limit the impact "
         "force, but that effect is **not modelled in this study**: the plant has no load and no contact "
         "(the finger moves freely up to the contact instant and the run is cut there); the contact itself "
         "belongs to the grasp models (another engineer's work).",
         f"- The stroke runs from alpha = {P['alpha_start_rad']:.3f} rad (open) to the **contact instant at "
         f"alpha = {P['alpha_contact_rad']:.2f} rad** (the end of the paper's stroke, 0.6988 rad, rounded); "
         "the run is cut there (the reference stays positive up to that instant; the controllers are "
         "designed for flexion, V3 > 0). The profile is planned per finger size from its tip path "
         "(integral of |J3| d alpha): the transition starts at t1 so that the planned travel ends "
         "after the contact phase. The actual contact instant comes ~20 ms later (see the table): the "
         "controller's integrator of the speed error is the tip's position lag behind the plan, and at a "
         "constant speed it settles at the value whose feedback supplies the motor voltage (integral action, "
         "no feedforward), a few tenths of a mm.",
         "",
         "Metrics (per case, from the co-simulation samples at 1 ms): RMS of r - V3 over the approach phase "
         "[0, t1) (including the ramp) and over the contact phase [t1 + 0.1 s, contact instant]; contact "
         "speed = V3 at the contact instant (interpolated) and mean V3 over the contact phase; overshoot of "
         "the ramp-up (% of 40 mm/s) and undershoot of the transition (% of the 25 mm/s change); settling "
         f"time into the {100 * SETTLING_BAND:.0f} % band of the new speed, measured from the start of each "
         "reference change (so it includes the 0.1 s of the ramp itself); peak |voltage|.", ""]
    return L


def _report_designs(M):
    """The designs, the tip-speed gains and the frozen-pose stability."""
    g = M["tip_speed_gain_mm_rad"]
    L = ["## Designs", "",
         f"- **fixed**: LQR (Bryson weights of `prosthetic_lqr_weights`) at mid-stroke alpha = {ALPHA_FIXED:.4f} "
         "rad for the nominal 80 mm finger: the shipped default VelocityController, used unchanged on every "
         "finger size.",
         "- **scheduled**: the same LQR at 9 crank angles over 0.6988-1.658 rad, interpolated linearly on "
         "alpha (FMU input `schedule` = finger.alpha). It is **redesigned per finger size** (the plant of the "
         "scaled linkage): a prosthetic finger is built to size, so its linkage is known to its controller.",
         "",
         "The LQR weights act on the tip speed (C^T C / e^2), so the design compensates the plant gain: "
         "every scheduled point has the same closed-loop poles (largest |z| = 0.95124 = exp(-50 rad/s * Ts)).",
         "",
         "| finger | |J3| at alpha 1.658 (mm/rad) | at the fixed design point | at alpha 0.70 | ratio to the fixed design's |",
         "|---|---|---|---|---|"]
    g0 = g["paper"]["fixed_design_point"]
    for size, (lab, _) in SIZES.items():
        L.append(f"| {lab} | {g[size]['start']:.2f} | {g[size]['fixed_design_point']:.2f} | {g[size]['contact']:.2f} "
                 f"| {g[size]['contact'] / g0:.3f} .. {g[size]['start'] / g0:.3f} |")
    L += ["", f"The fixed design therefore meets plant gains between "
          f"{min(g[s]['contact'] for s in SIZES) / g0:.3f} and {max(g[s]['start'] for s in SIZES) / g0:.3f} "
          "of its own (stroke and finger size together).", "",
          "## Stability (linear, discrete, frozen poses)", "",
          f"Every frozen-pose linearisation of the designed closed loops is stable: the largest pole radius "
          f"over every design point, every interval midpoint of the schedules, and every design on its plants "
          f"linearised at 25 frozen crank angles over the stroke (the fixed design on all three finger sizes) "
          f"is **{M['closed_loop_poles_max_abs']:.6f}**. This rests on linear plants frozen at single crank "
          "angles; it does not by itself prove the time-varying loop stable. The nonlinear co-simulation's "
          "response to small disturbances along the stroke is checked below (\"Time-varying check\").", "",
          "| design | points: max |z| | midpoints: max |z| | plants over the stroke: max |z| |", "|---|---|---|---|"]
    for key, e in M["closed_loop_poles"].items():
        grid = max(r for k, v in e.items() if k.startswith("grid_") for _, r in v)
        mid = max((r for _, r in e.get("midpoints", [])), default=float("nan"))
        L.append(f"| {key} | {max(r for _, r in e['points']):.6f} | {mid:.6f} | {grid:.6f} |")
    return L


def _report_time_varying(M):
    """The time-varying check and the stability margins."""
    L = ["", "### Time-varying check (nonlinear co-simulation)", "",
         "The same loops (paper-size finger) are run again with small voltage pulses added to the motor "
         f"voltage, {PULSE_AMPLITUDE_V:g} V for {PULSE_WIDTH_S * 1e3:g} ms at {PULSES} points of the stroke; "
         "the difference of the tip speed to the nominal run is each pulse's response. Requirement (the "
         "project's own): what is left of each response at the end of its window (the last 10 %) is at most "
         f"{100 * DECAY_REQUIREMENT:g} % of its peak.", "",
         "| case | pulse at (s) | alpha (rad) | peak of abs(d V3) (mm/s) | residual (mm/s) | residual / peak |",
         "|---|---|---|---|---|---|"]
    for key, v in M["time_varying_check"].items():
        for r, a in zip(v["pulses"], v["alpha_at_pulse_rad"]):
            L.append(f"| {key} | {r['time_s']:.3f} | {a:.3f} | {1e3 * r['peak']:.3f} | {1e3 * r['residual']:.2e} | "
                     f"{r['ratio']:.2e} |")
    L += [""] + [f"- {key}: window {v['window_s']:.3f} s; largest residual / peak {v['max_ratio']:.2e} "
                 f"(requirement <= {v['requirement_max_ratio']:g}: {'holds' if v['holds'] else 'does NOT hold'}); "
                 f"difference before the first pulse {v['max_abs_difference_before_first_pulse']:.1e} m/s."
                 for key, v in M["time_varying_check"].items()]
    L += ["", "Loop gain at the plant input, L = -C_y(z) P(z), at the stroke ends (`fig_bode_loop_gains.png`, "
          "`stability_margins.csv`):", "",
          "| finger | design | alpha (rad) | |J3| (mm/rad) | gain margin (dB) | phase margin (deg) | crossover (rad/s) | "
          "ramp lag (ms) |", "|---|---|---|---|---|---|---|---|"]
    for r in M["stability_margins"]:
        L.append(f"| {SIZES[r['size']][0]} | {r['design']} | {r['alpha']:.3f} | {r['tip_speed_gain_mm_rad']:.2f} | "
                 f"{r['gain_margin_dB']:.2f} | {r['phase_margin_deg']:.2f} | {r['crossover_rad_s']:.1f} | "
                 f"{r['ramp_lag_ms']:.2f} |")
    return L


def _report_cases(M):
    """The cases and the project's requirements."""
    L = ["", "## Cases (nonlinear co-simulation, h = Ts = 1 ms)", "",
         "| case | contact at (s) | RMS error approach (mm/s) | RMS error contact (mm/s) | contact speed (mm/s) | "
         "contact-phase mean (mm/s) | overshoot ramp / transition (%) | settling ramp / transition (s) | "
         "peak voltage (V) | max |error| approach / contact (mm/s) | position lag at contact (mm) |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, m in M["cases"].items():
        r = m["rms_tracking_error_mm_s"]
        L.append(f"| {key} | {m['t_contact_s']:.3f} (plan {m['t_planned_contact_s']:.3f}) | {r['approach']:.4f} | "
                 f"{r['contact']:.4f} | {m['contact_speed_mm_s']:.4f} | {m['contact_phase_mean_speed_mm_s']:.4f} | "
                 f"{m['overshoot_pct']['ramp_up']:.3f} / {m['overshoot_pct']['transition']:.3f} | "
                 f"{m['settling_time_s']['ramp_up']:.3f} / {m['settling_time_s']['transition']:.3f} | "
                 f"{m['peak_command_V']:.4f} | {m['max_abs_error_mm_s']['approach']:.3f} / "
                 f"{m['max_abs_error_mm_s']['contact']:.3f} | {m['position_lag_at_contact_mm']:.3f} |")
    L += ["", "### Design requirements of this project (checked for every case by the tests, from metrics.json "
          "and from the CSVs)", "",
          "These bounds are the project's own design requirements for the controller, not numbers of the papers "
          "(this study reproduces no published number; the paper's stroke and speeds only set the profile).", "",
          "| requirement (project) | bound | worst case | holds |", "|---|---|---|---|"]
    names = {"rms_error_approach_max_mm_s": "RMS tracking error over the approach phase <= {} mm/s",
             "rms_error_contact_max_mm_s": "RMS tracking error over the contact phase <= {} mm/s",
             "contact_speed_error_max_mm_s": "|contact speed - 15 mm/s| <= {} mm/s",
             "overshoot_max_pct": "overshoot (ramp) and undershoot (transition) <= {} %",
             "settling_time_max_s": "settling into the 2 % band <= {} s after the start of each change",
             "peak_command_max_V": "peak |voltage| <= {} V (limit 6 V: the saturation is never reached)"}
    for k, b in M["claims"].items():
        worst_v = max(m["claims"][k]["value"] for m in M["cases"].values())
        L.append(f"| {names[k].format(b).replace('|', chr(92) + '|')} | {b:g} | {worst_v:.4g} | "
                 f"{'yes' if all(m['claims'][k]['ok'] for m in M['cases'].values()) else 'NO'} |")
    return L


def _report_comparison(M):
    """What the comparison of the designs shows."""
    g = M["tip_speed_gain_mm_rad"]
    c = M["cases"]

    def ratio(q, sub):
        return [c[f"fixed_{s}"][q][sub] / c[f"scheduled_{s}"][q][sub] for s in SIZES]
    app = ratio("rms_tracking_error_mm_s", "approach")
    con = ratio("rms_tracking_error_mm_s", "contact")
    L = ["", "## What the comparison shows", "",
         f"- The gain scheduling buys little here. The tip-speed gain |J3| changes only from "
         f"{g['paper']['start']:.1f} to {g['paper']['contact']:.1f} mm/rad along the stroke (-16 %), and the "
         f"finger sizes move it by +-3.75 %; the LQR loop with integral action has wide margins "
         f"(see the table) and hardly notices a +-13 % plant-gain error: its crossover frequency moves "
         f"in proportion, its phase margin by a few degrees.",
         f"- Tracking: the fixed/scheduled ratio of the approach-phase RMS error is "
         + ", ".join(f"{x:.3f}" for x in app) + " (paper, M50, F50), of the contact-phase RMS error "
         + ", ".join(f"{x:.3f}" for x in con) + " (paper, M50, F50): within +-11 %, in both directions. "
         "The RMS errors are dominated by the loop's lag behind the two 0.1 s speed ramps (integral action "
         "without reference feedforward: a speed error of the ramp slope times the ramp lag of "
         f"{min(r['ramp_lag_ms'] for r in M['stability_margins']):.0f}-"
         f"{max(r['ramp_lag_ms'] for r in M['stability_margins']):.0f} ms of the table above; peak "
         f"slope 0.6 m/s^2 on the ramp-up): the largest error is "
         f"{max(m['max_abs_error_mm_s']['approach'] for m in c.values()):.1f} mm/s during the ramp-up and "
         f"{max(m['max_abs_error_mm_s']['contact'] for m in c.values()):.1f} mm/s at the start of the contact "
         "phase, both designs alike; once the transients have settled the error stays below "
         f"{max(m['max_abs_error_steady_mm_s'] for m in c.values()):.4f} mm/s from {STEADY_AFTER} s after the start "
         "of each change on (the slow change of |J3| along the stroke, "
         "which the integrator absorbs). Scheduling's real effect is on the contact speed: "
         f"{max(abs(c[f'scheduled_{s}']['contact_speed_mm_s'] - 15) for s in SIZES):.4f} mm/s off "
         f"15 mm/s with scheduling, {max(abs(c[f'fixed_{s}']['contact_speed_mm_s'] - 15) for s in SIZES):.4f} "
         "mm/s without -- both far below anything a grasp would notice.",
         "- Contact speed: every case reaches the contact instant at 15 mm/s within "
         f"{max(abs(m['contact_speed_mm_s'] - 15) for m in c.values()):.4f} mm/s; the peak voltage is "
         f"{max(m['peak_command_V'] for m in c.values()):.3f} V, a tenth of the 6 V supply, so the "
         "saturation and anti-windup never act in these runs.",
         "- Where scheduling would matter: a linkage whose |J3| varies by a factor of several along its "
         "stroke, or a faster (higher-gain) loop with less margin; for this linkage a single mid-stroke "
         "design is adequate.", ""]
    return L


def _report_monolithic(M):
    """Co-simulation against the monolithic simulation, further checks."""
    L = ["## Co-simulation against a monolithic simulation", "",
         "The same loop as one model: the DCMotor, sign, UnderactuatedFinger and controller definitions "
         "the FMUs are generated from, composed by `fingersim.compose` with a sample-and-hold between "
         "the controller and the motor (`fingersim.loops.prosthetic_loop`), integrated by CVODES (rtol "
         "1e-12, the linkage's position solved by Newton inside each step), against the co-simulation at "
         "communication steps h = Ts/m (the controller FMU samples at Ts = 1 ms; a zero-order-hold block "
         "keeps its command over each sample period). Short profile: ramp, approach, transition at "
         f"{CONVERGENCE_T1} s, run to {CONVERGENCE_STOP} s, paper-size finger. Largest differences at the "
         "sample instants:", "",
         "| design | h (ms) | max |d alpha| (rad) | order | max |d V3| (m/s) | order | max |d command| (V) |",
         "|---|---|---|---|---|---|---|"]
    for dkey, rows in M["cosim_vs_monolithic"].items():
        for r in rows:
            L.append(f"| {dkey} | {r['h'] * 1e3:.4g} | {r['alpha']:.3e} | {r.get('order_alpha', float('nan')):.2f} | "
                     f"{r['V3']:.3e} | {r.get('order_V3', float('nan')):.2f} | {r['command']:.3e} |")
    L += ["", "The difference is the co-simulation's coupling error: the finger integrates alpha with the "
          "motor speed held over each communication step (explicit Euler of the coupling), so it shrinks in "
          "proportion to h (first order). Without the hold block, at h = Ts/4 the controller FMU's command "
          "changes at t_k + h instead of t_k + Ts (its output follows the sample instantly) and the "
          "difference to the monolithic loop with one sample of delay is "
          + ", ".join(f"{k}: max |d V3| = {v['V3']:.2e} m/s" for k, v in M["cosim_without_hold_vs_monolithic"].items())
          + " -- another controller timing, not a smaller error.", "",
          "Further checks: the Python controller fed the recorded co-simulation inputs reproduces the FMU's "
          f"commands to {max(M['python_controller_replay_max_abs_V'].values()):.1e} V in every case; the same "
          "scheduled paper-size case with the FMI 3 builds of all three FMUs differs from FMI 2 by "
          f"{M['fmi3_vs_fmi2_scheduled_paper']['V3_m_s']:.1e} m/s in V3 and "
          f"{M['fmi3_vs_fmi2_scheduled_paper']['command_V']:.1e} V in the command.", ""]
    return L


def _report_files(M):
    """The files and the runtime."""
    L = ["## Files", "",
         "- `case_<design>_<size>.csv`: time, reference, V3, command, alpha, crank rate, current, tip position "
         "(SI) at 1 ms up to the contact instant",
         "- `cosim_vs_monolithic.csv`, `stability_margins.csv` (size 0/1/2 = paper/M50/F50, design 0/1 = "
         "fixed/scheduled)",
         "- `design_<key>.json`: the designs; `fmu/fmi{2,3}/VelocityController*.fmu`: the controller FMUs",
         "- `fig_time_responses.png` (V3, voltage, alpha of all cases), `fig_tracking_error.png`, "
         "`fig_bode_loop_gains.png`, `fig_step_responses.png`, `fig_tip_speed_gain.png`, "
         "`fig_cosim_convergence.png`", "",
         f"Runtime: {M['runtime_s']:.1f} s.", ""]
    return L
