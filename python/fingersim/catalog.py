"""The catalog of fingersim: which models exist and how they are exported.

The one module that names models for the exporters. It owns

- :data:`MODELS`: model name -> builder of the default model definition
  (``fingersim build`` builds an FMU of each; ``fingersim modelica`` a block);
- :data:`LAYOUT`: the sub-package of each model in the Modelica package
  ``FingerSim`` and the sub-packages' descriptions;
- :func:`examples`: the paper examples (connected blocks with experiments);
- the default controller designs (:func:`default_velocity_controller`).

Everything is built lazily: importing the catalog builds no model and
designs no controller; :func:`build` builds one model, :func:`build_all`
all of them.
"""

from __future__ import annotations

import os
from pathlib import Path

from . import hand
from .compose import Example
from .errors import UnknownNameError
from .export.modelica import Layout, package_files, write_package
from .model import Model
from .models import coupling, dcmotor, finger_dynamics, grasp_object, hand_kinematics, linkage, sources

__all__ = ["MODELS", "LAYOUT", "build", "build_all", "names", "examples", "default_velocity_controller",
           "modelica_files", "write_modelica", "UnknownModelError", "CONTROLLER_STEP",
           "REFERENCE_EXCURSIONS"]


class UnknownModelError(UnknownNameError):
    """A model name that the catalog does not have."""

    kind = "model"


def default_velocity_controller() -> Model:
    """The VelocityController shipped by ``fingersim build``.

    The fixed-gain LQR design of the prosthetic study
    (:func:`fingersim.designs.prosthetic_design`) at mid-stroke, alpha =
    (1.658 + 0.6988) / 2 rad: DCMotor voltage -> fingertip speed V3, sample
    period 1 ms, inputs ``reference`` and ``measurement`` (m/s), output
    ``command`` (V, saturated at the motor's 6 V). Other designs (gain
    scheduled, pole placement, the exoskeleton's) are exported by the
    studies with :func:`fingersim.control.velocity_controller_model`.
    """
    # deferred: python-control (with scipy.signal) takes about 2 s to import, and the
    # catalog is imported by every command and by code that never designs a controller
    from . import designs
    from .control import velocity_controller_model
    alpha_mid = 0.5 * (linkage.ALPHA0 + linkage.ALPHA_END)
    return velocity_controller_model(designs.prosthetic_design("lqr", alphas=[alpha_mid]))


_GRASP_DESIGN = {}


def default_grasp_controller() -> Model:
    """The GraspController shipped by ``fingersim build``: :func:`fingersim.designs_grasp.design_grasp`
    with its defaults (one design for the three shipped GraspObjects), the fingertip-sensor variant by
    default (parameter ``sensorless`` = 0; 1 selects the estimate from the motor current). The design is
    made once per process."""
    # deferred: python-control (with scipy.signal) takes about 2 s to import, and the
    # catalog is imported by every command and by code that never designs a controller
    from . import designs_grasp
    from .control.grasp import grasp_controller_model
    if "design" not in _GRASP_DESIGN:
        _GRASP_DESIGN["design"] = designs_grasp.design_grasp()
    return grasp_controller_model(_GRASP_DESIGN["design"])


#: model name -> builder of its default definition (every model gets FMUs and a Modelica block)
MODELS = {
    "UnderactuatedFinger": linkage.build,
    "FingerDynamics": finger_dynamics.build_dynamics,
    "FingerInverseDynamics": finger_dynamics.build_inverse_dynamics,
    "DCMotor": dcmotor.build,
    "HandKinematics": hand_kinematics.build,
    "VelocityController": default_velocity_controller,
    "GraspObject": grasp_object.build,
    "ProstheticCoupling": coupling.build,
    "GraspController": default_grasp_controller,
}

#: excursion of the unbounded inputs in the regression references (:mod:`fingersim.references`):
#: model -> input -> how far the input moves away from its start value and back (a raised cosine
#: over the default experiment); inputs not listed keep their start value, inputs with a finite
#: min and max move to the middle of their range. The controllers see a speed reference and
#: measurement (and the grasp controller a force, current and motor speed) of the size of the
#: prosthetic studies, so that their references exercise the control law.
REFERENCE_EXCURSIONS = {
    "VelocityController": {"reference": 0.04, "measurement": 0.03},
    "GraspController": {"reference": 0.04, "measurement": 0.03, "force": 1.5, "current": 0.2, "omega": 2.0},
}

