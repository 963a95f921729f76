"""The finger of FingerDynamics as a Pinocchio rigid-body model (the benchmark's ABA row).

Pinocchio (PyPI package ``pin``, the ``bench`` extra) computes the forward dynamics of
a kinematic tree by the articulated-body algorithm (ABA) from the bodies' masses,
centres of mass and inertias, with no equations of motion written out: an independent
check of the Euler-Lagrange model that CasADi differentiates, and a baseline of cost.

The chain: three revolute joints about z (MCP at the origin, PIP at L1 and DIP at L2
along the previous phalanx's x), each phalanx with mass m_i, centre of mass (b_ix,
b_iy) in its frame and inertia I_i about z at the centre of mass; gravity g along -y.
The joint stiffness and damping of the model enter as the torques -k_i theta_i -
c_i omega_i added to the muscle torques; contact forces are zero here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["available", "finger_model", "forward_dynamics", "rk4_run"]


def available():
    """True if Pinocchio is installed."""
    try:
        # deferred: Pinocchio is optional (the bench extra) and heavy to import
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def finger_model(p):
    """A Pinocchio model and data of the three-phalanx finger for the parameters ``p`` (SI).

    ``p`` maps the FingerDynamics parameter names (``m1 I1 L1 b1x b1y ... g``) to values.
    """
    # deferred: Pinocchio is optional (the bench extra)
    import pinocchio as pin
    model = pin.Model()
    parent = 0
    for i in (1, 2, 3):
        offset = np.array([p[f"L{i - 1}"], 0.0, 0.0]) if i > 1 else np.zeros(3)
        joint = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), offset), f"joint{i}")
        # the in-plane inertia is what matters; the out-of-plane moments only keep it valid
        inertia = pin.Inertia(p[f"m{i}"], np.array([p[f"b{i}x"], p[f"b{i}y"], 0.0]),
                              np.diag([p[f"I{i}"], p[f"I{i}"], p[f"I{i}"]]))
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        parent = joint
    model.gravity.linear = np.array([0.0, -p["g"], 0.0])
    return model, model.createData()


def forward_dynamics(model, data, p, theta, omega, tau):
    """Joint accelerations by ABA, the model's springs and dampers as joint torques."""
    # deferred: Pinocchio is optional (the bench extra)
    import pinocchio as pin
    k = np.array([p["k1"], p["k2"], p["k3"]])
    c = np.array([p["c1"], p["c2"], p["c3"]])
    return pin.aba(model, data, theta, omega, np.asarray(tau) - k * theta - c * omega)


def rk4_run(p, x0, h, steps, substeps, torques):
    """RK4 with ``substeps`` per step of ABA; ``torques(t)`` held over each step.

    Returns the states (theta, omega) after every step, shape (steps, 6).
    """
    model, data = finger_model(p)
    x = np.array(x0, dtype=float)
    out = np.empty((steps, 6))
    dt = h / substeps

    def f(y, tau):
        return np.concatenate([y[3:], forward_dynamics(model, data, p, y[:3], y[3:], tau)])
    for s in range(steps):
        tau = np.asarray(torques(s * h), dtype=float)
        for _ in range(substeps):
            k1 = f(x, tau)
            k2 = f(x + 0.5 * dt * k1, tau)
            k3 = f(x + 0.5 * dt * k2, tau)
            k4 = f(x + dt * k3, tau)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[s] = x
    return out
