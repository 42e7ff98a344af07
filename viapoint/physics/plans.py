"""The value type of a planned movement, shared by every planning criterion."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class SolverInfo:
    """How the solver ended: IPOPT's return status, iterations, wall seconds."""

    status: str
    iterations: int
    seconds: float


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """A planned movement on the solver grid of n nodes.

    Attributes:
        t: (n,) time [s], starting at 0.
        q, qd, qdd: (n, 2) joint angle [rad], velocity, acceleration.
        tau: (n, 2) commanded torque [N m], linear between nodes (ctc).
        pen: (n, 2) pen position [m].
        points: (m, 2) start, via-points and end [m].
        pass_times: (m,) times the pen passes ``points`` [s].
        pass_nodes: (m,) node index of each pass.
        cost: the criterion's objective, J of eq. (4) for "ctc" [N^2 m^2 s^-1].
        criterion: "ctc" or "tc".
        solver: :class:`SolverInfo`.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    pen: np.ndarray
    points: np.ndarray
    pass_times: np.ndarray
    pass_nodes: np.ndarray
    cost: float
    criterion: str
    solver: SolverInfo

    @property
    def duration(self) -> float:
        return float(self.t[-1])
