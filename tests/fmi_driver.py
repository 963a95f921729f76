"""A small uniform driver over fmpy's low-level FMI 2 / FMI 3 classes for the tests.

It instantiates an FMU in ME or CS, captures every log message, and maps
variable names to value references, so each test reads the same for both
FMI versions.
"""

import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


class Driver:
    """One FMU instance. ``kind`` is 'CS' or 'ME'."""

    def __init__(self, path, kind, logging=True, instance="test"):
        self.md = read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.kind = kind
        self.tmp = tempfile.mkdtemp(prefix="fingersim_test_")
        self.dir = extract(str(path), self.tmp)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.logs = []
        ident = (self.md.coSimulation if kind == "CS" else self.md.modelExchange).modelIdentifier
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=ident,
                  instanceName=instance)
        if self.version == 2:
            from fmpy import fmi2
            from fingersim.fmilog import fmi2_callbacks
            cls = fmi2.FMU2Slave if kind == "CS" else fmi2.FMU2Model
            self.fmu = cls(**kw)
            self._cb = fmi2_callbacks(lambda st, cat, msg: self.logs.append((st, cat, msg)))
            self.fmu.instantiate(callbacks=self._cb, loggingOn=logging)
        else:
            from fmpy import fmi3
            cls = fmi3.FMU3Slave if kind == "CS" else fmi3.FMU3Model
            self.fmu = cls(**kw)
            self.fmu.instantiate(loggingOn=logging, logMessage=self._log3)
        if logging:
            cats = ["logStatusError", "logStatusDiscard", "logStatusWarning"]
            self.fmu.setDebugLogging(True, cats)

    # -------------------------------------------------------------- logging
    def _log3(self, env, status, category, message):
        self.logs.append((status, category.decode(), message.decode()))

    def messages(self):
        return [m for _, _, m in self.logs]

    def last_message(self):
        return self.logs[-1][2] if self.logs else ""

    # ------------------------------------------------------------- values
    def set(self, **values):
        refs = [self.vr[k] for k in values]
        vals = [float(v) for v in values.values()]
        if self.version == 2:
            self.fmu.setReal(refs, vals)
        else:
            self.fmu.setFloat64(refs, vals)

    def get(self, *names):
        refs = [self.vr[n] for n in names]
        vals = self.fmu.getReal(refs) if self.version == 2 else self.fmu.getFloat64(refs)
        return list(vals)

    def get1(self, name):
        return self.get(name)[0]

    # ------------------------------------------------------------ lifecycle
    def init(self, start=0.0, stop=None, tolerance=None):
        if self.version == 2:
            self.fmu.setupExperiment(tolerance=tolerance, startTime=start, stopTime=stop)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            if self.kind == "ME":
                self.fmu.enterContinuousTimeMode()
        else:
            self.fmu.enterInitializationMode(tolerance=tolerance, startTime=start, stopTime=stop)
            self.fmu.exitInitializationMode()
            if self.kind == "ME":
                self.fmu.enterContinuousTimeMode()

    def step(self, t, h):
        if self.version == 2:
            return self.fmu.doStep(t, h)
        return self.fmu.doStep(t, h)

    def reset(self):
        """fmiReset: back to the instantiated state (the way out of the error state)."""
        self.fmu.reset()

    def free(self):
        try:
            self.fmu.terminate()
        except (FMICallException, Exception):
            pass
        self.fmu.freeInstance()

    # ---------------------------------------------------------- derivatives
    def directional(self, unknowns, knowns, seed):
        u = [self.vr[n] for n in unknowns]
        k = [self.vr[n] for n in knowns]
        return list(self.fmu.getDirectionalDerivative(u, k, seed))

    def adjoint(self, unknowns, knowns, seed):
        u = [self.vr[n] for n in unknowns]
        k = [self.vr[n] for n in knowns]
        # fmpy's default nSensitivity is len(unknowns); the standard's is len(knowns)
        return list(self.fmu.getAdjointDerivative(u, k, seed, nSensitivity=len(k)))

    # --------------------------------------------------------------- state
    def get_state(self):
        return self.fmu.getFMUState()

    def set_state(self, s):
        self.fmu.setFMUState(s)

    def free_state(self, s):
        self.fmu.freeFMUState(s)

    def serialize(self, s):
        return bytes(self.fmu.serializeFMUState(s))

    def deserialize(self, data):
        return self.fmu.deserializeFMUState(data)


def error_state_name(version):
    """The state a call returning Error leaves an instance in: FMI 2 "error",
    FMI 3 Terminated (FMI 3.0, super state FMU State Setable)."""
    return "error" if version == 2 else "terminated"


def assert_refused_in_error_state(d):
    """After an Error, a doStep (or, for Model Exchange, SetTime) is refused
    with a message naming the error state."""
    call = (lambda: d.step(0.0, 1e-3)) if d.kind == "CS" else (lambda: d.fmu.setTime(0.0))
    assert status_of(call) == ERROR
    assert f"called in state {error_state_name(d.version)}" in d.last_message(), d.last_message()


def status_of(call):
    """Run ``call()``; return 0 on success or the FMI status of the raised FMICallException."""
    try:
        call()
    except FMICallException as e:
        return e.status
    return OK
