"""The planner's grid against a 4x finer one, and its plans against their MuJoCo execution.

Random tasks: 0-10 via-points over 0.3-4 s, written like handwriting (a
random walk at a mean pen speed of 0.05-0.25 m/s inside the 130 x 80 mm
writing area, each segment timed in proportion to its length, at least
20 ms, on the millisecond grid).
"""

import numpy as np
import pytest

import viapoint
from viapoint.physics.planner import DEFAULT, Planner

#: Largest relative cost difference to the 4x finer grid, and largest pen deviation of the execution [mm].
COST_TOLERANCE = 0.01
EXECUTION_TOLERANCE_MM = 0.05


def random_task(arm, rng):
    """(points (m, 2) [m], pass times (m,) [s]) of one random handwriting-like movement."""
    m = int(rng.integers(0, 11))
    duration = float(rng.uniform(0.3, 4.0))
    speed = float(rng.uniform(0.05, 0.25))
    lengths = speed * duration * rng.dirichlet(np.full(m + 1, 2.0))
    lo, hi = arm.home_pen - [0.065, 0.04], arm.home_pen + [0.065, 0.04]
    points = [arm.home_pen + rng.uniform(-0.02, 0.02, 2)]
    for length in lengths:
        angle = rng.uniform(0, 2 * np.pi)
        points.append(np.clip(points[-1] + length * np.array([np.cos(angle), np.sin(angle)]), lo, hi))
    points = np.array(points)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1) + 1e-3
    gaps = 0.02 + (duration - 0.02 * (m + 1)) * seg / seg.sum()
    return points, np.round(np.r_[0.0, np.cumsum(gaps)], 3)


@pytest.fixture(scope="module")
def planners(arm):
    # Without jit: the many sizes here would each be compiled once.
    return Planner(arm, jit=False), Planner(arm, jit=False, settings=DEFAULT.finer(4))


def _check(arm, planners, points, times):
    coarse, fine = planners
    plan = coarse.plan(points, times=times)
    reference = fine.plan(points, times=times)
    assert len(reference.t) - 1 == 4 * (len(plan.t) - 1)
    assert abs(plan.cost - reference.cost) / reference.cost < COST_TOLERANCE
    run = viapoint.execute(arm, plan, inverse=False)
    assert viapoint.compare(plan, run).pen_max_mm < EXECUTION_TOLERANCE_MM
    return plan


def test_random_tasks_are_accurate_on_the_grid(arm, planners):
    rng = np.random.default_rng(12)
    sizes = set()
    for _ in range(6):
        points, times = random_task(arm, rng)
        plan = _check(arm, planners, points, times)
        sizes.add((len(points) - 1, len(plan.t) - 1))
    assert len(sizes) >= 5  # distinct structures were checked


@pytest.mark.parametrize("duration", [0.06, 0.45, 0.7, 1.1, 1.6, 2.3, 3.2, 4.0])
def test_point_to_point_is_accurate_at_every_grid_size(arm, planners, duration):
    # 0.06-4 s cover the sizes 8, 12, 16, 24, 32, 48, 64 and 96 intervals; a stroke at 0.15 m/s on average.
    direction = np.array([0.9, 0.3]) / np.linalg.norm([0.9, 0.3])
    length = min(0.15 * duration, 0.12)
    points = arm.home_pen + np.array([-0.5, 0.5])[:, None] * length * direction
    _check(arm, planners, points, np.array([0.0, duration]))