#: where the models go in the Modelica package FingerSim
LAYOUT = Layout(
    subpackages={
        "UnderactuatedFinger": "Linkage",
        "FingerDynamics": "Dynamics",
        "FingerInverseDynamics": "Dynamics",
        "DCMotor": "Actuators",
        "VelocityController": "Control",
        "HandKinematics": "Kinematics",
        "GraspObject": "Objects",
        "ProstheticCoupling": "Actuators",
        "GraspController": "Control",
    },
    descriptions={
        "Sources": "Signal sources of the examples (generated from fingersim.models.sources)",
        "Linkage": "Prosthetic-finger linkages",
        "Dynamics": "Rigid-body dynamics of the finger",
        "Actuators": "Drives of the prosthetic finger",
        "Kinematics": "Kinematics of the human hand (modified Denavit-Hartenberg chains of all five digits)",
        "Control": "Sampled-data (discrete-time) controllers",
        "Objects": "Grasped objects (contact models)",
    },
    first=("Sources", "Linkage", "Dynamics"),
)


def names() -> list[str]:
    """The names of the catalog's models."""
    return list(MODELS)


def build(name: str) -> Model:
    """Build the catalog's model ``name`` with its default parameters.

    Raises
    ------
    UnknownModelError
        If the catalog has no model of that name.
    """
    try:
        builder = MODELS[name]
    except KeyError:
        raise UnknownModelError.of(name, MODELS) from None
    return builder()


def build_all(only=None) -> dict:
    """Build every model of the catalog (or those named in ``only``): dict name -> Model."""
    return {name: build(name) for name in (MODELS if only is None else only)}


def _as_dict(models):
    if models is None:
        return build_all()
    if isinstance(models, Model):
        return {models.name: models}
    if isinstance(models, dict):
        return dict(models)
    return {m.name: m for m in models}


def modelica_files(models: dict | None = None) -> dict:
    """The files of the Modelica package: dict relative path -> text.

    ``models`` (dict name -> Model) defaults to every model of the catalog.
    """
    models = _as_dict(models)
    return package_files(models, examples(models), LAYOUT)


def write_modelica(out_dir: str | os.PathLike, models: dict | None = None) -> list[Path]:
    """Write the Modelica package ``FingerSim`` under ``out_dir`` (replacing it).

    Parameters
    ----------
    out_dir : str or path-like
        The folder that receives ``FingerSim/``.
    models : dict, sequence of Model or Model, optional
        Name -> Model, or models (default: every model of the catalog). The
        catalog's models go to their sub-packages with the paper examples
        that use them; other models go to ``FingerSim.Blocks``.

    Returns
    -------
    list of pathlib.Path
        The written files.

    Examples
    --------
    >>> import fingersim
    >>> written = fingersim.write_modelica("modelica", [fingersim.build("DCMotor")])  # doctest: +SKIP
    """
    models = _as_dict(models)
    return write_package(Path(out_dir), models, examples(models), LAYOUT)


