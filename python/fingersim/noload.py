"""The no-load test of Chen Chen et al. (2013), Section 6, Tables 9-10.

Motion law (paper, Section 6): every joint follows

    theta_j(t) = (D_j / 2) (cos(w t) - 1),      D = (85, 105, 70) deg

(MCP, PIP, DIP; flexion negative), starting from the extended finger,
flexing to the fist (theta = -D at w t = pi) and extending again
(w t = 2 pi). The paper writes ``cos(pi t / t1)`` with
``t1 = 10 s / N`` ("the period of each cycle"), N = flexion-extension
cycles counted in 10 s, and ``omega_max = pi D / (2 t1)``. Those three
statements are inconsistent; the two readings are

* reading ``'A'`` (the formula as printed): ``w = pi / t1`` with
  ``t1 = 10/N``. Then t1 is the half period (one flexion OR one extension)
  and the law makes N/2 full cycles in 10 s; ``omega_max = pi D N / 20``.
* reading ``'B'`` (t1 is the period, as the text says): one full
  flexion-extension cycle lasts ``t1 = 10/N``, i.e. ``w = 2 pi / t1``
  (the printed ``cos(pi t/t1)`` then needs t1 = 5/N, the half period);
  ``omega_max = pi D N / 10``.

Reading B reproduces Table 9's omega max to all printed digits (see
:func:`table9`). For Table 10 and the powers the paper is ambiguous on the
measure of a time-varying torque; :func:`fraction_candidates` and
:func:`power_candidates` compute the candidates and :func:`compare_with_paper`
reports the distance of each to the published numbers.

Findings (men, N = 26.1, Table 11 parameters, g = 9.81 m/s^2):

* Table 9 omega max: reading B, errors below 5e-4 rad/s (printed rounding);
  reading A gives exactly half.
* Table 10: reading A with ``instant_sum`` (cycle mean of the instantaneous
  ``|C_x| / (|C_k| + |C_c| + |C_d|)``) is the closest candidate, within
  1.6 percentage points: f_k 36.74 37.14 37.22 (paper 38.05 38.48 38.58),
  f_c 59.21 62.14 62.50 (57.58 60.59 61), f_d 4.05 0.72 0.28 (4.37 0.93
  0.42). With g = 0 the MCP f_d drops to 2.58 %, so the paper did include
  gravity. Every reading-B candidate misses by more than 8 points.
* Powers: reading A; the mean power is the cycle mean of the net
  ``sum_j P_j`` (= the damping loss) 1.334 W (paper 1.3), the maximum
  joint powers max_t P_j 1.254 1.955 0.869 W (paper 1.24 1.94 0.86;
  with the women's N = 26: 1.246 1.943 0.863). Reading B gives 5.33 W and
  4.09 6.40 2.85 W.

So the paper computed Table 9 with t1 = 10/N as the full period but ran
its inverse dynamics with the law as printed (t1 = 10/N as the half
period, i.e. half the measured speed).

All functions are pure (no file I/O); angles in rad, torques in N m,
powers in W inside, the published numbers in their units (rad/s, %, W).
"""

from __future__ import annotations

import math

import numpy as np

from .data import read_table
from .models.finger_dynamics import JOINTS, build_inverse_dynamics
from .errors import UserError

__all__ = ["RANGES_DEG", "READINGS", "angular_frequency", "period", "motion_law", "motion_signal", "omega_max",
           "table9", "inverse_dynamics_along_law", "fraction_candidates", "power_candidates",
           "published", "compare_with_paper", "torque_peaks", "CYCLES_MEN", "CYCLES_WOMEN", "ReadingError",
           "sex_difference", "TABLE9_PRINTED", "HASSER_UNIT_ASSUMED", "HASSER_UNIT_NOTE",
           "TABLE9_FREQ_HZ", "table9_population", "reading_per_number", "TEST_DURATION"]

