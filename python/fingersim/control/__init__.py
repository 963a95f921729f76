"""Linearisation of the models and design of discrete-time velocity controllers.

Modules: :mod:`~fingersim.control.linearize` (model and FMU linearisation),
:mod:`~fingersim.control.design` (design data, closed loops, JSON),
:mod:`~fingersim.control.synthesis` (LQR, pole placement, gain scheduling),
:mod:`~fingersim.control.runtime` (the saturated controller sample by sample),
:mod:`~fingersim.control.controller` (a design as a model definition). The
prosthetic and exoskeleton plants and designs of the studies are in
:mod:`fingersim.designs`.

Linearisation
-------------
:func:`linearize` turns any model definition into a continuous-time
:class:`control.StateSpace` at an operating point. Every matrix is CasADi
automatic differentiation of the model's own expressions (never finite
differences): with ``xdot = f(t, x, u, p, z)``, ``y = g(t, x, u, p, z)`` and
the implicit unknowns defined by ``0 = r(t, x, u, p, z)`` (solved by Newton's
method at the point), the implicit function theorem eliminates z,

    dz/dx = -r_z^-1 r_x,    dz/du = -r_z^-1 r_u,
    A = f_x + f_z dz/dx,    B = f_u + f_z dz/du,
    C = g_x + g_z dz/dx,    D = g_u + g_z dz/du,

which is the forward directional derivative the FMUs export
(:func:`fingersim.export.fmu.kernels.symbolic_system`), written as whole
Jacobian blocks. Linear unknowns are already eliminated by
:meth:`fingersim.model.Model.explicit`. Discrete states are held at their
values (start values unless given). :func:`fmu_linearize` builds the same
StateSpace from an FMU's ``fmi2GetDirectionalDerivative`` /
``fmi3GetDirectionalDerivative``; the tests compare both.

Velocity controllers
--------------------
The designs, their closed loops, saturation and anti-windup, gain scheduling
and feedforward are described in :mod:`fingersim.control.controller` (whose
text is also the documentation of every generated controller block).
"""

from __future__ import annotations

import importlib

from .controller import controller_model, velocity_controller_model
from .design import FORMAT, FORMAT_VERSION, DesignPoint, Schedule, VelocityDesign, closed_loop, load
from .exceptions import ControlError, DesignError, DesignFileError, LinearizationError, PlantMismatchError
from .linearize import Linearizer, fmu_linearize, linearize, max_relative_difference, trim
from .runtime import ControllerRuntime, reference_state_gain
from .synthesis import design_lqr, design_place, gain_schedule

__all__ = [
    "ControlError", "LinearizationError", "DesignError", "PlantMismatchError", "DesignFileError",
    "Linearizer", "linearize", "trim", "fmu_linearize", "max_relative_difference",
    "DesignPoint", "Schedule", "VelocityDesign", "design_lqr", "design_place", "gain_schedule",
    "closed_loop", "load", "velocity_controller_model", "controller_model", "FORMAT", "FORMAT_VERSION", "ControllerRuntime",
    "reference_state_gain",
]

#: names that moved to :mod:`fingersim.designs` (the studies' plants and designs)
_MOVED_TO_DESIGNS = frozenset((
    "prosthetic_plant", "tip_speed_gain", "prosthetic_lqr_weights", "exoskeleton_lqr_weights",
    "prosthetic_design", "exoskeleton_plant", "exoskeleton_design", "PROSTHETIC_TS",
    "PROSTHETIC_VOLTAGE_LIMIT", "EXOSKELETON_TS", "EXOSKELETON_TORQUE_LIMIT", "PROSTHETIC_OBSERVER",
    "EXOSKELETON_OBSERVER", "EXOSKELETON_POSES"))


def __getattr__(name):
    """``fingersim.control.prosthetic_design`` and the other presets of :mod:`fingersim.designs`.

    Kept for code written before the presets moved; the module is loaded on
    first use because :mod:`fingersim.designs` imports this package (and the
    models): new code imports :mod:`fingersim.designs` itself.
    """
    if name in _MOVED_TO_DESIGNS:
        return getattr(importlib.import_module("fingersim.designs"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
