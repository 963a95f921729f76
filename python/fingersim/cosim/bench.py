"""Cost of the co-simulation master against a hand-written ctypes loop over the same FMUs.

:func:`master_overhead` times :meth:`System.run <fingersim.cosim.System.run>`
on the prosthetic speed loop (VelocityController -> DCMotor ->
UnderactuatedFinger -> V3 back to the controller) against :func:`bare_loop`,
the same co-simulation written out by hand: the FMUs' own C functions
called through ctypes on preallocated buffers in the master's propagation
order, with the same recording. Both give bit-identical results (tested), so
the ratio of their costs is the master's overhead. The benchmark study
reports it.
"""

from __future__ import annotations

import ctypes
import os
import time

import numpy as np

from ..fmi import Instance
from .master import System

__all__ = ["speed_loop", "bare_loop", "master_overhead", "LOOP_CONNECTIONS", "LOOP_START_VALUES"]

#: the connections of the prosthetic speed loop
LOOP_CONNECTIONS = (("ctrl.command", "motor.voltage"), ("motor.omega", "finger.omega"),
                    ("finger.V3", "ctrl.measurement"))
#: start values of the loop: a tip-speed reference for the controller, the finger's solver tolerance
LOOP_START_VALUES = {"ctrl": {"reference": 0.03}, "finger": {"cs_rtol": 1e-9}}
_LOOP_MODELS = (("ctrl", "VelocityController"), ("motor", "DCMotor"), ("finger", "UnderactuatedFinger"))


def _path(fmu_dir, model, version):
    return os.path.join(os.fspath(fmu_dir), f"fmi{version}", f"{model}.fmu")


def speed_loop(fmu_dir="fmu", version=2):
    """The prosthetic speed loop as a :class:`~fingersim.cosim.System`.

    Parameters
    ----------
    fmu_dir : path-like
        Folder holding ``fmi2/`` and ``fmi3/`` with the built FMUs.
    version : {2, 3}
        FMI version of the three FMUs.

    Returns
    -------
    System
    """
    s = System()
    for name, model in _LOOP_MODELS:
        s.add_fmu(name, _path(fmu_dir, model, version), start_values=LOOP_START_VALUES.get(name))
    for a, b in LOOP_CONNECTIONS:
        s.connect(a, b)
    return s