#: flexion ranges of the index finger in the no-load test (Section 6), deg
RANGES_DEG = {"mcp": 85.0, "pip": 105.0, "dip": 70.0}
#: the two readings of t1
READINGS = ("A", "B")
#: duration of the test, s
TEST_DURATION = 10.0
#: mean cycles in 10 s (Table 9)
CYCLES_MEN = 26.1
CYCLES_WOMEN = 26.0


class ReadingError(UserError, ValueError):
    """An unknown reading of t1 was requested (neither 'A' nor 'B')."""


def _check_reading(reading):
    if reading not in READINGS:
        raise ReadingError(f"reading must be 'A' or 'B', not {reading!r}")


def angular_frequency(cycles, reading):
    """The w of ``theta = (D/2)(cos(w t) - 1)``, rad/s.

    Parameters
    ----------
    cycles : float
        Flexion-extension cycles counted in 10 s (N).
    reading : {'A', 'B'}
        ``'A'``: w = pi / t1, t1 = 10/N (the printed law);
        ``'B'``: w = 2 pi / t1, t1 = 10/N is the full period.
    """
    _check_reading(reading)
    if not cycles > 0:
        raise ValueError(f"cycles must be positive, not {cycles}")
    t1 = TEST_DURATION / cycles
    return math.pi / t1 if reading == "A" else 2.0 * math.pi / t1


def period(cycles, reading):
    """Duration of one full flexion-extension cycle of the motion law, s."""
    return 2.0 * math.pi / angular_frequency(cycles, reading)


def motion_law(t, cycles, reading, ranges_deg=None):
    """Angles, rates and accelerations of the motion law.

    Parameters
    ----------
    t : array_like
        Times, s.
    cycles : float
        N, cycles in 10 s.
    reading : {'A', 'B'}
    ranges_deg : dict, optional
        D per joint (deg), default :data:`RANGES_DEG`.

    Returns
    -------
    theta, omega, domega : ndarray, shape (3, len(t))
        rad, rad/s, rad/s^2 for MCP, PIP, DIP.
    """
    w = angular_frequency(cycles, reading)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    D = np.radians([(ranges_deg or RANGES_DEG)[j] for j in JOINTS])[:, None]
    c, s = np.cos(w * t)[None, :], np.sin(w * t)[None, :]
    return 0.5 * D * (c - 1.0), -0.5 * D * w * s, -0.5 * D * w ** 2 * c


def motion_signal(t, cycles, reading, ranges_deg=None):
    """The motion law as an input signal of FingerInverseDynamics (e.g. for ``fmpy.simulate_fmu``).

    Returns
    -------
    numpy.ndarray
        Structured array with ``time`` and ``theta_<j>``, ``omega_<j>``,
        ``domega_<j>`` for the joints mcp, pip, dip (rad, rad/s, rad/s2).
    """
    th, om, dom = motion_law(t, cycles, reading, ranges_deg)
    names = [f"{q}_{j}" for q in ("theta", "omega", "domega") for j in JOINTS]
    sig = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    sig["time"] = t
    for i, j in enumerate(JOINTS):
        sig["theta_" + j], sig["omega_" + j], sig["domega_" + j] = th[i], om[i], dom[i]
    return sig


def omega_max(cycles, reading, ranges_deg=None):
    """Peak joint rate ``D w / 2`` per joint, rad/s (dict)."""
    w = angular_frequency(cycles, reading)
    return {j: math.radians((ranges_deg or RANGES_DEG)[j]) * w / 2.0 for j in JOINTS}


def published():
    """The published numbers of Section 6 as a dict ``{quantity: {joint or '': value}}``."""
    out = {}
    for r in read_table("noload_results"):
        out.setdefault(r["quantity"], {})[r["joint"] if isinstance(r["joint"], str) else ""] = r["value"]
    return out


