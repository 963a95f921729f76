"""The errors of the co-simulation and the helpers shared by the master and the SSP writer."""

from __future__ import annotations

import math

from .. import errors
from ..errors import ComputationError, FingersimError, UnknownNameError, UserError
from ..fmi import FMUError  # raised by the master too (FMU calls are fingersim.fmi's)

__all__ = ["CosimError", "UnknownComponentError", "UnknownVariableError", "InvalidConnectionError",
           "AlgebraicLoopError", "ExperimentError", "BlockError", "NonFiniteError", "FMUError",
           "SSPExportError"]


class CosimError(FingersimError):
    """Base class of every co-simulation error raised by this module."""


class UnknownComponentError(CosimError, UnknownNameError):
    """A name refers to an instance that is not in the system."""


class UnknownVariableError(CosimError, errors.UnknownVariableError):
    """A name refers to a variable an instance does not have (or not with that causality)."""


class InvalidConnectionError(CosimError, UserError):
    """A connection is not output -> input, or an input is connected twice."""


class AlgebraicLoopError(CosimError, UserError):
    """The connections form a cycle of direct feedthrough."""


class ExperimentError(CosimError, UserError):
    """Bad experiment settings: step <= 0, stop <= start, non-finite times, ..."""


class BlockError(CosimError, ComputationError):
    """A Python block is badly defined or returned something unusable."""


class NonFiniteError(CosimError, ComputationError):
    """A signal became NaN or infinite during a run."""


class SSPExportError(CosimError, UserError):
    """The system cannot be written as an SSP archive that fmpy can run."""


# ============================================================================ helpers
def _split(name):
    """Split ``"Inst.var"`` at the first dot (variable names may hold dots)."""
    if not isinstance(name, str) or "." not in name:
        raise UnknownVariableError(f"{name!r} is not of the form 'Instance.variable'")
    inst, var = name.split(".", 1)
    if not inst or not var:
        raise UnknownVariableError(f"{name!r} is not of the form 'Instance.variable'")
    return inst, var


def _finite(value, what):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ExperimentError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ExperimentError(f"{what} must be finite, got {v!r}")
    return v


def _listing(names, limit=40):
    names = list(names)
    text = ", ".join(names[:limit])
    if len(names) > limit:
        text += f", ... ({len(names)} in all)"
    return text or "none"


