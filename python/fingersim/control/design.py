"""Velocity designs: their data, closed loops, JSON save and load."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import control
import numpy as np

from .. import __version__
from ..model import Model
from .exceptions import DesignError, DesignFileError, PlantMismatchError
from .linearize import _names
from .runtime import ControllerRuntime

__all__ = ["DesignPoint", "Schedule", "VelocityDesign", "closed_loop", "load", "FORMAT", "FORMAT_VERSION"]

#: file format name and version of a saved design
FORMAT = "fingersim.VelocityDesign"
FORMAT_VERSION = 1


def _dm(a):
    """A numpy matrix as a sparse CasADi DM (exact zeros dropped, so they add no terms)."""
    return ca.sparsify(ca.DM(np.asarray(a, dtype=float)))


@dataclass
class DesignPoint:
    """The controller (and its discrete plant) at one operating point.

    Attributes
    ----------
    Ac, Bc, Cc, Dc : ndarray
        Linear controller: ``xc+ = Ac xc + Bc w``, ``v = Cc xc + Dc w`` with
        ``w = (reference, measurement)``.
    Baw : ndarray
        Anti-windup input matrix (multiplies ``clip(v) - v``).
    K, L : ndarray
        State feedback ``(Kx, Ki)`` and predictor gain.
    Ad, Bd, Cd, Dd : ndarray
        The plant discretised by zero-order hold.
    poles : ndarray (complex)
        Closed-loop poles (discrete).
    value : float or None
        The scheduling variable's value (None for a fixed design).
    operating_point : dict
        What the plant linearisation recorded (``StateSpace.fingersim``).
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Baw: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    poles: np.ndarray
    value: float | None = None
    operating_point: dict = field(default_factory=dict)

    _MATS = ("Ac", "Bc", "Cc", "Dc", "Baw", "K", "L", "Ad", "Bd", "Cd", "Dd")

    def to_json(self):
        d = {k: np.asarray(getattr(self, k)).tolist() for k in self._MATS}
        d["shapes"] = {k: list(np.asarray(getattr(self, k)).shape) for k in self._MATS}
        d["poles"] = [[float(z.real), float(z.imag)] for z in np.asarray(self.poles)]
        d["value"] = self.value
        d["operating_point"] = self.operating_point
        return d

    @classmethod
    def from_json(cls, d):
        mats = {k: np.array(d[k], dtype=float).reshape(d["shapes"][k]) for k in cls._MATS}
        poles = np.array([complex(a, b) for a, b in d["poles"]])
        return cls(**mats, poles=poles, value=d["value"], operating_point=d.get("operating_point", {}))


@dataclass
class Schedule:
    """The scheduling variable of a gain-scheduled design.

    Attributes
    ----------
    name : str
        What is scheduled on (e.g. ``'alpha'``); the controller model's
        extra input is called ``schedule`` and carries this variable.
    unit : str
        Its unit (e.g. ``'rad'``).
    description : str
    """

    name: str
    unit: str = "1"
    description: str = ""


