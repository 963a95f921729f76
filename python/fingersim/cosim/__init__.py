"""Co-simulation of FMUs and Python blocks: the master (:mod:`~fingersim.cosim.master`)
and SSP archives (:mod:`~fingersim.cosim.ssp`).

See :mod:`fingersim.cosim.master` for the scheme.
"""

from __future__ import annotations

from .base import (AlgebraicLoopError, BlockError, CosimError, ExperimentError, FMUError, InvalidConnectionError,
                   NonFiniteError, SSPExportError, UnknownComponentError, UnknownVariableError)
from .master import System, write_csv
from .single import simulate_cs
from .ssp import run_ssp, write_ssp

__all__ = [
    "System", "simulate_cs", "run_ssp", "write_ssp", "write_csv",
    "CosimError", "UnknownComponentError", "UnknownVariableError", "InvalidConnectionError",
    "AlgebraicLoopError", "ExperimentError", "BlockError", "NonFiniteError", "FMUError",
    "SSPExportError",
]
