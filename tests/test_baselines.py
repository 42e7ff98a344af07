"""Wada & Kawato extraction and the kinematic criteria of Nakano et al. (1999)."""

import numpy as np
import pytest

import viapoint
from viapoint.data.letters import letter
from viapoint.errors import InvalidInput
from viapoint.learning.extract import extract
from viapoint.learning.trial import TrialEnv
from viapoint.physics.jerk import min_jerk_spline


@pytest.fixture(scope="module")
def env(arm):
    return TrialEnv(arm, letter("a", arm))


@pytest.fixture(scope="module")
def extraction(env):
    return extract(env, max_via=10)


def test_extraction_error_falls_as_via_points_are_added(extraction):
    assert list(extraction.counts) == list(range(11))
    smooth = np.convolve(extraction.mean_error_mm, np.ones(3) / 3, mode="valid")
    assert np.all(np.diff(smooth) <= 1e-9)
    assert extraction.mean_error_mm[-1] < extraction.mean_error_mm[0] / 10


def test_extraction_with_ten_via_points_reaches_five_millimetres(extraction):
    assert extraction.mean_error_mm[-1] <= 5.0
    assert len(extraction.indices) == 12 and extraction.indices[0] == 0 and extraction.indices[-1] == 129


def test_extraction_is_deterministic(arm, extraction):
    again = extract(TrialEnv(arm, letter("a", arm)), max_via=4)
    assert again.history == extraction.history[:5]
    np.testing.assert_array_equal(again.mean_error_mm, extraction.mean_error_mm[:5])


def test_extraction_stops_at_the_error_threshold(env, extraction):
    target = float(extraction.mean_error_mm[5]) + 1e-9
    short = extract(env, max_via=10, threshold_mm=target)
    assert short.counts[-1] == 5 and short.mean_error_mm[-1] <= target


def test_bad_extraction_budget_is_rejected(env):
    with pytest.raises(InvalidInput, match="max_via must be an integer"):
        extract(env, max_via=-1)


def _one_via_closed_form(x0, x1, xf, t1, tf, t):
    """Minimum jerk through one via-point: two quintics, C4 at t1, rest at both ends (solved exactly)."""
    A = np.zeros((12, 12))
    rhs = np.zeros(12)

    def row(tt, d):
        return np.array([np.prod(range(k - d + 1, k + 1)) * tt ** (k - d) if k >= d else 0.0 for k in range(6)])

    for d in range(3):  # start and end at rest
        A[d, :6] = row(0.0, d)
        A[3 + d, 6:] = row(tf, d)
    rhs[0], rhs[3] = x0, xf
    A[6, :6], rhs[6] = row(t1, 0), x1
    A[7, 6:], rhs[7] = row(t1, 0), x1
    for i, d in enumerate(range(1, 5)):  # continuity of derivatives 1..4
        A[8 + i, :6], A[8 + i, 6:] = row(t1, d), -row(t1, d)
    c = np.linalg.solve(A, rhs)
    first = np.polynomial.polynomial.polyval(t, c[:6])
    second = np.polynomial.polynomial.polyval(t, c[6:])
    return np.where(t <= t1, first, second)


def test_min_hand_jerk_reproduces_the_one_via_point_closed_form(arm):
    c = arm.home_pen
    pts = c + np.array([[-0.05, -0.02], [0.01, 0.04], [0.06, -0.01]])
    times = np.array([0.0, 0.45, 1.2])
    plan = viapoint.plan(arm, pts, times=times, criterion="hand_jerk")
    for axis in range(2):
        ref = _one_via_closed_form(*pts[:, axis], times[1], times[2], plan.t)
        np.testing.assert_allclose(plan.pen[:, axis], ref, atol=1e-9, rtol=0)


def test_min_hand_jerk_point_to_point_is_straight_with_bell_shaped_speed(arm):
    c = arm.home_pen
    pts = c + np.array([[-0.06, -0.03], [0.05, 0.04]])
    plan = viapoint.plan(arm, pts, duration=0.8, criterion="hand_jerk")
    direction = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    offset = (plan.pen - pts[0]) @ np.array([-direction[1], direction[0]])
    assert np.abs(offset).max() < 1e-12
    speed = np.linalg.norm(np.gradient(plan.pen, plan.t, axis=0), axis=1)
    peak = np.argmax(speed)
    assert plan.t[peak] == pytest.approx(0.4, abs=2e-3)
    assert np.all(np.diff(speed[: peak + 1]) >= -1e-12) and np.all(np.diff(speed[peak:]) <= 1e-12)
    np.testing.assert_allclose(speed.max(), 1.875 * np.linalg.norm(pts[1] - pts[0]) / 0.8, rtol=1e-4)


@pytest.mark.parametrize("criterion", ["hand_jerk", "angle_jerk"])
def test_kinematic_plans_execute_and_their_torque_is_inverse_dynamics(arm, letter_points, criterion):
    plan = viapoint.plan(arm, letter_points[:6], duration=1.2, criterion=criterion)
    np.testing.assert_allclose(plan.pen[plan.pass_nodes], letter_points[:6], atol=1e-9)
    run = viapoint.execute(arm, plan)
    cmp = viapoint.compare(plan, run)
    assert cmp.pen_max_mm < 0.05
    assert cmp.tau_inverse_rms < 1e-3


def test_min_angle_jerk_is_a_quintic_spline_in_joint_space(arm, letter_points):
    plan = viapoint.plan(arm, letter_points[:4], duration=0.9, criterion="angle_jerk")
    spline = min_jerk_spline(plan.pass_times, arm.inverse_kinematics(letter_points[:4]))
    np.testing.assert_allclose(plan.q, spline(plan.t), atol=1e-12)


def test_free_times_are_refused_for_kinematic_criteria(arm, letter_points):
    with pytest.raises(InvalidInput, match="free_times is available for"):
        viapoint.plan(arm, letter_points[:3], duration=1.0, criterion="hand_jerk", free_times=True)
