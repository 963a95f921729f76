"""Closed-loop metrics of a tracking run: errors against the reference, overshoot, settling.

Functions of recorded signals (numpy arrays on the run's time grid), for any
loop: the co-simulation master's results, a Python simulation or a CSV read
back.

* :func:`tracking_errors` - RMS and peak error per signal, absolute and in
  percent of a full scale.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

__all__ = ["tracking_errors"]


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

