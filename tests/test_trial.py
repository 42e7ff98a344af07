"""The trial environment: scoring from the simulated pen, pen-up transits, point rewards, replay."""

import numpy as np
import pytest

import viapoint
from viapoint.errors import InvalidInput
from viapoint.learning.trial import RewardKind, Rewards, TrialEnv, TrialRecord


@pytest.fixture(scope="module")
def dotted(arm):
    return TrialEnv(arm, viapoint.letter("i", arm))


def test_pen_up_transits_are_executed_but_not_scored(dotted):
    T = dotted.teaching
    prims = [(int(a), int(b)) for a, b in T.strokes]
    motion = dotted.path(prims)
    ev = dotted.evaluate(prims)
    # The transit is in the motion, pen up ...
    transit = (motion.t > T.t[T.strokes[0, 1]] + 1e-9) & (motion.t < T.t[T.strokes[1, 0]] - 1e-9)
    assert transit.any() and not motion.pen_down[transit].any() and motion.pen_down[~transit].all()
    # ... and the error is the time-aligned error over the pen-down times alone.
    down = ~transit
    err = np.linalg.norm(motion.pen[down] - T.pen_at(motion.t[down]), axis=1)
    assert ev.mean_error_mm == pytest.approx(err.mean() * 1e3, rel=1e-12)
    assert ev.reward.kind is RewardKind.PER_PRIMITIVE and len(ev.reward.values) == 2  # none for the transit
    every = np.linalg.norm(motion.pen - T.pen_at(motion.t), axis=1)
    assert abs(every.mean() - err.mean()) > 0.05 * err.mean()  # scoring the transit would have changed it


