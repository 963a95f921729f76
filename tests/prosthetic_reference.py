"""A hand-written monolithic simulation of the prosthetic tip-speed loop: the independent
reference of :func:`fingersim.loops.prosthetic_loop` (tests only).

States ``(current, omega_motor, angle)`` of the DCMotor definition plus the crank angle with
``d alpha / dt = -omega`` (the sign coupling, exact), integrated by CVODES over each sample
period with the held voltage; the tip speed V3 from the UnderactuatedFinger definition at each
sample (its position problem solved by Newton, warm-started). At sample k the Python
controller gives ``c_k = ControllerRuntime.step(r_k, V3_k, alpha_k)``, applied over
[k Ts, (k+1) Ts).
"""

import casadi as ca
import numpy as np

from fingersim import control as fc
from fingersim.models import dcmotor, linkage


class HandLoop:
    def __init__(self, ts, scale=1.0, rtol=1e-12, atol=1e-14):
        self.ts = ts
        motor = dcmotor.build()
        f = motor.functions()
        x = ca.SX.sym("x", 3)
        v = ca.SX.sym("v")
        p = ca.DM(motor.defaults()["p"])
        z0, xd0 = ca.DM.zeros(0, 1), ca.DM.zeros(0, 1)
        u = ca.vertcat(v, 0.0)
        xdot = f["ode"](0.0, x, u, p, z0, xd0)
        omega = f["out"](0.0, x, u, p, z0, xd0)[[o.name for o in motor.outputs].index("omega")]
        self.omega = ca.Function("omega", [x], [omega])
        dae = {"x": ca.vertcat(x, ca.SX.sym("alpha")), "p": v, "ode": ca.vertcat(xdot, -omega)}
        self.step = ca.integrator("plant", "cvodes", dae, 0.0, ts, {"abstol": atol, "reltol": rtol})
        self.finger = fc.Linearizer(linkage.build(scale=scale))
        self._out = [o.name for o in self.finger.model.outputs]

    def tip(self, alpha, crank_rate, z=None):
        lin = self.finger
        _, y, z = lin.evaluate(np.array([alpha]), np.array([crank_rate, 0.0, 0.0, 0.0]), lin.p_default, z_guess=z)
        return y[self._out.index("V3")], z

    def run(self, design, profile, stop, alpha_start):
        n = int(round(stop / self.ts))
        rt = design.runtime()
        X = np.array([0.0, 0.0, 0.0, alpha_start])
        z = None
        rows = []
        for k in range(n + 1):
            t = k * self.ts
            w = float(self.omega(X[:3]))
            v3, z = self.tip(X[3], -w, z)
            r = profile(t)
            c = float(rt.step(r, v3, X[3] if design.scheduled else None)[0])
            rows.append((t, r, v3, c, X[3], -w, X[0]))
            if k < n:
                X = np.array(self.step(x0=X, p=c)["xf"]).ravel()
        names = ["time", "reference", "V3", "command", "alpha", "crank_rate", "current"]
        return {k: np.array([row[i] for row in rows]) for i, k in enumerate(names)}
