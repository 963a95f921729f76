"""The one runner of the studies: results folders, ``metrics.json``, ``report.md``, atomic writes.

A study is a module of :mod:`fingersim.studies` with a function
``main(out_dir, fmu_dir="fmu", **options)`` that writes its CSV files and
figures into ``out_dir`` and returns a :class:`StudyResult` (the metrics and
the report text). :func:`run_study` gives it a fresh staging folder next to
the destination, writes ``metrics.json`` and ``report.md`` from the result,
and only then replaces the destination with the staging folder (one rename),
so a study that fails leaves no half-written folder: the previous results,
if any, stay as they were.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np

from .errors import UnknownNameError

__all__ = ["STUDIES", "StudyResult", "UnknownStudyError", "load_study", "run_study", "write_json"]

# the studies draw into files only: no display is needed (or wanted) where they run
matplotlib.use("Agg")

#: the studies, in the order ``fingersim study all`` runs them
STUDIES = ("linkage_kinematics", "finger_dynamics", "hand_kinematics", "prosthetic_velocity_control",
           "prosthetic_grasp",
           "exoskeleton_velocity_control", "population_sweep", "fmu_benchmark")


class UnknownStudyError(UnknownNameError):
    """A study name that fingersim does not have."""

    kind = "study"


@dataclass
class StudyResult:
    """What a study's ``main`` returns: the metrics (JSON-able) and the Markdown report.

    ``files`` lists the further files the study wrote into its folder
    (relative names; informative, the runner keeps whatever is there).
    """

    metrics: dict
    report: str
    files: list = field(default_factory=list)


def load_study(name: str):
    """The module ``fingersim.studies.<name>``.

    Raises
    ------
    UnknownStudyError
        If ``name`` is not one of :data:`STUDIES`.
    """
    if name not in STUDIES:
        raise UnknownStudyError.of(name, STUDIES + ("all",))
    return importlib.import_module(f"fingersim.studies.{name}")


def _json_default(o):
    if isinstance(o, (np.bool_, np.integer, np.floating)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def write_json(path, data) -> None:
    """``data`` as indented JSON (the format of every ``metrics.json``; numpy values as numbers)."""
    Path(path).write_text(json.dumps(data, indent=2, default=_json_default))


def run_study(name: str, out_dir: str | os.PathLike, fmu_dir: str | os.PathLike = "fmu", **options) -> StudyResult:
    """Run the study ``name`` into the folder ``out_dir`` (replaced only if the study succeeds).

    Parameters
    ----------
    name : str
        One of :data:`STUDIES`.
    out_dir : str or path-like
        The results folder of the study (e.g. ``results/<name>``); its parent
        is created if needed.
    fmu_dir : str or path-like
        Where the built FMUs are (``fmu/fmi2``, ``fmu/fmi3``).
    **options
        Passed to the study's ``main`` (e.g. fewer cycles for a quick run).

    Returns
    -------
    StudyResult
    """
    mod = load_study(name)
    dest = Path(out_dir)
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}.partial-", dir=dest.parent))
    try:
        result = mod.main(staging, fmu_dir=fmu_dir, **options)
        if not isinstance(result, StudyResult):
            raise TypeError(f"study {name}: main() returned {type(result).__name__}, not a StudyResult")
        write_json(staging / "metrics.json", result.metrics)
        (staging / "report.md").write_text(result.report)
        _replace(staging, dest)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return result


def _replace(staging: Path, dest: Path) -> None:
    """Put ``staging`` at ``dest``: the old folder moves aside first and goes only after the rename."""
    old = None
    if dest.exists() or dest.is_symlink():
        old = dest.with_name(f".{dest.name}.old-{os.getpid()}-{time.monotonic_ns()}")
        dest.rename(old)
    try:
        staging.rename(dest)
    except BaseException:
        if old is not None:
            old.rename(dest)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