def table9():
    """omega max of both readings for men (26.1) and women (26) against Table 9.

    Returns
    -------
    dict
        ``{sex: {reading: {joint: {'model', 'paper', 'error'}}}}`` in rad/s.
    """
    pub = published()
    out = {}
    for sex, n in (("men", CYCLES_MEN), ("women", CYCLES_WOMEN)):
        out[sex] = {}
        for rd in READINGS:
            om = omega_max(n, rd)
            out[sex][rd] = {j: {"model": om[j], "paper": pub["omega_max_" + sex][j],
                                "error": om[j] - pub["omega_max_" + sex][j]} for j in JOINTS}
    return out


#: the average frequencies Table 9 prints (Hz)
TABLE9_FREQ_HZ = {"men": 2.61, "women": 2.6}


def table9_population(reading_for_statistics: str = "B") -> tuple[list[dict], dict]:
    """The Table 9 population: omega max of every subject, and the statistics of each sex.

    Parameters
    ----------
    reading_for_statistics : {'A', 'B'}
        The reading of t1 whose omega max enters the population statistics
        (B reproduces Table 9).

    Returns
    -------
    subjects : list of dict
        One row per subject of ``data/noload_cycles.csv``: ``sex`` ('men',
        'women'), ``subject``, ``cycles_in_10_s``, ``freq_Hz`` and
        ``omega_max_<joint>_<reading>_rad_s`` for both readings.
    population : dict
        ``{'men' | 'women': {...}}``: number of subjects, mean, sample
        standard deviation (ddof = 1), min and max of the cycle counts, the
        mean frequency, the mean and standard deviation of omega max per
        joint (rad/s), and the printed values under ``'paper'``.
    """
    _check_reading(reading_for_statistics)
    pub = published()
    subjects = read_table("noload_cycles")
    rows, population = [], {}
    for sex, code in (("men", "M"), ("women", "F")):
        mine = [s for s in subjects if s["sex"] == code]
        n = np.array([s["cycles_in_10_s"] for s in mine], dtype=float)
        om = {j: np.array([omega_max(x, reading_for_statistics)[j] for x in n]) for j in JOINTS}
        for s in mine:
            row = {"sex": sex, "subject": s["subject"], "cycles_in_10_s": float(s["cycles_in_10_s"]),
                   "freq_Hz": s["cycles_in_10_s"] / TEST_DURATION}
            for rd in READINGS:
                o = omega_max(s["cycles_in_10_s"], rd)
                row.update({f"omega_max_{j}_{rd}_rad_s": o[j] for j in JOINTS})
            rows.append(row)
        population[sex] = {
            "subjects": int(len(n)), "cycles_mean": float(n.mean()), "cycles_sd": float(n.std(ddof=1)),
            "cycles_min": float(n.min()), "cycles_max": float(n.max()),
            "freq_Hz_mean": float(n.mean() / TEST_DURATION),
            "omega_max_mean_rad_s": {j: float(om[j].mean()) for j in JOINTS},
            "omega_max_sd_rad_s": {j: float(om[j].std(ddof=1)) for j in JOINTS},
            "paper": {"cycles_mean": pub[f"mean_cycles_{sex}"][""], "cycles_sd": pub[f"sd_cycles_{sex}"][""],
                      "freq_Hz": TABLE9_FREQ_HZ[sex]}}
    return rows, population


def reading_per_number(t9: dict | None = None, comparison: dict | None = None) -> dict[str, str]:
    """Which reading of t1 reproduces each published number, decided by the distances.

    Parameters
    ----------
    t9 : dict, optional
        :func:`table9` (computed if not given).
    comparison : dict, optional
        :func:`compare_with_paper` (computed for the men if not given).

    Returns
    -------
    dict
        ``table9_omega_max``, ``table10_fractions``, ``mean_power``,
        ``max_joint_power`` -> ``'A'`` or ``'B'``: the reading with the
        smaller largest distance (for the fractions and powers, each
        reading's closest candidate definition).
    """
    t9 = table9() if t9 is None else t9
    cmp = compare_with_paper() if comparison is None else comparison
    best = cmp["best"]
    out = {}
    om_err = {rd: max(abs(t9[s][rd][j]["error"]) for s in ("men", "women") for j in JOINTS) for rd in READINGS}
    out["table9_omega_max"] = min(om_err, key=om_err.get)
    fr_err = {rd: cmp[rd]["fractions"][best[rd]["fractions"]]["max_abs_error_pct_points"] for rd in READINGS}
    out["table10_fractions"] = min(fr_err, key=fr_err.get)
    pm_err = {rd: abs(cmp[rd]["power_mean"][best[rd]["power_mean"]]["error"]) for rd in READINGS}
    out["mean_power"] = min(pm_err, key=pm_err.get)
    px_err = {rd: max(abs(v["error"]) for v in cmp[rd]["power_max"][best[rd]["power_max"]].values())
              for rd in READINGS}
    out["max_joint_power"] = min(px_err, key=px_err.get)
    return out


