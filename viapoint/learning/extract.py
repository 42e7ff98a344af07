"""Wada & Kawato (1995) via-point extraction: the deterministic baseline.

Start with each pen-down stroke's start and end. Write the letter with one
movement per stroke through the current via-points (pass times fixed at the
teaching samples' times), execute it, add the pen-down teaching sample of
largest time-aligned position error, and repeat until the mean error (and,
if given, the largest error) is below a threshold or the via-point budget is
spent. Errors are measured by
the same trial environment that scores the learner.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.trial import Motion, TrialEnv


@dataclasses.dataclass(frozen=True, eq=False)
class Extraction:
    """Result of :func:`extract`.

    Attributes:
        counts: (n,) interior via-points of each step (0, 1, 2, ...).
        mean_error_mm, max_error_mm: (n,) errors of each step's executed letter.
        primitives: the final movements, one tuple of sample indices per stroke.
        history: the primitives of every step.
        motion: the final executed motion.
    """

    counts: np.ndarray
    mean_error_mm: np.ndarray
    max_error_mm: np.ndarray
    primitives: list[tuple[int, ...]]
    history: list[list[tuple[int, ...]]]
    motion: Motion

    @property
    def indices(self) -> list[int]:
        """Every sample index of the final movements, in order."""
        return sorted({k for p in self.primitives for k in p})

    def via_needed(self, error_mm: float) -> int | None:
        """Fewest interior via-points whose mean error is at most ``error_mm`` (None if never)."""
        ok = np.flatnonzero(self.mean_error_mm <= error_mm)
        return int(self.counts[ok[0]]) if len(ok) else None

    def error_at(self, interior: int) -> tuple[float, float]:
        """(mean, max) error [mm] with ``interior`` via-points (the last step if it never got that many)."""
        i = min(int(np.searchsorted(self.counts, interior)), len(self.counts) - 1)
        return float(self.mean_error_mm[i]), float(self.max_error_mm[i])


def extract(
    env: TrialEnv, max_via: int = 12, threshold_mm: float = 0.0, max_threshold_mm: float = np.inf, min_via: int = 0
) -> Extraction:
    """Greedy maximum-error via-point insertion on ``env``'s teaching trajectory.

    It stops at ``max_via`` interior via-points, or once it has ``min_via`` or more and its
    mean error is at most ``threshold_mm`` and its largest error at most ``max_threshold_mm``.
    """
    T = env.teaching
    down = T.pen_down
    limit = int(down.sum()) - 2 * len(T.strokes)
    if isinstance(max_via, bool) or not (isinstance(max_via, (int, np.integer)) and 0 <= max_via <= limit):
        raise InvalidInput(f"max_via must be an integer in [0, {limit}], got {max_via!r}")
    for name, value in (("threshold_mm", threshold_mm), ("max_threshold_mm", max_threshold_mm)):
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and value >= 0):
            raise InvalidInput(f"{name} must be a number >= 0, got {value!r}")
    if isinstance(min_via, bool) or not (isinstance(min_via, (int, np.integer)) and min_via >= 0):
        raise InvalidInput(f"min_via must be an integer >= 0, got {min_via!r}")
    chosen = [[int(a), int(b)] for a, b in T.strokes]
    counts, means, maxes, history = [], [], [], []
    while True:
        prims = [tuple(c) for c in chosen]
        ev = env.evaluate(prims)
        motion = env.path(prims)
        interior = sum(len(c) - 2 for c in chosen)
        counts.append(interior)
        means.append(ev.mean_error_mm)
        maxes.append(ev.max_error_mm)
        history.append(prims)
        met = ev.mean_error_mm <= threshold_mm and ev.max_error_mm <= max_threshold_mm
        if (met and interior >= min_via) or interior >= max_via:
            break
        err = np.linalg.norm(
            np.stack([np.interp(T.t, motion.t, motion.pen[:, i]) for i in range(2)], -1) - T.pen, axis=1
        )
        err[~down] = -1.0
        err[[k for c in chosen for k in c]] = -1.0  # a chosen point is never chosen again
        k = int(np.argmax(err))
        stroke = int(np.searchsorted(T.strokes[:, 1], k))
        chosen[stroke] = sorted(chosen[stroke] + [k])
    return Extraction(np.array(counts), np.array(means), np.array(maxes), prims, history, motion)
