"""fingersim: Modelica/FMU co-simulation components for prosthetic and human fingers.

Each model is defined once, symbolically with CasADi (:class:`Model`), and
exported from that definition to native-C FMUs (FMI 2.0 and 3.0, Model
Exchange and Co-Simulation, :func:`build_fmu`) and to a Modelica package
(:func:`write_modelica`). The catalog (:mod:`fingersim.catalog`) lists the
models fingersim ships; :func:`linearize`, the designs of
:mod:`fingersim.control` and :func:`controller_model` turn a model into a
controller model, and :class:`System` co-simulates FMUs and Python blocks.

The names below are loaded on first use (``import fingersim`` itself is
fast; python-control, which the controller functions need, takes about
two seconds to import).

=============================  =================================================
:class:`Model`                 the model definition (variables, CasADi equations)
:mod:`catalog`                 the shipped models, their Modelica layout, examples
:func:`build`                  a catalog model by name (``build("DCMotor")``)
:func:`simulate`               direct CasADi simulation of a model
:func:`compose`                connected models as one model
:func:`build_fmu`              a model as an FMU (FMI 2 or 3)
:func:`build_fmus`             several FMUs, sharing the compiled runtime and kernels
:func:`write_modelica`         models as the Modelica package FingerSim
:func:`linearize`              a model at an operating point as a ``control.StateSpace``
:func:`design_lqr`             discrete LQR with integral action (``VelocityDesign``)
:func:`design_place`           pole placement with integral action
:func:`gain_schedule`          designs along a scheduling variable
:func:`velocity_controller_model`  a ``VelocityDesign`` as a model (with anti-windup)
:func:`controller_model`       any discrete ``control.StateSpace`` as a model
:class:`System`                the co-simulation master (FMUs and Python blocks)
:func:`simulate_cs`            one Co-Simulation FMU run fast (inputs on the grid)
:func:`run_sweep`              independent FMU tasks on dask.distributed, resumable
:class:`Instance`              one FMU instance (FMI 2/3, CS/ME) by variable name
:func:`run_study`              run one of the studies into a results folder
:func:`compare`                regression comparison of two results, signal by signal
:func:`compare_with_reference` an FMU run against its model's shipped reference
:class:`FingersimError`        the root of every fingersim exception
=============================  =================================================
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# bound now, not on first use: these functions share their names with their modules
# (``import fingersim.simulate`` anywhere would otherwise leave the module under the name)
from .compose import compose  # noqa: E402
from .simulate import simulate  # noqa: E402

#: public name -> module that defines it
_API = {
    "Model": "fingersim.model",
    "catalog": None,
    "build": "fingersim.catalog",
    "simulate": "fingersim.simulate",
    "compose": "fingersim.compose",
    "Example": "fingersim.compose",
    "build_fmu": "fingersim.export.fmu.builder",
    "build_fmus": "fingersim.export.fmu.builder",
    "write_modelica": "fingersim.catalog",
    "linearize": "fingersim.control.linearize",
    "fmu_linearize": "fingersim.control.linearize",
    "design_lqr": "fingersim.control.synthesis",
    "design_place": "fingersim.control.synthesis",
    "gain_schedule": "fingersim.control.synthesis",
    "VelocityDesign": "fingersim.control.design",
    "velocity_controller_model": "fingersim.control.controller",
    "controller_model": "fingersim.control.controller",
    "System": "fingersim.cosim.master",
    "simulate_cs": "fingersim.cosim.single",
    "run_sweep": "fingersim.sweep",
    "Instance": "fingersim.fmi",
    "FMUError": "fingersim.fmi",
    "run_study": "fingersim.runner",
    "compare": "fingersim.regression",
    "Comparison": "fingersim.regression",
    "compare_with_reference": "fingersim.references",
    "FingersimError": "fingersim.errors",
    "UserError": "fingersim.errors",
    "DefinitionError": "fingersim.errors",
    "ComputationError": "fingersim.errors",
    "UnknownNameError": "fingersim.errors",
}

__all__ = ["__version__", *_API]

if TYPE_CHECKING:   # for type checkers and IDEs; at run time the names load on first use
    from . import catalog
    from .catalog import build, write_modelica
    from .compose import Example, compose
    from .control.controller import controller_model, velocity_controller_model
    from .control.design import VelocityDesign
    from .control.linearize import fmu_linearize, linearize
    from .control.synthesis import design_lqr, design_place, gain_schedule
    from .cosim.master import System
    from .cosim.single import simulate_cs
    from .errors import ComputationError, DefinitionError, FingersimError, UnknownNameError, UserError
    from .export.fmu.builder import build_fmu, build_fmus
    from .fmi import FMUError, Instance
    from .model import Model
    from .references import compare_with_reference
    from .regression import Comparison, compare
    from .runner import run_study
    from .simulate import simulate
    from .sweep import run_sweep


def __getattr__(name):
    if name not in _API:
        raise AttributeError(f"module 'fingersim' has no attribute {name!r}")
    where = _API[name]
    value = importlib.import_module(f"fingersim.{name}") if where is None \
        else getattr(importlib.import_module(where), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
