"""Study prosthetic_grasp: grasping delicate objects with the prosthetic finger (issue 8).

The DCMotor drives the loaded UnderactuatedFinger (masses, gravity, contact
point at the fingertip) through the ProstheticCoupling; the fingertip pad
meets a GraspObject (Hunt-Crossley contact; the shipped rigid, medium and
delicate objects, placed so the pad touches each head-on at the design
crank angle); three controllers close the loop at 1 kHz:

* ``velocity_only``: the shipped VelocityController (fixed LQR tip-speed
  control) keeps commanding the contact speed into the object;
* ``grasp_sensor``: the GraspController with the fingertip force sensor;
* ``grasp_sensorless``: the same design estimating the contact force from
  the motor current and speed.

For the DIN 33402-2 P50 man's and woman's fingers. Every component is an
FMU (FMI 2, Co-Simulation) run by :class:`fingersim.cosim.System` with a
communication step of Ts/8; the loop, its algebraic-loop break, the runs
and the metrics are :mod:`fingersim.grasp`; the controller design is
:func:`fingersim.designs_grasp.design_grasp` (the registered default). The
same loop of one case is exported as SSP and run by fmpy.

Writes ``report.md``, ``metrics.json``, ``cases.csv``, one CSV per run and
PNG figures (metrics.json and report.md through the runner). Run with
``fingersim study prosthetic_grasp``.
"""

import math
from pathlib import Path

import numpy as np

from fingersim import grasp
from fingersim import designs_grasp as gc
from fingersim.anthropometry import linkage_scale
from fingersim.designs import PROSTHETIC_TS
from fingersim.models import dcmotor, grasp_object, linkage
from fingersim.results import write_csv, write_rows
from fingersim.runner import StudyResult

#: finger sizes: key -> (label, linkage scale)
SIZES = {"M50": ("DIN 33402-2 man P50 (83 mm)", linkage_scale("M", 50)),
         "F50": ("DIN 33402-2 woman P50 (77 mm)", linkage_scale("F", 50))}
OBJECTS = tuple(grasp_object.OBJECTS)
CONTROLLERS = grasp.CONTROLLERS
#: communication step of the master (the controllers sample every Ts = 1 ms)
H = PROSTHETIC_TS / 8
#: simulated time after the planned contact instant, s
HOLD = 1.0
#: the case of the step-halving check and of the SSP comparison
HALVING_CASE = ("M50", "rigid", "grasp_sensor")
SSP_CASE = ("M50", "delicate", "grasp_sensor")
#: what the study claims (the tests assert these bounds themselves)
CLAIMS = {
    "inertia_ratio_max": 0.1,            # the delayed omega_dot coupling is a strong contraction
    "halving_order_min": 0.7,            # first-order convergence of the co-simulation
}


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _fmt(v, spec=".3g"):
    return "n/a" if v is None else format(v, spec)


# --------------------------------------------------------------------------- figures
def _figures(out, runs, target):
    # matplotlib is imported here: the library and the study's computations do not need it
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for size, per in runs.items():
        files.append(_timeseries_figure(plt, out, size, per, target))
        files.append(_configuration_figure(plt, out, size, per))
    return files


def _timeseries_figure(plt, out, size, per, target):
    colors = {"velocity_only": "tab:red", "grasp_sensor": "tab:blue", "grasp_sensorless": "tab:green"}
    fig, ax = plt.subplots(4, len(OBJECTS), figsize=(4.2 * len(OBJECTS), 10), sharex="col")
    for j, obj in enumerate(OBJECTS):
        o = grasp_object.OBJECTS[obj]
        for ctl, (res, m) in per[obj].items():
            t = res["time"]
            tc = m["time_to_contact_s"] or 0.0
            sel = t >= tc - 0.15
            ax[0, j].plot(t[sel], res["object.F_normal"][sel], color=colors[ctl], label=ctl)
            ax[1, j].plot(t[sel], 1e3 * res["finger.V3"][sel], color=colors[ctl])
            ax[2, j].plot(t[sel], res["ctrl.command"][sel], color=colors[ctl])
            ax[3, j].plot(t[sel], 1e3 * res["motor.current"][sel], color=colors[ctl])
        ax[0, j].axhline(target, color="k", lw=0.8, ls="--", label="target")
        if o["F_damage"] < 20:
            ax[0, j].axhline(o["F_damage"], color="tab:red", lw=0.8, ls=":", label="damage")
        ax[0, j].set_title(f"{obj}: {o['label']}", fontsize=9)
        ax[3, j].set_xlabel("time (s)")
    for i, lab in enumerate(("contact force (N)", "tip speed V3 (mm/s)", "voltage (V)", "current (mA)")):
        ax[i, 0].set_ylabel(lab)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"Grasp of the three objects, {SIZES[size][0]}")
    return _save(plt, fig, out, f"grasp_timeseries_{size}.png")


