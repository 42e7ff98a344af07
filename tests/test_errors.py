"""Bad input is rejected before solving, with a message naming the value."""

import numpy as np
import pytest

import viapoint
from viapoint.errors import InvalidInput, PlanningError, Unreachable
from viapoint.physics.planner import Planner


@pytest.fixture()
def pts(arm):
    return arm.home_pen + np.array([[-0.05, 0.0], [0.0, 0.02], [0.05, 0.0]])


def test_point_outside_the_annulus_is_unreachable(arm, pts):
    far = pts.copy()
    far[1] = [0.0, 0.65]
    with pytest.raises(Unreachable, match=r"point 1 at \[0.0, 0.65\] m is 0.6500 m"):
        viapoint.plan(arm, far, duration=1.0)
    near = pts.copy()
    near[2] = [0.05, 0.05]
    with pytest.raises(Unreachable, match="point 2 .* outside the reachable annulus"):
        viapoint.plan(arm, near, duration=1.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_point_is_rejected(arm, pts, bad):
    pts = pts.copy()
    pts[1, 0] = bad
    with pytest.raises(InvalidInput, match="point 1 is not finite"):
        viapoint.plan(arm, pts, duration=1.0)


@pytest.mark.parametrize("shape", [(3,), (3, 3), (1, 2)])
def test_wrong_point_shape_is_rejected(arm, shape):
    with pytest.raises(InvalidInput, match=r"points must have shape \(m, 2\)"):
        viapoint.plan(arm, np.zeros(shape) + 0.4, duration=1.0)


def test_pass_times_must_increase_strictly(arm, pts):
    with pytest.raises(InvalidInput, match=r"strictly increasing: times\[1\]=0.5 >= times\[2\]=0.5"):
        viapoint.plan(arm, pts, times=[0.0, 0.5, 0.5])


def test_pass_times_must_match_points_and_start_at_zero(arm, pts):
    with pytest.raises(InvalidInput, match=r"shape \(3,\)"):
        viapoint.plan(arm, pts, times=[0.0, 1.0])
    with pytest.raises(InvalidInput, match="start at 0, got 0.1"):
        viapoint.plan(arm, pts, times=[0.1, 0.5, 1.0])


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan")])
def test_non_positive_duration_is_rejected(arm, pts, duration):
    with pytest.raises(InvalidInput, match="duration must be a positive"):
        viapoint.plan(arm, pts, duration=duration)


def test_missing_times_and_duration_is_rejected(arm, pts):
    with pytest.raises(InvalidInput, match="give times=, or duration="):
        viapoint.plan(arm, pts)


def test_unknown_criterion_is_rejected(arm, pts):
    with pytest.raises(InvalidInput, match="unknown criterion 'jerk'"):
        viapoint.plan(arm, pts, duration=1.0, criterion="jerk")


def test_solver_failure_raises_planning_error_with_status(arm, pts, monkeypatch):
    from viapoint.physics import planner as planner_module

    monkeypatch.setattr(planner_module, "NEWTON_MAX_ITER", 1)  # Newton gives up, then IPOPT does
    planner = Planner(arm, max_iter=1)
    with pytest.raises(PlanningError, match="Maximum_Iterations_Exceeded") as info:
        planner.plan(pts, duration=1.0)
    assert info.value.status == "Maximum_Iterations_Exceeded"
