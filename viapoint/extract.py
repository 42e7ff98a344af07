"""Wada & Kawato (1995) via-point extraction: the deterministic baseline.

Start with the teaching trajectory's start and end. Plan through the current
via-points (pass times fixed at the teaching samples' times), execute it,
add the teaching sample of largest time-aligned position error, and repeat
until the mean error is below a threshold or the via-point budget is spent.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.arm import Arm
from viapoint.errors import InvalidInput
from viapoint.letters import Teaching
from viapoint.planner import Plan, planner_for
from viapoint.simulate import Execution, execute


@dataclasses.dataclass(frozen=True, eq=False)
class Extraction:
    """Result of :func:`extract`.

    Attributes:
        counts: (n,) interior via-points of each step (0, 1, 2, ...).
        mean_error_mm, max_error_mm: (n,) errors of each step's executed path.
        indices: sample indices of the final points (start, via-points, end).
        history: list of index lists, one per step.
        plan, run: the final plan and its execution.
    """

    counts: np.ndarray
    mean_error_mm: np.ndarray
    max_error_mm: np.ndarray
    indices: list[int]
    history: list[list[int]]
    plan: Plan
    run: Execution

    def via_needed(self, error_mm: float) -> int | None:
        """Fewest interior via-points whose mean error is at most ``error_mm`` (None if never)."""
        ok = np.flatnonzero(self.mean_error_mm <= error_mm)
        return int(self.counts[ok[0]]) if len(ok) else None


def extract(
    arm: Arm, teaching: Teaching, max_via: int = 12, threshold_mm: float = 0.0, criterion: str = "ctc"
) -> Extraction:
    """Greedy maximum-error via-point insertion on ``teaching``."""
    if not (isinstance(max_via, (int, np.integer)) and 0 <= max_via <= teaching.K - 2):
        raise InvalidInput(f"max_via must be an integer in [0, {teaching.K - 2}], got {max_via!r}")
    if not threshold_mm >= 0:
        raise InvalidInput(f"threshold_mm must be >= 0, got {threshold_mm!r}")
    planner = planner_for(arm, criterion)
    indices = [0, teaching.K - 1]
    counts, means, maxes, history = [], [], [], []
    while True:
        plan = planner.plan(teaching.pen[indices], times=teaching.t[indices])
        run = execute(arm, plan, inverse=False)
        err = np.linalg.norm(run.pen_at(teaching.t) - teaching.pen, axis=1)
        counts.append(len(indices) - 2)
        means.append(float(err.mean() * 1e3))
        maxes.append(float(err.max() * 1e3))
        history.append(list(indices))
        if means[-1] <= threshold_mm or len(indices) - 2 >= max_via:
            break
        err[indices] = -1.0  # a chosen point is never chosen again
        indices = sorted(indices + [int(np.argmax(err))])
    return Extraction(np.array(counts), np.array(means), np.array(maxes), indices, history, plan, run)