def _inverse_function(params):
    m = build_inverse_dynamics(params)
    fun = m.functions()["out"]
    p = np.array(m.defaults()["p"], dtype=float)
    names = [v.name for v in m.outputs]
    u_names = [v.name for v in m.inputs]
    return fun, p, names, u_names


def inverse_dynamics_along_law(cycles=CYCLES_MEN, reading="B", params=None, samples=4000,
                               ranges_deg=None):
    """Muscle torques and their parts along one cycle of the motion law.

    Evaluates the CasADi FingerInverseDynamics model on a uniform grid of
    ``samples`` points covering one period (end point excluded, so means
    over the samples are exact cycle means of trigonometric polynomials).

    Returns
    -------
    dict
        ``t`` (s), ``theta omega domega`` (3 x n), and for each joint
        ``tau_<j> tau_k_<j> tau_c_<j> tau_d_<j> P_<j>`` (N m, W); also
        ``period`` (s) and ``w`` (rad/s).
    """
    T = period(cycles, reading)
    t = np.arange(samples) * (T / samples)
    th, om, dom = motion_law(t, cycles, reading, ranges_deg)
    fun, p, names, u_names = _inverse_function(params)
    vals = {"theta": th, "omega": om, "domega": dom}
    U = np.vstack([vals[n.split("_")[0]][JOINTS.index(n.split("_")[1])] for n in u_names])
    Y = np.array(fun.map(samples)(np.zeros((1, samples)), np.zeros((0, samples)), U,
                                  np.repeat(p[:, None], samples, axis=1), np.zeros((0, samples)),
                                  np.zeros((0, samples))))
    out = {"t": t, "theta": th, "omega": om, "domega": dom, "period": T,
           "w": angular_frequency(cycles, reading)}
    for i, n in enumerate(names):
        out[n] = Y[i]
    return out


def _measures(x):
    a = np.abs(x)
    return {"peak": a.max(), "mean_abs": a.mean(), "rms": math.sqrt(np.mean(x ** 2))}


def fraction_candidates(res):
    """Candidate definitions of Table 10's f_k, f_c, f_d (percent).

    The paper defines ``f_kj = |C_kj| / |C_mj|`` without saying how the
    time-varying torques are measured. Its printed fractions add up to
    100 % in every column, so the denominator behaves like
    ``|C_k| + |C_c| + |C_d|`` rather than ``|C_k + C_c + C_d|``. Candidates:

    * ``<measure>_total``: ``mu(C_x) / mu(C_m)`` with mu = peak, mean of
      absolute value or RMS over a cycle, and C_m the total torque;
    * ``<measure>_sum``: ``mu(C_x) / (mu(C_k) + mu(C_c) + mu(C_d))``
      (fractions sum to 100 %);
    * ``instant_sum``: cycle mean of the instantaneous
      ``|C_x| / (|C_k| + |C_c| + |C_d|)`` (sums to 100 %).

    (The cycle mean of the instantaneous ``|C_x|/|C_m|`` is not finite:
    C_m crosses zero with nonzero slope, so it is not a candidate.)

    Returns
    -------
    dict
        ``{candidate: {'f_k'|'f_c'|'f_d': {joint: percent}}}``
    """
    out = {}
    for meas in ("peak", "mean_abs", "rms"):
        tot, sm = {"f_k": {}, "f_c": {}, "f_d": {}}, {"f_k": {}, "f_c": {}, "f_d": {}}
        for j in JOINTS:
            mu = {x: _measures(res[f"tau_{x}_{j}"])[meas] for x in "kcd"}
            mu_m = _measures(res["tau_" + j])[meas]
            s = mu["k"] + mu["c"] + mu["d"]
            for x in "kcd":
                tot["f_" + x][j] = 100.0 * mu[x] / mu_m
                sm["f_" + x][j] = 100.0 * mu[x] / s
        out[meas + "_total"] = tot
        out[meas + "_sum"] = sm
    inst = {"f_k": {}, "f_c": {}, "f_d": {}}
    for j in JOINTS:
        a = {x: np.abs(res[f"tau_{x}_{j}"]) for x in "kcd"}
        s = a["k"] + a["c"] + a["d"]
        ok = s > 0
        for x in "kcd":
            inst["f_" + x][j] = 100.0 * float(np.mean(a[x][ok] / s[ok]))
    out["instant_sum"] = inst
    return out


