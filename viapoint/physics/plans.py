"""The value type of a planned movement, shared by every planning criterion."""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.interp import hermite, interp_columns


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
        tau: (n, 2) commanded torque [N m]: linear between nodes, or, where
            ``tau_rate`` is given, the cubic Hermite interpolant of ``tau`` and
            ``tau_rate`` (exact for "ctc", whose torque is then quadratic).
        pen: (n, 2) pen position [m].
        points: (m, 2) start, via-points and end [m].
        pass_times: (m,) times the pen passes ``points`` [s].
        pass_nodes: (m,) node index of each pass.
        cost: the criterion's objective, J of eq. (4) for "ctc" [N^2 m^2 s^-1].
        criterion: "ctc" or "tc".
        solver: :class:`SolverInfo`.
        tau_rate: (n, 2) d tau / dt at the nodes [N m/s], or None.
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
    tau_rate: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def tau_at(self, times) -> np.ndarray:
        """Commanded torque (len(times), 2) [N m] at ``times`` [s] inside the plan, as ``tau`` documents."""
        times = np.asarray(times, dtype=float)
        if self.tau_rate is None:
            return interp_columns(times, self.t, self.tau)
        return hermite(self.t, self.tau, self.tau_rate, times)
