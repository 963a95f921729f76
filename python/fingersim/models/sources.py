"""Signal sources for the examples: small models whose outputs are
expressions of time and parameters (no inputs).

They are model definitions like any other (:class:`fingersim.model.Model`),
so the Modelica exporter writes them as blocks of ``FingerSim.Sources`` and
the tests evaluate the very same expressions with CasADi. They are not in
:data:`fingersim.catalog.MODELS` (no FMUs are built for them).
"""

from __future__ import annotations

import math

import casadi as ca

from ..model import Model

__all__ = ["constant_source", "step_source", "noload_motion_law", "approach_profile", "sample_delay", "gain", "NOLOAD_RANGE_DEG", "NOLOAD_CYCLES_PER_10S"]

#: flexion ranges of the no-load test (Chen Chen et al. 2013, Section 6), deg: MCP, PIP, DIP
NOLOAD_RANGE_DEG = (85.0, 105.0, 70.0)
#: mean number of no-load cycles in 10 s of the men (Table 9)
NOLOAD_CYCLES_PER_10S = 26.1


def constant_source(name, description, signals):
    """A source of constant signals, one tunable parameter ``k_<signal>`` each.

    Parameters
    ----------
    name, description : str
    signals : sequence of tuples
        ``(signal name, value, unit, description, display unit or None)``.
    """
    m = Model(name, description, documentation=(
        "Constant signals; each output equals its parameter k_<output>."))
    for sig, value, unit, desc, disp in signals:
        k = m.add_parameter("k_" + sig, value, unit, f"value of {sig}", display_unit=disp, tunable=True)
        m.add_output(sig, k, unit, desc, display_unit=disp)
    return m.validate()


def step_source(name, description, signals, documentation=""):
    """A source of steps, optionally first-order filtered, one group of parameters per signal.

    Each output is ``initial + (final - initial) s(time)`` with ``s = 0`` before
    ``step_time`` and, from it on, ``s = 1`` (a step) or ``s = 1 - exp(-(time -
    step_time) / time_constant)`` (the step response of a first-order lag).

    Parameters
    ----------
    name, description : str
    signals : sequence of tuples
        ``(signal name, initial, final, step_time, time_constant or None, unit,
        description, display unit or None)``; the parameters are
        ``<signal>_initial``, ``<signal>_final``, ``<signal>_step_time`` and
        (with a time constant) ``<signal>_time_constant``.
    """
    m = Model(name, description, documentation=documentation or (
        "Steps from <signal>_initial to <signal>_final at <signal>_step_time, either sharp or\n"
        "the response of a first-order lag with <signal>_time_constant."))
    for sig, initial, final, t_step, tau, unit, desc, disp in signals:
        a = m.add_parameter(sig + "_initial", initial, unit, f"value of {sig} before the step", display_unit=disp)
        b = m.add_parameter(sig + "_final", final, unit, f"final value of {sig}", display_unit=disp)
        ts = m.add_parameter(sig + "_step_time", t_step, "s", f"time of the step of {sig}")
        if tau:
            T = m.add_parameter(sig + "_time_constant", tau, "s", f"time constant of the lag of {sig}", min=0.0)
            m.add_assertion(T > 0, f"{sig}_time_constant must be positive")
            shape = ca.if_else(m.t >= ts, 1 - ca.exp(-(m.t - ts) / T), 0)
        else:
            shape = ca.if_else(m.t >= ts, 1, 0)
        m.add_output(sig, a + (b - a) * shape, unit, desc, display_unit=disp)
    return m.validate()