def power_candidates(res):
    """Candidate definitions of the mean power and the maximum joint powers (W).

    Mean power (the paper's 1.3 W "associated with the opening and closing"):

    * ``mean_abs_sum``: cycle mean of ``sum_j |P_j|``;
    * ``mean_pos_sum``: cycle mean of ``sum_j max(P_j, 0)`` (work the
      muscles deliver, no recovery);
    * ``mean_net_sum``: cycle mean of ``sum_j P_j`` (net, = dissipated);
    * ``mean_abs_total``: cycle mean of ``|sum_j P_j|``.

    Maximum joint power (the paper's MCP 1.24, PIP 1.94, DIP 0.86 W):

    * ``max_P``: max over the cycle of P_j;
    * ``max_abs_P``: max of |P_j|.

    Returns
    -------
    dict
        ``{'mean': {candidate: W}, 'max': {candidate: {joint: W}}}``
    """
    P = np.vstack([res["P_" + j] for j in JOINTS])
    mean = {"mean_abs_sum": float(np.mean(np.abs(P).sum(axis=0))),
            "mean_pos_sum": float(np.mean(np.clip(P, 0, None).sum(axis=0))),
            "mean_net_sum": float(np.mean(P.sum(axis=0))),
            "mean_abs_total": float(np.mean(np.abs(P.sum(axis=0))))}
    mx = {"max_P": {j: float(P[i].max()) for i, j in enumerate(JOINTS)},
          "max_abs_P": {j: float(np.abs(P[i]).max()) for i, j in enumerate(JOINTS)}}
    return {"mean": mean, "max": mx}


def torque_peaks(res):
    """Peak |muscle torque| per joint (N m) and the cycle mean of |tau_mcp|."""
    return {"peak": {j: float(np.abs(res["tau_" + j]).max()) for j in JOINTS},
            "mean_abs": {j: float(np.abs(res["tau_" + j]).mean()) for j in JOINTS}}