def _configuration_figure(plt, out, size, per):
    fig, ax = plt.subplots(1, len(OBJECTS), figsize=(4.5 * len(OBJECTS), 4.6))
    fp = grasp.finger_start_values(SIZES[size][1])
    A, D = (fp["XA"], fp["YA"]), (fp["XD"], fp["YD"])
    for j, obj in enumerate(OBJECTS):
        o = grasp_object.OBJECTS[obj]
        res, m = per[obj]["grasp_sensor"]
        k_c = int(np.flatnonzero(res["object.F_normal"] > 0)[0]) if m["time_to_contact_s"] is not None else 0
        vel = per[obj]["velocity_only"][0]
        draws = (("contact", res, k_c, "tab:orange", "-"), ("hold (grasp_sensor)", res, len(res) - 1, "tab:blue", "-"),
                 ("end (velocity_only)", vel, len(vel) - 1, "tab:red", "--"))
        for lab, r, k, c, ls in draws:
            P = {n: (r[f"finger.X{n}"][k], r[f"finger.Y{n}"][k]) for n in "123"}
            xs = [A[0], P["1"][0], P["2"][0], P["3"][0], P["1"][0], np.nan, D[0], P["2"][0]]
            ys = [A[1], P["1"][1], P["2"][1], P["3"][1], P["1"][1], np.nan, D[1], P["2"][1]]
            ax[j].plot(1e3 * np.array(xs), 1e3 * np.array(ys), color=c, ls=ls, marker="o", ms=3,
                       label=f"{lab}, F = {r['object.F_normal'][k]:.2f} N")
            ax[j].add_patch(plt.Circle((1e3 * P["3"][0], 1e3 * P["3"][1]), 1e3 * o["r_pad"], fill=False,
                                       color=c, ls=ls, lw=0.8))
        ostart, _ = grasp.place(obj, SIZES[size][1])
        ax[j].add_patch(plt.Circle((1e3 * ostart["x_obj"], 1e3 * ostart["y_obj"]), 1e3 * o["r_obj"], fill=False,
                                   color="0.3"))
        ax[j].set_aspect("equal")
        ax[j].set_title(obj, fontsize=10)
        ax[j].set_xlabel("x (mm)")
        ax[j].legend(fontsize=7, loc="lower left")
    ax[0].set_ylabel("y (mm)")
    fig.suptitle(f"Finger (crank A-1, link D-2, phalanx 1-2-3, fingertip pad) and object, {SIZES[size][0]}")
    return _save(plt, fig, out, f"grasp_configuration_{size}.png")


def _save(plt, fig, out, name):
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _coupling_figure(out, halving_runs, ssp):
    # matplotlib is imported here: the library and the study's computations do not need it
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    base = halving_runs[0]
    for i, r in enumerate(halving_runs[1:], start=1):
        f = grasp._on_grid(r, H, "object.F_normal")[:len(base)]
        ax[0].plot(base["time"][:len(f)], np.abs(f - base["object.F_normal"][:len(f)]) + 1e-16,
                   label=f"|F(h/{2 ** i}) - F(h)|")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("time (s)")
    ax[0].set_ylabel("force difference (N)")
    ax[0].set_title(f"step halving, {'/'.join(HALVING_CASE)}, h = {1e3 * H:g} ms")
    ax[0].legend()
    s = ssp["series"]
    ax[1].plot(s["time"], s["master"], label="master")
    ax[1].plot(s["time"], s["ssp"], "--", label="SSP in fmpy")
    ax[1].set_xlabel("time (s)")
    ax[1].set_ylabel("contact force (N)")
    ax[1].set_title(f"SSP vs master, {'/'.join(SSP_CASE)}")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out / "coupling_checks.png", dpi=110)
    plt.close(fig)
    return "coupling_checks.png"


