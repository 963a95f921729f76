"""The models of fingersim, one module each; ``build()`` returns a Model.

:data:`MODELS` maps each exported model name to its default builder; the
FMU and Modelica exporters iterate over it, so a new model appears in every
export by being registered here.
"""

from __future__ import annotations

from . import dcmotor, finger_dynamics, linkage

__all__ = ["MODELS", "build", "dcmotor", "finger_dynamics", "linkage"]

MODELS = {
    "UnderactuatedFinger": linkage.build,
    "FingerDynamics": finger_dynamics.build_dynamics,
    "FingerInverseDynamics": finger_dynamics.build_inverse_dynamics,
    "DCMotor": dcmotor.build,
}


def build(name):
    """Build the registered model ``name`` with its default parameters."""
    try:
        builder = MODELS[name]
    except KeyError:
        raise KeyError(f"unknown model {name!r}; known: {', '.join(MODELS)}") from None
    return builder()
