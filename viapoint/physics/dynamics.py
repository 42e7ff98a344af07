"""Analytic two-link dynamics in casadi, built from an :class:`~viapoint.physics.arm.Arm`.

Commanded torque of the minimum commanded torque change model, in which the
muscles' viscoelasticity belongs to the arm:
``tau_c = M(q) qdd + h(q, qd) + B qd + K (q - q_rest)``. MuJoCo applies
``tau_c`` through the motors and ``-B qd - K (q - q_rest)`` through joint and
tendon viscoelasticity, so both sides use the same numbers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from viapoint.errors import InvalidInput
from viapoint.physics.arm import Arm, link_components


class Dynamics:
    """casadi functions of one arm. ``viscoelastic=False`` drops B and K.

    Functions (all column vectors):
        mass(q) -> (2, 2) M [kg m^2]
        bias(q, qd) -> (2,) Coriolis and centripetal torque h [N m]
        passive(q, qd) -> (2,) viscoelastic torque -B qd - K (q - q_rest) [N m]
        torque(q, qd, qdd) -> (2,) commanded torque [N m]
        accel(q, qd, tau) -> (2,) forward dynamics qdd [rad/s^2]
        pen(q) -> (2,) pen position [m]
    """

    def __init__(self, arm: Arm, viscoelastic: bool = True):
        self.arm = arm
        self.viscoelastic = bool(viscoelastic)
        self._maps: dict[tuple[str, int], ca.Function] = {}
        q = ca.SX.sym("q", 2)
        qd = ca.SX.sym("qd", 2)
        qdd = ca.SX.sym("qdd", 2)
        tau = ca.SX.sym("tau", 2)
        (m1, m2), (i1, i2) = arm.masses, arm.inertia
        l1, l2 = arm.lengths
        (c1x, c1y), (a, b) = arm.com
        # l1 * (com of forearm) projected on the upper arm's axis, and its derivative.
        p = l1 * (a * ca.cos(q[1]) - b * ca.sin(q[1]))
        s = l1 * (a * ca.sin(q[1]) + b * ca.cos(q[1]))
        c2sq = a * a + b * b
        m12 = i2 + m2 * (c2sq + p)
        mass = ca.vertcat(
            ca.horzcat(i1 + m1 * (c1x**2 + c1y**2) + i2 + m2 * (l1**2 + c2sq + 2 * p) + arm.armature[0], m12),
            ca.horzcat(m12, i2 + m2 * c2sq + arm.armature[1]),
        )
        bias = ca.vertcat(-m2 * s * (2 * qd[0] * qd[1] + qd[1] ** 2), m2 * s * qd[0] ** 2)
        if viscoelastic:
            passive = -ca.DM(arm.damping) @ qd - ca.DM(arm.stiffness) @ (q - ca.DM(arm.q_rest))
        else:
            passive = ca.SX.zeros(2)
        self.mass = ca.Function("mass", [q], [mass])
        self.bias = ca.Function("bias", [q, qd], [bias])
        self.passive = ca.Function("passive", [q, qd], [passive])
        self.torque = ca.Function("torque", [q, qd, qdd], [mass @ qdd + bias - passive])
        self.accel = ca.Function("accel", [q, qd, tau], [ca.solve(mass, tau - bias + passive)])
        (x1, y1), (x2, y2) = link_components(arm.lengths, q[0], q[0] + q[1], ca.cos, ca.sin)
        self.pen = ca.Function("pen", [q], [ca.vertcat(x1 + x2, y1 + y2)])

    def _mapped(self, f: ca.Function, n: int) -> ca.Function:
        """``f`` evaluated over n columns in one call (built once per size: building costs more than calling)."""
        key = (f.name(), n)
        mapped = self._maps.get(key)
        if mapped is None:
            mapped = self._maps[key] = f.map(n)
        return mapped

    def _over_rows(self, f: ca.Function, *arrays: np.ndarray) -> np.ndarray:
        """``f`` of each row of the (n, 2) ``arrays`` -> (n, 2), through casadi's buffer interface: a C-ordered
        (n, 2) array is the column-major (2, n) matrix the mapped function takes, so nothing is copied
        into casadi matrices (5x faster on 81 rows, the same numbers)."""
        args = [np.ascontiguousarray(a, dtype=float) for a in arrays]
        if any(a.shape != (len(args[0]), 2) for a in args):  # casadi's buffers check only the size
            raise InvalidInput(f"{f.name()} takes (n, 2) arrays of equal length, got {[a.shape for a in args]}")
        out = np.empty((len(args[0]), 2))
        buffer, call = self._mapped(f, len(out)).buffer()
        for i, a in enumerate(args):
            buffer.set_arg(i, a.data)  # type: ignore[call-arg]  # casadi's stub wrongly requires size
        buffer.set_res(0, out.data)  # type: ignore[call-arg]  # casadi's stub wrongly requires size
        call()
        return out

    def torque_np(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Commanded torque (n, 2) along a motion given as (n, 2) arrays."""
        return self._over_rows(self.torque, q, qd, qdd)

    def accel_np(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics (n, 2) for (n, 2) arrays."""
        return self._over_rows(self.accel, q, qd, tau)

    def passive_np(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Viscoelastic torque (n, 2) for (n, 2) arrays."""
        return self._over_rows(self.passive, q, qd)
