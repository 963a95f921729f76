"""The no-load test of :mod:`fingersim.noload` through the FMUs.

* :func:`inverse_dynamics_fmus`: the FingerInverseDynamics FMU in every
  interface (FMI 2 and 3, CS and ME, through fmpy) along the motion law, on
  the grid of a CasADi result of
  :func:`fingersim.noload.inverse_dynamics_along_law`, and
  :func:`inverse_dynamics_deviation`: how far it is from that result, in
  the outputs and in the fractions and powers derived from them.
* :func:`forward_check`: the inverse-dynamics torques fed to the
  FingerDynamics FMU (Co-Simulation) must bring the finger back onto the
  motion law. The FMU holds each input over a communication step, so the
  torque of step ``[t_k, t_k + h]`` is taken at mid-step (a midpoint rule,
  second order in h); a left-point hold and a coarse step show the orders.
* :func:`model_exchange_check`: why the forward check runs in
  Co-Simulation (fmpy's CVode driver applies continuous inputs late).

The FMUs are looked up in ``fmu_dir`` (``fmi2/``, ``fmi3/``) under their
model names.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from fmpy import read_model_description

from . import noload
from .errors import ComputationError
from .fmurun import INTERFACES, captured_output, fmu_path, run_fmu
from .models.finger_dynamics import JOINTS

__all__ = ["TORQUE_PARTS", "OUTPUT_NAMES", "FORCE_INPUTS", "quiet_run", "cs_method", "inverse_dynamics_fmus",
           "inverse_dynamics_deviation", "held_torque_signal", "forward_run", "forward_error", "forward_check",
           "model_exchange_check"]

#: the torque parts (and the power) of FingerInverseDynamics, per joint
TORQUE_PARTS = ("tau", "tau_k", "tau_c", "tau_d", "P")
#: the outputs of FingerInverseDynamics compared with the CasADi result
OUTPUT_NAMES = [f"{p}_{j}" for p in TORQUE_PARTS for j in JOINTS]
#: the contact-force inputs of FingerDynamics (zero in the no-load test)
FORCE_INPUTS = ("F1x", "F1y", "F2x", "F2y", "F3x", "F3y")
_ANGLES_RATES = [f"theta_{j}" for j in JOINTS] + [f"omega_{j}" for j in JOINTS]


def quiet_run(*args, **kw) -> tuple[np.ndarray, list[str]]:
    """:func:`fingersim.fmurun.run_fmu` with the FMU's and the solver's messages captured.

    Returns the result and the captured message lines (e.g. the CVode
    failure that :func:`model_exchange_check` demonstrates, which belongs in
    a report, not on the terminal).
    """
    with captured_output() as lines:
        res = run_fmu(*args, **kw)
    return res, lines


def cs_method(path: str | os.PathLike) -> tuple[dict, str]:
    """The start values that select the stiff CS integrator of an FMU, and a description.

    Returns ``({'cs_method': 1}, ...)`` if the FMU has a ``cs_method``
    parameter, else ``({}, ...)`` (the build's adaptive Dormand-Prince).
    """
    names = {v.name for v in read_model_description(str(path)).modelVariables}
    if "cs_method" in names:
        return {"cs_method": 1}, "cs_method = 1 (Rosenbrock, stiff)"
    return {}, "adaptive Dormand-Prince 5(4) (no cs_method parameter in this build)"


def inverse_dynamics_fmus(fmu_dir: str | os.PathLike, ref: Mapping, cycles: float, reading: str) -> dict[str, dict]:
    """FingerInverseDynamics in every interface on the grid of the CasADi result ``ref``.

    fmpy applies the input signal at t_k, then (CS) calls doStep(t_k, h) and
    records the outputs at t_k + h: in CS the recorded row k+1 is the output
    for the inputs held from t_k, i.e. y(t_k) (the model has no states). In
    ME the inputs are applied at the output instant itself, so row k is
    y(t_k). The rows are aligned accordingly.

    Parameters
    ----------
    fmu_dir : str or path-like
    ref : mapping
        :func:`fingersim.noload.inverse_dynamics_along_law` of the same
        ``cycles`` and ``reading``.
    cycles : float
        Cycles in 10 s.
    reading : {'A', 'B'}

    Returns
    -------
    dict
        Interface label (:data:`fingersim.fmurun.INTERFACES`) -> a dict
        shaped like ``ref`` (the law of ``ref`` and the FMU's outputs).

    Raises
    ------
    ComputationError
        If fmpy returns another output grid.
    """
    n = len(ref["t"])
    dt = ref["period"] / n
    t = np.arange(n + 1) * dt
    sig = noload.motion_signal(t, cycles, reading)
    out = {}
    for label, version, iface in INTERFACES:
        path = fmu_path(fmu_dir, "FingerInverseDynamics", version)
        r, _ = quiet_run(path, iface, t[-1], dt, inputs=sig, output=OUTPUT_NAMES)
        if len(r) != n + 1 or np.max(np.abs(r["time"] - t)) > 1e-12:
            raise ComputationError(f"{label}: unexpected output grid from fmpy")
        rows = slice(1, n + 1) if iface == "CoSimulation" else slice(0, n)
        res = {k: ref[k] for k in ("t", "theta", "omega", "domega", "period", "w")}
        for name in OUTPUT_NAMES:
            res[name] = np.asarray(r[name][rows], dtype=float)
        out[label] = res
    return out


def _relative_deviation(fmu_res, ref):
    """max over outputs of max_t |y_fmu - y_casadi| / max_t |y_casadi|, and per output."""
    dev = {}
    for name in OUTPUT_NAMES:
        scale = float(np.max(np.abs(ref[name])))
        dev[name] = float(np.max(np.abs(fmu_res[name] - ref[name]))) / scale
    return max(dev.values()), dev


def inverse_dynamics_deviation(fmu_res: Mapping, ref: Mapping, fractions: str = "instant_sum",
                               mean_power: str = "mean_net_sum", max_power: str = "max_P") -> tuple[dict, dict]:
    """How far an FMU's inverse dynamics is from the CasADi result, in outputs and derived numbers.

    Parameters
    ----------
    fmu_res, ref : mapping
        One entry of :func:`inverse_dynamics_fmus` and the CasADi result.
    fractions, mean_power, max_power : str
        The candidate definitions (:func:`fingersim.noload.fraction_candidates`,
        :func:`fingersim.noload.power_candidates`) compared.

    Returns
    -------
    deviation : dict
        ``max_rel_deviation`` (``max_t |y_FMU - y_CasADi| / max_t |y_CasADi|``,
        the largest over :data:`OUTPUT_NAMES`) and ``per_output``.
    derived : dict
        Absolute deviations of the fractions (percentage points), the
        largest joint power and the mean power (W), and the FMU's values.
    """
    mx, per = _relative_deviation(fmu_res, ref)
    fc, pc = noload.fraction_candidates(fmu_res)[fractions], noload.power_candidates(fmu_res)
    fr, pr = noload.fraction_candidates(ref)[fractions], noload.power_candidates(ref)
    derived = {
        "fractions_pct_points": max(abs(fc[f][j] - fr[f][j]) for f in ("f_k", "f_c", "f_d") for j in JOINTS),
        "max_joint_power_W": max(abs(pc["max"][max_power][j] - pr["max"][max_power][j]) for j in JOINTS),
        "mean_power_W": abs(pc["mean"][mean_power] - pr["mean"][mean_power]),
        "max_joint_power_W_values": pc["max"][max_power], "mean_power_W_value": pc["mean"][mean_power],
        "fractions_values": fc}
    return {"max_rel_deviation": mx, "per_output": per}, derived


def held_torque_signal(inv: Mapping, steps: int, midpoint: bool = True) -> np.ndarray:
    """The torques of an inverse-dynamics result as an fmpy input signal held over ``steps`` steps a cycle.

    ``inv`` is on a uniform grid of N samples per cycle; the torque held over
    step k is tau((k + 1/2) h) (``midpoint``, N divisible by 2 ``steps``) or
    tau(k h). The contact forces are zero.

    Raises
    ------
    ValueError
        If the grid of ``inv`` does not contain the instants needed.
    """
    n = len(inv["t"])
    stride = n // steps
    if stride * steps != n or (midpoint and stride % 2):
        raise ValueError("the inverse grid does not contain the mid-step instants")
    h = inv["period"] / steps
    sig = np.zeros(steps + 1, dtype=[("time", float)] + [("tau_" + j, float) for j in JOINTS]
                   + [(f, float) for f in FORCE_INPUTS])
    sig["time"] = np.arange(steps + 1) * h
    first = stride // 2 if midpoint else 0
    for j in JOINTS:
        held = inv["tau_" + j][first::stride]
        sig["tau_" + j][:steps] = held
        sig["tau_" + j][steps] = held[-1]   # past the last step: not used
    return sig


def forward_run(fmu_dir: str | os.PathLike, version: int, inv: Mapping, steps: int,
                midpoint: bool = True) -> tuple[np.ndarray, list[str], str]:
    """FingerDynamics (CS, the stiff integrator if the build has one) driven by :func:`held_torque_signal`.

    Runs one cycle from the extended finger at rest. Returns the result
    (joint angles and rates), the FMU's log lines and the CS integrator's
    description (:func:`cs_method`).
    """
    sig = held_torque_signal(inv, steps, midpoint)
    path = fmu_path(fmu_dir, "FingerDynamics", version)
    start, method = cs_method(path)
    r, log = quiet_run(path, "CoSimulation", inv["period"], inv["period"] / steps, start_values=start,
                       inputs=sig, output=_ANGLES_RATES)
    return r, log, method


def forward_error(r, cycles: float, reading: str) -> tuple[np.ndarray, dict, dict]:
    """The motion law at the instants of a forward run and the run's angle and rate errors from it.

    Returns ``(theta_law (3 x n), {joint: theta - theta_law}, {joint: omega - omega_law})``.
    """
    th, om, _ = noload.motion_law(r["time"], cycles, reading)
    err = {j: np.asarray(r["theta_" + j]) - th[i] for i, j in enumerate(JOINTS)}
    rate = {j: np.asarray(r["omega_" + j]) - om[i] for i, j in enumerate(JOINTS)}
    return th, err, rate


def forward_check(fmu_dir: str | os.PathLike, inv: Mapping, version: int, cycles: float, reading: str,
                  steps: int = 2000, coarse_steps: int = 200) -> tuple[dict, dict, dict]:
    """The forward check of the FingerDynamics FMU (FMI ``version``, CS) with the torques of ``inv``.

    Three runs: the midpoint feed at ``steps`` and at ``coarse_steps`` steps
    per cycle (second order in h), and the left-point hold tau(t_k) at
    ``steps`` (first order).

    Returns
    -------
    variants : dict
        ``midpoint``, ``midpoint_coarse``, ``left_point`` -> steps per cycle,
        ``h_s``, the largest angle and rate errors per joint (rad, rad/s)
        and the number of FMU messages.
    midpoint : dict
        The midpoint run: ``time``, ``err`` (per joint), ``theta`` (the law),
        ``fmu`` (the FMU's angles per joint) and ``cs_integrator``.
    logs : dict
        Variant -> the FMU's log lines.
    """
    variants, logs, mid = {}, {}, None
    for key, n, midpoint in (("midpoint", steps, True), ("midpoint_coarse", coarse_steps, True),
                             ("left_point", steps, False)):
        r, log, method = forward_run(fmu_dir, version, inv, n, midpoint=midpoint)
        th, err, rate = forward_error(r, cycles, reading)
        variants[key] = {
            "steps_per_cycle": n, "h_s": inv["period"] / n,
            "max_abs_error_rad": {j: float(np.max(np.abs(err[j]))) for j in JOINTS},
            "max_abs_rate_error_rad_s": {j: float(np.max(np.abs(rate[j]))) for j in JOINTS},
            "fmu_messages": len(log)}
        logs[key] = log
        if key == "midpoint":
            mid = {"time": np.asarray(r["time"]), "err": err, "theta": th,
                   "fmu": {j: np.asarray(r["theta_" + j]) for j in JOINTS}}
    mid["cs_integrator"] = method
    return variants, mid, logs


def model_exchange_check(fmu_dir: str | os.PathLike, inv: Mapping, steps: int = 2000,
                         cycles: float = noload.CYCLES_MEN, reading: str = "A") -> dict:
    """FingerDynamics (FMI 3) in Model Exchange through fmpy's CVode driver.

    (a) constant torques, ME (CVode, rtol 1e-10) against CS over 0.2 s:
    tests the ME equations themselves; (b) the time-varying midpoint torque
    signal of ``inv`` (:func:`held_torque_signal`) in ME at rtol 1e-6 and
    1e-10: fmpy sets continuous inputs only at the output instants (CVode,
    CV_NORMAL, is not reset, and has usually stepped past the instant
    already), so the stiff model sees a staircase applied late.

    Returns
    -------
    dict
        ``constant_torque_me_vs_cs_max_abs_rad``, ``constant_torque`` and
        ``signal_runs``: ``'rtol=<r>'`` -> ``{'ok': True, 'max_abs_error_rad'}``
        or ``{'ok': False, 'error': CVode's message}``.
    """
    path = fmu_path(fmu_dir, "FingerDynamics", 3)
    sv = {"tau_mcp": -0.05, "tau_pip": -0.03, "tau_dip": -0.01}
    a, _ = quiet_run(path, "ModelExchange", 0.2, 1e-3, start_values=sv, rtol=1e-10, output=_ANGLES_RATES)
    b, _ = quiet_run(path, "CoSimulation", 0.2, 1e-3, start_values=sv, output=_ANGLES_RATES)
    out = {"constant_torque_me_vs_cs_max_abs_rad": float(max(np.max(np.abs(a[n] - b[n])) for n in _ANGLES_RATES
                                                             if n.startswith("theta"))),
           "constant_torque": sv, "signal_runs": {}}
    sig = held_torque_signal(inv, steps)
    for rtol in (1e-6, 1e-10):
        key = f"rtol={rtol:g}"
        try:
            r, _ = quiet_run(path, "ModelExchange", inv["period"], inv["period"] / steps, inputs=sig, rtol=rtol,
                             output=_ANGLES_RATES)
            _, err, _ = forward_error(r, cycles, reading)
            out["signal_runs"][key] = {"ok": True, "max_abs_error_rad": float(max(np.max(np.abs(e))
                                                                                 for e in err.values()))}
        except RuntimeError as e:   # fmpy raises RuntimeError with CVode's message
            msg = str(e)
            out["signal_runs"][key] = {"ok": False, "error": msg[msg.find("At t ="):] if "At t =" in msg else msg}
    return out
