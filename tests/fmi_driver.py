"""The tests' FMU driver: :class:`fingersim.fmi.Instance` under the name the tests use.

The tests drive FMUs through the library's one wrapper, so the tests and the
master exercise the same code; :func:`status_of` reads the FMI status a call
returned (an :class:`~fingersim.fmi.FMUError` carries it).
"""

from fmpy.fmi1 import FMICallException

from fingersim.fmi import FMUError, Instance

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


class Driver(Instance):
    """One FMU instance for a test. ``kind`` is 'CS' or 'ME'."""

    def __init__(self, path, kind, logging=True, instance="test"):
        # every message is kept (tests count them)
        super().__init__(path, kind, name=instance, logging=logging, log_size=None)

    def init(self, start=0.0, stop=None, tolerance=None):
        """Initialise (an ME instance ends in Continuous-Time Mode)."""
        self.initialize(start, stop, tolerance=tolerance)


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
    """Run ``call()``; return 0 on success or the FMI status that made it fail (a call
    through the Driver, or straight through fmpy's object ``d.fmu``)."""
    try:
        call()
    except FMICallException as e:
        return e.status
    except FMUError as e:
        if e.status is None:
            raise
        return e.status
    return OK
