"""C-side benchmarks of the generated FMUs: model-independent harnesses, compiled here.

Three small C programs (package data beside this module), each timing thread
CPU time per communication step and taking the median of repeated runs:

* ``cs_step.c`` drives an FMI 3 Co-Simulation FMU from C as a fast importer
  does (inputs set every step, fmi3DoStep, every requested output read);
* ``rk4_ode.c`` integrates a model's generated ODE kernel with the classical
  Runge-Kutta method of order 4 (the fixed-step baseline);
* ``kernels.c`` calls a model's generated kernels directly, without the
  runtime: the closed-form (or Newton) position solve and the outputs, per
  step at the state the FMU reached (the floor of the FMU's own arithmetic).

:func:`cs_step`, :func:`rk4` and :func:`kernels` compile them (with the C
compiler of the linux64 platform and the FMU's own sources where a model's
kernels are needed) and return :class:`Run` results.
"""

from __future__ import annotations

import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from ..errors import ComputationError
from ..export.fmu.builder import fmi_header_dir

__all__ = ["Run", "cs_step", "rk4", "kernels", "BenchmarkError"]

#: flags of the harnesses (those of the FMU binaries, -O2)
FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-Werror")


class BenchmarkError(ComputationError):
    """A benchmark harness could not be compiled or failed."""


@dataclass
class Run:
    """One timed harness run."""
    ns_per_step: float          #: median thread CPU time per communication step, ns
    final: np.ndarray           #: the recorded values after the last step
    trace: np.ndarray | None    #: time and recorded values after every step (untimed run), or None


def _source(name):
    return Path(str(resources.files("fingersim.benchmark").joinpath(name)))


def _compile(sources, output, include=(), libs=("-lm",)):
    cmd = ["gcc", *FLAGS, f"-I{fmi_header_dir()}", f"-I{_source('bench_clock.h').parent}",
           *(f"-I{d}" for d in include), *map(str, sources), "-o", str(output), *libs]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BenchmarkError("compiling a benchmark harness failed:\n" + " ".join(cmd) + "\n" + proc.stderr[-3000:])
    return output


def _run(cmd, trace):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BenchmarkError(f"{Path(cmd[0]).name} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    lines = proc.stdout.split()
    if not lines or lines[0] != "ns_per_step":
        raise BenchmarkError(f"unexpected output of {Path(cmd[0]).name}: {proc.stdout[:200]!r}")
    data = np.loadtxt(trace, delimiter=",", ndmin=2) if trace is not None else None
    return Run(float(lines[1]), np.array([float(v) for v in lines[2:]]), data)


def _unpack(fmu_path, where):
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(where)
    return Path(where)


def _arguments(pairs):
    out = []
    for key, values in pairs:
        for v in values:
            out += [key, *map(repr, v)] if isinstance(v, tuple) else [key, repr(v)]
    return out


def cs_step(fmu_path, h, steps, repeats=5, inputs=(), outputs=(), settings=(), trace=False):
    """Time the FMI 3 CS FMU ``fmu_path`` stepped from C.

    Parameters
    ----------
    fmu_path : path
        An FMI 3 FMU with a linux64 (x86_64-linux) binary.
    h : float
        Communication step size.
    steps, repeats : int
        Steps per run; timed runs (their median is reported).
    inputs : sequence of (name, amplitude, frequency)
        Inputs set every step to ``amplitude * cos(frequency * t)``.
    outputs : sequence of str
        Variables read every step (default: every output).
    settings : sequence of (name, value)
        Values set in initialization mode (solver settings, parameters).
    trace : bool
        Also record every step (one more, untimed run).

    Returns
    -------
    Run
    """
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = list(outputs) or [v.name for v in md.modelVariables if v.causality == "output"]
    with tempfile.TemporaryDirectory(prefix="fingersim_bench_") as tmp:
        tmp = Path(tmp)
        exe = _compile([_source("cs_step.c")], tmp / "cs_step", libs=("-ldl", "-lm"))
        root = _unpack(fmu_path, tmp / "fmu")
        lib = root / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"
        csv = tmp / "trace.csv"
        args = ([exe, lib, md.instantiationToken, repr(h), steps, repeats, csv if trace else "-"]
                + _arguments([("set", [(vr[n], v) for n, v in settings]),
                              ("input", [(vr[n], a, w) for n, a, w in inputs]),
                              ("out", [vr[n] for n in outputs])]))
        return _run(args, csv if trace else None)


def _model_sources(fmu_path, tmp):
    root = _unpack(fmu_path, tmp / "fmu")
    ident = read_model_description(str(fmu_path)).coSimulation.modelIdentifier
    return root / "sources", [root / "sources" / f"{ident}_kernels.c", root / "sources" / f"{ident}_model.c"]


def rk4(fmu_path, h, steps, substeps, repeats=5, inputs=(), trace=False):
    """Time RK4 with ``substeps`` per step on the generated ODE of the FMU's model.

    ``inputs`` are ``(name, amplitude, frequency)`` as for :func:`cs_step`; the
    recorded values are the states.
    """
    md = read_model_description(str(fmu_path))
    index = {v.name: i for i, v in enumerate(v for v in md.modelVariables if v.causality == "input")}
    with tempfile.TemporaryDirectory(prefix="fingersim_bench_") as tmp:
        tmp = Path(tmp)
        src, units = _model_sources(fmu_path, tmp)
        exe = _compile([_source("rk4_ode.c"), *units], tmp / "rk4_ode", include=[src])
        csv = tmp / "trace.csv"
        args = ([exe, repr(h), steps, substeps, repeats, csv if trace else "-"]
                + _arguments([("input", [(index[n], a, w) for n, a, w in inputs])]))
        return _run(args, csv if trace else None)


def kernels(fmu_path, states, inputs_at, repeats=5):
    """Time the generated kernels alone: per step, the implicit solve (closed form where the
    model has one, else Newton) and the outputs, at given states and inputs.

    Parameters
    ----------
    fmu_path : path
        The FMU whose shipped sources are compiled with the harness.
    states : array (steps, nx)
        The states of each step (e.g. an FMU run's trace).
    inputs_at : array (steps, nu)
        The inputs of each step.

    Returns
    -------
    Run
        ``final`` holds the outputs of the last step; ``trace`` every step's outputs.
    """
    states = np.atleast_2d(np.asarray(states, dtype=float))
    inputs_at = np.atleast_2d(np.asarray(inputs_at, dtype=float))
    with tempfile.TemporaryDirectory(prefix="fingersim_bench_") as tmp:
        tmp = Path(tmp)
        src, units = _model_sources(fmu_path, tmp)
        exe = _compile([_source("kernels.c"), *units], tmp / "kernels", include=[src])
        np.savetxt(tmp / "points.csv", np.hstack([states, inputs_at]), delimiter=",", fmt="%.17g")
        csv = tmp / "trace.csv"
        return _run([exe, tmp / "points.csv", states.shape[1], inputs_at.shape[1], repeats, csv], csv)


def harness_sources():
    """The C sources of the harnesses (for documentation and packaging checks)."""
    return [_source(n) for n in ("cs_step.c", "rk4_ode.c", "kernels.c", "bench_clock.h")]

