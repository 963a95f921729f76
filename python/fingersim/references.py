"""The regression references shipped with fingersim: one per model of the catalog.

Each model's folder ``fingersim/data/references/<Model>/`` holds

- ``<Model>_ref.csv``: the FMU's default experiment at its full resolution
  (every ``stepSize`` from ``startTime`` to ``stopTime``), every output
  recorded, as fmpy writes it; simulated from the FMI 3 FMU in Model
  Exchange (fmpy's CVode at the experiment's tolerance), or in
  Co-Simulation for the sampled models that have no Model Exchange;
- ``<Model>_in.csv``: the inputs of that run (fmpy interpolates them
  linearly): each input moves from its start value to the middle of its
  range and back as a raised cosine over the experiment when it has a
  finite ``min`` and ``max``, by the excursion of
  :data:`fingersim.catalog.REFERENCE_EXCURSIONS` when the catalog gives one,
  else it keeps its start value;
- ``<Model>_tol.csv``: the tolerance of every signal
  (:func:`fingersim.regression.default_tolerances` of the reference with the
  FMU's nominal values; edit it to tighten or loosen one signal).

One reference serves all four FMUs of a model (FMI 2 and 3, Co-Simulation
and Model Exchange): they agree far within the tolerances, except where an
importer samples outputs differently: fmpy records a Co-Simulation FMU's
outputs at a communication point before it sets that point's inputs, so
outputs that depend directly on moving inputs (FingerInverseDynamics,
HandKinematics) lag the reference by one step there (documented in
``fmu/README.md``).
``fingersim references`` (``make references``) regenerates every
reference from the built FMUs; review the diff before committing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.util import write_csv

from . import catalog
from .errors import did_you_mean
from .fmurun import fmu_path, run_fmu
from .regression import (ComparisonInputError, compare, default_tolerances, nominal_values, read_result,
                         run_fmu_like, write_tolerances)

__all__ = ["REFERENCE_DIR", "ReferenceFiles", "reference_files", "reference_inputs", "write_reference",
           "write_references", "compare_with_reference", "model_of"]

#: the folder of the shipped references (inside the package)
REFERENCE_DIR = Path(__file__).resolve().parent / "data" / "references"

#: the FMI version whose default experiment is the reference (Model Exchange where the FMU has it)
REFERENCE_FMI = 3


@dataclass(frozen=True)
class ReferenceFiles:
    """The three files of one model's reference."""

    model: str
    result: Path
    inputs: Path
    tolerances: Path

    @classmethod
    def under(cls, folder, model):
        """The file names of ``model``'s reference in ``folder/<model>/``."""
        d = Path(folder) / model
        return cls(model, d / f"{model}_ref.csv", d / f"{model}_in.csv", d / f"{model}_tol.csv")

    def files(self):
        """The three paths."""
        return (self.result, self.inputs, self.tolerances)


def reference_files(model, folder=REFERENCE_DIR) -> ReferenceFiles:
    """The reference of a catalog model; raise a :class:`~fingersim.errors.UserError` if the
    name is unknown or the files are missing."""
    if model not in catalog.MODELS:
        raise catalog.UnknownModelError(f"no reference for {model!r}{did_you_mean(model, catalog.MODELS)}; "
                                        f"known: {', '.join(catalog.MODELS)}")
    ref = ReferenceFiles.under(folder, model)
    missing = [p for p in ref.files() if not p.is_file()]
    if missing:
        raise ComparisonInputError(f"{missing[0]} not found: run `fingersim references`")
    return ref


def model_of(fmu) -> str:
    """The model name of an FMU (its ``modelName``)."""
    return read_model_description(str(fmu)).modelName


