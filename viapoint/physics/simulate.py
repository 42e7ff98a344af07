"""Open-loop execution of a planned torque profile in MuJoCo."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from mujoco import rollout

from viapoint.errors import InvalidInput, SimulationError
from viapoint.interp import interp_columns
from viapoint.physics.arm import Arm
from viapoint.physics.plans import Plan

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: MuJoCo treats larger controls as a diverged simulation (its mjMAXVAL).
MAX_CTRL = 1e10


@dataclasses.dataclass(frozen=True, eq=False)
class Execution:
    """A simulated movement on MuJoCo's time grid of n = steps + 1 samples.

    Attributes:
        t: (n,) time [s].
        q, qd: (n, 2) joint angle [rad] and velocity [rad/s].
        pen: (n, 2) pen site position [m] (MuJoCo's ``pen`` site).
        tau_applied: (n - 1, 2) actuator force during each step [N m].
        tau_inverse: (n - 2, 2) inverse dynamics of the executed motion at the
            inner samples (qacc by central differences of qd) [N m], or None:
            the arm's analytic model, vectorized over the whole movement
            (tests hold it to MuJoCo's ``mj_inverse``).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    pen: np.ndarray
    tau_applied: np.ndarray
    tau_inverse: np.ndarray | None

    def pen_at(self, times: np.ndarray) -> np.ndarray:
        """Pen position (len(times), 2) linearly interpolated at ``times`` [s]."""
        return interp_columns(times, self.t, self.pen)


class Simulator:
    """Executes plans on one arm; owns the ``MjData`` it simulates in (one per thread for batches)."""

    def __init__(self, arm: Arm):
        self.arm = arm
        self.data = mujoco.MjData(arm.model)
        self._batch: list[mujoco.MjData] = []

    def execute(self, plan: Plan, inverse: bool = True) -> Execution:
        """See :func:`execute`."""
        return _execute(self.arm, self.data, plan, inverse)

    def execute_many(self, plans: list[Plan], inverse: bool = True, threads: int = 1) -> list[Execution]:
        """Execute ``plans`` in one ``mujoco.rollout`` call on ``threads`` threads (one ``MjData`` each).

        Each plan is simulated from its own initial state exactly as by
        :meth:`execute` (bit for bit): shorter plans are padded with their last
        torque and their extra steps are dropped.
        """
        if not plans:
            return []
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise InvalidInput(f"threads must be a positive integer, got {threads!r}")
        while len(self._batch) < threads:
            self._batch.append(mujoco.MjData(self.arm.model))
        prepared = [_prepare(self.arm, self.data, plan) for plan in plans]
        longest = max(len(ctrl) for _, ctrl in prepared)
        start = np.stack([st for st, _ in prepared])
        ctrl = np.stack([np.vstack([c, np.repeat(c[-1:], longest - len(c), axis=0)]) for _, c in prepared])
        datas = self._batch[:threads]
        for d in datas:
            mujoco.mj_resetData(self.arm.model, d)
        state, sensors = rollout.rollout(self.arm.model, datas, start, ctrl)
        runs = []
        for i, plan in enumerate(plans):
            steps = len(prepared[i][1])
            runs.append(_finish(self.arm, datas, plan, state[i, :steps], sensors[i, :steps], inverse))
        return runs


def execute(arm: Arm, plan: Plan, inverse: bool = True) -> Execution:
    """Simulate ``plan`` open-loop from its initial state.

    The motors get the planned commanded torque at the middle of each step
    (RK4 holds ctrl over the step), interpolated as the plan defines it
    (:meth:`~viapoint.physics.plans.Plan.tau_at`). With ``inverse`` the
    torque the executed motion needed is recovered by inverse dynamics.

    Raises:
        InvalidInput: the plan holds non-finite values.
        SimulationError: MuJoCo warned or the state diverged.
    """
    return _execute(arm, mujoco.MjData(arm.model), plan, inverse)


def _execute(arm: Arm, data: mujoco.MjData, plan: Plan, inverse: bool) -> Execution:
    start, ctrl = _prepare(arm, data, plan)
    state, sensors = rollout.rollout(arm.model, data, start, ctrl[None])
    return _finish(arm, [data], plan, state[0], sensors[0], inverse)


def _prepare(arm: Arm, data: mujoco.MjData, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """Check ``plan``; return MuJoCo's initial state and the (steps, 2) controls."""
    if not isinstance(plan, Plan):
        raise InvalidInput(f"execute needs a Plan, got {type(plan).__name__}")
    for name in ("t", "q", "qd", "tau"):
        if not np.isfinite(getattr(plan, name)).all():
            raise InvalidInput(f"plan.{name} holds non-finite values")
    model = arm.model
    dt = arm.timestep
    steps = max(1, int(round(plan.duration / dt)))
    mid = (np.arange(steps) + 0.5) * dt
    ctrl = plan.tau_at(mid)
    peak = float(np.abs(ctrl).max())
    if peak > MAX_CTRL:  # MuJoCo would flag the value as unstable and write a warning log
        raise SimulationError(
            f"the simulation would diverge: commanded torque {peak:.3g} N m exceeds {MAX_CTRL:.0e} N m"
        )
    mujoco.mj_resetData(model, data)
    data.qpos[:] = plan.q[0]
    data.qvel[:] = plan.qd[0]
    mujoco.mj_forward(model, data)
    start = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, start, _STATE)
    return start, ctrl


def _finish(
    arm: Arm, datas: list[mujoco.MjData], plan: Plan, state: np.ndarray, sensors: np.ndarray, inverse: bool
) -> Execution:
    dt = arm.timestep
    steps = len(state)
    qpos = np.vstack([plan.q[0], state[:, 1:3]])
    qvel = np.vstack([plan.qd[0], state[:, 3:5]])
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        bad = int(np.flatnonzero(~(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)))[0])
        raise SimulationError(f"simulation diverged: non-finite state at step {bad} (t = {bad * dt:.3f} s)")
    # One array read per MjData (per-item access costs 0.4 ms).
    counts = np.sum([d.warning.number for d in datas], axis=0)
    warned = [mujoco.mjtWarning(i).name for i in np.flatnonzero(counts)]
    if warned:
        raise SimulationError(f"MuJoCo warned during the simulation: {', '.join(warned)}")
    # Sensors are evaluated before each step's integration, so they lag the
    # returned state by one step; the pen is computed from the state instead.
    pen = arm.forward_kinematics(qpos)
    tau_inverse = inverse_dynamics(arm, qpos, qvel) if inverse else None
    return Execution(
        t=np.arange(steps + 1) * dt,
        q=qpos,
        qd=qvel,
        pen=pen,
        tau_applied=sensors[:, 3:5].copy(),
        tau_inverse=tau_inverse,
    )


def inverse_dynamics(arm: Arm, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Torque (n - 2, 2) [N m] the motion sampled every time step needed at its inner samples.

    qacc by central differences of qvel (O(dt^2)); the arm's two-link
    equations ``M(q) qdd + h(q, qd) + B qd + K (q - q_rest)`` with the
    numbers MuJoCo simulates, in numpy over the whole movement at once.
    """
    dt = arm.timestep
    q, qd = qpos[1:-1], qvel[1:-1]
    qdd = (qvel[2:] - qvel[:-2]) / (2 * dt)
    (m1, m2), (i1, i2) = arm.masses, arm.inertia
    l1 = arm.lengths[0]
    (c1x, c1y), (a, b) = arm.com
    c, s = np.cos(q[:, 1]), np.sin(q[:, 1])
    p = l1 * (a * c - b * s)
    r = l1 * (a * s + b * c)
    c2sq = a * a + b * b
    m11 = i1 + m1 * (c1x**2 + c1y**2) + i2 + m2 * (l1**2 + c2sq + 2 * p) + arm.armature[0]
    m12 = i2 + m2 * (c2sq + p)
    m22 = i2 + m2 * c2sq + arm.armature[1]
    tau = np.stack(
        [
            m11 * qdd[:, 0] + m12 * qdd[:, 1] - m2 * r * (2 * qd[:, 0] * qd[:, 1] + qd[:, 1] ** 2),
            m12 * qdd[:, 0] + m22 * qdd[:, 1] + m2 * r * qd[:, 0] ** 2,
        ],
        axis=-1,
    )
    return tau + qd @ arm.damping.T + (q - arm.q_rest) @ arm.stiffness.T


def mj_inverse_dynamics(arm: Arm, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The same as :func:`inverse_dynamics` by MuJoCo's ``mj_inverse``, one sample at a time (the independent check)."""
    model, data = arm.model, mujoco.MjData(arm.model)
    qacc = (qvel[2:] - qvel[:-2]) / (2 * arm.timestep)
    out = np.empty((len(qacc), 2))
    for k in range(len(qacc)):
        data.qpos[:] = qpos[k + 1]
        data.qvel[:] = qvel[k + 1]
        data.qacc[:] = qacc[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    return out