# ------------------------------------------------------------------ examples
def examples(models):
    """The paper examples for the built ``models`` (dict name -> Model): those whose models exist.

    Returns
    -------
    list of fingersim.compose.Example
        Each with the class path of every instance in :data:`LAYOUT`.
    """
    out = []
    lk = models.get("UnderactuatedFinger")
    if lk is not None:
        w, wd = lk.variable("omega"), lk.variable("omega_dot")
        drive = sources.constant_source(
            "CrankDrive", "Constant crank rate and zero crank acceleration",
            [(v.name, v.start, v.unit, v.description, v.display_unit) for v in lk.inputs])
        ex = Example(
            "LinkagePaperRun",
            "Underactuated finger linkage at the paper's constant crank rate (Tables 2-4)",
            [("drive", drive), ("finger", lk)],
            {f"finger.{v.name}": f"drive.{v.name}" for v in lk.inputs},
            stop_time=lk.stop_time, interval=1e-3, tolerance=1e-10,
            documentation=(
                "The run of Soriano-Heras, Rubio and Barber (2024), Tables 2-4: the crank turns from "
                "alpha0 (the start value of finger.alpha) for "
                f"{lk.stop_time:g} s at the constant rate drive.k_omega = {w.start:.6g} {w.unit} with "
                f"the angular acceleration drive.k_omega_dot = {wd.start:g} {wd.unit}; these are the "
                "start values of finger's inputs omega and omega_dot, which the FMU and an unconnected "
                "input of the block declare too. The point positions (Table 2), the fingertip "
                "velocity (Table 3) and acceleration (Table 4) are the outputs of finger (mm in the "
                "tables)."))
        ex.paths = {"drive": LAYOUT.class_path("CrankDrive", "Sources"), "finger": LAYOUT.class_path(lk.name)}
        out.append(ex)
    inv = models.get("FingerInverseDynamics")
    fwd = models.get("FingerDynamics")
    if inv is not None:
        law = sources.noload_motion_law()
        conn = {f"inverse.{v.name}": f"motion.{v.name}" for v in inv.inputs}
        doc = ("The no-load test of Chen Chen et al. (2013), Section 6: the finger flexes from the "
               "extended position with the motion law theta_j = (D_j/2)(cos(pi time/t1) - 1), "
               "D = (85, 105, 70) deg (MCP, PIP, DIP), t1 = 10/26.1 s. ")
        ex = Example("NoLoadInverseDynamics",
                     "Muscle torques of the no-load flexion (inverse dynamics driven by the motion law)",
                     [("motion", law), ("inverse", inv)], conn, stop_time=law.stop_time, interval=1e-3,
                     tolerance=1e-12,
                     documentation=doc + "The inverse dynamics gives the muscle torques and their "
                                         "stiffness, damping and dynamic parts.")
        ex.paths = {"motion": LAYOUT.class_path(law.name, "Sources"), "inverse": LAYOUT.class_path(inv.name)}
        out.append(ex)
        if fwd is not None:
            force_inputs = [v for v in fwd.inputs if not v.name.startswith("tau_")]
            zero = sources.constant_source(
                "ZeroContactForces", "Zero contact forces (no load)",
                [(v.name, 0.0, v.unit, v.description, v.display_unit) for v in force_inputs])
            conn2 = dict(conn)
            for v in fwd.inputs:
                conn2[f"finger.{v.name}"] = (f"inverse.{v.name}" if v.name.startswith("tau_")
                                             else f"load.{v.name}")
            ex = Example("NoLoadForwardDynamics",
                         "Forward dynamics driven by the no-load muscle torques: follows the motion law",
                         [("motion", law), ("inverse", inv), ("load", zero), ("finger", fwd)], conn2,
                         stop_time=law.stop_time, interval=1e-3, tolerance=1e-12,
                         documentation=doc + "The torques of the inverse dynamics drive the forward "
                                             "dynamics (no contact forces), whose joint angles then "
                                             "follow the motion law up to the integration error.")
            ex.paths = {"motion": LAYOUT.class_path(law.name, "Sources"), "inverse": LAYOUT.class_path(inv.name),
                        "load": LAYOUT.class_path(zero.name, "Sources"), "finger": LAYOUT.class_path(fwd.name)}
            out.append(ex)
    hk = models.get("HandKinematics")
    if hk is not None:
        # the circular grasp of Table 4 at half of its largest closure within Table 6
        free = {j: 0.5 * hand.grasp_max_closure("circular", j) for j in hand.grasp_free_joints("circular")
                if j.endswith(("_dip", "_ip")) or j == "little_cmc"}
        q = hand.grasp_posture("circular", free)
        pose = sources.constant_source(
            "CircularGraspPose", "Joint angles of the circular grasp (Table 4) at half closure",
            [(v.name, float(q.get(v.name, 0.0)), v.unit, v.description, v.display_unit)
             for v in hk.inputs])
        ex = Example("CircularGrasp", "Fingertip positions of the five digits in a circular grasp",
                     [("pose", pose), ("hand", hk)], {f"hand.{v.name}": f"pose.{v.name}" for v in hk.inputs},
                     stop_time=1.0, interval=0.1, tolerance=1e-10,
                     documentation=("The circular grasp of Chen Chen et al. (2013), Table 4: the distal "
                                    "joints (and the little finger's CMC) at half of the largest "
                                    "closure that keeps every dependent joint inside the static ranges "
                                    "of Table 6, the other joints from the grasp table; the outputs "
                                    "are the fingertip positions in the hand frame."))
        ex.paths = {"pose": LAYOUT.class_path(pose.name, "Sources"), "hand": LAYOUT.class_path(hk.name)}
        out.append(ex)
    ctl = models.get("VelocityController")
    if ctl is not None and ctl.discretes:
        out.append(_controller_example(ctl, models.get("DCMotor")))
    for ex in out:
        ex.check()
    return out