def noload_motion_law(joints=("mcp", "pip", "dip"), range_deg=NOLOAD_RANGE_DEG,
                      t1=10.0 / NOLOAD_CYCLES_PER_10S):
    """The no-load flexion motion law ``theta_j = (D_j/2) (cos(pi t / t1) - 1)``.

    Flexion is negative: each joint moves from 0 (extended) to ``-D_j`` at
    ``t = t1``. The rates and accelerations are the time derivatives of the
    angles by automatic differentiation.
    """
    m = Model("NoLoadMotion",
              "No-load flexion motion law theta_j = (D_j/2)(cos(pi time/t1) - 1) with its derivatives",
              stop_time=t1, documentation=(
                  "The motion of the no-load test (Chen Chen et al. 2013, Section 6): every joint\n"
                  "flexes from the extended finger (0) to -D_j in t1 with a cosine law, so that the\n"
                  "rate is zero at both ends. Rates and accelerations are derived by automatic\n"
                  "differentiation of the angles with respect to time."))
    t1s = m.add_parameter("t1", t1, "s", "duration of the flexion", min=0.0)
    m.add_assertion(t1s > 0, "t1 must be positive")
    angles = []
    for j, d in zip(joints, range_deg):
        D = m.add_parameter("D_" + j, math.radians(d), "rad", f"flexion range of the {j.upper()} joint",
                            display_unit="deg")
        angles.append((j, D / 2 * (ca.cos(math.pi * m.t / t1s) - 1)))
    for j, th in angles:
        m.add_output("theta_" + j, th, "rad", f"{j.upper()} joint angle (flexion negative)",
                     display_unit="deg")
    for j, th in angles:
        m.add_output("omega_" + j, ca.jacobian(th, m.t), "rad/s", f"{j.upper()} joint rate",
                     display_unit="deg/s")
    for j, th in angles:
        m.add_output("domega_" + j, ca.jacobian(ca.jacobian(th, m.t), m.t), "rad/s2",
                     f"{j.upper()} joint acceleration", display_unit="deg/s2")
    return m.validate()


def _smoothstep(s):
    s = ca.fmin(ca.fmax(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def approach_profile(v_approach=0.040, v_contact=0.015, t_ramp=0.10, t1=0.5, t_transition=0.10,
                     name="GraspApproachProfile"):
    """The tip-speed reference of a grasp: ramp to ``v_approach``, hold, slow down to ``v_contact``, hold.

    ``r = v_approach S(time / t_ramp)`` before ``t1``, then
    ``v_approach + (v_contact - v_approach) S((time - t1) / t_transition)``,
    with the smoothstep ``S(s) = 3 s^2 - 2 s^3`` clamped to [0, 1] (continuous
    speed and acceleration at both ends of each change).
    """
    m = Model(name, "Tip-speed reference of a grasp: smooth ramp to the approach speed, smooth change to the "
              "contact speed", stop_time=t1 + t_transition + 0.5, documentation=approach_profile.__doc__)
    va = m.add_parameter("v_approach", v_approach, "m/s", "approach tip speed", display_unit="mm/s")
    vc = m.add_parameter("v_contact", v_contact, "m/s", "contact tip speed", display_unit="mm/s")
    tr = m.add_parameter("t_ramp", t_ramp, "s", "duration of the ramp 0 -> v_approach", min=0.0)
    ts = m.add_parameter("t1", t1, "s", "start of the change to the contact speed", min=0.0)
    tt = m.add_parameter("t_transition", t_transition, "s", "duration of the change to the contact speed", min=0.0)
    m.add_assertion(tr > 0, "t_ramp must be positive")
    m.add_assertion(tt > 0, "t_transition must be positive")
    m.add_assertion(ts >= tr, "t1 must not be before the end of the ramp")
    r = ca.if_else(m.t < ts, va * _smoothstep(m.t / tr), va + (vc - va) * _smoothstep((m.t - ts) / tt))
    m.add_output("r", r, "m/s", "tip-speed reference", display_unit="mm/s")
    return m.validate()


def sample_delay(period, name="SampleDelay", unit="1", description="delayed signal"):
    """A one-sample delay ``y(k) = u(k-1)`` with the sample period ``period`` (s), CS only.

    Its output depends on its held state only, so it breaks an algebraic
    loop of direct feedthrough in any master, also in an SSP archive (which
    has no delayed connections).
    """
    m = Model(name, f"One-sample delay (period {period:g} s)", stop_time=max(1.0, 100 * period), step_size=period,
              documentation=sample_delay.__doc__)
    m.sample_period = float(period)
    u = m.add_input("u", 0.0, unit, f"{description} (input)")
    x = m.add_discrete_state("held", 0.0, unit, "the input at the previous sample")
    m.set_update("held", u)
    m.add_output("y", x, unit, f"{description}, one sample late")
    return m.validate()


def gain(k, name="Gain", unit="1", description="scaled signal"):
    """A static gain ``y = k u`` (``k`` a parameter; same unit in and out).

    Parameters
    ----------
    k : float
        The gain.
    name : str
        Model name.
    unit : str
        Unit of the input and the output.
    description : str
        What the output is.
    """
    m = Model(name, f"Static gain y = k u (k = {k:g})", documentation=gain.__doc__)
    kk = m.add_parameter("k", float(k), "1", "gain")
    u = m.add_input("u", 0.0, unit, f"input of the gain ({description})")
    m.add_output("y", kk * u, unit, description)
    return m.validate()
