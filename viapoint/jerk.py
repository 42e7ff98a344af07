"""Kinematic criteria of Nakano et al. (1999): minimum hand jerk and minimum angle jerk.

With the pass times given, the minimum-jerk interpolant through via-points
with rest at both ends is the quintic spline with C4 continuity and zero
first and second derivatives at the ends (Flash & Hogan 1985 give its closed
form for one via-point). Hand jerk interpolates the pen in Cartesian space,
angle jerk the joint angles. Their torques come from the model's inverse
dynamics, so every plan can be executed.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.interpolate import make_interp_spline

from viapoint.arm import Arm
from viapoint.dynamics import Dynamics
from viapoint.errors import Unreachable
from viapoint.planner import Plan, SolverInfo

KINEMATIC_CRITERIA = ("hand_jerk", "angle_jerk")


def min_jerk_spline(times: np.ndarray, values: np.ndarray):
    """The minimum-jerk interpolant of ``values`` (m, d) at ``times`` (m,), at rest at both ends."""
    rest = [(1, np.zeros(values.shape[1])), (2, np.zeros(values.shape[1]))]
    return make_interp_spline(times, values, k=5, bc_type=(rest, rest))


def _joint_rates(arm: Arm, q: np.ndarray, vel: np.ndarray, acc: np.ndarray):
    """Exact joint velocity and acceleration (n, 2) of a hand path: J qd = v, J qdd = a - Jdot qd."""
    l1, l2 = arm.lengths
    s1, c1 = np.sin(q[:, 0]), np.cos(q[:, 0])
    s12, c12 = np.sin(q[:, 0] + q[:, 1]), np.cos(q[:, 0] + q[:, 1])
    J = np.empty((len(q), 2, 2))
    J[:, 0, 0], J[:, 0, 1] = -l1 * s1 - l2 * s12, -l2 * s12
    J[:, 1, 0], J[:, 1, 1] = l1 * c1 + l2 * c12, l2 * c12
    qd = np.linalg.solve(J, vel[..., None])[..., 0]
    w1, w12 = qd[:, 0], qd[:, 0] + qd[:, 1]
    jdot_qd = np.stack([-l1 * c1 * w1**2 - l2 * c12 * w12**2, -l1 * s1 * w1**2 - l2 * s12 * w12**2], axis=-1)
    qdd = np.linalg.solve(J, (acc - jdot_qd)[..., None])[..., 0]
    return qd, qdd


def kinematic_plan(arm: Arm, points: np.ndarray, times: np.ndarray, criterion: str, dyn: Dynamics) -> Plan:
    """A hand- or angle-jerk plan through ``points`` (m, 2) at ``times`` (m,), on the arm's time step."""
    start = time.perf_counter()
    n = max(2, int(round(times[-1] / arm.timestep)) + 1)
    t = np.unique(np.concatenate([np.linspace(0.0, times[-1], n), times]))  # pass times on the grid
    if criterion == "hand_jerk":
        spline = min_jerk_spline(times, points)
        pen, vel, acc = spline(t), spline(t, 1), spline(t, 2)
        try:
            q = arm.inverse_kinematics(pen)
        except Unreachable as exc:
            raise Unreachable(f"the minimum hand jerk path leaves the workspace: {exc}") from None
        qd, qdd = _joint_rates(arm, q, vel, acc)
        jerk = spline(t, 3)
    else:
        q_pts = arm.inverse_kinematics(points)
        spline = min_jerk_spline(times, q_pts)
        q, qd, qdd, jerk = spline(t), spline(t, 1), spline(t, 2), spline(t, 3)
        pen = arm.forward_kinematics(q)
    tau = dyn.torque_np(q, qd, qdd)
    cost = float(0.5 * np.trapezoid((jerk**2).sum(axis=1), t))
    nodes = np.searchsorted(t, times)
    return Plan(
        t=t, q=q, qd=qd, qdd=qdd, tau=tau, pen=pen, points=points, pass_times=times, pass_nodes=nodes,
        cost=cost, criterion=criterion, solver=SolverInfo("closed form", 0, time.perf_counter() - start),
    )
