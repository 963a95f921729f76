"""The kinematic results of Soriano-Heras, Rubio and Barber (2024), Tables 2-4,
against simulations of the UnderactuatedFinger linkage.

The paper's run turns the crank at constant omega from
:data:`~fingersim.models.linkage.ALPHA0` to
:data:`~fingersim.models.linkage.ALPHA_END` in
:data:`~fingersim.models.linkage.DURATION` s and prints, at five instants,
the positions of points 1, 2, 3 (Table 2, mm), the velocity (Table 3, mm/s)
and the acceleration (Table 4, mm/s^2) of the fingertip. The functions here
run that motion with the CasADi model and with each built FMU, read a
result at the table instants, measure its distance from each table and
derive the paper's further numbers (the tip-speed drop, the crank angle
implied by point 1, the linkage scaled to DIN 33402-2 fingers).

A *result* is what :func:`fingersim.simulate` or
:func:`fingersim.fmurun.run_fmu` returns: a structured array (or a mapping)
with a ``time`` column and the model's outputs in SI units.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from .anthropometry import linkage_scale
from .errors import UserError
from .fmurun import INTERFACES, fmu_path, run_fmu
from .models import linkage
from .simulate import SimulationError, simulate

__all__ = ["POINTS", "TABLE_COLUMNS", "TABLE_UNITS", "ERROR_KEYS", "STEP", "paper_tables", "paper_grid",
           "sample_indices", "table_values", "table_errors", "run_sources", "source_errors",
           "stated_geometry_error", "implied_crank_angles", "tip_speed_drop", "din_scaled_run"]

#: the communication step (and output grid) of the paper's run, s
STEP = 1e-3
#: the coordinates of points 1, 2, 3 (Table 2)
POINTS = ("X1", "Y1", "X2", "Y2", "X3", "Y3")
#: the columns of each table (model outputs of the same names)
TABLE_COLUMNS = {2: POINTS, 3: ("Vx3", "Vy3", "V3"), 4: ("Ax3", "Ay3", "A3")}
#: the paper's unit of each table (the model's are SI: m, m/s, m/s^2)
TABLE_UNITS = {2: "mm", 3: "mm/s", 4: "mm/s2"}
#: the name of the largest absolute error from each table in :func:`table_errors`
ERROR_KEYS = {2: "max_abs_error_table2_mm", 3: "max_abs_error_table3_mm_s", 4: "max_abs_error_table4_mm_s2"}


def paper_tables() -> dict[int, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """Tables 2, 3 and 4 of the paper: ``{number: (times_s, {column: values in paper units})}``."""
    return {n: linkage.paper_table(n) for n in (2, 3, 4)}


def paper_grid(step: float = STEP) -> np.ndarray:
    """The output grid of the paper's run: 0 to :data:`~fingersim.models.linkage.DURATION` s every ``step``."""
    return np.round(np.arange(0.0, linkage.DURATION + step / 2, step), 12)


def sample_indices(result, times: Sequence[float], tol: float = 1e-9) -> list[int]:
    """Row indices of ``result`` at the instants ``times``.

    Parameters
    ----------
    result : structured array or mapping
        A simulation result with a ``time`` column.
    times : sequence of float
        Instants (s) that must be on the result's grid.
    tol : float
        How far (s) the nearest sample may be from each instant.

    Returns
    -------
    list of int

    Raises
    ------
    UserError
        If the result has no sample within ``tol`` of an instant.
    """
    t_res = np.asarray(result["time"])
    idx = [int(np.argmin(np.abs(t_res - t))) for t in times]
    for i, t in zip(idx, times):
        if abs(t_res[i] - t) > tol:
            raise UserError(f"result has no sample at t = {t}")
    return idx


def table_values(result, number: int, times: Sequence[float] | None = None) -> dict[str, np.ndarray]:
    """The columns of Table ``number`` read from ``result`` at the table instants, in paper units.

    Parameters
    ----------
    result : structured array or mapping
        A run of the paper's motion (SI units).
    number : int
        2, 3 or 4.
    times : sequence of float, optional
        The instants (default: those of the table).

    Returns
    -------
    dict
        Column name -> values (mm, mm/s or mm/s^2), one per instant.
    """
    if times is None:
        times = linkage.paper_table(number)[0]
    idx = sample_indices(result, times)
    return {c: np.asarray(result[c])[idx] * 1e3 for c in TABLE_COLUMNS[number]}


def table_errors(result, tables: Mapping | None = None) -> tuple[dict[str, float], dict[int, dict]]:
    """Largest absolute deviation of ``result`` from each of Tables 2-4.

    Parameters
    ----------
    result : structured array or mapping
        A run of the paper's motion (SI units).
    tables : mapping, optional
        :func:`paper_tables` (read if not given).

    Returns
    -------
    errors : dict
        :data:`ERROR_KEYS` name -> largest absolute error over the table's
        columns and instants, in the table's unit.
    values : dict
        Table number -> :func:`table_values` of ``result``.
    """
    tables = paper_tables() if tables is None else tables
    errors, values = {}, {}
    for n in (2, 3, 4):
        times, paper = tables[n]
        ours = table_values(result, n, times)
        errors[ERROR_KEYS[n]] = max(float(np.max(np.abs(ours[c] - paper[c]))) for c in TABLE_COLUMNS[n])
        values[n] = ours
    return errors, values


