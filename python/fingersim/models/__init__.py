"""The models of fingersim, one module each; ``build()`` returns a Model.

:data:`MODELS` maps each exported model name to its default builder; the
FMU and Modelica exporters iterate over it, so a new model appears in every
export by being registered here.
"""

from __future__ import annotations

from . import dcmotor, finger_dynamics, hand_kinematics, linkage

__all__ = ["MODELS", "build", "dcmotor", "finger_dynamics", "hand_kinematics", "linkage"]

MODELS = {
    "UnderactuatedFinger": linkage.build,
    "FingerDynamics": finger_dynamics.build_dynamics,
    "FingerInverseDynamics": finger_dynamics.build_inverse_dynamics,
    "DCMotor": dcmotor.build,
    "HandKinematics": hand_kinematics.build,
    "VelocityController": lambda: default_velocity_controller(),
}


def default_velocity_controller():
    """The VelocityController shipped by ``fingersim build``.

    The fixed-gain LQR design of the prosthetic study
    (:func:`fingersim.control.prosthetic_design`) at mid-stroke, alpha =
    (1.658 + 0.6988) / 2 rad: DCMotor voltage -> fingertip speed V3, sample
    period 1 ms, inputs ``reference`` and ``measurement`` (m/s), output
    ``command`` (V, saturated at the motor's 6 V). Other designs (gain
    scheduled, pole placement, the exoskeleton's) are exported by the
    studies with :func:`fingersim.control.velocity_controller_model`.
    """
    from ..control import prosthetic_design, velocity_controller_model
    alpha_mid = 0.5 * (linkage.ALPHA0 + linkage.ALPHA_END)
    return velocity_controller_model(prosthetic_design("lqr", alphas=[alpha_mid]))


def build(name):
    """Build the registered model ``name`` with its default parameters."""
    try:
        builder = MODELS[name]
    except KeyError:
        raise KeyError(f"unknown model {name!r}; known: {', '.join(MODELS)}") from None
    return builder()
