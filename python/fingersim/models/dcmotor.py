"""DCMotor: a permanent-magnet DC gear-motor, the actuator of the prosthetic finger.

Equations (SI; back-EMF constant = torque constant ``kt``, as for any
permanent-magnet DC motor in SI units)

    Lm di/dt        = voltage - R i - kt omega_motor
    J  domega_motor/dt = kt i - b omega_motor - tau_load / ratio
    d(angle)/dt     = omega_motor / ratio
    omega           = omega_motor / ratio          (output shaft)
    omega_dot       = (domega_motor/dt) / ratio    (output shaft acceleration)

``J`` and ``b`` belong to the rotor; the gear is ideal (no losses, no
backlash) with reduction ``ratio`` (output speed = motor speed / ratio), so a
load torque ``tau_load`` at the output shaft acts on the rotor as
``tau_load / ratio``. The inertia of whatever the output drives belongs to
the driven model, which returns it through ``tau_load``. Positive voltage
turns the output shaft positively; in the prosthetic finger the crank angle
of UnderactuatedFinger decreases during flexion, so the finger crank rate is
``-omega`` (see :func:`fingersim.control.prosthetic_plant`).

Default parameters
------------------
A 10 mm coreless (ironless-rotor) DC motor with precious-metal brushes and a
6 V winding, with a 10 mm four-stage planetary gearhead of 256:1 (4^4): the
size class of the finger drives of multi-articulating prosthetic hands
(10-12 mm coreless motors with 100:1-300:1 gearheads inside the proximal
phalanx or the palm). The values are representative, rounded values of that
class (catalogue data of 10 mm coreless motors with 6 V windings lie around
R = 5-10 Ohm, kt = 4-6 mN m/A, rotor inertia 0.1-0.2 g cm^2, inductance
0.05-0.15 mH); they are not the data sheet of one particular part:

==========  ===============  ==============================================
parameter   default          why
==========  ===============  ==============================================
R           7.5 Ohm          terminal resistance of a 6 V, 10 mm winding
Lm          0.10 mH          terminal inductance (L/R = 13 us)
kt          5.0 mN m/A       torque constant (= back-EMF 5.0 mV s/rad)
J           0.15 g cm^2      rotor inertia (1.5e-8 kg m^2)
b           8.0e-8 N m s/rad viscous friction: 0.09 mN m at no-load speed,
                             no-load current about 19 mA
ratio       256              four 4:1 planetary stages
==========  ===============  ==============================================

Resulting characteristics at 6 V (no gear losses): no-load motor speed
kt V / (kt^2 + R b) = 1172 rad/s (11 190 rev/min), output 4.58 rad/s (43.7 rev/min)
-- eleven times the linkage's largest crank rate of 0.40 rad/s (the paper's
1.658 -> 0.699 rad in 2.4 s), so with the tip-speed gain |J3| of about
0.09 m/rad the contact speed of ~15 mm/s (crank 0.15-0.18 rad/s) and the
approach speed of ~40 mm/s (crank ~0.45 rad/s) need well under 1 V of the
6 V range; stall torque at the output kt V / R * ratio = 1.02 N m (about
11 N at the fingertip through |J3|, the pinch-force range of prosthetic
fingers); mechanical time constant J R / (kt^2 + R b) = 4.4 ms, electrical
time constant Lm / R = 13 us.
"""

from __future__ import annotations

from ..errors import UnknownParameterError
from ..model import Model

__all__ = ["build", "DEFAULTS", "NOMINAL_VOLTAGE"]

#: nominal (supply) voltage of the default winding, V
NOMINAL_VOLTAGE = 6.0

#: default parameters (SI)
DEFAULTS = {
    "R": 7.5,
    "Lm": 1.0e-4,
    "kt": 5.0e-3,
    "J": 1.5e-8,
    "b": 8.0e-8,
    "ratio": 256.0,
}

_PARAMS = (
    # name, unit, display unit, description, strictly positive
    ("R", "Ohm", None, "terminal resistance of the winding", True),
    ("Lm", "H", "mH", "terminal inductance of the winding", True),
    ("kt", "N.m/A", "mN.m/A", "torque constant (equal to the back-EMF constant in V.s/rad)", True),
    ("J", "kg.m2", "g.cm2", "rotor inertia (motor side)", True),
    ("b", "N.m.s/rad", "N.mm.s/rad", "viscous friction of the rotor (motor side)", False),
    ("ratio", "1", None, "gear ratio: output shaft speed = motor speed / ratio", True),
)


def build(params=None, voltage=NOMINAL_VOLTAGE):
    """Build the DCMotor model.

    Parameters
    ----------
    params : dict, optional
        Parameter defaults overriding :data:`DEFAULTS` (SI).
    voltage : float
        Start value of the ``voltage`` input (V); default the nominal 6 V, so
        the default experiment is the no-load run-up.

    Returns
    -------
    Model
        Validated model named ``DCMotor``.
    """
    values = dict(DEFAULTS)
    for k, v in (params or {}).items():
        if k not in values:
            raise UnknownParameterError.of(k, values, where="DCMotor")
        values[k] = float(v)
    m = Model("DCMotor", "Permanent-magnet DC gear-motor (micro coreless motor with planetary gearhead)",
              start_time=0.0, stop_time=0.05, step_size=1e-5, documentation=__doc__)
    p = {}
    for name, unit, disp, desc, positive in _PARAMS:
        p[name] = m.add_parameter(name, values[name], unit, desc, display_unit=disp, min=0.0)
        if positive:
            m.add_assertion(p[name] > 0, f"{name} must be positive")
        else:
            m.add_assertion(p[name] >= 0, f"{name} must not be negative")
    v = m.add_input("voltage", voltage, "V", "terminal voltage")
    tau_load = m.add_input("tau_load", 0.0, "N.m", "load torque at the output shaft (opposing positive rotation)",
                           display_unit="N.mm")
    i = m.add_state("current", 0.0, "A", "winding current", display_unit="mA", output=True, nominal=0.1)
    w = m.add_state("omega_motor", 0.0, "rad/s", "rotor speed (motor side of the gear)", display_unit="rev/min",
                    output=False, nominal=1000.0)
    m.add_state("angle", 0.0, "rad", "output shaft angle", display_unit="deg", output=True)
    m.set_derivative("current", (v - p["R"] * i - p["kt"] * w) / p["Lm"])
    m.set_derivative("omega_motor", (p["kt"] * i - p["b"] * w - tau_load / p["ratio"]) / p["J"])
    m.set_derivative("angle", w / p["ratio"])
    m.add_output("omega", w / p["ratio"], "rad/s", "output shaft speed", display_unit="rev/min")
    m.add_output("omega_dot", m.der("omega_motor") / p["ratio"], "rad/s2",
                 "output shaft angular acceleration (depends directly on tau_load)", display_unit="deg/s2")
    return m.validate()
