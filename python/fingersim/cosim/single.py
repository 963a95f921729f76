"""One Co-Simulation FMU run fast: inputs given on the communication grid, direct FMI calls.

:func:`simulate_cs` is what a sweep task calls: the FMU's own C functions
through ctypes on preallocated buffers (the master's instance layer,
:mod:`fingersim.cosim.master`), the inputs given as one value per
communication point (held over the step, no interpolation), the outputs
copied into a preallocated array. The FMU's description and extracted files
are kept per process (:func:`fmu_description`), so the runs of a sweep in one
worker read and unzip each FMU once.
"""

from __future__ import annotations

import os
from collections import OrderedDict

import numpy as np

from ..fmi import Instance
from .base import CosimError, ExperimentError, NonFiniteError, UnknownVariableError, _finite, _listing
from .master import _FMU

__all__ = ["simulate_cs", "fmu_description"]

_CACHE = OrderedDict()
_CACHE_SIZE = 16


def fmu_description(path):
    """The parsed description and extracted copy of the FMU at ``path``, kept per process.

    Parameters
    ----------
    path : str or path-like
        An ``.fmu`` file or an extracted FMU directory. A file is read again
        when its size or modification time changed.

    Returns
    -------
    object
        An opaque handle for :func:`simulate_cs` (``.inputs``, ``.outputs``,
        ``.vars``, ``.model`` are its interface).
    """
    p = os.path.abspath(os.fspath(path))
    try:
        st = os.stat(p)
    except OSError:
        raise CosimError(f"no FMU at {p}") from None
    key = (p, st.st_size, st.st_mtime_ns)
    c = _CACHE.get(key)
    if c is None:
        c = _FMU("fmu", p, None)
        c.name = c.model                 # instance name and error messages: the model's name
        _CACHE[key] = c
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    return c


def _input_matrix(comp, inputs, n):
    """``(names, (n, k) float64 array)`` from a mapping or structured array of input columns."""
    if inputs is None:
        return [], np.empty((n, 0))
    names = [f for f in (inputs.dtype.names if isinstance(inputs, np.ndarray) else inputs) if f != "time"]
    cols = []
    for name in names:
        v = comp.variable(name)
        if v.causality != "input":
            raise UnknownVariableError(f"{comp.model}.{name} is not an input (inputs: {_listing(comp.inputs)})")
        col = np.asarray(inputs[name], dtype=np.float64)
        if col.shape != (n,):
            raise ExperimentError(f"input {name!r} has shape {col.shape}: one value per communication "
                                  f"point is expected, {n} values")
        if not np.isfinite(col).all():
            k = int(np.flatnonzero(~np.isfinite(col))[0])
            raise NonFiniteError(f"input {name} = {col[k]} at point {k}")
        cols.append(col)
    u = np.ascontiguousarray(np.column_stack(cols)) if cols else np.empty((n, 0))
    return names, u


def simulate_cs(path, stop_time, step, start_values=None, inputs=None, outputs=None, start_time=0.0):
    """Run one Co-Simulation FMU with a fixed communication step.

    At each communication point ``t_k = start_time + k * step`` the inputs
    take their k-th values, the outputs are read (so an output with direct
    feedthrough reflects the inputs of ``t_k``, as in
    :meth:`System.run <fingersim.cosim.System.run>`), and the FMU steps to
    ``t_(k+1)`` with the inputs held.

    Parameters
    ----------
    path : str or path-like
        ``.fmu`` file or extracted FMU directory (FMI 2.0 or 3.0, Co-Simulation).
    stop_time, step : float
        ``stop_time - start_time`` must be a whole number of steps.
    start_values : dict, optional
        Parameters, inputs and ``initial="exact"`` variables, set before
        initialization.
    inputs : mapping or numpy structured array, optional
        ``{input name: values}``, one value per communication point
        (``n + 1`` values for ``n`` steps); a ``time`` field is ignored.
    outputs : sequence of str, optional
        Real/Float64 variables to record (default: every output).
    start_time : float

    Returns
    -------
    numpy.ndarray
        Structured array with ``time`` and one field per recorded variable,
        one row per communication point (``start_time`` to ``stop_time``).

    Raises
    ------
    ExperimentError, UnknownVariableError, NonFiniteError, FMUError
    """
    start, stop, h = (_finite(start_time, "start_time"), _finite(stop_time, "stop_time"),
                      _finite(step, "step"))
    if h <= 0 or stop <= start:
        raise ExperimentError(f"need step > 0 and stop_time > start_time (step {h:g}, "
                              f"start {start:g}, stop {stop:g})")
    nsteps = int(round((stop - start) / h))
    if nsteps < 1 or abs(nsteps * h - (stop - start)) > 1e-9 * max(1.0, abs(stop - start)):
        raise ExperimentError(f"stop_time - start_time = {stop - start:g} is not a whole number "
                              f"of communication steps h = {h:g}")
    comp = fmu_description(path).with_start_values(start_values)
    out_names = list(comp.outputs if outputs is None else outputs)
    for name in out_names:
        comp.variable(name)
    in_names, u = _input_matrix(comp, inputs, nsteps + 1)
    rec = np.empty((nsteps + 1, len(out_names)))
    inst = Instance(comp.path, "CS", comp.name, unzipdir=comp.unzipdir, model_description=comp.md,
                    pool=comp._pool)
    try:
        inst.initialize(start, stop, start_values=comp.start_values)
        set_u = inst.values_call_at("Set", [comp.vars[n].valueReference for n in in_names])
        get_y = inst.values_call_at("Get", [comp.vars[n].valueReference for n in out_names])
        do = inst.step_call()
        urow, yrow = 8 * len(in_names), 8 * len(out_names)
        u_at, rec_at = u.ctypes.data, rec.ctypes.data
        has_u = bool(in_names)
        for k in range(nsteps + 1):
            t = start + k * h
            if has_u:
                set_u(t, u_at + k * urow)
            get_y(t, rec_at + k * yrow)
            if k < nsteps:
                do(t, h)
    finally:
        inst.free()
    if not np.isfinite(rec).all():
        k, j = (int(x[0]) for x in np.nonzero(~np.isfinite(rec)))
        raise NonFiniteError(f"{comp.model}.{out_names[j]} = {rec[k, j]} at t = {start + k * h:.9g}")
    res = np.zeros(nsteps + 1, dtype=[("time", np.float64)] + [(n, np.float64) for n in out_names])
    res["time"] = start + np.arange(nsteps + 1) * h
    for j, n in enumerate(out_names):
        res[n] = rec[:, j]
    return res
