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

from viapoint.errors import Unreachable
from viapoint.physics.arm import Arm
from viapoint.physics.dynamics import Dynamics
from viapoint.physics.plans import Plan, SolverInfo

KINEMATIC_CRITERIA = ("hand_jerk", "angle_jerk")


def min_jerk_spline(times: np.ndarray, values: np.ndarray):
    """The minimum-jerk interpolant of ``values`` (m, d) at ``times`` (m,), at rest at both ends."""
    from scipy.interpolate import make_interp_spline  # scipy.interpolate adds 0.4 s to every import of viapoint

    rest = [(1, np.zeros(values.shape[1])), (2, np.zeros(values.shape[1]))]
    return make_interp_spline(times, values, k=5, bc_type=(rest, rest))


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
        qd, qdd = arm.joint_rates(q, vel, acc)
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
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        pen=pen,
        points=points,
        pass_times=times,
        pass_nodes=nodes,
        cost=cost,
        criterion=criterion,
        solver=SolverInfo("closed form", 0, time.perf_counter() - start),
    )
