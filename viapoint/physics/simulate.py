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
        tau_inverse: (n - 2, 2) ``mj_inverse`` of the executed motion at the
            inner samples (qacc by central differences of qd) [N m], or None.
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
    """Executes plans on one arm; owns the ``MjData`` it simulates in."""

    def __init__(self, arm: Arm):
        self.arm = arm
        self.data = mujoco.MjData(arm.model)

    def execute(self, plan: Plan, inverse: bool = True) -> Execution:
        """See :func:`execute`."""
        return _execute(self.arm, self.data, plan, inverse)


def execute(arm: Arm, plan: Plan, inverse: bool = True) -> Execution:
    """Simulate ``plan`` open-loop from its initial state.

    The motors get the planned commanded torque at the middle of each step
    (RK4 holds ctrl over the step), interpolated as the plan defines it
    (:meth:`~viapoint.physics.plans.Plan.tau_at`). With ``inverse`` the
    torque the executed motion needed is recovered by ``mj_inverse``.

    Raises:
        InvalidInput: the plan holds non-finite values.
        SimulationError: MuJoCo warned or the state diverged.
    """
    return _execute(arm, mujoco.MjData(arm.model), plan, inverse)


def _execute(arm: Arm, data: mujoco.MjData, plan: Plan, inverse: bool) -> Execution:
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
        raise SimulationError(f"the simulation would diverge: commanded torque {peak:.3g} N m exceeds {MAX_CTRL:.0e} N m")

    mujoco.mj_resetData(model, data)
    data.qpos[:] = plan.q[0]
    data.qvel[:] = plan.qd[0]
    mujoco.mj_forward(model, data)
    start = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, start, _STATE)
    state, sensors = rollout.rollout(model, data, start, ctrl[None])
    state, sensors = state[0], sensors[0]
    qpos = np.vstack([plan.q[0], state[:, 1:3]])
    qvel = np.vstack([plan.qd[0], state[:, 3:5]])
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        bad = int(np.flatnonzero(~(np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)))[0])
        raise SimulationError(f"simulation diverged: non-finite state at step {bad} (t = {bad * dt:.3f} s)")
    warned = [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number > 0]
    if warned:
        raise SimulationError(f"MuJoCo warned during the simulation: {', '.join(warned)}")
    # Sensors are evaluated before each step's integration, so they lag the
    # returned state by one step; the pen is computed from the state instead.
    pen = arm.forward_kinematics(qpos)
    tau_inverse = _inverse(model, data, qpos, qvel, dt) if inverse else None
    return Execution(
        t=np.arange(steps + 1) * dt,
        q=qpos,
        qd=qvel,
        pen=pen,
        tau_applied=sensors[:, 3:5].copy(),
        tau_inverse=tau_inverse,
    )


def _inverse(model, data, qpos, qvel, dt) -> np.ndarray:
    qacc = (qvel[2:] - qvel[:-2]) / (2 * dt)
    out = np.empty((len(qacc), 2))
    for k in range(len(qacc)):
        data.qpos[:] = qpos[k + 1]
        data.qvel[:] = qvel[k + 1]
        data.qacc[:] = qacc[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    return out