# --------------------------------------------------------------------------- main
def main(out_dir, fmu_dir="fmu") -> StudyResult:
    """Run the grasp grid, the coupling checks and the SSP comparison into ``out_dir``.

    The runner (:func:`fingersim.runner.run_study`) writes ``metrics.json``
    and ``report.md`` from the returned :class:`~fingersim.runner.StudyResult`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    design = gc.design_grasp()
    target = design.force_target
    scales = {k: s for k, (_, s) in SIZES.items()}
    prof_fmu = grasp.build_profile_fmu(out / "fmu")
    runs = grasp.run_grid(fmu_dir, scales, OBJECTS, CONTROLLERS, H, HOLD, target, profile_fmu=prof_fmu)
    metrics = {size: {obj: {ctl: m for ctl, (_, m) in per.items()} for obj, per in d.items()}
               for size, d in runs.items()}
    _write_runs(out, runs)
    coupling, halving_runs, ssp = _coupling_checks(out, fmu_dir, runs, scales, prof_fmu, target)
    files = _figures(out, runs, target) + [_coupling_figure(out, halving_runs, ssp)]
    goal = {size: grasp.design_goal(metrics[size]) for size in metrics}
    M = {
        "sizes": metrics,
        "size_labels": {k: v[0] for k, v in SIZES.items()},
        "metric_keys": list(grasp.METRIC_KEYS),
        "design_goal": goal,
        "design_goal_met": {size: all(c["met"] for c in g.values()) for size, g in goal.items()},
        "objects": {k: {kk: vv for kk, vv in o.items()} for k, o in grasp_object.OBJECTS.items()},
        "stiffness_span": grasp_object.OBJECTS["rigid"]["k_eff_N_m"] / grasp_object.OBJECTS["delicate"]["k_eff_N_m"],
        "design": _design_metrics(design),
        "coupling": coupling,
        "ssp": {k: v for k, v in ssp.items() if k != "series"},
        "claims": CLAIMS,
        "figures": files,
    }
    M = _jsonable(M)
    return StudyResult(metrics=M, report=_report(M), files=files + ["cases.csv", "prosthetic_grasp.ssp"])


def _write_runs(out, runs):
    """One CSV per run and ``cases.csv`` with the metrics of every run."""
    rows = []
    for size, d in runs.items():
        for obj, per in d.items():
            for ctl, (res, m) in per.items():
                write_csv(out / f"run_{size}_{obj}_{ctl}.csv", res)
                rows.append({"size": size, "object": obj, "controller": ctl,
                             **{k: (math.nan if v is None else v) for k, v in m.items()}})
    write_rows(out / "cases.csv", rows, list(rows[0]))


def _coupling_checks(out, fmu_dir, runs, scales, prof_fmu, target):
    """The algebraic-loop break (inertia ratio, step halving) and the SSP archive against the master."""
    P = dcmotor.DEFAULTS
    mu = {size: grasp.inertia_ratio(linkage.build(scale=s), gc.ALPHA_DESIGN_CONTACT, P) for size, s in scales.items()}
    size, obj, ctl = HALVING_CASE
    ostart, prof = grasp.place(obj, scales[size])
    stop = prof["planned_contact_s"] + HOLD
    halving, halving_runs = grasp.step_halving(fmu_dir, grasp.GraspCase(obj, ctl, scales[size]), ostart, prof,
                                               stop, H, profile_fmu=prof_fmu, target=target)
    size, obj, ctl = SSP_CASE
    ostart, prof = grasp.place(obj, scales[size])
    stop = prof["planned_contact_s"] + HOLD
    ssp = grasp.ssp_compare(fmu_dir, grasp.GraspCase(obj, ctl, scales[size]), ostart, prof, stop, H,
                            out / "prosthetic_grasp.ssp", master=runs[size][obj][ctl][0], profile_fmu=prof_fmu)
    coupling = {"communication_step_s": H, "inertia_ratio": mu, "step_halving": halving}
    return coupling, halving_runs, ssp


def _design_metrics(design):
    return {"Ki_V_per_Ns": design.Ki, "beta": design.beta, "T_ref_s": design.T_ref, "T_est_s": design.T_est,
            "F_detect_N": design.F_detect, "F_detect_sensorless_N": design.F_detect_sensorless,
            "force_target_N": design.force_target, "m_red_kg_m2": design.m_red, "J_eff_kg_m2": design.J_eff,
            "tau_gravity_N_m": design.tau_gravity, "alpha_contact_rad": design.alpha_contact,
            "linear": design.analysis["objects"]}


def _report(M):
    L = ["# Study prosthetic_grasp: grasping delicate objects", ""]
    L += _report_design(M) + _report_objects(M)
    for size in M["sizes"]:
        L += _report_size(M, size)
    L += _report_coupling(M) + _report_ssp(M)
    L += ["## Figures", ""] + [f"![{f}]({f})" for f in M["figures"]]
    return "\n".join(L) + "\n"


def _report_design(M):
    d = M["design"]
    return ["One GraspController design (`fingersim.designs_grasp.design_grasp`, the registered default) for "
            f"all three objects: force target {d['force_target_N']:g} N, integral gain Ki = {d['Ki_V_per_Ns']:.3g} "
            f"V/(N s), back-EMF compensation beta = {d['beta']:g}, reference lags T_ref = {1e3 * d['T_ref_s']:g} ms, "
            f"contact detection at {d['F_detect_N']:g} N (sensor) / {d['F_detect_sensorless_N']:g} N (sensorless). "
            f"The objects' effective stiffness at 2 N spans {M['stiffness_span']:.0f}x "
            f"({'at least' if M['stiffness_span'] >= 100 else 'LESS than'} the 100x the goal asks).", ""]


def _report_objects(M):
    L = ["## Objects", "", "| object | k_eff at 2 N (N/m) | k_obj (N/m^n) | n | lambda (s/m) | r_obj (mm) | "
         "F_damage (N) |", "|---|---|---|---|---|---|---|"]
    for k, o in M["objects"].items():
        L.append(f"| {k}: {o['label']} | {o['k_eff_N_m']:.3g} | {o['k_obj']:.4g} | {o['n_obj']:g} | "
                 f"{o['lambda_obj']:g} | {1e3 * o['r_obj']:g} | {o['F_damage']:g} |")
    return L + [""] + [f"- {k}: {o['basis']}" for k, o in M["objects"].items()] + [""]


def _report_size(M, size):
    per, d = M["sizes"][size], M["design"]
    L = [f"## {M['size_labels'][size]}", "", "| object | controller | peak F (N) | overshoot (%) | "
         "settling 2 % (s) | steady error (N) | contact at (s) | peak V (V) | peak I (A) | "
         "min damage margin (N) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for obj, cc in per.items():
        for ctl, m in cc.items():
            L.append(f"| {obj} | {ctl} | {m['peak_contact_force_N']:.4f} | {m['force_overshoot_pct']:.3f} | "
                     f"{_fmt(m['force_settling_time_s'])} | {m['steady_force_error_N']:+.2e} | "
                     f"{_fmt(m['time_to_contact_s'], '.4f')} | {m['peak_voltage_V']:.3f} | "
                     f"{m['peak_current_A']:.3f} | {m['damage_margin_min_N']:.3f} |")
    L += ["", "Design goal (overshoot <= 5 %, steady error <= 2 % of the target with the sensor and <= 10 % "
          "sensorless, delicate object intact with the grasp controllers and damaged with velocity-only "
          "control):", ""]
    for name, c in M["design_goal"][size].items():
        L.append(f"- {name}: {c['value']:.3g} against {c['bound']}: {'met' if c['met'] else 'NOT met'}")
    L.append("")
    L.append(f"The design goal is {'met' if M['design_goal_met'][size] else 'NOT met'} in every check for the "
             f"{M['size_labels'][size]}.")
    dv, ds = per["delicate"]["velocity_only"], per["delicate"]["grasp_sensor"]
    L.append(f"Velocity-only control pushes the delicate object to {dv['peak_contact_force_N']:.2f} N, "
             f"{'above' if dv['damage_margin_min_N'] < 0 else 'below'} its damage force of "
             f"{M['objects']['delicate']['F_damage']:g} N; the grasp controller with the sensor holds it at "
             f"{d['force_target_N'] + ds['steady_force_error_N']:.3f} N with a peak of "
             f"{ds['peak_contact_force_N']:.3f} N.")
    return L + [""]


def _report_coupling(M):
    c, d = M["coupling"], M["design"]
    L = ["## The algebraic loop and the communication step", ""]
    mu = max(c["inertia_ratio"].values())
    L.append(f"The loop motor.omega_dot -> finger.tau_crank -> motor.tau_load is broken by delaying "
             f"motor.omega_dot by one communication step (h = {1e3 * c['communication_step_s']:g} ms): only the "
             f"linkage's inertia term uses the previous acceleration. The linkage's reduced inertia at the design "
             f"contact is {mu:.3g} of the motor's inertia at the output shaft (largest over the sizes), "
             f"{'well below 1, so the delayed coupling is a contraction with that factor' if mu < CLAIMS['inertia_ratio_max'] else 'not small: the delay is NOT harmless'}.")
    rows = c["step_halving"]
    for r in rows:
        L.append(f"- h = {1e3 * r['h']:g} ms vs h/2: max |dF| = {r['object.F_normal']:.3g} N, max |d alpha| = "
                 f"{r['finger.alpha']:.3g} rad" + (f", observed order {r['order_object.F_normal']:.2f}"
                                                   if "order_object.F_normal" in r else "")
                 + f"; peak force changes by {r['metric_change_peak_contact_force_N']:.3g} N, steady force by "
                   f"{r['metric_change_steady_force_error_N']:.3g} N, overshoot by "
                   f"{r['metric_change_force_overshoot_pct']:.3g} %")
    order = rows[-1].get("order_object.F_normal")
    L.append("")
    worst = max(rows[0][k] for k in ("metric_change_peak_contact_force_N", "metric_change_steady_force_error_N"))
    L.append(f"Halving the step changes the force pointwise by up to {rows[0]['object.F_normal']:.3g} N at h "
             f"({100 * rows[0]['object.F_normal'] / d['force_target_N']:.3g} % of the target; the largest "
             f"difference sits at the impact, where the contact instant moves by a fraction of h on the steepest "
             f"rise of the force)"
             + (f", and the change shrinks with order {order:.2f}, "
                + ("consistent with the first-order explicit coupling" if order >= CLAIMS["halving_order_min"]
                   else "slower than first order") if order is not None else "")
             + f". The reported metrics change by at most {worst:.3g} N "
               f"({100 * worst / d['force_target_N']:.3g} % of the target).")
    return L


def _report_ssp(M):
    s = M["ssp"]
    L = ["", "## SSP archive in fmpy", ""]
    for f in ("object.F_normal", "finger.alpha"):
        v = s[f]
        L.append(f"- {f}: max |SSP - master| = {v['max_difference']:.3g}, derived bound {v['bound']:.3g} "
                 f"(e_ssp {v['e_ssp']:.3g} + e_master {v['e_master']:.3g}): "
                 f"{'within' if v['max_difference'] <= v['bound'] else 'OUTSIDE'} the bound")
    return L + ["", "The bound: both schemes converge at first order in h to the same loop, so each run's error is "
                "estimated by twice its change when h is halved (Richardson), and their difference is at most "
                "the sum (fingersim.grasp.ssp_compare).", ""]