#: the reference step of the controller example (plant output units, e.g. m/s of the fingertip)
CONTROLLER_STEP = 0.05


def _controller_example(ctl, motor=None):
    """The sampled controller driven by a reference step and a lagging measurement (and a motor)."""
    ts = ctl.sample_period
    t_step, tau = 10.5 * ts, 20 * ts
    sigs = []
    for v in ctl.inputs:
        if v.name.startswith("reference"):
            sigs.append((v.name, 0.0, CONTROLLER_STEP, t_step, None, v.unit, v.description, v.display_unit))
        elif v.name.startswith("measurement"):
            sigs.append((v.name, 0.0, CONTROLLER_STEP / 2, t_step, tau, v.unit, v.description, v.display_unit))
        else:
            sigs.append((v.name, v.start, v.start, t_step, None, v.unit, v.description, v.display_unit))
    drive = sources.step_source(
        "ControllerTestSignals", "Reference step and a lagging measurement that settles at half of it",
        sigs, documentation=(
            f"A reference step of {CONTROLLER_STEP:g} at t = {t_step:g} s (between two samples, so "
            "that no tool has to decide on which side of a sample instant it falls) and a measurement "
            f"that follows it with a first-order lag of {tau:g} s but settles at half of it (the "
            "open-loop stand-in of a plant with an unrejected load)."))
    comps = [("signals", drive), ("controller", ctl)]
    conn = {f"controller.{v.name}": f"signals.{v.name}" for v in ctl.inputs}
    paths = {"signals": LAYOUT.class_path(drive.name, "Sources"), "controller": LAYOUT.class_path(ctl.name)}
    doc = (f"The sampled controller {ctl.name} (sample period {ts:g} s) driven by a reference step and a "
           "measurement that lags it and settles at half of it: the integral of the error grows, the "
           "command saturates and the anti-windup holds the integrator. The run checks the sampled "
           "semantics of the generated when-clause against fingersim (the value at a sample instant is "
           "the one before the update, the left limit here).")
    cmd = ctl.outputs[0] if ctl.outputs else None
    if motor is not None and cmd is not None and any(v.unit == cmd.unit for v in motor.inputs):
        drv = next(v for v in motor.inputs if v.unit == cmd.unit)
        rest = [v for v in motor.inputs if v is not drv]
        comps.append(("motor", motor))
        paths["motor"] = LAYOUT.class_path(motor.name)
        conn[f"motor.{drv.name}"] = f"controller.{cmd.name}"
        if rest:
            load = sources.constant_source(
                "ZeroMotorLoad", f"Zero further inputs of {motor.name}",
                [(v.name, 0.0, v.unit, v.description, v.display_unit) for v in rest])
            comps.insert(-1, ("load", load))
            paths["load"] = LAYOUT.class_path(load.name, "Sources")
            conn.update({f"motor.{v.name}": f"load.{v.name}" for v in rest})
        doc += (f" The command drives {motor.name}.{drv.name} (open loop: the measurement is the signal "
                "above), so the continuous states integrate the command held between samples, which "
                "checks the intervals as well.")
    ex = Example(f"{ctl.name}Step", f"{ctl.name} driven by a reference step (sampled-data semantics)",
                 comps, conn, stop_time=300 * ts, interval=ts, tolerance=1e-10, documentation=doc)
    ex.paths = paths
    return ex

