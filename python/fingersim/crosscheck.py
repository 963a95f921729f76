"""FMI cross-check bundles of the built FMUs, and importers run against them.

:func:`write_bundle` writes every built FMU with its shipped reference
(:mod:`fingersim.references`) in the layout of the FMI cross-check
repository::

    fmus/<2.0|3.0>/<cs|me>/<platform>/fingersim/<version>/<Model>/
        <Model>.fmu  <Model>_in.csv  <Model>_ref.csv  <Model>_ref.opt  ReadMe.md

one case per FMI version, interface and platform binary in the FMU
(platforms named as in the FMU: ``linux64``, ``win64`` for FMI 2;
``x86_64-linux``, ``x86_64-windows``, ``aarch64-linux`` for FMI 3). The
CSV files follow the cross-check rules (header of plain variable names,
``time`` first); the cross-check rules limit each file to 1 MB, so a
reference that is larger is thinned to every k-th row of the shipped one
(the smallest k that fits; ``ReadMe.md`` says which). ``_ref.opt`` gives
the default experiment (``StartTime``, ``StopTime``, ``StepSize``,
``RelTol``).

:func:`run_importer` runs an importer's command line on each case of a
bundle and compares its output with the reference within the shipped
per-signal tolerances (:func:`fingersim.regression.compare`). The command
is a template with the placeholders ``{fmu}``, ``{inputs}``, ``{options}``,
``{output}``, ``{start}``, ``{stop}``, ``{step}``, ``{rtol}``,
``{interface}`` (``cs``/``me``), ``{fmi_type}``
(``CoSimulation``/``ModelExchange``), ``{model}`` and ``{fmi_version}``;
for example fmpy's command line::

    python -m fmpy simulate {fmu} --interface-type {fmi_type} --input-file {inputs}
        --output-file {output} --output-interval {step} --relative-tolerance {rtol}
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from . import __version__, catalog
from .errors import UserError, did_you_mean
from .fmurun import fmu_path
from .references import reference_files
from .regression import ComparisonInputError, compare, nominal_values, read_result

__all__ = ["Case", "CaseResult", "write_bundle", "bundle_cases", "run_importer", "check_command", "PLACEHOLDERS",
           "MAX_FILE_SIZE"]

#: the cross-check rules' limit of a CSV file
MAX_FILE_SIZE = 1_000_000
#: the placeholders of an importer command
PLACEHOLDERS = ("fmu", "inputs", "options", "output", "start", "stop", "step", "rtol", "interface",
                "fmi_type", "model", "fmi_version")
_TOOL = "fingersim"


@dataclass(frozen=True)
class Case:
    """One cross-check case: a folder ``fmus/<version>/<cs|me>/<platform>/fingersim/<v>/<Model>/``."""

    folder: Path
    model: str
    fmi_version: str
    interface: str
    platform: str

    @property
    def fmu(self):
        """The FMU of the case."""
        return self.folder / f"{self.model}.fmu"

    def file(self, suffix):
        """``<Model><suffix>`` in the case folder."""
        return self.folder / f"{self.model}{suffix}"

    @property
    def label(self):
        """``<version>/<cs|me>/<platform>/<Model>``."""
        return f"{self.fmi_version}/{self.interface}/{self.platform}/{self.model}"


@dataclass
class CaseResult:
    """The outcome of an importer on one case: ``status`` is ``pass``, ``fail`` or ``error``."""

    case: Case
    status: str
    detail: str
    comparison: object = None


def _platforms(fmu):
    with zipfile.ZipFile(fmu) as z:
        return sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2
                       and n.split("/")[1]})


def _write_cross_check_csv(path, arr):
    """A CSV file by the cross-check rules: a header of plain names, ``time`` first, one row per
    sample, numbers as Python prints them (round-trip exact)."""
    names = arr.dtype.names
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in arr.tolist():
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def _thinned(arr, path):
    """Write ``arr`` (every k-th row, the last row kept) so the file stays below the size limit;
    return k."""
    k = 1
    while True:
        idx = np.unique(np.r_[np.arange(0, len(arr), k), len(arr) - 1])
        _write_cross_check_csv(path, arr[idx])
        if path.stat().st_size <= MAX_FILE_SIZE or len(idx) <= 2:
            return k
        k = int(np.ceil(k * path.stat().st_size / (0.95 * MAX_FILE_SIZE)))


def _readme(case, md, k, n_rows, moving_inputs):
    de = md.defaultExperiment
    iface = "Co-Simulation" if case.interface == "cs" else "Model Exchange"
    lines = [f"# {case.model} (FMI {case.fmi_version}, {iface}, {case.platform})", "",
             md.description or "", "",
             f"Exported by fingersim {__version__} from its CasADi model definition (native C, generated).",
             "",
             "## The reference", "",
             f"- `{case.model}_ref.csv`: the default experiment from {de.startTime} s to {de.stopTime} s "
             f"(output interval {de.stepSize} s) simulated by fingersim (fmpy, FMI 3"
             + (" Model Exchange, CVode" if md.modelExchange is not None else " Co-Simulation")
             + f" at relative tolerance {de.tolerance}), every output"
             + (f"; every k-th of its {n_rows} rows, k = {k} (the cross-check limit of 1 MB per file)"
                if k > 1 else "")
             + ".",
             f"- `{case.model}_in.csv`: its inputs (interpolate linearly).",
             f"- `{case.model}_ref.opt`: start time, stop time, step size (the output interval), relative tolerance.",
             "",
             "## Passing", "",
             "fingersim compares each signal at the reference's time points: "
             "|result - reference| <= atol, atol = 1e-4 of the signal's range in the full-resolution reference "
             "(at least 1e-3 of its largest magnitude) "
             "(`fingersim crosscheck --importer` runs an importer on every case and applies these tolerances; "
             "`fingersim compare RESULT.csv REFERENCE.csv` one case).", ""]
    if moving_inputs and md.modelExchange is not None and case.interface == "cs":
        lines += ["## Known importer effect", "",
                  "An importer that reads the outputs at a communication point before it sets that point's "
                  "inputs (fmpy does) records outputs that depend directly on moving inputs one step late; "
                  "with moving inputs that shows as a deviation of one step's change.", ""]
    return "\n".join(lines)


def write_bundle(out, fmu_dir="fmu", models=None, fmi_versions=(2, 3)) -> list:
    """Write the cross-check bundle of the built FMUs into ``out`` (see the module documentation).

    Parameters
    ----------
    out : path-like
        Folder that receives ``fmus/``.
    fmu_dir : path-like
        Folder of the built FMUs (``fmi2/``, ``fmi3/``).
    models : list of str, optional
        Catalog models to include (default all).
    fmi_versions : tuple of int

    Returns
    -------
    list of Case
    """
    names = list(models or catalog.MODELS)
    unknown = [n for n in names if n not in catalog.MODELS]
    if unknown:
        raise catalog.UnknownModelError(f"unknown model {unknown[0]!r}{did_you_mean(unknown[0], catalog.MODELS)}; "
                                        f"known: {', '.join(catalog.MODELS)}")
    fmus = [(n, v, fmu_path(fmu_dir, n, v)) for n in names for v in fmi_versions]   # all exist first
    out = Path(out)
    cases = []
    for name, v, fmu in fmus:
        md = read_model_description(str(fmu))
        ref = reference_files(name)
        reference = read_result(ref.result)
        de = md.defaultExperiment
        for iface, present in (("cs", md.coSimulation), ("me", md.modelExchange)):
            if present is None:
                continue
            for platform in _platforms(fmu):
                folder = out / "fmus" / f"{v}.0" / iface / platform / _TOOL / __version__ / name
                folder.mkdir(parents=True, exist_ok=True)
                case = Case(folder, name, f"{v}.0", iface, platform)
                shutil.copyfile(fmu, case.fmu)
                inputs = read_result(ref.inputs)
                _write_cross_check_csv(case.file("_in.csv"), inputs)
                k = _thinned(reference, case.file("_ref.csv"))
                case.file("_ref.opt").write_text(
                    f"StartTime, {float(de.startTime or 0.0)!r}\nStopTime, {float(de.stopTime)!r}\n"
                    f"StepSize, {float(de.stepSize)!r}\nRelTol, {float(de.tolerance)!r}\n")
                (folder / "ReadMe.md").write_text(_readme(case, md, k, len(reference), len(inputs) > 2))
                cases.append(case)
    return cases


def bundle_cases(out) -> list:
    """The cases of a bundle written by :func:`write_bundle` (every case folder under ``out/fmus``)."""
    root = Path(out) / "fmus"
    cases = []
    for fmu in sorted(root.glob(f"*/*/*/{_TOOL}/*/*/*.fmu")):
        folder = fmu.parent
        rel = folder.relative_to(root).parts
        if fmu.stem == rel[-1]:
            cases.append(Case(folder, rel[-1], rel[0], rel[1], rel[2]))
    return cases


def _expand(template, values):
    if not template.strip():
        raise UserError("the importer command is empty")
    try:
        return [part.format(**{k: str(v) for k, v in values.items()}) for part in shlex.split(template)]
    except (KeyError, IndexError, ValueError) as e:
        raise UserError(f"bad importer command {template!r}: {type(e).__name__} {e} (placeholders: "
                        + ", ".join("{" + p + "}" for p in PLACEHOLDERS) + ")") from None


def check_command(template):
    """Raise a :class:`~fingersim.errors.UserError` if an importer command is empty, not
    quoted properly or names an unknown placeholder."""
    _expand(template, {p: p for p in PLACEHOLDERS})


def _command(template, case, output):
    opts = {}
    for line in case.file("_ref.opt").read_text().splitlines():
        key, _, value = line.partition(",")
        opts[key.strip()] = value.strip()
    values = dict(fmu=case.fmu, inputs=case.file("_in.csv"), options=case.file("_ref.opt"), output=output,
                  start=opts["StartTime"], stop=opts["StopTime"], step=opts["StepSize"], rtol=opts["RelTol"],
                  interface=case.interface,
                  fmi_type="CoSimulation" if case.interface == "cs" else "ModelExchange",
                  model=case.model, fmi_version=case.fmi_version)
    return _expand(template, values)


def run_importer(template, cases, results_dir, timeout=600.0, progress=None, show_command=None) -> list:
    """Run an importer's command on each case and compare its output with the reference.

    Parameters
    ----------
    template : str
        The importer's command line with placeholders (see the module documentation).
    cases : list of Case
    results_dir : path-like
        Where the importer writes ``<label>/<Model>_out.csv`` and its log.
    timeout : float
        Seconds an importer may run on one case.
    progress : callable, optional
        Called with one line per case (its outcome).
    show_command : callable, optional
        Called with the command line of each case before it runs.

    Returns
    -------
    list of CaseResult
    """
    check_command(template)   # a bad command fails before any run
    out = []
    for case in cases:
        res_dir = Path(results_dir) / case.label
        res_dir.mkdir(parents=True, exist_ok=True)
        output = res_dir / f"{case.model}_out.csv"
        if output.exists():
            output.unlink()
        cmd = _command(template, case, output)
        if show_command:
            show_command(" ".join(shlex.quote(c) for c in cmd))
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except FileNotFoundError:
            raise UserError(f"importer {cmd[0]!r} not found") from None
        except subprocess.TimeoutExpired:
            r = CaseResult(case, "error", f"no result within {timeout:g} s")
        else:
            (res_dir / "importer.log").write_text(p.stdout + p.stderr)
            if p.returncode != 0:
                last = (p.stderr.strip() or p.stdout.strip() or "no message").splitlines()[-1]
                r = CaseResult(case, "error", f"importer exit status {p.returncode}: {last}")
            elif not output.is_file():
                r = CaseResult(case, "error", f"the importer wrote no {output.name}")
            else:
                try:
                    c = compare(output, case.file("_ref.csv"), tolerances=reference_files(case.model).tolerances,
                                nominals=nominal_values(case.fmu))
                except ComparisonInputError as e:
                    r = CaseResult(case, "error", str(e))
                else:
                    w = c.signals[0]
                    detail = (f"worst {w.name}: {'missing' if w.missing else f'{w.ratio:.3g} x its tolerance'}"
                              + (f" at t = {w.time:g} s" if not w.missing else ""))
                    r = CaseResult(case, "pass" if c.passed else "fail", detail, c)
        out.append(r)
        if progress:
            progress(f"{r.status.upper():5} {case.label}: {r.detail}")
    return out
