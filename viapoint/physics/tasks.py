"""Random handwriting-like movements, to check the planner's accuracy and speed on tasks it was not tuned on."""

from __future__ import annotations

import numpy as np

from viapoint.physics.arm import Arm

#: Half width and half height [m] of the writing area around the arm's home pen position (130 x 80 mm).
HALF_AREA = np.array([0.065, 0.04])
#: Pen speeds [m/s] of the random movements (the taught 'a' averages 0.15 m/s).
SPEEDS = (0.05, 0.25)
#: Shortest segment [s]: one teaching-sample interval.
MIN_SEGMENT_S = 0.02


def random_task(
    arm: Arm, rng: np.random.Generator, via: tuple[int, int] = (0, 10), duration: tuple[float, float] = (0.3, 4.0)
) -> tuple[np.ndarray, np.ndarray]:
    """(points (m, 2) [m], pass times (m,) [s]) of one random movement.

    ``via`` interior via-points (uniform in the closed range) over a duration
    uniform in ``duration`` [s]: a random walk from near the home position at
    a mean pen speed uniform in ``SPEEDS``, kept inside the writing area, each
    segment timed in proportion to its length (at least ``MIN_SEGMENT_S``),
    pass times on the arm's simulation steps.
    """
    m = int(rng.integers(via[0], via[1] + 1))
    total = float(rng.uniform(*duration))
    speed = float(rng.uniform(*SPEEDS))
    lengths = speed * total * rng.dirichlet(np.full(m + 1, 2.0))
    lo, hi = arm.home_pen - HALF_AREA, arm.home_pen + HALF_AREA
    walk = [arm.home_pen + rng.uniform(-0.02, 0.02, 2)]
    for length in lengths:
        angle = rng.uniform(0, 2 * np.pi)
        walk.append(np.clip(walk[-1] + length * np.array([np.cos(angle), np.sin(angle)]), lo, hi))
    points = np.array(walk)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1) + 1e-3
    gaps = MIN_SEGMENT_S + (total - MIN_SEGMENT_S * (m + 1)) * seg / seg.sum()
    return points, np.round(np.r_[0.0, np.cumsum(gaps)] / arm.timestep) * arm.timestep
