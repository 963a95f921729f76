"""One FMU instance, the same for FMI 2 and FMI 3, Co-Simulation and Model Exchange.

:class:`Instance` is the one wrapper of fmpy's low-level classes
(``FMU2Slave``, ``FMU2Model``, ``FMU3Slave``, ``FMU3Model``) that fingersim
uses: the co-simulation master, the linearisation of an FMU, the studies and
the tests all drive FMUs through it. It

- instantiates the FMU with a logger of its own (per instance, see
  :func:`fmi2_callbacks`) and keeps the last messages;
- maps variable names to value references and gets/sets Real (FMI 2) or
  Float64 (FMI 3) values by name;
- turns every FMI status worse than Warning into one :class:`FMUError`
  naming the instance, the C function, the status, the time and the FMU's
  last log messages;
- offers the FMU's own C functions with preallocated arguments
  (:meth:`Instance.values_call`) for loops that must not pay fmpy's
  per-call Python overhead (the master's compiled plan).

fmpy does the loading (``read_model_description``, ``extract``); this module
adds nothing to the standard's calling sequence but the name handling and
the error reporting.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from collections import deque
from pathlib import Path

import numpy as np
from fmpy import extract, fmi2, fmi3, read_model_description
from fmpy.fmi1 import FMICallException

from .errors import ComputationError, UnknownVariableError

__all__ = ["Instance", "FMUError", "fmi2_callbacks", "STATUS_LABELS"]

#: FMI status codes (the same numbers in FMI 2 and 3) and their names
STATUS_LABELS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FMUError(ComputationError):
    """An FMU call returned Discard, Error or Fatal, or the FMU could not be instantiated.

    Attributes
    ----------
    status : int or None
        The FMI status returned (2 Discard, 3 Error, 4 Fatal); None when the
        instance could not be created.
    function : str or None
        The C function that returned it (e.g. ``fmi2DoStep``).
    """

    def __init__(self, message, status=None, function=None):
        super().__init__(message)
        self.status, self.function = status, function


def status_label(status: int) -> str:
    """The name of an FMI status code (``3`` -> ``'Error'``)."""
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)


def fmi2_callbacks(sink):
    """Callbacks struct for ``FMU2Slave/FMU2Model.instantiate(callbacks=...)``, one per instance.

    fmpy's ``addLoggerProxy`` formats variadic FMI 2 log messages through one
    process-wide native function pointer, so two instances logging through it
    share one Python logger, and a freed logger crashes later calls.
    fingersim's runtime passes every message preformatted (a literal ``%`` is
    written as ``%%``), so the fixed arguments are all a logger needs.

    Parameters
    ----------
    sink : callable
        ``sink(status, category, message)`` with ``status`` an int and the
        two others str. Keep the returned struct alive as long as the FMU
        instance (ctypes does not).

    Returns
    -------
    fmpy.fmi2.fmi2CallbackFunctions
    """
    def logger(env, instance, status, category, message):
        cat = category.decode("utf-8", "replace") if category else ""
        msg = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
        sink(int(status), cat, msg)

    cb = fmi2.fmi2CallbackFunctions()
    cb.logger = fmi2.fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
    cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
    return cb


#: log categories switched on by default: every one that reports a problem
_PROBLEM_WORDS = ("error", "discard", "warning", "fatal")


class Instance:
    """One instance of an FMU (FMI 2 or 3; ``kind`` ``'CS'`` or ``'ME'``).

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (extracted into a temporary folder removed by
        :meth:`free`), unless ``unzipdir`` is given.
    kind : {'CS', 'ME'}
        Co-Simulation or Model Exchange.
    name : str
        The instance name (passed to the FMU; also the prefix of every error).
    logging : bool
        ``loggingOn`` of instantiate; with True, the problem categories
        (error, discard, warning, fatal) are switched on.
    log_size : int or None
        How many of the last log messages are kept (None: all).
    unzipdir : str or path-like, optional
        An already extracted FMU (``path`` then only names it in messages).
    model_description : fmpy.model_description.ModelDescription, optional
        The FMU's model description, if already read.
    pool : list, optional
        Loaded FMU libraries (fmpy objects without an instance) of this FMU:
        one is reused if there is any, and :meth:`free` puts the library back
        instead of unloading it (fmpy's loading inspects every FMI function,
        which costs more than a short run), unless a call returned Fatal.

    Raises
    ------
    FMUError
        If the FMU cannot be instantiated (the FMU's log is in the message).
    """

    def __init__(self, path, kind: str = "CS", name: str = "instance", logging: bool = True,
                 log_size: int | None = 100, unzipdir=None, model_description=None,
                 pool: list | None = None):
        if kind not in ("CS", "ME"):
            raise ValueError(f"kind must be 'CS' or 'ME', not {kind!r}")
        self.path, self.kind, self.name = Path(path), kind, name
        self.md = model_description or read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.logs = deque(maxlen=log_size)
        self.fmu = None
        self._tmp = None
        self._pool, self._fatal = pool, False
        if unzipdir is None:
            self._tmp = tempfile.mkdtemp(prefix="fingersim_fmu_")
            unzipdir = extract(str(path), self._tmp)
        self.dir = str(unzipdir)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.variables.items()}
        iface = self.md.coSimulation if kind == "CS" else self.md.modelExchange
        if iface is None:
            self._cleanup()
            raise FMUError(f"{name}: {self.path.name} has no {'Co-Simulation' if kind == 'CS' else 'Model Exchange'}"
                           f" interface")
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=iface.modelIdentifier,
                  instanceName=name)
        if self.version == 2:
            cls = fmi2.FMU2Slave if kind == "CS" else fmi2.FMU2Model
            self._vrtype, self._valtype = fmi2.fmi2ValueReference, fmi2.fmi2Real
            self._real = "Real"
        else:
            cls = fmi3.FMU3Slave if kind == "CS" else fmi3.FMU3Model
            self._vrtype, self._valtype = fmi3.fmi3ValueReference, fmi3.fmi3Float64
            self._real = "Float64"
        fmu = pool.pop() if pool else cls(**kw)
        try:
            if self.version == 2:
                self._cb = fmi2_callbacks(self._sink)
                fmu.instantiate(callbacks=self._cb, loggingOn=logging)
            else:
                self._cb = self._log3
                fmu.instantiate(loggingOn=logging, logMessage=self._log3)
        except Exception as e:  # fmpy raises a bare Exception when instantiate returns NULL
            self._cleanup()
            if pool is not None:
                pool.append(fmu)
            raise FMUError(f"{name}: cannot instantiate {self.path}: {e}{self.log_text()}") from None
        self.fmu = fmu
        cats = [c.name for c in self.md.logCategories if any(w in c.name.lower() for w in _PROBLEM_WORDS)]
        if logging and cats:
            try:
                self.call(fmu.setDebugLogging, True, cats)
            except FMUError:
                self.free()
                raise

    # ------------------------------------------------------------------ logging
    def _sink(self, status, category, message):
        self.logs.append((status, category, message))

    def _log3(self, env, status, category, message):
        self.logs.append((int(status), category.decode(errors="replace"), message.decode(errors="replace")))

    def messages(self) -> list:
        """The kept log messages (text only), oldest first."""
        return [m for _, _, m in self.logs]

    def last_message(self) -> str:
        """The last log message, or ``''``."""
        return self.logs[-1][2] if self.logs else ""

    def log_text(self) -> str:
        """The last problem messages (or the last messages) as an error-message suffix."""
        msgs = [m for st, _, m in self.logs if st >= 1] or [m for _, _, m in self.logs]
        return ("; FMU log: " + " | ".join(msgs[-5:])) if msgs else "; the FMU logged nothing"

    # ------------------------------------------------------------------ calls
    @staticmethod
    def _where(t):
        return f" at t = {t:.9g}" if t is not None else ""

    def fail(self, function: str, status: int, t=None):
        """Raise the :class:`FMUError` of ``function`` having returned ``status``."""
        self._fatal = self._fatal or status >= 4
        raise FMUError(f"{self.name}: {function} returned {status_label(status)}{self._where(t)}{self.log_text()}",
                       status, function)

    def call(self, fn, *args, t=None):
        """``fn(*args)`` (an fmpy method); a status worse than Warning raises :class:`FMUError`."""
        try:
            return fn(*args)
        except FMICallException as e:
            self.fail(e.function, e.status, t)

    def raw(self, name: str):
        """The FMU's own C function ``fmi2<name>`` / ``fmi3<name>`` (argument types set by fmpy)
        and its full name; the caller checks the returned status (:meth:`fail`)."""
        return self._raw_of(self.fmu, name)

    def _raw_of(self, fmu, name):
        prefix = f"fmi{self.version}"
        return getattr(fmu.dll, prefix + name), prefix + name

    def step_call(self):
        """A call ``do(t, h)`` doing one Co-Simulation step from ``t`` straight through the C
        function (status checked; an FMI 3 request to terminate the simulation is an
        :class:`FMUError`)."""
        f, fname = self.raw("DoStep")
        comp, fail = self.fmu.component, self.fail
        if self.version == 2:
            def do(t, h):
                st = f(comp, t, h, 1)
                if st > 1:
                    fail(fname, st, t)
        else:
            flags = tuple(fmi3.fmi3Boolean() for _ in range(3)) + (fmi3.fmi3Float64(),)
            refs = tuple(ctypes.byref(o) for o in flags)
            term = flags[1]

            def do(t, h):
                st = f(comp, t, h, True, *refs)
                if st > 1:
                    fail(fname, st, t)
                if term.value:
                    raise FMUError(f"{self.name}: doStep at t = {t:.9g} asked to terminate "
                                   f"the simulation{self.log_text()}", None, fname)
            do.keep = flags
        return do

    def value_refs(self, vrs):
        """A ctypes array of the value references ``vrs``."""
        return (self._vrtype * len(vrs))(*vrs)

    def values_call(self, what: str, vrs, view):
        """A call ``do(t)`` that gets or sets (``what``: ``'Get'`` or ``'Set'``) the Real/Float64
        variables ``vrs`` from/into ``view``, a float64 array whose memory the call uses
        in place (keep it alive); the status is checked at each call."""
        vr = self.value_refs(vrs)
        n = len(vrs)
        buf = (ctypes.c_double * n).from_address(view.ctypes.data) if n else None
        f, fname = self.raw(what + self._real)
        comp, fail = self.fmu.component, self.fail
        if self.version == 2:
            def do(t=None):
                st = f(comp, vr, n, buf)
                if st > 1:
                    fail(fname, st, t)
        else:
            def do(t=None):
                st = f(comp, vr, n, buf, n)
                if st > 1:
                    fail(fname, st, t)
        do.keep = (vr, buf, view)
        return do

    def values_call_at(self, what: str, vrs):
        """Like :meth:`values_call`, but ``do(t, address)`` takes the address of the values
        (an ``int``: e.g. a row of a preallocated array), so that no copy is needed."""
        vr = self.value_refs(vrs)
        n = len(vrs)
        f, fname = self.raw(what + self._real)
        extra = () if self.version == 2 else (ctypes.c_size_t,)
        proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                 ctypes.c_void_p, *extra)
        g = proto(ctypes.cast(f, ctypes.c_void_p).value)     # the same C function, values by address
        comp, fail = self.fmu.component, self.fail
        if self.version == 2:
            def do(t, at):
                st = g(comp, vr, n, at)
                if st > 1:
                    fail(fname, st, t)
        else:
            def do(t, at):
                st = g(comp, vr, n, at, n)
                if st > 1:
                    fail(fname, st, t)
        do.keep = (vr, f, self.fmu)
        return do

    # ------------------------------------------------------------------ values by name
    def refs(self, names) -> list:
        """Value references of ``names``; an unknown name raises :class:`~fingersim.errors.UnknownVariableError`."""
        try:
            return [self.vr[n] for n in names]
        except KeyError as e:
            raise UnknownVariableError.of(e.args[0], self.vr, where=f"{self.name} ({self.md.modelName})") from None

    def set(self, t=None, **values):
        """Set Real/Float64 variables by name: ``inst.set(omega=1.0)``."""
        self.set_values(values, t=t)

    def set_values(self, values: dict, t=None):
        """Set the Real/Float64 variables of the mapping ``values`` (name -> number)."""
        if not values:
            return
        refs = self.refs(values)
        vals = [float(v) for v in values.values()]
        self.call(self.fmu.setReal if self.version == 2 else self.fmu.setFloat64, refs, vals, t=t)

    def get(self, *names, t=None) -> list:
        """The values of the Real/Float64 variables ``names`` (a list of floats)."""
        refs = self.refs(names)
        return list(self.call(self.fmu.getReal if self.version == 2 else self.fmu.getFloat64, refs, t=t))

    def get1(self, name: str, t=None) -> float:
        """The value of one Real/Float64 variable."""
        return self.get(name, t=t)[0]

    # ------------------------------------------------------------------ lifecycle
    def initialize(self, start: float = 0.0, stop=None, tolerance=None, start_values=None,
                   continuous_time_mode: bool = True):
        """Set up the experiment, set ``start_values`` (name -> value), initialise.

        A Model Exchange instance is then in Continuous-Time Mode (after the
        discrete states of the initial event are updated) unless
        ``continuous_time_mode`` is False (it stays in Event Mode).
        """
        fmu = self.fmu
        if self.version == 2:
            self.call(fmu.setupExperiment, tolerance, start, stop, t=start)
        if start_values:
            refs = self.refs(start_values)
            vals = np.array([float(v) for v in start_values.values()], dtype=np.float64)
            self.values_call("Set", refs, vals)(start)
        if self.version == 2:
            self.call(fmu.enterInitializationMode, t=start)
        else:
            self.call(fmu.enterInitializationMode, tolerance, start, stop, t=start)
        self.call(fmu.exitInitializationMode, t=start)
        if self.kind == "ME" and continuous_time_mode:
            self.update_discrete_states(t=start)
            self.call(fmu.enterContinuousTimeMode, t=start)

    def update_discrete_states(self, t=None):
        """Event iteration of a Model Exchange instance (newDiscreteStates / updateDiscreteStates)."""
        update = self.fmu.newDiscreteStates if self.version == 2 else self.fmu.updateDiscreteStates
        # fmpy returns (discrete states need an update, terminate, ...) for both versions
        while True:
            r = self.call(update, t=t)
            if not r[0]:
                return r

    # ------------------------------------------------------------------ Model Exchange
    @property
    def n_states(self) -> int:
        """Number of continuous states."""
        return int(self.md.numberOfContinuousStates)

    def _array_call(self, fn, x, t):
        p = x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self.call(fn, p, len(x), t=t)

    def continuous_states(self, t=None) -> np.ndarray:
        """The continuous state vector (getContinuousStates)."""
        x = np.zeros(self.n_states)
        self._array_call(self.fmu.getContinuousStates, x, t)
        return x

    def set_continuous_states(self, x, t=None):
        """Set the continuous state vector (setContinuousStates)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n_states,):
            raise ValueError(f"{self.name}: {self.n_states} continuous states expected, got shape {x.shape}")
        self._array_call(self.fmu.setContinuousStates, x, t)

    def derivatives(self, t=None) -> np.ndarray:
        """The state derivatives (getDerivatives / getContinuousStateDerivatives)."""
        dx = np.zeros(self.n_states)
        self._array_call(self.fmu.getDerivatives if self.version == 2 else self.fmu.getContinuousStateDerivatives,
                         dx, t)
        return dx

    # ------------------------------------------------------------------ Co-Simulation
    def step(self, t: float, h: float):
        """One Co-Simulation step from ``t`` over ``h``."""
        return self.call(self.fmu.doStep, t, h, t=t)

    def directional(self, unknowns, knowns, seed) -> list:
        """Directional derivative of ``unknowns`` along ``seed`` on ``knowns`` (names)."""
        return list(self.call(self.fmu.getDirectionalDerivative, self.refs(unknowns), self.refs(knowns), seed))

    def adjoint(self, unknowns, knowns, seed) -> list:
        """Adjoint derivative (FMI 3): ``seed`` on ``unknowns`` back to ``knowns`` (names)."""
        u, k = self.refs(unknowns), self.refs(knowns)
        # fmpy's default nSensitivity is len(unknowns); the standard's is len(knowns)
        return list(self.call(lambda: self.fmu.getAdjointDerivative(u, k, seed, nSensitivity=len(k))))

    def get_state(self):
        """A new FMU state (getFMUState)."""
        return self.call(self.fmu.getFMUState)

    def set_state(self, state):
        """Restore an FMU state (setFMUState)."""
        self.call(self.fmu.setFMUState, state)

    def free_state(self, state):
        """Free an FMU state (freeFMUState)."""
        self.call(self.fmu.freeFMUState, state)

    def serialize(self, state) -> bytes:
        """The serialised FMU state."""
        return bytes(self.call(self.fmu.serializeFMUState, state))

    def deserialize(self, data: bytes):
        """A new FMU state from serialised bytes."""
        return self.call(self.fmu.deserializeFMUState, data)

    def reset(self):
        """fmiReset: back to the state after instantiation (also the way out of the error state)."""
        self.call(self.fmu.reset)

    def free(self):
        """Terminate and free the instance (errors while doing so are ignored) and remove
        its temporary folder; calling it again does nothing."""
        if self.fmu is not None:
            fmu, self.fmu = self.fmu, None
            try:
                fmu.terminate()
            except (FMICallException, OSError):
                pass
            if self._pool is None:
                try:
                    fmu.freeInstance()          # and unloads the library
                except (FMICallException, OSError):
                    pass
            else:
                try:
                    free, _ = self._raw_of(fmu, "FreeInstance")
                    free(fmu.component)
                except OSError:
                    pass
                fmu.component = None
                if self._fatal:     # Fatal: the library's state is not to be trusted any more
                    fmu.freeLibrary()
                else:
                    self._pool.append(fmu)
        self._cleanup()

    def _cleanup(self):
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
