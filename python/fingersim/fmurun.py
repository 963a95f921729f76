"""Run a built FMU through fmpy (thin wrapper used by the studies and tests)."""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from .errors import UserError

__all__ = ["run_fmu", "fmu_path", "captured_output", "INTERFACES", "FmuNotFoundError"]

#: the C library (its fflush), for flushing native output before a capture ends
_LIBC = ctypes.CDLL(None)

#: the four ways every FMU is run: (label, FMI version, fmpy interface type)
INTERFACES = (("FMI2 CS", 2, "CoSimulation"), ("FMI2 ME", 2, "ModelExchange"),
              ("FMI3 CS", 3, "CoSimulation"), ("FMI3 ME", 3, "ModelExchange"))


class FmuNotFoundError(UserError, FileNotFoundError):
    """The FMU has not been built."""


def fmu_path(fmu_dir, model_name, fmi_version):
    """Path of a built FMU; raise :class:`FmuNotFoundError` with a hint if missing.

    The hint tells the likely mistake: a folder that does not exist, a folder given one level
    too deep (``fmu/fmi3`` for ``fmu``) or without ``fmi2/``/``fmi3/``, an FMI version not built.
    """
    d = Path(fmu_dir)
    p = d / f"fmi{fmi_version}" / f"{model_name}.fmu"
    if p.is_file():
        return p
    other = 5 - int(fmi_version)
    if not d.is_dir():
        hint = f"the folder {d} does not exist: run `fingersim build` first (its --out is the --fmu-dir here)"
    elif (d / f"{model_name}.fmu").is_file() or (d.name in ("fmi2", "fmi3") and any(d.glob("*.fmu"))):
        hint = (f"{d} holds the FMUs themselves: give the folder above it ({d.parent}), "
                "the one `fingersim build --out` wrote")
    elif not (d / "fmi2").is_dir() and not (d / "fmi3").is_dir():
        hint = (f"{d} has no fmi2/ or fmi3/ folder: give the folder `fingersim build --out` wrote "
                "(default fmu), or run `fingersim build` first")
    elif (d / f"fmi{other}" / f"{model_name}.fmu").is_file():
        hint = (f"{model_name} is built for FMI {other} only: run `fingersim build --fmi {fmi_version} "
                f"--model {model_name}`")
    else:
        hint = f"run `fingersim build` first (or `fingersim build --model {model_name}`)"
    raise FmuNotFoundError(f"{p} not found: {hint}")


@contextlib.contextmanager
def captured_output():
    """Capture what is written to stdout and stderr inside the block, by Python code (fmpy's
    logger) and by native code (an FMU's binary, SUNDIALS' CVode inside fmpy, which print to the
    file descriptors directly); yields a list that receives the lines when the block ends.

    For runs whose messages are expected (a solver failure that a study demonstrates and reports):
    they go into the caller's report instead of the terminal.
    """
    lines = []
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            with contextlib.redirect_stdout(io.StringIO()) as py_out, contextlib.redirect_stderr(py_out):
                try:
                    yield lines
                finally:
                    _LIBC.fflush(None)   # C stdio buffers of the native code
            text = py_out.getvalue()
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            native = tmp.read().decode("utf-8", "replace")
        lines.extend(ln for ln in (text + native).splitlines() if ln.strip())


def run_fmu(path, interface, stop_time, step, start_values=None, inputs=None, rtol=1e-10,
            output=None):
    """Simulate an FMU with fmpy from 0 to ``stop_time``.

    Parameters
    ----------
    path : path-like
    interface : {'CoSimulation', 'ModelExchange'}
    stop_time : float
    step : float
        Communication step (CS) and output interval (both).
    start_values : dict, optional
        Parameter and input start values.
    inputs : numpy structured array, optional
        fmpy input signal (``time`` plus input columns).
    rtol : float
        CVode relative tolerance (ME).
    output : list of str, optional
        Variables to record (default all outputs).
    """
    kw = {}
    if interface == "ModelExchange":
        kw.update(solver="CVode", relative_tolerance=rtol)
    res = simulate_fmu(str(path), fmi_type=interface, start_time=0.0, stop_time=stop_time,
                       step_size=step, output_interval=step, start_values=start_values or {},
                       input=inputs, output=output, **kw)
    return np.asarray(res)