def run_sources(fmu_dir: str | os.PathLike = "fmu", step: float = STEP, model=None) -> dict[str, np.ndarray]:
    """The paper's run with the CasADi model and with the FMU in each interface.

    Parameters
    ----------
    fmu_dir : str or path-like
        Where the built FMUs are (``fmi2/``, ``fmi3/``).
    step : float
        Output grid and Co-Simulation communication step, s.
    model : Model, optional
        The linkage model (default: :func:`fingersim.models.linkage.build`,
        the identified geometry); its FMU must have been built under its name.

    Returns
    -------
    dict
        ``'CasADi'`` and each label of :data:`fingersim.fmurun.INTERFACES`
        (``'FMI2 CS'`` ...) -> result on the grid :func:`paper_grid`.
    """
    model = linkage.build() if model is None else model
    results = {"CasADi": simulate(model, paper_grid(step))}
    for label, version, iface in INTERFACES:
        results[label] = run_fmu(fmu_path(fmu_dir, model.name, version), iface, linkage.DURATION, step)
    return results


def source_errors(results: Mapping, check_times: Sequence[float], reference: str = "CasADi",
                  tables: Mapping | None = None) -> tuple[dict[str, dict], dict[str, dict]]:
    """Each source's errors from Tables 2-4 and its largest position deviation from the reference.

    Parameters
    ----------
    results : mapping
        Source label -> result (e.g. :func:`run_sources`).
    check_times : sequence of float
        Instants at which the positions are compared with the reference.
    reference : str
        The label of the reference result.
    tables : mapping, optional
        :func:`paper_tables` (read if not given).

    Returns
    -------
    errors : dict
        Label -> :func:`table_errors` plus
        ``'max_abs_deviation_from_casadi_positions_m'`` (m).
    values : dict
        Label -> table number -> :func:`table_values`.
    """
    tables = paper_tables() if tables is None else tables
    ref = results[reference]
    errors, values = {}, {}
    for src, res in results.items():
        errors[src], values[src] = table_errors(res, tables)
        idx = sample_indices(res, check_times)
        dev = max(float(np.max(np.abs(res[c][idx] - ref[c][idx]))) for c in POINTS)
        errors[src]["max_abs_deviation_from_casadi_positions_m"] = dev
    return errors, values


def stated_geometry_error(grid: Sequence[float] | None = None) -> dict:
    """Simulate the dimensions stated in the paper's text and measure them against Table 2.

    Parameters
    ----------
    grid : sequence of float, optional
        Output times, s; must contain the Table 2 instants (default: every
        0.6 s of the paper's run, the Table 2 instants).

    Returns
    -------
    dict
        ``max_abs_error_table2_mm`` (None when the stated linkage cannot be
        assembled), ``failure`` (the simulation's message, or None) and
        ``collinear_triangle`` (whether L12 + L23 = L13: points 1, 2, 3 on a
        line).
    """
    grid = paper_grid()[::600] if grid is None else grid
    sg = linkage.PAPER_STATED_GEOMETRY_MM
    out = {"max_abs_error_table2_mm": None, "failure": None,
           "collinear_triangle": abs(sg["L12"] + sg["L23"] - sg["L13"]) < 1e-12}
    times, paper = linkage.paper_table(2)
    try:
        ours = table_values(simulate(linkage.build(geometry_mm=sg), grid), 2, times)
    except (SimulationError, ValueError) as e:
        out["failure"] = str(e)
        return out
    out["max_abs_error_table2_mm"] = max(float(np.max(np.abs(ours[c] - paper[c]))) for c in POINTS)
    return out


def implied_crank_angles(points_mm: Mapping, geometry_mm: Mapping) -> np.ndarray:
    """The crank angle implied by point 1 at each sample: ``atan2(Y1 - YA, X1 - XA)``, rad.

    Parameters
    ----------
    points_mm : mapping
        ``X1``, ``Y1`` (mm), e.g. the columns of Table 2.
    geometry_mm : mapping
        ``XA``, ``YA`` (mm), e.g. :func:`fingersim.models.linkage.identify_geometry`.

    Returns
    -------
    numpy.ndarray
    """
    return np.arctan2(points_mm["Y1"] - geometry_mm["YA"], points_mm["X1"] - geometry_mm["XA"])


def tip_speed_drop(result) -> dict[str, float]:
    """Tip speed V3 at the start and at the end of a run (mm/s) and its drop in percent of the start.

    The paper reports 16.4 %, from 40.23 to 33.63 mm/s.
    """
    v0, v1 = float(result["V3"][0] * 1e3), float(result["V3"][-1] * 1e3)
    return {"start": v0, "end": v1, "drop_percent": 100 * (v0 - v1) / v0}


def din_scaled_run(sex: str, percentile: float = 50, grid: Sequence[float] | None = None) -> tuple[float, np.ndarray, dict]:
    """The paper's run with the identified linkage scaled to a DIN 33402-2 finger.

    Parameters
    ----------
    sex : {'M', 'F'}
    percentile : float
        The DIN 33402-2 percentile of the middle-finger length.
    grid : sequence of float, optional
        Output times, s (default: :func:`paper_grid`).

    Returns
    -------
    scale : float
        :func:`fingersim.anthropometry.linkage_scale`.
    result : numpy structured array
        The CasADi run of the scaled linkage.
    summary : dict
        ``scale``, ``tip_speed_start_mm_s``, ``tip_speed_end_mm_s``,
        ``tip_path_length_mm`` (length of the path of point 3) and
        ``max_tip_acceleration_mm_s2``.
    """
    s = linkage_scale(sex, percentile)
    r = simulate(linkage.build(scale=s), paper_grid() if grid is None else grid)
    path_len = float(np.sum(np.hypot(np.diff(r["X3"]), np.diff(r["Y3"]))) * 1e3)
    summary = {"scale": s, "tip_speed_start_mm_s": float(r["V3"][0] * 1e3),
               "tip_speed_end_mm_s": float(r["V3"][-1] * 1e3),
               "tip_path_length_mm": path_len,
               "max_tip_acceleration_mm_s2": float(np.max(r["A3"]) * 1e3)}
    return s, r, summary
