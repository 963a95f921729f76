"""Regression comparison of simulation results, signal by signal.

:func:`compare` checks a result (an FMU run, or a CSV file as fmpy writes
it) against a reference at the reference's own time points, each signal
within its own tolerance::

    |result(t) - reference(t)| <= atol + rtol * |reference(t)|

The result is interpolated linearly to the reference's time points (at a
time that appears twice in the reference, an event, its first row is
compared with the result's left limit and its second row with the right
limit). Each signal has its own ``atol`` (in the signal's unit) and
``rtol``; the defaults (:func:`default_tolerances`) are

- ``atol = DEFAULT_SCALE_FRACTION * scale``, where ``scale`` is the
  signal's range in the reference (maximum minus minimum), but at least
  ``SCALE_FLOOR`` (1e-3) of its largest magnitude (a signal that is
  constant up to rounding noise is not held to its noise); for a signal
  that is zero throughout, its nominal value if known (from the FMU's
  ``modelDescription.xml``), else 1;
- ``rtol = 0``,

so a deviation of 1e-4 of a signal's excursion fails. That is tight enough
to catch a 0.7 % change of a link length of the linkage (a fingertip
deviation of about 1 mm on a 0.1 m excursion fails by two orders of
magnitude) and loose enough for a rebuild of the same FMU, for FMI 2
against FMI 3 of the same model, for Model Exchange against
Co-Simulation and for another importer's solver at the tolerance the
reference states.

A tolerance file (:func:`read_tolerances`, :func:`write_tolerances`) is a
CSV file with the header ``"name","atol","rtol"`` and one row per signal;
signals it does not list get the defaults.

Reading CSV files and running FMUs is fmpy's (:func:`fmpy.util.read_csv`,
:func:`fmpy.simulate_fmu`); the comparison is this module's.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv

from .errors import ComputationError, UserError

__all__ = ["compare", "Comparison", "SignalComparison", "Tolerance", "default_tolerances",
           "read_tolerances", "write_tolerances", "read_result", "run_fmu_like",
           "nominal_values", "DEFAULT_SCALE_FRACTION", "SCALE_FLOOR", "ComparisonInputError"]

#: default absolute tolerance of a signal, as a fraction of its scale (its range in the reference)
DEFAULT_SCALE_FRACTION = 1e-4
#: a signal's scale is at least this fraction of its largest magnitude in the reference
SCALE_FLOOR = 1e-3


class ComparisonInputError(UserError, ValueError):
    """A result, reference or tolerance file that cannot be compared (missing, unreadable, no time)."""


@dataclass(frozen=True)
class Tolerance:
    """Tolerance of one signal: ``|result - reference| <= atol + rtol * |reference|``."""

    atol: float
    rtol: float = 0.0

    def __post_init__(self):
        for what, v in (("atol", self.atol), ("rtol", self.rtol)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ComparisonInputError(f"tolerance {what} = {v!r} must be a finite number >= 0")


@dataclass
class SignalComparison:
    """The comparison of one signal.

    Attributes
    ----------
    name : str
    tolerance : Tolerance
    ratio : float
        Largest deviation over the tolerance at the same point (> 1 fails;
        ``inf`` when the result lacks the signal or is not finite).
    deviation : float
        Largest absolute deviation ``|result - reference|``.
    time : float
        Time of the largest ratio.
    value, reference_value : float
        Result and reference at that time.
    failed_points : int
        Number of reference time points where the signal is out of tolerance.
    missing : bool
        The result has no such signal.
    """

    name: str
    tolerance: Tolerance
    ratio: float
    deviation: float
    time: float
    value: float
    reference_value: float
    failed_points: int
    missing: bool = False

    @property
    def passed(self) -> bool:
        """Whether the signal stays within its tolerance at every point."""
        return not self.missing and self.ratio <= 1.0


@dataclass
class Comparison:
    """The outcome of :func:`compare`; true when every signal passed.

    Attributes
    ----------
    signals : list of SignalComparison
        One per signal of the reference, worst (largest ratio) first.
    time : numpy.ndarray
        The reference's time points.
    result_values, reference_values : dict
        Signal name -> values at the reference's time points (for plots).
    extra : list of str
        Signals of the result that the reference does not have (not compared).
    """

    signals: list
    time: np.ndarray
    result_values: dict = field(repr=False)
    reference_values: dict = field(repr=False)
    extra: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """Whether every signal passed."""
        return all(s.passed for s in self.signals)

    def __bool__(self):
        return self.passed

    @property
    def failed(self) -> list:
        """The signals that failed, worst first."""
        return [s for s in self.signals if not s.passed]

    def report(self, worst=5) -> str:
        """A plain-text report: the verdict and the ``worst`` signals with time and values."""
        n_fail = len(self.failed)
        head = (f"PASS: {len(self.signals)} signals within tolerance" if self.passed else
                f"FAIL: {n_fail} of {len(self.signals)} signals out of tolerance")
        lines = [head + f" at {len(self.time)} time points of the reference",
                 f"{'signal':<24} {'ratio':>10} {'|deviation|':>12} {'atol':>10} {'rtol':>8} "
                 f"{'at time':>10} {'result':>14} {'reference':>14}"]
        for s in self.signals[:worst]:
            if s.missing:
                lines.append(f"{s.name:<24} {'missing':>10}   (not in the result)")
                continue
            lines.append(f"{s.name:<24} {s.ratio:>10.3g} {s.deviation:>12.4g} {s.tolerance.atol:>10.3g} "
                         f"{s.tolerance.rtol:>8.3g} {s.time:>10.6g} {s.value:>14.8g} {s.reference_value:>14.8g}")
        if len(self.signals) > worst:
            lines.append(f"... {len(self.signals) - worst} more signal(s)"
                         + (f", {n_fail - sum(not s.passed for s in self.signals[:worst])} of them failed"
                            if n_fail else ""))
        if self.extra:
            lines.append("not in the reference (not compared): " + ", ".join(self.extra))
        return "\n".join(lines)

    def plot(self, path, worst=4):
        """Plot the ``worst`` signals (result over reference, and the deviation against the
        tolerance band) into an image file at ``path``."""
        # deferred: matplotlib takes about a second to import; only plots need it
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        shown = [s for s in self.signals if not s.missing][:worst]
        if not shown:
            raise ComparisonInputError("no signal to plot: the result has none of the reference's signals")
        fig, axes = plt.subplots(2, len(shown), figsize=(4.2 * len(shown), 5.6), squeeze=False)
        for k, s in enumerate(shown):
            ref, res = self.reference_values[s.name], self.result_values[s.name]
            tol = s.tolerance.atol + s.tolerance.rtol * np.abs(ref)
            top, bottom = axes[0][k], axes[1][k]
            top.plot(self.time, ref, "k-", lw=2.0, label="reference")
            top.plot(self.time, res, "r--", lw=1.2, label="result")
            top.set_title(f"{s.name} ({'pass' if s.passed else 'FAIL'}, ratio {s.ratio:.3g})", fontsize=9)
            top.legend(fontsize=8)
            bottom.fill_between(self.time, -tol, tol, color="0.85", label="tolerance")
            bottom.plot(self.time, res - ref, "r-", lw=1.0, label="result - reference")
            bottom.set_xlabel("time (s)")
            bottom.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return Path(path)


def read_result(source) -> np.ndarray:
    """A result as a structured array with a ``time`` column: the array itself, or a CSV file
    read with :func:`fmpy.util.read_csv`."""
    if isinstance(source, np.ndarray):
        arr = source
    else:
        p = Path(source)
        if not p.is_file():
            raise ComparisonInputError(f"{p}: no such file")
        try:
            arr = read_csv(str(p))
        except (ValueError, IndexError, UnicodeDecodeError) as e:
            raise ComparisonInputError(f"{p}: not a CSV result as fmpy writes it ({e})") from None
    if arr.dtype.names is None or "time" not in arr.dtype.names:
        raise ComparisonInputError(f"{source if not isinstance(source, np.ndarray) else 'result'}: "
                                   "no 'time' column")
    if len(arr) < 1:
        raise ComparisonInputError("the result has no rows")
    t = np.asarray(arr["time"], dtype=float)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ComparisonInputError("the time column is not finite and non-decreasing")
    return arr


def nominal_values(fmu) -> dict:
    """Variable name -> nominal value of the real variables of an FMU that declare one."""
    md = read_model_description(str(fmu))
    return {v.name: float(v.nominal) for v in md.modelVariables if getattr(v, "nominal", None) is not None}


def _signals(arr):
    names = [n for n in arr.dtype.names if n != "time"]
    for n in names:
        if arr.dtype[n].shape:
            raise ComparisonInputError(f"signal {n!r} is an array: compare scalar signals")
    return names


def default_tolerances(reference, nominals=None, scale_fraction=DEFAULT_SCALE_FRACTION) -> dict:
    """The default tolerance of every signal of ``reference`` (see the module documentation).

    Parameters
    ----------
    reference : numpy structured array or path-like
        The reference result.
    nominals : dict, optional
        Signal name -> nominal value (:func:`nominal_values` of the FMU), used for signals that
        are zero throughout the reference.
    scale_fraction : float
        ``atol`` as a fraction of the signal's scale.

    Returns
    -------
    dict
        Signal name -> :class:`Tolerance`.
    """
    ref = read_result(reference)
    nominals = nominals or {}
    out = {}
    for n in _signals(ref):
        y = np.asarray(ref[n], dtype=float)
        y = y[np.isfinite(y)]
        scale = max(float(np.ptp(y)), SCALE_FLOOR * float(np.max(np.abs(y)))) if y.size else 0.0
        if scale == 0.0:
            scale = abs(nominals.get(n, 0.0)) or 1.0
        out[n] = Tolerance(atol=scale_fraction * scale, rtol=0.0)
    return out


def read_tolerances(path) -> dict:
    """Read a tolerance file (CSV: header ``"name","atol","rtol"``, one row per signal)."""
    p = Path(path)
    if not p.is_file():
        raise ComparisonInputError(f"{p}: no such tolerance file")
    out = {}
    with p.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    if not rows or [c.strip() for c in rows[0]] != ["name", "atol", "rtol"]:
        raise ComparisonInputError(f"{p}: a tolerance file starts with the header \"name\",\"atol\",\"rtol\"")
    for k, r in enumerate(rows[1:], start=2):
        if len(r) != 3:
            raise ComparisonInputError(f"{p}:{k}: expected name,atol,rtol")
        try:
            atol, rtol = float(r[1]), float(r[2])
        except ValueError:
            raise ComparisonInputError(f"{p}:{k}: atol and rtol must be numbers, not {r[1]!r}, {r[2]!r}") from None
        try:
            out[r[0].strip()] = Tolerance(atol, rtol)
        except ComparisonInputError as e:
            raise ComparisonInputError(f"{p}:{k}: {e}") from None
    return out


def write_tolerances(path, tolerances) -> Path:
    """Write a tolerance file (see :func:`read_tolerances`) from name -> :class:`Tolerance`."""
    p = Path(path)
    with p.open("w", newline="") as f:
        w = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC, lineterminator="\n")
        w.writerow(["name", "atol", "rtol"])
        for n, t in tolerances.items():
            w.writerow([n, float(f"{t.atol:.3g}"), float(f"{t.rtol:.3g}")])
    return p


def run_fmu_like(fmu, reference, inputs=None, interface=None, rtol=None, start_values=None):
    """Run an FMU over the reference's time span with output at the reference's step.

    Parameters
    ----------
    fmu : path-like
    reference : numpy structured array or path-like
    inputs : numpy structured array or path-like, optional
        Input signals (CSV as fmpy reads it).
    interface : {'CoSimulation', 'ModelExchange'}, optional
        Default Co-Simulation if the FMU has it.
    rtol : float, optional
        Relative tolerance of the Model Exchange solver (fmpy's CVode); default the FMU's default
        experiment's tolerance, else 1e-10.
    start_values : dict, optional

    Returns
    -------
    numpy structured array
        fmpy's result, every output recorded.
    """
    ref = read_result(reference)
    t = np.asarray(ref["time"], dtype=float)
    if len(t) < 2 or t[-1] <= t[0]:
        raise ComparisonInputError("the reference spans no time interval: cannot run an FMU like it")
    step = float(t[-1] - t[0]) / (len(np.unique(t)) - 1)   # the reference's (uniform) output interval
    md = read_model_description(str(fmu))
    if interface is None:
        interface = "CoSimulation" if md.coSimulation is not None else "ModelExchange"
    if rtol is None:
        de = md.defaultExperiment
        rtol = float(de.tolerance) if de is not None and de.tolerance is not None else 1e-10
    kw = dict(solver="CVode", relative_tolerance=rtol) if interface == "ModelExchange" else {}
    inp = read_result(inputs) if inputs is not None else None
    try:
        res = simulate_fmu(str(fmu), fmi_type=interface, start_time=float(t[0]), stop_time=float(t[-1]),
                           step_size=step, output_interval=step, input=inp, start_values=start_values or {},
                           **kw)
    except Exception as e:   # fmpy raises plain Exceptions for a failed FMI call
        raise ComputationError(f"{fmu}: simulation failed: {e}") from e
    return np.asarray(res)


def _at(t_res, y_res, t_q, side):
    """Result values at the query times: linear interpolation; at a result time that appears
    several times (an event) the first row (``side='left'``) or the last (``'right'``)."""
    n = len(t_res)
    j = np.searchsorted(t_res, t_q, side=side)
    if side == "left":
        exact = (j < n) & (t_res[np.minimum(j, n - 1)] == t_q)
        idx_exact = np.minimum(j, n - 1)
    else:
        exact = (j > 0) & (t_res[np.maximum(j - 1, 0)] == t_q)
        idx_exact = np.maximum(j - 1, 0)
    hi = np.clip(j, 1, n - 1)
    lo = hi - 1
    span = t_res[hi] - t_res[lo]
    w = np.where(span > 0, (t_q - t_res[lo]) / np.where(span > 0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    interp = y_res[lo] * (1 - w)[:, None] + y_res[hi] * w[:, None]
    return np.where(exact[:, None], y_res[idx_exact], interp)


def compare(result, reference, tolerances=None, rtol=None, atol=None, nominals=None,
            scale_fraction=DEFAULT_SCALE_FRACTION) -> Comparison:
    """Compare a result with a reference, signal by signal, at the reference's time points.

    Parameters
    ----------
    result, reference : numpy structured array or path-like
        Results with a ``time`` column (fmpy's result arrays, or CSV files as fmpy writes them).
    tolerances : dict or path-like, optional
        Signal name -> :class:`Tolerance` (or a tolerance file); signals not listed get the
        defaults of :func:`default_tolerances`.
    rtol, atol : float, optional
        Replace the relative / absolute part of every signal's tolerance.
    nominals : dict, optional
        Signal name -> nominal value, for the defaults of signals zero throughout the reference.
    scale_fraction : float
        Default ``atol`` as a fraction of each signal's scale.

    Returns
    -------
    Comparison
        True when every signal of the reference is within its tolerance at every time point.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.array([(0.0, 0.0), (1.0, 1.0)], dtype=[('time', float), ('x', float)])
    >>> res = np.array([(0.0, 0.0), (1.0, 1.00001)], dtype=[('time', float), ('x', float)])
    >>> bool(compare(res, ref))
    True
    >>> bool(compare(res, ref, atol=1e-6))
    False
    """
    ref, res = read_result(reference), read_result(result)
    names = _signals(ref)
    tol = default_tolerances(ref, nominals, scale_fraction)
    if tolerances is not None:
        given = tolerances if isinstance(tolerances, dict) else read_tolerances(tolerances)
        tol.update({n: t for n, t in given.items() if n in tol})
    if rtol is not None or atol is not None:
        tol = {n: Tolerance(t.atol if atol is None else float(atol), t.rtol if rtol is None else float(rtol))
               for n, t in tol.items()}
    t_ref = np.asarray(ref["time"], dtype=float)
    t_res = np.asarray(res["time"], dtype=float)
    span = max(t_ref[-1] - t_ref[0], abs(t_ref[-1]), 1.0)
    if t_res[0] > t_ref[0] + 1e-9 * span or t_res[-1] < t_ref[-1] - 1e-9 * span:
        raise ComparisonInputError(f"the result spans [{t_res[0]:g}, {t_res[-1]:g}] s and does not cover "
                                   f"the reference's [{t_ref[0]:g}, {t_ref[-1]:g}] s")
    res_names = set(res.dtype.names) - {"time"}
    common = [n for n in names if n in res_names]
    y_ref = np.column_stack([np.asarray(ref[n], dtype=float) for n in common]) if common else \
        np.zeros((len(t_ref), 0))
    y_res = np.column_stack([np.asarray(res[n], dtype=float) for n in common]) if common else \
        np.zeros((len(t_res), 0))
    left, right = _at(t_res, y_res, t_ref, "left"), _at(t_res, y_res, t_ref, "right")
    # position of each reference row in its group of equal times: first -> left limit, last -> right
    first = np.r_[True, t_ref[1:] != t_ref[:-1]]
    last = np.r_[t_ref[1:] != t_ref[:-1], True]
    single = first & last
    with np.errstate(invalid="ignore"):
        d_left, d_right = np.abs(left - y_ref), np.abs(right - y_ref)
        for d, y in ((d_left, left), (d_right, right)):
            both_nan = np.isnan(y) & np.isnan(y_ref)
            d[both_nan] = 0.0
            d[~np.isfinite(d)] = np.inf
    dev = np.where(single[:, None], np.minimum(d_left, d_right),
                   np.where(first[:, None], d_left, d_right))
    value = np.where(single[:, None], np.where(d_left <= d_right, left, right),
                     np.where(first[:, None], left, right))
    signals = []
    for k, n in enumerate(common):
        t_n = tol[n]
        bound = t_n.atol + t_n.rtol * np.abs(y_ref[:, k])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(bound > 0, dev[:, k] / np.where(bound > 0, bound, 1.0),
                             np.where(dev[:, k] > 0, np.inf, 0.0))
        i = int(np.argmax(ratio))
        signals.append(SignalComparison(n, t_n, float(ratio[i]), float(np.max(dev[:, k])), float(t_ref[i]),
                                        float(value[i, k]), float(y_ref[i, k]), int(np.sum(ratio > 1.0))))
    for n in names:
        if n not in res_names:
            signals.append(SignalComparison(n, tol[n], math.inf, math.inf, math.nan, math.nan, math.nan,
                                            len(t_ref), missing=True))
    signals.sort(key=lambda s: (not s.missing, -s.ratio if not math.isnan(s.ratio) else 0.0))
    return Comparison(signals, t_ref, {n: value[:, k] for k, n in enumerate(common)},
                      {n: y_ref[:, k] for k, n in enumerate(common)},
                      extra=sorted(res_names - set(names)))
