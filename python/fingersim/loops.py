"""Closed loops of the studies as one composed model: the monolithic references.

A co-simulation of FMUs is checked against the same loop simulated as one
system. :func:`prosthetic_loop` connects the model definitions the FMUs are
generated from (DCMotor, a sign block, UnderactuatedFinger, the velocity
controller, a sample-and-hold) with :func:`fingersim.compose.compose`, the
composer the Modelica examples use too, and :func:`simulate_at_samples` runs
it with :class:`fingersim.simulate.Simulator` (CVODES for the continuous
states, Newton for the linkage's position, the controller's sample updates at
the sample instants).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .compose import compose
from .control.controller import velocity_controller_model
from .control.design import VelocityDesign
from .errors import UserError
from .model import Model
from .models import dcmotor, linkage, sources
from .simulate import Simulator

__all__ = ["prosthetic_loop", "simulate_at_samples", "LoopError"]


class LoopError(UserError, ValueError):
    """A closed loop cannot be built from the arguments given."""


def prosthetic_loop(design: VelocityDesign, scale: float = 1.0, *, reference: Model | None = None,
                    alpha_start: float | None = None, name: str = "ProstheticVelocityLoop") -> Model:
    """The prosthetic finger's tip-speed loop as one model.

    ``ctrl.command -> dac -> motor.voltage``, ``motor.omega -> sign ->
    finger.omega`` (crank rate = -omega), ``finger.V3 -> ctrl.measurement``,
    ``ref.r -> ctrl.reference`` and, for a scheduled design, ``finger.alpha ->
    ctrl.schedule``; the motor's load torque, the crank acceleration input and
    the contact forces are zero. ``dac`` holds the command of sample k over
    [k Ts, (k + 1) Ts), the co-simulation's zero-order hold; it is also what
    breaks the loop (the controller's command depends on its measurement at
    the sample instant).

    Parameters
    ----------
    design : VelocityDesign
        A tip-speed design over the UnderactuatedFinger and DCMotor plant
        (:func:`fingersim.designs.prosthetic_design`).
    scale : float
        Linkage scale (:func:`fingersim.models.linkage.build`).
    reference : Model, optional
        A source with the output ``r`` (m/s); default
        :func:`fingersim.models.sources.approach_profile` with its defaults.
    alpha_start : float, optional
        Start value of the crank angle (rad); default the linkage's.
    name : str
        Name of the composed model.

    Returns
    -------
    Model
        The composed model (variables ``instance_variable``: ``finger_V3``,
        ``finger_alpha``, ``ctrl_command``, ``motor_current``, ...).

    Raises
    ------
    LoopError
        The design does not have one command, one measurement and at most one
        schedule, or the reference has no output ``r``.
    """
    ctrl = velocity_controller_model(design, name="LoopController")
    ins = {v.name for v in ctrl.inputs}
    if len(ctrl.outputs) != 1 or not {"reference", "measurement"} <= ins or ins - {"reference", "measurement",
                                                                                       "schedule"}:
        raise LoopError(f"prosthetic_loop: the design must have one command and the inputs reference, "
                        f"measurement (and schedule); it has inputs {sorted(ins)} and outputs "
                        f"{[v.name for v in ctrl.outputs]}")
    ref = reference if reference is not None else sources.approach_profile()
    if "r" not in {v.name for v in ref.outputs}:
        raise LoopError(f"prosthetic_loop: the reference {ref.name} has no output 'r'")
    finger = linkage.build(scale=scale) if alpha_start is None else linkage.build(scale=scale, alpha0=alpha_start)
    motor = dcmotor.build()
    sign = sources.gain(-1.0, "CrankSign", "rad/s", "crank rate = -motor speed")
    dac = sources.sample_delay(ctrl.sample_period, "CommandHold", "V", "held command")
    held_zero = [(inst, v) for inst, m, keep in (("motor", motor, {"voltage"}), ("finger", finger, {"omega"}))
                 for v in m.inputs if v.name not in keep]
    zero = sources.constant_source(
        "LoopZeroInputs", "The inputs of the loop held at zero",
        [(f"{inst}_{v.name}", 0.0, v.unit, v.description, v.display_unit) for inst, v in held_zero])
    comps = [("ref", ref), ("ctrl", ctrl), ("dac", dac), ("motor", motor), ("sign", sign),
             ("finger", finger), ("zero", zero)]
    conn = {"ctrl.reference": "ref.r", "ctrl.measurement": "finger.V3", "dac.u": f"ctrl.{ctrl.outputs[0].name}",
            "motor.voltage": "dac.y", "sign.u": "motor.omega", "finger.omega": "sign.y"}
    if "schedule" in ins:
        conn["ctrl.schedule"] = "finger.alpha"
    conn.update({f"{inst}.{v.name}": f"zero.{inst}_{v.name}" for inst, v in held_zero})
    return compose(name, comps, conn, "Tip-speed loop of the prosthetic finger (monolithic reference)",
                   stop_time=1.0, interval=ctrl.sample_period)


def simulate_at_samples(model: Model, stop: float, parameters: dict | None = None, *,
                        inputs: dict[str, Callable[[float], float]] | None = None,
                        rtol: float = 1e-12, atol: float = 1e-14) -> np.ndarray:
    """Simulate a sampled composed model on the grid of its sample instants, ``0 .. stop``.

    Parameters
    ----------
    model : Model
        A model with a sample period (e.g. :func:`prosthetic_loop`).
    stop : float
        Stop time (s), rounded to a whole number of sample periods.
    parameters : dict, optional
        Parameter values (SI) by the composed names, e.g. ``{"ref_t1": 0.25}``.
    inputs : dict, optional
        Functions of time for the model's inputs (a composed model has none).
    rtol, atol : float
        CVODES tolerances.

    Returns
    -------
    numpy.ndarray
        Structured array with ``time``, every state and every output.

    Raises
    ------
    LoopError
        The model has no sample period or ``stop`` is not after its start.
    """
    ts = model.sample_period
    if not ts:
        raise LoopError(f"simulate_at_samples: {model.name} has no sample period")
    n = int(round((stop - model.start_time) / ts))
    if n < 1:
        raise LoopError(f"simulate_at_samples: stop {stop} s is not after the start {model.start_time} s")
    grid = model.start_time + ts * np.arange(n + 1)
    return Simulator(model, parameters, rtol=rtol, atol=atol).run(grid, inputs)