@dataclass
class VelocityDesign:
    """A discrete-time velocity controller with integral action (fixed or gain-scheduled).

    Build it with :func:`design_lqr`, :func:`design_place` or
    :func:`gain_schedule`; save with :meth:`save`, load with :func:`load`.

    Attributes
    ----------
    plant : str
        Name of the plant it was designed for.
    plant_inputs, plant_outputs, plant_states : list of str
        The plant's signals: commands, measured velocities, states.
    Ts : float
        Sample period, s.
    method : str
        ``'lqr'`` or ``'place'``.
    settings : dict
        Weights (``Q``, ``R``), observer noise (``Su``, ``Sy``) or poles,
        anti-windup gain: everything the design was made from.
    points : list of DesignPoint
        One for a fixed design; one per scheduling value otherwise.
    schedule : Schedule or None
    command_min, command_max : list of float or None
        Saturation of each command (None: no saturation).
    """

    plant: str
    plant_inputs: list
    plant_outputs: list
    plant_states: list
    Ts: float
    method: str
    settings: dict
    points: list
    schedule: Schedule | None = None
    command_min: list | None = None
    command_max: list | None = None
    description: str = ""
    units: dict = field(default_factory=dict)

    # ---------------------------------------------------------- names
    @property
    def n_commands(self):
        return len(self.plant_inputs)

    @property
    def n_measurements(self):
        return len(self.plant_outputs)

    @property
    def scheduled(self):
        return self.schedule is not None

    def _signal(self, prefix, names):
        return [prefix] if len(names) == 1 else [f"{prefix}_{n}" for n in names]

    @property
    def reference_names(self):
        """Controller input names of the references (``reference`` if SISO)."""
        return self._signal("reference", self.plant_outputs)

    @property
    def measurement_names(self):
        """Controller input names of the measurements (``measurement`` if SISO)."""
        return self._signal("measurement", self.plant_outputs)

    @property
    def command_names(self):
        """Controller output names (``command`` if SISO)."""
        return self._signal("command", self.plant_inputs)

    @property
    def feedforward_names(self):
        """Feedforward input names of the model with ``feedforward=True`` (``feedforward`` if SISO)."""
        return self._signal("feedforward", self.plant_inputs)

    @property
    def state_names(self):
        """Controller state names: ``xhat_<plant state>`` then ``xi_<measurement>``."""
        return [f"xhat_{s}" for s in self.plant_states] + [f"xi_{y}" for y in self.plant_outputs]

    @property
    def signature(self):
        """Hash of the plant's name and interface (what a plant must match to use this design)."""
        return _signature(self.plant, self.plant_inputs, self.plant_outputs, self.plant_states)

    @property
    def values(self):
        """Scheduling values of the points (None for a fixed design)."""
        return None if self.schedule is None else np.array([pt.value for pt in self.points])

    # ------------------------------------------------------- matrices
    def _interval(self, s):
        """``(j, w)``: interval j of the table and the weight of point j+1 (0 <= w <= 1)."""
        vals = self.values
        s = min(max(float(s), vals[0]), vals[-1])
        j = int(np.searchsorted(vals, s, side="right")) - 1
        j = min(max(j, 0), len(vals) - 2)
        return j, (s - vals[j]) / (vals[j + 1] - vals[j])

    def matrices(self, schedule=None):
        """``(Ac, Bc, Cc, Dc, Baw)`` of the controller, interpolated at ``schedule`` if scheduled.

        Interpolation: ``M = M_j + w (M_{j+1} - M_j)`` on the interval j
        holding the clamped value, ``w = (s - s_j) / (s_{j+1} - s_j)``.
        """
        keys = ("Ac", "Bc", "Cc", "Dc", "Baw")
        if not self.scheduled:
            return tuple(getattr(self.points[0], k) for k in keys)
        if schedule is None:
            raise DesignError(f"the design for {self.plant} is scheduled on {self.schedule.name}: "
                              "give its value (schedule=...)")
        if len(self.points) == 1:
            return tuple(getattr(self.points[0], k) for k in keys)
        j, w = self._interval(schedule)
        a, b = self.points[j], self.points[j + 1]
        return tuple(getattr(a, k) + w * (getattr(b, k) - getattr(a, k)) for k in keys)

    def point(self, schedule=None):
        """The design point nearest to ``schedule`` (the only one for a fixed design)."""
        if not self.scheduled or schedule is None:
            return self.points[0]
        return self.points[int(np.argmin(np.abs(self.values - float(schedule))))]

    def controller_ss(self, schedule=None):
        """The linear controller as a discrete :class:`control.StateSpace` (dt = Ts).

        Inputs ``reference_names + measurement_names``, outputs
        ``command_names``, states ``state_names``.
        """
        Ac, Bc, Cc, Dc, _ = self.matrices(schedule)
        return control.StateSpace(Ac, Bc, Cc, Dc, self.Ts,
                                  inputs=self.reference_names + self.measurement_names,
                                  outputs=self.command_names, states=self.state_names,
                                  name="VelocityController")

    # --------------------------------------------------- closed loops
    def closed_loop(self, plant_ss=None, schedule=None):
        """See :func:`closed_loop`."""
        return closed_loop(self, plant_ss, schedule)

    # --------------------------------------------------- loop analysis
    def discrete_plant(self, plant_ss=None, schedule=None) -> control.StateSpace:
        """The plant at the design's sample period (ZOH if ``plant_ss`` is continuous).

        Default: the design's own discrete plant (at the point nearest to ``schedule``).
        """
        if plant_ss is None:
            pt = self.point(schedule)
            return control.StateSpace(pt.Ad, pt.Bd, pt.Cd, pt.Dd, self.Ts, inputs=list(self.plant_inputs),
                                      outputs=list(self.plant_outputs), states=list(self.plant_states),
                                      name=self.plant)
        if plant_ss.isctime():
            return plant_ss.sample(self.Ts, method="zoh")
        if not math.isclose(float(plant_ss.dt), self.Ts, rel_tol=1e-12):
            raise DesignError(f"the plant samples every {plant_ss.dt} s, the design every {self.Ts} s")
        return plant_ss

    def loop_gain(self, plant_ss=None, schedule=None) -> control.StateSpace:
        """The discrete loop gain broken at the plant input, ``L(z) = -C_y(z) P(z)``.

        ``C_y`` is the controller from the measurements to the commands (the
        references set to zero), ``P`` the plant (see :meth:`discrete_plant`);
        with the negative-feedback convention the loop is ``u = -L u``, so
        :func:`control.stability_margins` of ``L`` gives the margins.
        """
        ny = self.n_measurements
        ctrl = self.controller_ss(schedule if self.scheduled else None)
        Cy = ctrl[:, ny:]
        return -Cy * self.discrete_plant(plant_ss, schedule)

    def margins(self, plant_ss=None, schedule=None) -> dict:
        """Gain and phase margins of the loop broken at the plant input (single-input plants).

        Returns
        -------
        dict
            ``gain_margin_dB`` (inf if the phase never crosses -180 deg),
            ``phase_margin_deg``, ``crossover_rad_s`` (gain crossover) and
            ``phase_crossover_rad_s``, from :func:`control.stability_margins`
            of :meth:`loop_gain`.
        """
        if self.n_commands != 1 or self.n_measurements != 1:
            raise DesignError("margins are defined for one command and one measurement; use loop_gain() "
                              "and python-control's MIMO tools otherwise")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(self.loop_gain(plant_ss, schedule), returnall=False)
        return {"gain_margin_dB": float(20 * np.log10(gm)) if np.isfinite(gm) else float("inf"),
                "phase_margin_deg": float(pm), "crossover_rad_s": float(wgc),
                "phase_crossover_rad_s": float(wpc)}

    def frequency_response(self, omega, plant_ss=None, schedule=None, loop="closed"):
        """Frequency response of the loop (``loop='open'``: :meth:`loop_gain`) or of the
        closed loop (``'closed'``: :meth:`closed_loop`, references to plant outputs and commands).

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s (below the Nyquist frequency pi / Ts).
        plant_ss, schedule : optional
            As in :meth:`closed_loop`.
        loop : {'closed', 'open'}

        Returns
        -------
        control.FrequencyResponseData
        """
        if loop == "open":
            sys = self.loop_gain(plant_ss, schedule)
        elif loop == "closed":
            sys = self.closed_loop(plant_ss, schedule)
        else:
            raise DesignError(f"loop must be 'open' or 'closed', not {loop!r}")
        return control.frequency_response(sys, np.asarray(omega, dtype=float))

    def simulate(self, T, reference, plant_ss=None, schedule=None, X0=0.0):
        """Linear closed-loop response by :func:`control.forced_response`.

        Parameters
        ----------
        T : array_like
            Sample times (multiples of Ts from 0).
        reference : array_like
            References, shape (n_measurements, len(T)) or (len(T),) for SISO.
        plant_ss : control.StateSpace, optional
            Plant (continuous, discretised by ZOH); default the design's own
            discrete plant at ``schedule``.

        Returns
        -------
        control.TimeResponseData
            Outputs: the plant outputs then the commands.
        """
        sys = self.closed_loop(plant_ss, schedule)
        return control.forced_response(sys, T=np.asarray(T, dtype=float), U=np.asarray(reference, dtype=float),
                                       X0=X0)

    # --------------------------------------------- nonlinear controller
    def runtime(self, reference_state=False):
        """A :class:`ControllerRuntime` (the saturated controller, sample by sample)."""
        return ControllerRuntime(self, reference_state)

    def run(self, reference, measurement, schedule=None, feedforward=None, reference_state=False):
        """Commands of the saturated controller for sequences of inputs (from rest).

        Parameters
        ----------
        reference, measurement : array_like
            Shape (N,) for SISO or (N, n_measurements).
        schedule : array_like, optional
            Shape (N,); required for a scheduled design.
        feedforward : array_like, optional
            Shape (N,) for one command or (N, n_commands): added to the
            feedback command before the saturation (see the module's
            *Feedforward*); what the model with ``feedforward=True`` computes.
        reference_state : bool
            State feedback on ``xhat - Nx r`` (the model's ``reference_state``).

        Returns
        -------
        ndarray
            Commands, shape (N,) for one command or (N, n_commands).
        """
        rt = self.runtime(reference_state)
        r = np.asarray(reference, dtype=float).reshape(len(reference), -1)
        y = np.asarray(measurement, dtype=float).reshape(len(measurement), -1)
        s = [None] * len(r) if schedule is None else list(np.asarray(schedule, dtype=float))
        if feedforward is None:
            out = np.array([rt.step(rk, yk, sk) for rk, yk, sk in zip(r, y, s)])
        else:
            f = np.asarray(feedforward, dtype=float).reshape(len(feedforward), -1)
            if len(f) != len(r):
                raise DesignError(f"feedforward has {len(f)} samples, the references {len(r)}")
            out = np.array([rt.step(rk, yk, sk, fk) for rk, yk, sk, fk in zip(r, y, s, f)])
        return out[:, 0] if self.n_commands == 1 else out

    # ----------------------------------------------------- save/load
    def to_json(self):
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "fingersim_version": __version__,
            "description": self.description,
            "plant": {"name": self.plant, "signature": self.signature, "inputs": list(self.plant_inputs),
                      "outputs": list(self.plant_outputs), "states": list(self.plant_states)},
            "Ts": self.Ts, "method": self.method, "settings": _jsonable(self.settings),
            "schedule": None if self.schedule is None else vars(self.schedule),
            "command_min": self.command_min, "command_max": self.command_max,
            "units": dict(self.units), "points": [pt.to_json() for pt in self.points],
        }

    def save(self, path):
        """Write the design as JSON to ``path`` (floats round-trip exactly)."""
        Path(path).write_text(json.dumps(self.to_json(), indent=1))
        return Path(path)

    @classmethod
    def from_json(cls, d, source="<design>"):
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise DesignFileError(f"{source} is not a fingersim velocity design")
        if d.get("format_version") != FORMAT_VERSION:
            raise DesignFileError(f"{source} has design format version {d.get('format_version')}; "
                                  f"this fingersim reads version {FORMAT_VERSION}")
        try:
            pl = d["plant"]
            des = cls(plant=pl["name"], plant_inputs=pl["inputs"], plant_outputs=pl["outputs"],
                      plant_states=pl["states"], Ts=float(d["Ts"]), method=d["method"],
                      settings=d["settings"], points=[DesignPoint.from_json(p) for p in d["points"]],
                      schedule=None if d["schedule"] is None else Schedule(**d["schedule"]),
                      command_min=d["command_min"], command_max=d["command_max"],
                      description=d.get("description", ""), units=d.get("units", {}))
        except (KeyError, TypeError, ValueError) as e:
            raise DesignFileError(f"{source} is a damaged velocity design ({e})") from None
        if des.signature != pl.get("signature"):
            raise DesignFileError(f"{source}: the plant signature does not match its interface (edited file?)")
        return des

    def check_plant(self, plant, source="the controller"):
        """Raise :class:`PlantMismatchError` unless ``plant`` is the plant of this design.

        ``plant`` is a plant name, a :class:`fingersim.model.Model` (its name
        must match and it must have the design's commands as inputs, its
        measurements as outputs and its states), or a
        :class:`control.StateSpace` (name and signals must match).
        """
        name = plant if isinstance(plant, str) else getattr(plant, "name", None)
        if name != self.plant:
            raise PlantMismatchError(f"{source} was designed for plant {self.plant!r}, not {name!r}")
        if isinstance(plant, Model):
            have_in = _names(plant.inputs)
            have_out = [v.name for v in plant.states if v.output] + _names(plant.outputs)
            have_x = _names(plant.states)
            missing = ([n for n in self.plant_inputs if n not in have_in]
                       + [n for n in self.plant_outputs if n not in have_out]
                       + [n for n in self.plant_states if n not in have_x])
            if missing:
                raise PlantMismatchError(f"{source} was designed for plant {self.plant!r} with signals "
                                         f"{', '.join(missing)}, which this {name!r} lacks")
        elif isinstance(plant, control.StateSpace):
            sig = _signature(name, plant.input_labels, plant.output_labels, plant.state_labels)
            if sig != self.signature:
                raise PlantMismatchError(
                    f"{source} was designed for plant {self.plant!r} with inputs {self.plant_inputs}, "
                    f"outputs {self.plant_outputs}, states {self.plant_states}; this {name!r} has inputs "
                    f"{plant.input_labels}, outputs {plant.output_labels}, states {plant.state_labels}")
        return self


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        if np.iscomplexobj(v):
            return [[float(z.real), float(z.imag)] for z in v.ravel()]
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, complex):
        return [v.real, v.imag]
    return v


