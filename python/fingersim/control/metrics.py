"""Closed-loop metrics of a tracking run: errors against the reference, overshoot, settling.

Functions of recorded signals (numpy arrays on the run's time grid), for any
loop: the co-simulation master's results, a Python simulation or a CSV read
back.

* :func:`tracking_errors` - RMS and peak error per signal, absolute and in
  percent of a full scale;
* :func:`settling_time` - time into a band around the final value;
* :func:`cut_at_crossing` - a run cut where one signal reaches a level, the
  crossing interpolated (e.g. the contact instant of a grasp);
* :func:`tip_speed_metrics` - the tracking metrics of a tip-speed loop over
  a grasp profile (approach, transition, contact phase).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..errors import ComputationError

__all__ = ["tracking_errors", "settling_time", "cut_at_crossing", "tip_speed_metrics"]


def tracking_errors(measured, reference, full_scale: Mapping[str, float], names: Sequence[str],
                    unit: str = "rad_s") -> dict:
    """RMS and peak of ``measured - reference`` per signal, absolute and in percent of a full scale.

    Parameters
    ----------
    measured, reference : array_like
        One row per signal (shape ``(len(names), n)``), on one time grid.
    full_scale : mapping
        Signal name -> the value that is 100 % (e.g. the reference's peak).
    names : sequence of str
        The signals' names, in row order.
    unit : str
        Suffix of the absolute values' keys (``rms_<unit>``, ``peak_<unit>``).

    Returns
    -------
    dict
        ``{name: {"rms_<unit>", "peak_<unit>", "rms_pct", "peak_pct"}}``.

    Examples
    --------
    >>> e = tracking_errors([[1.0, 2.0]], [[1.0, 0.0]], {"x": 4.0}, ["x"], unit="m")
    >>> e["x"]["peak_m"], e["x"]["peak_pct"]
    (2.0, 50.0)
    """
    out = {}
    for i, j in enumerate(names):
        e = np.asarray(measured[i]) - np.asarray(reference[i])
        rms, peak = float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))
        out[j] = {f"rms_{unit}": rms, f"peak_{unit}": peak, "rms_pct": 100 * rms / full_scale[j],
                  "peak_pct": 100 * peak / full_scale[j]}
    return out


def settling_time(t, y, final: float, t_from: float, t_to: float, band: float = 0.02) -> float:
    """Time from ``t_from`` until ``|y - final|`` stays within ``band |final|`` (looked at up to ``t_to``).

    Parameters
    ----------
    t, y : numpy.ndarray
        Samples of the response.
    final : float
        The value it settles to.
    t_from, t_to : float
        The window: from the start of the change to the end of the look.
    band : float
        Relative half-width of the band (default 2 %).

    Returns
    -------
    float
        0 if the response is in the band over the whole window, ``inf`` if it
        is outside at the window's last sample.
    """
    sel = (t >= t_from) & (t <= t_to)
    ts, ys = t[sel], y[sel]
    out = np.flatnonzero(np.abs(ys - final) > band * abs(final))
    if not len(out):
        return 0.0
    if out[-1] == len(ts) - 1:
        return float("inf")
    return float(ts[out[-1] + 1] - t_from)


def cut_at_crossing(columns: Mapping[str, np.ndarray], key: str, level: float,
                    time: str = "time_s") -> tuple[dict, float, dict]:
    """The rows up to the first at or below a level of one column, and the crossing by linear interpolation.

    Parameters
    ----------
    columns : mapping
        Column name -> samples (one time grid).
    key : str
        The column that crosses ``level`` from above (e.g. a crank angle).
    level : float
    time : str
        The time column.

    Returns
    -------
    cut : dict
        Every column up to and including the first sample with ``columns[key] <= level``.
    t_cross : float
        The crossing time, interpolated linearly between that sample and the one before.
    at : dict
        Every column's value at the crossing, interpolated the same way.

    Raises
    ------
    ComputationError
        If the column never reaches the level.
    """
    x = columns[key]
    idx = np.flatnonzero(x <= level)
    if not len(idx):
        raise ComputationError(f"{key} did not reach {level:g} ({key} = {x[-1]:.4f} at "
                               f"{time} = {columns[time][-1]:.3f})")
    k = int(idx[0])
    w = (x[k - 1] - level) / (x[k - 1] - x[k])
    at = {n: float(c[k - 1] + w * (c[k] - c[k - 1])) for n, c in columns.items()}
    return {n: c[:k + 1] for n, c in columns.items()}, at[time], at


def tip_speed_metrics(t, reference, speed, command, t1: float, t2: float, t_end: float, v_approach: float,
                      v_contact: float, band: float = 0.02, steady_after: float = 0.3) -> dict:
    """Tracking metrics of a tip-speed loop over a grasp profile (speeds in m/s in, mm/s out).

    The profile: a ramp from rest to ``v_approach`` held until ``t1``, a change
    to ``v_contact`` over ``[t1, t2]``, held until ``t_end`` (the contact).

    Parameters
    ----------
    t, reference, speed, command : numpy.ndarray
        Samples up to the contact instant (s, m/s, m/s, the command's unit).
    t1, t2, t_end : float
        Start and end of the change of speed, end of the contact phase (s).
    v_approach, v_contact : float
        The two speeds (m/s).
    band : float
        Settling band, relative to each new speed.
    steady_after : float
        The steady part of a phase begins this long after the start of its change (s).

    Returns
    -------
    dict
        ``rms_tracking_error_mm_s`` (approach [0, t1), transition, contact
        [t2, t_end], overall), ``max_abs_error_mm_s`` (approach, contact),
        ``contact_phase_mean_speed_mm_s``, ``overshoot_pct`` (of the ramp-up in
        % of ``v_approach``; undershoot of the transition in % of the change),
        ``settling_time_s`` (from the start of each change, :func:`settling_time`),
        ``max_abs_error_steady_mm_s``, ``peak_command_V`` (the peak of the absolute command),
        ``tip_travel_mm`` and ``position_lag_at_contact_mm`` (the integral of
        reference - speed: the tip's lag behind the plan).
    """
    r, y, c = reference, speed, command
    e = (r - y) * 1e3
    app = t < t1
    con = (t >= t2) & (t <= t_end)
    rms = {"approach": float(np.sqrt(np.mean(e[app] ** 2))),
           "transition": float(np.sqrt(np.mean(e[(t >= t1) & (t < t2)] ** 2))),
           "contact": float(np.sqrt(np.mean(e[con] ** 2))),
           "overall": float(np.sqrt(np.mean(e ** 2)))}
    over_up = max(0.0, (np.max(y[app]) - v_approach) / v_approach * 100.0)
    under = max(0.0, (v_contact - np.min(y[t >= t1])) / (v_approach - v_contact) * 100.0)
    settle = {"ramp_up": settling_time(t, y, v_approach, 0.0, t1, band),
              "transition": settling_time(t, y, v_contact, t1, t_end, band)}
    settled = ((t >= steady_after) & app) | ((t >= t1 + steady_after) & (t <= t_end))
    return {
        "rms_tracking_error_mm_s": rms,
        "max_abs_error_mm_s": {"approach": float(np.max(np.abs(e[app]))), "contact": float(np.max(np.abs(e[con])))},
        "contact_phase_mean_speed_mm_s": float(np.mean(y[con]) * 1e3),
        "overshoot_pct": {"ramp_up": float(over_up), "transition": float(under)},
        "settling_time_s": settle,
        "max_abs_error_steady_mm_s": float(np.max(np.abs(e[settled]))),
        "peak_command_V": float(np.max(np.abs(c))),
        "tip_travel_mm": float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)) * 1e3),
        "position_lag_at_contact_mm": float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t))),
    }