def compare_with_paper(cycles=CYCLES_MEN, params=None, samples=4000):
    """All candidates of both readings beside the published Table 10 and powers.

    Returns
    -------
    dict
        ``{reading: {'fractions': {candidate: {'values', 'max_abs_error_pct_points',
        'rms_error_pct_points'}}, 'power_mean': {candidate: {'value', 'paper', 'error'}},
        'power_max': {candidate: {joint: {'value', 'paper', 'error'}}},
        'torque': {...}}}`` plus ``'best'`` naming the closest fraction and
        power candidates per reading.
    """
    pub = published()
    out = {}
    for rd in READINGS:
        res = inverse_dynamics_along_law(cycles, rd, params, samples)
        fr = fraction_candidates(res)
        frc = {}
        for name, vals in fr.items():
            errs = [vals[f][j] - pub[f][j] for f in ("f_k", "f_c", "f_d") for j in JOINTS]
            frc[name] = {"values": vals, "max_abs_error_pct_points": float(np.max(np.abs(errs))),
                         "rms_error_pct_points": float(np.sqrt(np.mean(np.square(errs))))}
        pw = power_candidates(res)
        pm = {k: {"value": v, "paper": pub["mean_power"][""], "error": v - pub["mean_power"][""]}
              for k, v in pw["mean"].items()}
        px = {k: {j: {"value": v[j], "paper": pub["max_power"][j], "error": v[j] - pub["max_power"][j]}
                  for j in JOINTS} for k, v in pw["max"].items()}
        tq = torque_peaks(res)
        tq_cmp = {j: {"peak_N_mm": 1e3 * tq["peak"][j], "hasser_limit_N_mm": pub["hasser_max_torque"][j]}
                  for j in JOINTS}
        out[rd] = {"fractions": frc, "power_mean": pm, "power_max": px, "torque": tq_cmp,
                   "mean_abs_tau_mcp_N_mm": 1e3 * tq["mean_abs"]["mcp"],
                   "period_s": res["period"]}
    best = {}
    for rd in READINGS:
        f = min(out[rd]["fractions"], key=lambda k: out[rd]["fractions"][k]["max_abs_error_pct_points"])
        pm = min(out[rd]["power_mean"], key=lambda k: abs(out[rd]["power_mean"][k]["error"]))
        px = min(out[rd]["power_max"],
                 key=lambda k: max(abs(v["error"]) for v in out[rd]["power_max"][k].values()))
        best[rd] = {"fractions": f, "power_mean": pm, "power_max": px}
    out["best"] = best
    return out


#: the paper's Table 9 cycle statistics (mean, st. dev.), for the check in :func:`sex_difference`
TABLE9_PRINTED = {"M": (26.1, 3.843), "F": (26.0, 4.784)}


def sex_difference(alpha=0.05):
    """Welch's t test of the Table 9 cycle counts, men against women.

    Checks the paper's "There are no significant differences between the
    male and the female subjects" (Section 6). Every omega max of Table 9 is
    proportional to the cycle count (the same factor for both sexes), so the
    test on the counts is the test on each joint's omega max. Returns the
    sample means and standard deviations (ddof = 1, the convention that
    reproduces the printed 3.843 and 4.784), Welch's t statistic, its
    Welch-Satterthwaite degrees of freedom, the two-sided p value and
    whether p >= ``alpha`` (no significant difference at that level).
    """
    # deferred: scipy.stats takes about a second to import and only this check needs it
    from scipy import stats

    rows = read_table("noload_cycles")
    x = {s: np.array([float(r["cycles_in_10_s"]) for r in rows if r["sex"] == s]) for s in ("M", "F")}
    res = stats.ttest_ind(x["M"], x["F"], equal_var=False)
    vm, vf = (float(np.var(x[s], ddof=1)) / len(x[s]) for s in ("M", "F"))
    dof = (vm + vf) ** 2 / (vm ** 2 / (len(x["M"]) - 1) + vf ** 2 / (len(x["F"]) - 1))
    return {"n": {s: int(len(x[s])) for s in x}, "mean": {s: float(np.mean(x[s])) for s in x},
            "sd": {s: float(np.std(x[s], ddof=1)) for s in x}, "printed": dict(TABLE9_PRINTED),
            "t": float(res.statistic), "dof": float(dof), "p": float(res.pvalue), "alpha": alpha,
            "no_significant_difference": bool(res.pvalue >= alpha)}


#: unit assumed for Hasser's maximum torques (the paper prints them without one)
HASSER_UNIT_ASSUMED = "N mm"
HASSER_UNIT_NOTE = ("The paper prints Hasser's maximum torques as C_m,max = [4630 2280 775]^T without a unit; "
                    "N mm is assumed here (the paper states its other torques, e.g. Deshpande's 100.8 and "
                    "194.9, in Nmm; read as N m they would be about a thousand times any finger's strength).")
