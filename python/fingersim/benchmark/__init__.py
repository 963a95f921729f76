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

:class:`Harness` compiles one of them for an FMU (with gcc, the compiler of the
linux64 binaries, and the FMU's own sources where a model's kernels are needed)
and runs it as often as asked; :func:`cs_step`, :func:`rk4` and :func:`kernels`
are one-off runs. Each returns a :class:`Run`.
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

__all__ = ["Run", "Harness", "cs_step", "rk4", "kernels", "BenchmarkError"]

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


class Harness:
    """A compiled harness of one FMU, kept (with the unpacked FMU) until :meth:`close`.

    ``kind`` is ``"cs_step"``, ``"rk4_ode"`` or ``"kernels"`` (the module text);
    the last two are compiled with the FMU's own generated sources.
    """

    def __init__(self, kind, fmu_path):
        if kind not in ("cs_step", "rk4_ode", "kernels"):
            raise ValueError(f"unknown harness {kind!r}")
        self.kind = kind
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self._tmp = tempfile.TemporaryDirectory(prefix="fingersim_bench_")
        self.dir = Path(self._tmp.name)
        root = _unpack(fmu_path, self.dir / "fmu")
        ident = self.md.coSimulation.modelIdentifier
        self.library = root / "binaries" / "x86_64-linux" / f"{ident}.so"
        src = root / "sources"
        units = [] if kind == "cs_step" else [src / f"{ident}_kernels.c", src / f"{ident}_model.c"]
        self.exe = _compile([_source(kind + ".c"), *units], self.dir / kind, include=[src],
                            libs=("-ldl", "-lm") if kind == "cs_step" else ("-lm",))

    def close(self):
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _inputs_index(self):
        return {v.name: i for i, v in enumerate(v for v in self.md.modelVariables if v.causality == "input")}

    def cs_step(self, h, steps, repeats=5, inputs=(), outputs=(), settings=(), trace=False):
        """Time the FMU's CS step from C (``cs_step`` harness).

        Parameters
        ----------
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
        outputs = list(outputs) or [v.name for v in self.md.modelVariables if v.causality == "output"]
        csv = self.dir / "trace.csv"
        args = ([self.exe, self.library, self.md.instantiationToken, repr(h), steps, repeats,
                 csv if trace else "-"]
                + _arguments([("set", [(self.vr[n], v) for n, v in settings]),
                              ("input", [(self.vr[n], a, w) for n, a, w in inputs]),
                              ("out", [self.vr[n] for n in outputs])]))
        return _run(args, csv if trace else None)

    def rk4(self, h, steps, substeps, repeats=5, inputs=(), trace=False):
        """Time RK4 with ``substeps`` per step on the generated ODE (``rk4_ode`` harness);
        ``inputs`` as for :meth:`cs_step`; the recorded values are the states."""
        index = self._inputs_index()
        csv = self.dir / "trace.csv"
        args = ([self.exe, repr(h), steps, substeps, repeats, csv if trace else "-"]
                + _arguments([("input", [(index[n], a, w) for n, a, w in inputs])]))
        return _run(args, csv if trace else None)

    def kernels(self, states, inputs_at, repeats=5):
        """Time the generated kernels alone (``kernels`` harness): per point the implicit
        solve (closed form where the model has one, else Newton) and the outputs.

        ``states`` (points x nx) and ``inputs_at`` (points x nu) give the points; the
        returned :class:`Run` holds the last point's outputs and every point's in ``trace``.
        """
        states = np.atleast_2d(np.asarray(states, dtype=float))
        inputs_at = np.atleast_2d(np.asarray(inputs_at, dtype=float))
        np.savetxt(self.dir / "points.csv", np.hstack([states, inputs_at]), delimiter=",", fmt="%.17g")
        csv = self.dir / "trace.csv"
        return _run([self.exe, self.dir / "points.csv", states.shape[1], inputs_at.shape[1], repeats, csv],
                    csv)


def cs_step(fmu_path, *args, **kw):
    """One :meth:`Harness.cs_step` run of a fresh harness."""
    with Harness("cs_step", fmu_path) as hn:
        return hn.cs_step(*args, **kw)


def rk4(fmu_path, *args, **kw):
    """One :meth:`Harness.rk4` run of a fresh harness."""
    with Harness("rk4_ode", fmu_path) as hn:
        return hn.rk4(*args, **kw)


def kernels(fmu_path, *args, **kw):
    """One :meth:`Harness.kernels` run of a fresh harness."""
    with Harness("kernels", fmu_path) as hn:
        return hn.kernels(*args, **kw)


def harness_sources():
    """The C sources of the harnesses (for documentation and packaging checks)."""
    return [_source(n) for n in ("cs_step.c", "rk4_ode.c", "kernels.c", "bench_clock.h")]