def bare_loop(fmu_dir, stop_time, step, version=2, system=None):
    """The speed loop written out by hand: direct ctypes calls, no master.

    Each FMU is instantiated and initialised as the master does it (same
    start values, same logging set-up); then every communication point gets
    the controller's command and the motor's speed, sets the finger's speed
    and the motor's voltage, gets the finger's tip speed, sets the
    controller's measurement, records the six connected signals and steps
    the three FMUs (the master's propagation order).

    Parameters
    ----------
    fmu_dir : path-like
    stop_time, step : float
        From 0 to ``stop_time`` with communication step ``step``.
    version : {2, 3}
    system : System, optional
        ``speed_loop(fmu_dir, version)`` already built (its FMUs extracted),
        so that a timing leaves out the extraction, as a timed ``System.run``
        does.

    Returns
    -------
    numpy.ndarray
        Structured array with the fields of ``speed_loop().run(...)``.
    """
    if system is None:
        system = speed_loop(fmu_dir, version)
    comps = system._comps
    insts = {name: Instance(comps[name].path, "CS", name, unzipdir=comps[name].unzipdir,
                            model_description=comps[name].md) for name, _ in _LOOP_MODELS}
    try:
        for name, inst in insts.items():
            inst.initialize(0.0, stop_time, start_values=comps[name].start_values)
        pre = "fmi2" if version == 2 else "fmi3"
        real = "Real" if version == 2 else "Float64"
        dll = {n: i.fmu.dll for n, i in insts.items()}
        c = {n: i.fmu.component for n, i in insts.items()}
        vr = {full: insts[full.split(".")[0]].value_refs(
            [comps[full.split(".")[0]].vars[full.split(".")[1]].valueReference])
            for conn in LOOP_CONNECTIONS for full in conn}
        get = {n: getattr(d, pre + "Get" + real) for n, d in dll.items()}
        set_ = {n: getattr(d, pre + "Set" + real) for n, d in dll.items()}
        do = [(getattr(dll[n], pre + "DoStep"), c[n]) for n, _ in _LOOP_MODELS]
        v = (ctypes.c_double * 6)()          # command, voltage, omega_m, omega_f, V3, measurement
        cmd, volt, om, omf, v3, meas = (ctypes.cast(ctypes.byref(v, 8 * k), ctypes.POINTER(ctypes.c_double))
                                        for k in range(6))
        n = int(round(stop_time / step))
        rec = np.empty((n + 1, 6))
        row, rec_at, v_at = 48, rec.ctypes.data, ctypes.addressof(v)
        g_ctrl, g_motor, g_finger = get["ctrl"], get["motor"], get["finger"]
        s_ctrl, s_motor, s_finger = set_["ctrl"], set_["motor"], set_["finger"]
        c_ctrl, c_motor, c_finger = c["ctrl"], c["motor"], c["finger"]
        vr_cmd, vr_volt, vr_om = vr["ctrl.command"], vr["motor.voltage"], vr["motor.omega"]
        vr_omf, vr_v3, vr_meas = vr["finger.omega"], vr["finger.V3"], vr["ctrl.measurement"]
        memmove = ctypes.memmove
        extra = (1,) if version == 2 else (True,) + tuple(
            ctypes.byref(x) for x in (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()))
        tail = () if version == 2 else (1,)
        for k in range(n + 1):
            t = k * step
            if g_ctrl(c_ctrl, vr_cmd, 1, cmd, *tail) > 1 or g_motor(c_motor, vr_om, 1, om, *tail) > 1:
                raise RuntimeError(f"a get failed at t = {t:g}")
            v[3] = v[2]
            if s_finger(c_finger, vr_omf, 1, omf, *tail) > 1:
                raise RuntimeError(f"a set failed at t = {t:g}")
            v[1] = v[0]
            if s_motor(c_motor, vr_volt, 1, volt, *tail) > 1 or g_finger(c_finger, vr_v3, 1, v3, *tail) > 1:
                raise RuntimeError(f"a get/set failed at t = {t:g}")
            v[5] = v[4]
            if s_ctrl(c_ctrl, vr_meas, 1, meas, *tail) > 1:
                raise RuntimeError(f"a set failed at t = {t:g}")
            memmove(rec_at + k * row, v_at, row)
            if k == n:
                break
            for f, comp in do:
                if f(comp, t, step, *extra) > 1:
                    raise RuntimeError(f"a doStep failed at t = {t:g}")
    finally:
        for inst in insts.values():
            inst.free()
    names = ["ctrl.command", "motor.voltage", "motor.omega", "finger.omega", "finger.V3", "ctrl.measurement"]
    out = np.zeros(n + 1, dtype=[("time", np.float64)] + [(x, np.float64) for x in names])
    out["time"] = np.arange(n + 1) * step
    for j, x in enumerate(names):
        out[x] = rec[:, j]
    return out


def master_overhead(fmu_dir="fmu", version=2, stop_time=2.0, step=1e-3, rounds=7):
    """Thread CPU time of ``System.run`` against :func:`bare_loop`, interleaved rounds.

    Parameters
    ----------
    fmu_dir : path-like
    version : {2, 3}
    stop_time, step : float
        The run timed (default 2000 communication steps).
    rounds : int
        Each round runs both once (alternating which goes first); medians are
        reported.

    Returns
    -------
    dict
        ``master_us_per_step``, ``bare_us_per_step`` (medians over the rounds,
        instantiation to free included in both), ``ratio`` (master / bare),
        ``identical`` (the two results are bit-identical), ``steps``,
        ``rounds``, ``version``.
    """
    n = int(round(stop_time / step))
    system = speed_loop(fmu_dir, version)
    tm, tb = [], []
    identical = True
    for r in range(rounds):
        order = ("master", "bare") if r % 2 == 0 else ("bare", "master")
        for which in order:
            t0 = time.thread_time()
            if which == "master":
                a = system.run(stop_time, step, progress=False)
                tm.append(time.thread_time() - t0)
            else:
                b = bare_loop(fmu_dir, stop_time, step, version, system)
                tb.append(time.thread_time() - t0)
        identical = identical and a.dtype == b.dtype and all(np.array_equal(a[x], b[x]) for x in a.dtype.names)
    m, b_ = float(np.median(tm)), float(np.median(tb))
    return {"master_us_per_step": 1e6 * m / n, "bare_us_per_step": 1e6 * b_ / n, "ratio": m / b_,
            "identical": bool(identical), "steps": n, "rounds": rounds, "version": version}
