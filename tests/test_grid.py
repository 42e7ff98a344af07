"""The planner's grid against a 4x finer one, and its plans against their MuJoCo execution.

Random tasks (:func:`viapoint.physics.tasks.random_task`): 0-10 via-points
over 0.3-4 s, written like handwriting.
"""

import numpy as np
import pytest

import viapoint
from viapoint.physics.planner import DEFAULT, Planner
from viapoint.physics.tasks import random_task

#: Largest relative cost difference to the 4x finer grid, and largest pen deviation of the execution [mm].
COST_TOLERANCE = 0.01
EXECUTION_TOLERANCE_MM = 0.05
#: The same for a stroke of under 0.1 s (under 25 simulation steps), where holding the torque over each
#: 4 ms step costs most: 0.088 mm on the 60 ms stroke below, 0.046 mm at 0.1 s.
SHORT_STROKE_TOLERANCE_MM = 0.1


@pytest.fixture(scope="module")
def planners(arm):
    # Without jit: the many sizes here would each be compiled once.
    return Planner(arm, jit=False), Planner(arm, jit=False, settings=DEFAULT.finer(4))


def _check(arm, planners, points, times, free_times=False):
    coarse, fine = planners
    plan = coarse.plan(points, times=times, free_times=free_times)
    reference = fine.plan(points, times=times, free_times=free_times)
    assert len(reference.t) - 1 == 4 * (len(plan.t) - 1)
    assert abs(plan.cost - reference.cost) / reference.cost < COST_TOLERANCE
    run = viapoint.execute(arm, plan, inverse=False)
    tolerance = SHORT_STROKE_TOLERANCE_MM if plan.duration < 0.1 else EXECUTION_TOLERANCE_MM
    assert viapoint.compare(plan, run).pen_max_mm < tolerance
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


def test_free_pass_times_are_accurate_on_the_grid(arm, planners, letter_points):
    rng = np.random.default_rng(5)
    for points, times in [(letter_points, np.linspace(0, 2.6, 11)), random_task(arm, rng, via=(3, 6))]:
        plan = _check(arm, planners, points, times, free_times=True)
        assert "kept fixed" not in plan.solver.status  # the free search itself was checked
