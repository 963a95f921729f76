"""Test cases of the linkage shared by the CasADi and the FMU tests: a second geometry and
a time-varying crank rate (so that each test module runs alone, without importing another)."""

import math

from fingersim.models import linkage

#: a second geometry (mm), unlike the paper's: it assembles over the whole sweep
GEOMETRY_2 = {"XA": 1.0, "YA": -2.0, "XD": -3.0, "YD": 6.0, "L1": 50.0, "L2": 55.0,
              "L12": 20.0, "L13": 33.0, "L23": 16.5}


def omega_fn(t):
    """A crank rate varying by +-50 % around the paper's with a period of 2.4 s (rad/s)."""
    return linkage.OMEGA_PAPER * (1 + 0.5 * math.sin(2 * math.pi * t / 2.4))


def omega_dot_fn(t):
    """The derivative of :func:`omega_fn` (rad/s2)."""
    return linkage.OMEGA_PAPER * 0.5 * (2 * math.pi / 2.4) * math.cos(2 * math.pi * t / 2.4)