def reference_inputs(fmu) -> np.ndarray:
    """The input signals of the reference run of an FMU (see the module documentation)."""
    md = read_model_description(str(fmu))
    de = md.defaultExperiment
    t0, t1, step = float(de.startTime or 0.0), float(de.stopTime), float(de.stepSize)
    excursions = catalog.REFERENCE_EXCURSIONS.get(md.modelName, {})
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    unknown = set(excursions) - {v.name for v in inputs}
    if unknown:
        raise ComparisonInputError(f"{md.modelName}: REFERENCE_EXCURSIONS names no input {sorted(unknown)[0]!r}")
    targets = {}
    for v in inputs:
        s = float(v.start)
        lo, hi = (float(v.min) if v.min is not None else -math.inf), (float(v.max) if v.max is not None else math.inf)
        targets[v.name] = (s, 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi)
                           else s + excursions.get(v.name, 0.0))
    moving = any(c != s for s, c in targets.values())
    n = int(round((t1 - t0) / step)) if moving else 1
    t = t0 + (t1 - t0) * np.arange(n + 1) / n
    shape = 0.5 * (1.0 - np.cos(2.0 * np.pi * (t - t0) / (t1 - t0)))
    arr = np.zeros(len(t), dtype=[("time", float)] + [(v.name, float) for v in inputs])
    arr["time"] = t
    for name, (s, c) in targets.items():
        arr[name] = s + (c - s) * shape
    return arr


def write_reference(fmu, folder=REFERENCE_DIR) -> ReferenceFiles:
    """Simulate an FMU's default experiment with :func:`reference_inputs` and write its
    reference, inputs and tolerances into ``folder/<Model>/``."""
    md = read_model_description(str(fmu))
    de = md.defaultExperiment
    ref = ReferenceFiles.under(folder, md.modelName)
    ref.result.parent.mkdir(parents=True, exist_ok=True)
    inputs = reference_inputs(fmu)
    interface = "ModelExchange" if md.modelExchange is not None else "CoSimulation"
    result = run_fmu(fmu, interface, float(de.stopTime), float(de.stepSize), inputs=inputs,
                     rtol=float(de.tolerance) if de.tolerance is not None else 1e-10)
    write_csv(str(ref.inputs), inputs)
    write_csv(str(ref.result), result)
    write_tolerances(ref.tolerances, default_tolerances(result, nominal_values(fmu)))
    return ref


def write_references(fmu_dir="fmu", folder=REFERENCE_DIR, models=None, progress=None) -> list:
    """Write the reference of every catalog model (or of ``models``) from the FMI 3 FMUs built
    in ``fmu_dir``; remove reference folders of models the catalog no longer has."""
    names = list(models or catalog.MODELS)
    fmus = [fmu_path(fmu_dir, n, REFERENCE_FMI) for n in names]   # every FMU exists before any run
    written = []
    for f in fmus:
        written.append(write_reference(f, folder))
        if progress:
            progress(f"wrote {written[-1].result.parent}")
    if models is None and Path(folder).is_dir():
        for d in sorted(Path(folder).iterdir()):
            if d.is_dir() and d.name not in catalog.MODELS:
                for p in d.iterdir():
                    p.unlink()
                d.rmdir()
    return written


def compare_with_reference(fmu, interface=None, start_values=None, folder=REFERENCE_DIR, **kw):
    """Run an FMU like its model's shipped reference (same inputs, time points) and compare.

    Parameters
    ----------
    fmu : path-like
        An FMU of a catalog model (FMI 2 or 3).
    interface : {'CoSimulation', 'ModelExchange'}, optional
        Default Co-Simulation.
    start_values : dict, optional
        Start values of the run (for instance a changed parameter).
    folder : path-like
        Where the references are (default the shipped ones).
    **kw
        Passed to :func:`fingersim.regression.compare` (``rtol``, ``atol``, ``tolerances``).

    Returns
    -------
    fingersim.regression.Comparison
    """
    ref = reference_files(model_of(fmu), folder)
    reference = read_result(ref.result)
    result = run_fmu_like(fmu, reference, inputs=ref.inputs, interface=interface, start_values=start_values)
    kw.setdefault("tolerances", ref.tolerances)
    return compare(result, reference, nominals=nominal_values(fmu), **kw)