def test_pen_up_transits_draw_no_ink(dotted):
    from helpers import project

    from viapoint.experiments.runs import trial_movement
    from viapoint.media.render import Writer

    T = dotted.teaching
    record = TrialRecord(
        1, 1, 1, tuple((int(a), int(b)) for a, b in T.strokes), 2, 2, True, (1.0, 1.0), (0.0, 0.0), 1.0, 1.0, 0, 0.0, ()
    )
    movement = trial_movement(dotted, record)
    writer = Writer(size=(320, 240))
    try:
        inked = writer.frame(movement, movement.t[-1]).astype(int)
        blank = type(movement)(movement.t, movement.q, movement.pen, pen_down=np.zeros(len(movement.t), bool))
        bare = writer.frame(blank, movement.t[-1]).astype(int)
        transit = ~movement.pen_down
        mid = movement.pen[np.flatnonzero(transit)[len(np.flatnonzero(transit)) // 2]][None]
        stroke = movement.pen[np.flatnonzero(~transit)[::40]]
        c, r = project(writer, mid).round().astype(int)[0]
        assert np.abs(inked[r - 1 : r + 2, c - 1 : c + 2] - bare[r - 1 : r + 2, c - 1 : c + 2]).sum() == 0
        changed = [
            np.abs(inked[r - 1 : r + 2, c - 1 : c + 2] - bare[r - 1 : r + 2, c - 1 : c + 2]).sum() > 60
            for c, r in project(writer, stroke).round().astype(int)
        ]
        assert np.mean(changed) > 0.5
    finally:
        writer.close()


def test_local_point_rewards_score_each_via_point_between_its_neighbours(arm):
    env = TrialEnv(arm, viapoint.letter("a", arm))
    prims = [(0, 20, 45, 70, 100, 129)]
    ev = env.evaluate(prims, "local")
    assert ev.reward.kind is RewardKind.PER_POINT and ev.reward.whole is None and len(ev.reward.values) == 5
    t, err = env.errors(env.path(prims))
    T = env.teaching
    chain = [0, 20, 45, 70, 100, 129]
    for i, r in enumerate(ev.reward.values, start=1):
        a, b = T.t[chain[i - 1]], T.t[chain[min(i + 1, 5)]]
        inside = (t >= a) & (t <= b)
        mean = np.trapezoid(err[inside], t[inside]) / (b - a)
        assert r == pytest.approx(np.exp(-800 * 0.1 * mean), rel=1e-3)


def test_the_whole_reward_scores_the_mean_and_a_fifth_of_the_maximum_over_the_pen_down_letter(dotted):
    T = dotted.teaching
    prims = [(int(a), int(a + b) // 2, int(b)) for a, b in T.strokes]
    ev = dotted.evaluate(prims, "whole")
    _, err = dotted.errors(dotted.path(prims))
    # one for the letter, its two strokes together, then each chosen point's window as "local_l8" gives it
    assert ev.reward.kind is RewardKind.WHOLE_THEN_POINTS
    assert ev.reward.values == dotted.evaluate(prims, "local_l8").reward.values and len(ev.reward.values) == 4
    assert ev.reward.flat == (ev.reward.whole, *ev.reward.values)
    expected = np.exp(-dotted.alpha * dotted.tau_ref * (err.mean() + 0.2 * err.max()))
    assert ev.reward.whole == pytest.approx(expected, rel=1e-12)
    assert ev.mean_error_mm == pytest.approx(err.mean() * 1e3, rel=1e-12)


@pytest.mark.parametrize("power", [1, 8, 16])
def test_a_quiet_window_beside_large_errors_keeps_its_power_mean(arm, power):
    env = TrialEnv(arm, viapoint.letter("a", arm))
    T = env.teaching
    t = np.arange(0.0, T.t[-1] + 1e-9, arm.timestep)
    err = np.where(t < T.t[60], 0.03, 1e-4)  # 30 mm, then 0.1 mm from sample 60 on
    windows = env._point_windows([(0, 40, 80, 129)], t, err, 0.0, 0.0, power=power)
    quiet, duration = windows[-1]  # between points 80 and 129
    assert duration == pytest.approx(T.t[129] - T.t[80])
    assert quiet / duration == pytest.approx(1e-4, rel=1e-9)
    loud = windows[0][0] / windows[0][1]  # 0 to 80: mostly 30 mm
    assert 0.02 < loud < 0.031


def test_point_windows_integrate_the_error_between_each_points_neighbours_stroke_by_stroke(dotted):
    T = dotted.teaching
    (a0, a1), (b0, b1) = (tuple(int(k) for k in s) for s in T.strokes)
    prims = [(a0, a0 + 7, a1), (b0, b1)]
    t = np.linspace(0.0, T.t[-1], 3001)
    err = np.random.default_rng(5).uniform(0.0, 2e-3, len(t))  # rough: a sample lost or doubled shows
    windows = dotted._point_windows(prims, t, err, 0.0, 0.0)
    bounds = [(a0, a1), (a0 + 7, a1), (b0, b1)]  # each point's neighbours within its stroke
    assert len(windows) == 3
    for (integral, duration), (lo, hi) in zip(windows, bounds):
        a, b = T.t[lo], T.t[hi]
        x = np.union1d(t[(t > a) & (t < b)], [a, b])  # the error is linear between its samples
        assert duration == pytest.approx(b - a, rel=1e-12)
        assert integral == pytest.approx(np.trapezoid(np.interp(x, t, err), x), rel=1e-12)


def test_replay_gives_the_recorded_motion_and_bad_primitives_are_rejected(arm):
    env = TrialEnv(arm, viapoint.letter("a", arm))
    prims = [(0, 40), (40, 90, 129)]
    first = env.path(prims)
    again = TrialEnv(arm, env.teaching).path(prims)  # a fresh cache: recomputed, bit for bit
    assert np.array_equal(first.pen, again.pen) and np.array_equal(first.q, again.q)
    with pytest.raises(InvalidInput, match="increasing sample indices"):
        env.primitive((40, 30))
    with pytest.raises(InvalidInput, match="unknown reward"):
        env.evaluate(prims, "nope")


def test_rewards_say_what_they_are_and_flatten_as_trials_jsonl_lists_them():
    per_primitive = Rewards(RewardKind.PER_PRIMITIVE, (0.5, 0.25))
    whole = Rewards(RewardKind.WHOLE_THEN_POINTS, (0.5, 0.25), whole=0.75)
    assert per_primitive.flat == (0.5, 0.25) and whole.flat == (0.75, 0.5, 0.25)
    assert whole.zeroed() == Rewards(RewardKind.WHOLE_THEN_POINTS, (0.0, 0.0), whole=0.0, scored=0.75)
    assert whole.zeroed().flat == (0.0, 0.0, 0.0)  # trials.jsonl lists what the trial earned
    with pytest.raises(InvalidInput, match="need whole-letter reward"):
        Rewards(RewardKind.WHOLE_THEN_POINTS, (0.5,))
    with pytest.raises(InvalidInput, match="take no whole-letter reward"):
        Rewards(RewardKind.PER_POINT, (0.5,), whole=1.0)


def test_every_reward_name_maps_once_to_a_shaping_and_a_kind():
    from viapoint.learning.trial import REWARDS, SHAPINGS

    assert REWARDS == tuple(SHAPINGS)
    kinds = {name: s.kind for name, s in SHAPINGS.items()}
    assert kinds["eq5"] is kinds["duration_normalized"] is RewardKind.PER_PRIMITIVE
    assert {n for n, k in kinds.items() if k is RewardKind.PER_POINT} == {
        "local",
        "local_rms",
        "local_l4",
        "local_l8",
        "local_l16",
        "to_go",
    }
    assert [n for n, k in kinds.items() if k is RewardKind.WHOLE_THEN_POINTS] == ["whole"]


def test_interior_via_counts_the_points_between_the_primitives_ends():
    record = TrialRecord(1, 4, 5, ((0, 5, 9, 20), (25, 30, 40)), 2, 5, True, (1.0,), (0.0,), 1.0, 1.0, 0, 0.0, ())
    assert record.n_via == 5 and record.interior_via == 3  # n_via counts each primitive's end too