def _signature(name, inputs, outputs, states):
    text = json.dumps([name, list(inputs), list(outputs), list(states)])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load(path, plant=None):
    """Load a saved :class:`VelocityDesign`.

    Parameters
    ----------
    path : path
    plant : str, Model or control.StateSpace, optional
        The plant it is to be used with; checked by
        :meth:`VelocityDesign.check_plant`.

    Raises
    ------
    DesignFileError
        Not a (readable) design file.
    PlantMismatchError
        ``controller <path> was designed for plant X, not Y``.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DesignFileError(f"cannot read the design {path}: {e}") from None
    design = VelocityDesign.from_json(data, source=str(path))
    if plant is not None:
        design.check_plant(plant, source=f"controller {path}")
    return design



def _discrete_plant(plant_ss, Ts):
    """``(Ad, Bd, Cd, Dd)`` of the plant at sample period Ts (ZOH if continuous)."""
    if not isinstance(plant_ss, control.StateSpace):
        raise DesignError("the plant must be a control.StateSpace (see fingersim.control.linearize)")
    if not (Ts > 0 and math.isfinite(Ts)):
        raise DesignError(f"the sample period must be positive, not {Ts}")
    if plant_ss.nstates == 0:
        raise DesignError(f"plant {plant_ss.name!r} has no states: a velocity controller needs dynamics")
    if plant_ss.isctime(strict=True):
        d = plant_ss.sample(Ts, method="zoh")
    elif plant_ss.isdtime(strict=True) and np.isclose(plant_ss.dt, Ts, rtol=1e-12, atol=0):
        d = plant_ss
    else:
        raise DesignError(f"plant {plant_ss.name!r} has dt = {plant_ss.dt}; give it in continuous time "
                          f"or sampled at Ts = {Ts}")
    Ad, Bd, Cd, Dd = (np.asarray(m, dtype=float) for m in (d.A, d.B, d.C, d.D))
    if np.any(Dd != 0):
        raise DesignError(f"plant {plant_ss.name!r} has direct feedthrough from its inputs to its "
                          "measurements (D != 0); the velocity controllers need D = 0")
    return Ad, Bd, Cd, Dd




def closed_loop(design, plant_ss=None, schedule=None):
    """The discrete closed loop of a design's linear controller and a plant.

    Parameters
    ----------
    design : VelocityDesign
    plant_ss : control.StateSpace, optional
        Continuous plant (discretised by ZOH with the design's Ts) or
        discrete with dt = Ts; default the design's own discrete plant (at
        the point nearest to ``schedule``).
    schedule : float, optional
        Scheduling value (scheduled designs).

    Returns
    -------
    control.StateSpace
        dt = Ts; inputs the references, outputs the plant outputs then the
        commands; states the plant's then the controller's.

    Raises
    ------
    DesignError
        If a pole is on or outside the unit circle.
    """
    Ac, Bc, Cc, Dc, _ = design.matrices(schedule)
    if plant_ss is None:
        pt = design.point(schedule)
        Ad, Bd, Cd, Dd = pt.Ad, pt.Bd, pt.Cd, pt.Dd
        pname, x_labels = design.plant, list(design.plant_states)
    else:
        if list(plant_ss.input_labels) != list(design.plant_inputs) or \
                list(plant_ss.output_labels) != list(design.plant_outputs):
            raise PlantMismatchError(
                f"the controller was designed for plant {design.plant!r} (inputs {design.plant_inputs}, "
                f"outputs {design.plant_outputs}), not {plant_ss.name!r} (inputs {plant_ss.input_labels}, "
                f"outputs {plant_ss.output_labels})")
        Ad, Bd, Cd, Dd = _discrete_plant(plant_ss, design.Ts)
        pname, x_labels = plant_ss.name, list(plant_ss.state_labels)
    ny = Cd.shape[0]
    Dr, Dy = Dc[:, :ny], Dc[:, ny:]
    Bcr, Bcy = Bc[:, :ny], Bc[:, ny:]
    E = np.linalg.inv(np.eye(Dd.shape[1]) - Dy @ Dd)
    # u = E (Dy Cd x + Cc xc + Dr r); y = Cd x + Dd u
    Ux, Uc, Ur = E @ Dy @ Cd, E @ Cc, E @ Dr
    Yx, Yc, Yr = Cd + Dd @ Ux, Dd @ Uc, Dd @ Ur
    A = np.block([[Ad + Bd @ Ux, Bd @ Uc], [Bcy @ Yx, Ac + Bcy @ Yc]])
    B = np.vstack([Bd @ Ur, Bcr + Bcy @ Yr])
    C = np.vstack([np.hstack([Yx, Yc]), np.hstack([Ux, Uc])])
    D = np.vstack([Yr, Ur])
    sys = control.StateSpace(A, B, C, D, design.Ts, inputs=design.reference_names,
                             outputs=list(design.plant_outputs) + design.command_names,
                             states=[f"plant_{s}" for s in x_labels] + design.state_names,
                             name=f"{pname}_closed_loop")
    radius = float(np.max(np.abs(sys.poles())))
    if not radius < 1.0:
        raise DesignError(f"the closed loop of the controller for {design.plant!r} with {pname!r}"
                          + (f" at {design.schedule.name} = {schedule:g}" if design.scheduled and schedule is not None
                             else "")
                          + f" is unstable: largest |pole| = {radius:.6g}")
    return sys


