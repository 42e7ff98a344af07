"""The polish stage's local search: probes one point at a time, keeps only what beats the best."""

import dataclasses

import numpy as np
import pytest

from viapoint.errors import InvalidInput
from viapoint.learning.agent import Handover
from viapoint.learning.search import LocalSearch, Phase, PolishAgent, SearchParams, search_limit
from viapoint.learning.stages import DEFAULT_STAGES, Stage
from viapoint.learning.trial import RewardKind, Rewards

START = [(0, 10, 20, 30, 40)]
STEPS = SearchParams().steps


def _w(whole, *windows) -> Rewards:
    """A whole-letter reward and the per-point (window) rewards after it."""
    return Rewards(RewardKind.WHOLE_THEN_POINTS, tuple(float(w) for w in windows), float(whole))


TARGET = (0, 13, 18, 33, 40)

#: Relocations of one and two points alone, without the stretch rounds that come first.
ONE_AND_TWO_POINTS = SearchParams(stretch_windows=0)


def _reward(prims) -> float:
    """A reward that peaks at TARGET: minus the distance of the via-points from it."""
    return -float(np.abs(np.subtract(prims[0], TARGET)).sum())


def _run(search: LocalSearch, trials: int) -> list:
    chosen = []
    for _ in range(trials):
        prims = search.choose()
        chosen.append(prims)
        search.update(
            prims,
            _w(
                _reward(prims),
            ),
        )
    return chosen


def test_search_reaches_the_optimum_of_a_separable_reward_and_then_replays_it():
    search = LocalSearch(START, limit=200)
    chosen = _run(search, 60)
    assert chosen[0] == START  # the first trial measures the start
    assert search.done and search.best == [TARGET] and chosen[-1] == [TARGET] == chosen[-2]
    rewards = [_reward(p) for p in chosen]
    best_so_far = np.maximum.accumulate(rewards)
    assert search.best_reward == best_so_far[-1] == 0.0


def test_probes_keep_the_ends_and_the_order_and_move_one_point_by_one_step():
    search = LocalSearch(START, limit=200)
    best = list(START)
    for prims in _run(search, 60)[1:]:
        (p,), (b,) = prims, best
        assert p[0] == 0 and p[-1] == 40 and all(x < y for x, y in zip(p, p[1:]))
        moved = [abs(x - y) for x, y in zip(p, b) if x != y]
        if prims == best:  # only once the search is over
            assert search.done
        else:
            assert moved in ([STEPS[0]], [STEPS[1]])
        if _reward(prims) > _reward(best):
            best = prims


def test_a_probe_that_does_not_beat_the_best_is_dropped():
    search = LocalSearch(START, limit=200)
    first = search.choose()
    search.update(
        first,
        _w(
            0.0,
        ),
    )  # the start holds the highest reward there is
    for _ in range(30):
        prims = search.choose()
        search.update(
            prims,
            _w(
                -1.0,
            ),
        )
    assert search.best == START and search.done and search.choose() == START


def test_search_stops_at_its_limit_and_plays_its_best():
    search = LocalSearch(START, limit=5)
    chosen = _run(search, 8)
    assert search.done and search.trials == 8
    assert chosen[5:] == [search.best] * 3 and _reward(search.best) == max(_reward(p) for p in chosen[:5])


def test_a_restored_search_continues_exactly_as_the_original():
    whole = _run(LocalSearch(START, limit=200), 40)
    first = LocalSearch(START, limit=200)
    part = _run(first, 17)
    resumed = LocalSearch([(0, 40)], limit=1)  # what begin_stage builds before the checkpoint is loaded
    resumed.load_state({k: v.copy() for k, v in first.state().items()})
    assert part + _run(resumed, 23) == whole


def test_a_two_point_relocation_takes_points_out_of_one_primitive_and_puts_them_into_another():
    start = [(0, 10, 20, 30), (30, 40, 50, 60)]
    search = LocalSearch(start, limit=200, params=ONE_AND_TWO_POINTS)
    windows = (0.99, 0.98, 0.5, 0.1, 0.2, 0.97)  # calmest 10, 20 (first primitive); worst 40's, 50's windows
    search.update(search.choose(), _w(1.0, *windows))
    while search.record.arity == 1:
        probe = search.choose()
        if search.record.arity == 1:
            search.update(probe, _w(0.0, *windows))
    assert probe == [(0, 30), (30, 35, 40, 45, 50, 60)]  # 10 and 20 out; in at 35 (40's side) and 45 (50's)


def test_a_search_restored_inside_a_two_point_round_continues_exactly():
    start = [(0, 10, 20, 30, 40, 50, 60)]
    windows = (0.9, 0.99, 0.5, 0.8, 0.95, 0.85)  # they place the relocations
    whole = _run_below_start(LocalSearch(start, limit=200, params=ONE_AND_TWO_POINTS), 40, windows)
    first = LocalSearch(start, limit=200, params=ONE_AND_TWO_POINTS)
    part = _run_below_start(first, 28, windows)
    assert first.record.arity == 2 and first.record.pair == 2
    resumed = LocalSearch([(0, 60)], limit=1, params=ONE_AND_TWO_POINTS)
    resumed.load_state({k: v.copy() for k, v in first.state().items()})
    assert part + _run_below_start(resumed, 12, windows) == whole


def test_a_search_state_saves_its_phase_and_counters_by_name():
    search = LocalSearch(START, limit=50)
    search.update(search.choose(), _w(0.5, 0.9, 0.99, 0.5, 0.8))
    search.update(search.choose(), _w(0.0, 0.9, 0.99, 0.5, 0.8))
    state = search.state()
    assert str(state["phase"]) == "relocate" and int(state["relocate.pair"]) == 1
    assert {k for k in state if "." in k} == {"relocate.rounds", "relocate.pair", "relocate.arity", "relocate.pruned"}
    del state["relocate.pair"]
    with pytest.raises(InvalidInput, match="missing 'relocate.pair'"):
        LocalSearch([(0, 40)], limit=1).load_state(state)


def test_pruning_takes_out_the_calmest_point_while_trials_earn_a_reward_then_relocates():
    search = LocalSearch(START, limit=50, prune=True)
    windows = (0.9, 0.99, 0.5, 0.8)  # point 20's window is the calmest, then 10's, then 40's
    search.update(search.choose(), _w(0.5, *windows))
    probe = search.choose()
    assert probe == [(0, 10, 30, 40)]  # 20 out
    search.update(probe, _w(0.4, 0.9, 0.5, 0.8))  # a worse reward, but a reward: one point fewer is enough
    assert search.best == [(0, 10, 30, 40)]
    refused = [search.choose()]
    search.update(refused[-1], _w(0.0, 0.5, 0.8))  # above the threshold: no reward, not kept
    refused.append(search.choose())
    search.update(refused[-1], _w(0.0, 0.9, 0.8))
    assert refused == [[(0, 30, 40)], [(0, 10, 40)]] and search.best == [(0, 10, 30, 40)]  # 10 is calmer than 30
    # A round of PRUNE_TRIES refusals (here every point of the movement) ends the pruning: the next choice
    # relocates a point of the kept movement.
    after = search.choose()
    assert search.phase is Phase.RELOCATE and after not in refused and len(after[0]) == 4
    resumed = LocalSearch([(0, 40)], limit=1)
    resumed.load_state({k: v.copy() for k, v in search.state().items()})
    assert resumed.choose() == search.choose() and resumed.best == search.best


def test_a_movement_without_via_points_is_replayed_once_measured():
    search = LocalSearch([(0, 20), (30, 40)], limit=5)
    assert _run_any(search, 4) == [[(0, 20), (30, 40)]] * 4 and search.done


def _run_below_start(search: LocalSearch, trials: int, windows) -> list:
    """``trials`` trials of which none beats the start (1.0, then 0.0), all with the window rewards ``windows``."""
    chosen = []
    for _ in range(trials):
        chosen.append(search.choose())
        search.update(chosen[-1], _w(0.0 if search.trials else 1.0, *windows))
    return chosen


def _run_any(search, trials):
    chosen = []
    for _ in range(trials):
        chosen.append(search.choose())
        search.update(
            chosen[-1],
            _w(
                -1.0,
            ),
        )
    return chosen


_SWEEP = {"phase": np.array("sweep"), "sweep.step": 0, "sweep.cursor": 0, "sweep.improved": 0}


@pytest.mark.parametrize(
    "change, message",
    [
        ({"lengths": np.array([3, 3])}, "do not split into primitives"),
        ({**_SWEEP, "sweep.step": 5}, "sweep.step out of range"),
        ({**_SWEEP, "sweep.cursor": -1}, "a negative counter out of range"),
        ({**_SWEEP, "sweep.cursor": 99}, "sweep.cursor out of range"),
        ({"relocate.arity": -1}, "a negative counter out of range"),
        ({"relocate.arity": 0, "relocate.pair": 999}, "relocate.pair out of range"),  # past a stretch round's
        ({"relocate.arity": 4}, "relocate.arity out of range"),  # beyond relocations' end
        ({**_SWEEP, "sweep.improved": 2}, "sweep.improved out of range"),  # a flag
        (
            {"phase": np.array("prune"), "prune.pick": SearchParams().prune_tries + 1, "prune.pruned": 0},
            "prune.pick out of range",
        ),
        ({"phase": np.array("wander")}, "unknown phase"),
        ({"best_reward": None}, r"missing \['best_reward'\]"),
    ],
)
def test_a_bad_search_state_is_an_error_that_names_it(change, message):
    state = LocalSearch(START, limit=9).state()  # in its first phase, relocate (no pruning)
    for key, value in change.items():
        if value is None:
            del state[key]
        else:
            state[key] = value
    with pytest.raises(InvalidInput, match=message):
        LocalSearch(START, limit=9).load_state(state)


def test_the_limit_counts_trials_per_movable_via_point():
    assert search_limit([(0, 5, 9, 20), (25, 30, 40)], 12) == 36
    assert search_limit([(0, 20)], 12) == 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"reward": "local_l8", "settle": True, "polish_trials_per_via": 12}, "its reward must be one of"),
        ({"reward": "whole", "settle": False, "polish_trials_per_via": 12}, "needs settle = true and grow = 0"),
        (
            {"reward": "whole", "settle": True, "grow": 0.5, "polish_trials_per_via": 12},
            "needs settle = true and grow = 0",
        ),
        (
            {"reward": "whole", "settle": True, "polish_trials_per_via": -1},
            "stage polish_trials_per_via must be a number",
        ),
        (
            {"reward": "whole", "settle": True, "polish_trials_per_via": True},
            "stage polish_trials_per_via must be a number",
        ),
        ({"reward": "whole", "settle": True}, "only a polish stage compares"),
    ],
)
def test_a_polish_stage_that_cannot_search_is_an_error(kwargs, message):
    with pytest.raises(InvalidInput, match=message):
        Stage(slots=10, cap=1, threshold_pct=5.25, **kwargs)


def test_the_first_stage_cannot_polish():
    from viapoint.learning.stages import check_stages

    with pytest.raises(InvalidInput, match="the first stage cannot polish"):
        check_stages(
            [Stage(slots=10, cap=1, threshold_pct=5.25, reward="whole", settle=True, polish_trials_per_via=12)]
        )


def test_a_relocation_moves_the_calmest_point_into_the_worst_window_first():
    search = LocalSearch(START, limit=50, params=ONE_AND_TWO_POINTS)
    search.update(search.choose(), _w(0.5, 0.9, 0.99, 0.5, 0.8))  # point 20's window is calmest, 30's worst
    probe = search.choose()
    assert probe == [(0, 10, 25, 30, 40)]  # 20 out, one in at the middle of the longer side of 30
    search.update(probe, _w(0.7, 0.9, 0.9, 0.9, 0.9))
    assert search.best == probe and search.record.rounds == 1 and search.record.pair == 0


def test_without_point_rewards_the_search_only_sweeps():
    search = LocalSearch(START, limit=50)
    search.update(
        search.choose(),
        _w(
            0.5,
        ),
    )
    assert search.choose() == [(0, 8, 20, 30, 40)]  # the first sweep probe: 10 two samples earlier


def test_a_relocation_round_never_probes_the_same_movement_twice():
    start = [(0, 10, 20, 40, 50, 60, 70, 80, 90)]
    search = LocalSearch(start, limit=200, params=ONE_AND_TWO_POINTS)
    # The two worst windows, 20's and 40's, share their longer side: both would put a point in at 30.
    search.update(search.choose(), _w(0.0, 0.9, 0.1, 0.1, 0.3, 0.4, 0.5, 0.98, 0.99))
    probes = []
    while search.phase is Phase.RELOCATE:
        probe = search.choose()
        if search.phase is not Phase.RELOCATE:
            break
        probes.append(probe)
        search.update(probe, _w(-1.0, *(0.5,) * 8))  # nothing is kept: one round
    single, double = probes[:25], probes[25:]
    assert len(single) == len(set(map(tuple, single))) == 25  # 5 distinct insertions x 5 calmest points
    inserted = {k for (p,) in single for k in set(p) - set(start[0])}
    assert inserted == {30, 45, 55, 65, 5}  # 30 once, and the next worst windows instead
    # Then two points at a time: 3 pairs of those insertions and 2 splits of a worst window's
    # longer side into thirds (20's and 40's shared side once: 26 and 33; then 50's: 43 and 46), x 3 calm pairs.
    assert len(double) == len(set(map(tuple, double))) == 15
    assert all(len(set(p) - set(start[0])) == len(set(start[0]) - set(p)) == 2 for (p,) in double)
    assert [sorted(set(p) - set(start[0])) for (p,) in double[9::3]] == [[26, 33], [43, 46]]


def test_when_moving_one_point_keeps_nothing_two_move_together_and_a_kept_pair_restarts_single_moves():
    start = [(0, 10, 20, 30, 40, 50, 60)]
    search = LocalSearch(start, limit=200, params=ONE_AND_TWO_POINTS)
    windows = (0.9, 0.99, 0.5, 0.8, 0.95, 0.85)  # calmest 20, 50, 10; worst windows 30's, 40's, 60's
    search.update(search.choose(), _w(1.0, *windows))
    for _ in range(25):  # 5 insertions x 5 calmest points, one at a time: nothing is kept
        probe = search.choose()
        assert search.record.arity == 1 and len(set(probe[0]) - set(start[0])) == 1
        search.update(probe, _w(0.0, *windows))
    probe = search.choose()
    assert search.record.arity == 2 and probe == [(0, 10, 25, 30, 35, 40, 60)]  # 20 and 50 out, in at 25 and 35
    search.update(probe, _w(2.0, *windows))
    assert search.best == probe and search.record.rounds == 1 and search.record.pair == 0
    probe = search.choose()  # the next round moves one point again
    assert search.record.arity == 1 and len(set(probe[0]) - set(search.best[0])) == 1


def test_the_search_params_reach_the_probes():
    first = {}
    for steps in ((2, 1), (3, 1)):
        search = LocalSearch(START, limit=50, params=SearchParams(steps=steps))
        search.update(search.choose(), _w(0.5))
        first[steps] = search.choose()  # without point rewards: the first sweep probe
    assert first[(2, 1)] == [(0, 8, 20, 30, 40)] and first[(3, 1)] == [(0, 7, 20, 30, 40)]
    # prune_tries bounds the removals a pruning round tries
    search = LocalSearch(START, limit=50, prune=True, params=SearchParams(prune_tries=1))
    search.update(search.choose(), _w(0.5, 0.9, 0.99, 0.5, 0.8))
    search.update(search.choose(), _w(0.0, 0.9, 0.5, 0.8))
    assert search.choose() != [(0, 20, 30, 40)] and search.phase is Phase.RELOCATE


def test_a_run_config_carries_the_search_block_to_the_polish_agent():
    from viapoint.experiments.config import RunConfig, override

    config = override(RunConfig(), ["search.steps=[3, 1]", "search.relocate_tries=4"])
    assert config.search == SearchParams(steps=(3, 1), relocate_tries=4)
    with pytest.raises(InvalidInput, match="search.steps"):
        override(RunConfig(), ["search.steps=[]"])


def _polish_stage():
    return Stage(slots=10, cap=1, threshold_pct=5.25, reward="whole", settle=True, polish_trials_per_via=16, prune=True)


def test_the_polish_agent_resumes_bit_for_bit_from_its_named_state():
    start = [(0, 10, 20, 30, 40, 50, 60)]
    strokes = np.array([[0, 60]])

    def run(agent, trials):
        chosen = []
        for _ in range(trials):
            chosen.append(agent.choose(None))
            p = chosen[-1][0]
            windows = [0.5 + 0.01 * ((k * 7) % 11) for k in p[1:]]
            agent.update(chosen[-1], _w(1.0 - 0.001 * abs(len(p) - 6) - 1e-5 * (sum(p) % 7), *windows))
        return chosen

    whole = PolishAgent()
    whole.begin_stage(_polish_stage(), strokes, 61, Handover(start=start, trial_cap=70))
    expected = run(whole, 60)
    first = PolishAgent()
    first.begin_stage(_polish_stage(), strokes, 61, Handover(start=start, trial_cap=70))
    part = run(first, 23)
    state = first.state()
    assert "search.phase" in state and "search.counters" not in state
    resumed = PolishAgent()
    resumed.begin_stage(_polish_stage(), strokes, 61, Handover(start=None, trial_cap=70))  # as on resume
    resumed.load_state({k: v.copy() for k, v in state.items()})
    assert part + run(resumed, 37) == expected
    # the trial cap the learner hands over ends the search
    capped = PolishAgent()
    capped.begin_stage(_polish_stage(), strokes, 61, Handover(start=start, trial_cap=10))
    played = run(capped, 14)
    assert capped.search.done and played[10:] == [capped.search.best] * 4


def _sweep_probes(params, start, count):
    """The first ``count`` sweep probes from ``start`` when nothing beats it (no point rewards: only sweeps)."""
    search = LocalSearch(start, limit=500, params=params)
    search.update(search.choose(), _w(1.0))
    probes = []
    for _ in range(count):
        probe = search.choose()
        if search.done:
            break
        probes.append(probe)
        search.update(probe, _w(0.0))
    return probes


def test_block_shifts_move_three_neighbouring_points_together_and_are_off_by_default():
    start = [(0, 10, 20, 30, 40, 50), (50, 60, 70, 80)]  # 4 + 2 movable points: 2 + 0 runs of three
    assert SearchParams().block_shift is False
    off = _sweep_probes(SearchParams(), start, 200)
    on = _sweep_probes(SearchParams(block_shift=True), start, 200)
    singles = 2 * 6  # every movable point, earlier then later, per step
    assert len(off) == 2 * singles  # steps 2 then 1, nothing kept
    assert on[:singles] == off[:singles] and on[singles + 4 : 2 * singles + 4] == off[singles:]
    blocks = on[singles : singles + 4] + on[2 * singles + 4 :]
    assert blocks == [
        [(0, 8, 18, 28, 40, 50), start[1]],
        [(0, 12, 22, 32, 40, 50), start[1]],
        [(0, 10, 18, 28, 38, 50), start[1]],
        [(0, 10, 22, 32, 42, 50), start[1]],
        [(0, 9, 19, 29, 40, 50), start[1]],
        [(0, 11, 21, 31, 40, 50), start[1]],
        [(0, 10, 19, 29, 39, 50), start[1]],
        [(0, 10, 21, 31, 41, 50), start[1]],
    ]
    for probe in on:  # the ends of every primitive stay, the points keep their order
        assert [(p[0], p[-1]) for p in probe] == [(p[0], p[-1]) for p in start]
        assert all(x < y for p in probe for x, y in zip(p, p[1:]))


def test_a_block_shift_that_would_pass_a_neighbour_is_skipped_and_a_kept_one_becomes_the_best():
    start = [(0, 2, 4, 6, 8, 30)]
    search = LocalSearch(start, limit=500, params=SearchParams(steps=(2,), block_shift=True))
    search.update(search.choose(), _w(1.0))
    probes = []
    while not search.done:
        probes.append(search.choose())
        if search.done:
            break
        search.update(probes[-1], _w(2.0 if probes[-1] == [(0, 2, 6, 8, 10, 30)] else 0.0))
    # 2, 4, 6 can move neither way, nor 4, 6, 8 earlier; 4, 6, 8 later is the only block shift
    assert probes[:2] == [[(0, 2, 4, 6, 10, 30)], [(0, 2, 6, 8, 10, 30)]]  # 8 later, then the block
    assert search.best == [(0, 2, 6, 8, 10, 30)] and search.best_reward == 2.0


def test_a_search_restored_inside_its_block_shifts_continues_exactly():
    params = SearchParams(block_shift=True)
    whole = _run(LocalSearch(START, limit=200, params=params), 60)
    first = LocalSearch(START, limit=200, params=params)
    part = _run(first, 7)  # the start, 5 single moves (3 kept), then the first block shift
    assert first.phase is Phase.SWEEP and first.record.cursor == 2 * 3 + 1
    assert part[-1] == [(0, 10, 16, 30, 40)]  # 12, 18 and 32 two samples earlier together
    resumed = LocalSearch([(0, 40)], limit=1, params=params)
    resumed.load_state({k: v.copy() for k, v in first.state().items()})
    assert part + _run(resumed, 53) == whole
    assert whole[-1] == [TARGET]  # block shifts on, the separable optimum is still reached
    with pytest.raises(InvalidInput, match="sweep.cursor out of range"):  # without block shifts, no such probe
        LocalSearch([(0, 40)], limit=1).load_state(first.state())


def test_the_block_shift_switch_is_a_search_field_of_a_run_config():
    from viapoint.experiments.config import RunConfig, override

    assert override(RunConfig(), ["search.block_shift=true"]).search == SearchParams(block_shift=True)
    with pytest.raises(InvalidInput, match="block_shift"):
        SearchParams(block_shift=1)


def test_the_search_never_tries_a_movement_twice_before_it_replays_its_best():
    # A sweep that keeps a move by +2 would next try -2 from there: the movement it came from.
    search = LocalSearch(START, limit=200)
    chosen = []
    while not search.done:
        chosen.append(search.choose())
        search.update(chosen[-1], _w(_reward(chosen[-1])))
    assert chosen[-1] == search.best == [TARGET]  # the search ended on a replay of its best
    keys = [tuple(map(tuple, p)) for p in chosen[:-1]]
    assert len(set(keys)) == len(keys) == len(search.tried)  # each trial's movement, remembered


def test_a_restored_search_remembers_what_it_tried():
    first = LocalSearch(START, limit=200)
    part = _run(first, 9)
    resumed = LocalSearch([(0, 40)], limit=1)
    resumed.load_state({k: v.copy() for k, v in first.state().items()})
    assert resumed.tried == first.tried and len(resumed.tried) == len({tuple(map(tuple, p)) for p in part})
    rest = _run(resumed, 20)
    assert not {tuple(map(tuple, p)) for p in rest[: resumed.trials - 9 - 1]} & {tuple(map(tuple, p)) for p in part}


def test_relocations_leave_the_sweeps_the_last_half_of_the_trials_the_points_get():
    start = [(0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60)]
    per_point = 4.0
    limit = search_limit(start, per_point)  # 44 trials for 11 points
    search = LocalSearch(start, limit=limit, per_point=per_point)
    phases = []
    for k in range(limit):
        probe = search.choose()
        phases.append(search.phase)
        # Nothing beats the start: left alone, the relocation rounds (25 single moves, then 15 pairs)
        # would take 40 of the 44 trials.
        windows = np.linspace(0.1, 0.99, len(probe[0]) - 1)
        search.update(probe, _w(1.0 if k == 0 else 0.5, *windows))
    relocating = [k for k, p in enumerate(phases) if p is Phase.RELOCATE]
    assert relocating and max(relocating) < limit - limit / 2
    assert Phase.SWEEP in phases[limit // 2 :]


def test_a_pruning_round_tries_every_point_calmest_first_until_one_can_go():
    start = [(0, 10, 20, 30, 40, 50, 60, 70)]
    search = LocalSearch(start, limit=100, prune=True)
    windows = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)  # 10 is the calmest, then 20, 30, ...
    search.update(search.choose(), _w(1.0, *windows))
    tried = []
    while len(tried) < 6:
        probe = search.choose()
        tried.append(probe)
        spared = probe == [(0, 10, 20, 30, 40, 60, 70)]  # only 50, the fifth calmest, can go
        search.update(probe, _w(0.5 if spared else 0.0, *windows[:-1]))
        if spared:
            break
    assert [next(k for k in start[0] if k not in p[0]) for p in tried] == [10, 20, 30, 40, 50]
    assert search.best == [(0, 10, 20, 30, 40, 60, 70)]


def _spare_after_sweep(prims) -> float:
    """Three interior points score best at (10, 22, 30); of two, only (22, 30) is still accepted (> 0)."""
    interior = prims[0][1:-1]
    if len(interior) == 3:
        return 1.0 - 0.01 * float(np.abs(np.subtract(interior, (10, 22, 30))).sum())
    return 0.5 if tuple(interior) == (22, 30) else 0.0


def _prune_sweep_run(params: SearchParams, stop_after: int | None = None):
    search = LocalSearch(START, limit=200, prune=True, params=params)
    chosen = []
    while not search.done and (stop_after is None or len(chosen) < stop_after):
        chosen.append(search.choose())
        search.update(chosen[-1], _spare_rewards(chosen[-1]))
    return search, chosen


def _spare_rewards(prims) -> Rewards:
    return _w(_spare_after_sweep(prims), *np.linspace(0.9, 0.6, len(prims[0]) - 1))


def test_a_point_the_sweeps_made_spare_is_taken_out_unless_reprune_is_off():
    assert SearchParams().reprune is True
    plain, _ = _prune_sweep_run(SearchParams(reprune=False))
    assert plain.best == [(0, 10, 22, 30, 40)]  # every removal failed before the sweep moved 20 to 22
    search, chosen = _prune_sweep_run(SearchParams(reprune=True))
    assert search.best == [(0, 22, 30, 40)] and chosen[-1] == search.best
    assert [(0, 22, 30, 40)] in chosen and chosen.index([(0, 22, 30, 40)]) > chosen.index([(0, 10, 22, 30, 40)])
    keys = [tuple(map(tuple, p)) for p in chosen[:-1]]
    assert len(set(keys)) == len(keys)  # no movement tried twice


def test_no_pruning_round_comes_again_in_the_sweeps_half_of_the_trials():
    search = LocalSearch(START, limit=200, prune=True, per_point=16, params=SearchParams(reprune=True))
    search.update(search.choose(), _w(1.0, 0.9, 0.8, 0.7, 0.6))
    search.best_reward, search.pruned_reward = 1.0, 0.5  # the moves since the last pruning round helped
    search.trials = 200 - 16 * 3 // 2  # the sweeps' half: 8 trials for each of the three points left
    assert search._may_prune_again()
    search.trials += 1
    assert not search._may_prune_again()
    search.trials, search.pruned_reward = 100, 1.0  # nothing bettered since the last round
    assert not search._may_prune_again()


def test_a_search_restored_after_a_failed_pruning_round_reprunes_exactly_as_the_original():
    params = SearchParams(reprune=True)
    whole, whole_chosen = _prune_sweep_run(params)
    for stop in (5, 12):
        part, chosen = _prune_sweep_run(params, stop_after=stop)
        assert part.pruned_reward > -np.inf  # the first pruning round has ended
        resumed = LocalSearch(START, limit=1, prune=True, params=params)
        resumed.load_state({k: v.copy() for k, v in part.state().items()})
        assert resumed.pruned_reward == part.pruned_reward
        while not resumed.done:
            chosen.append(resumed.choose())
            resumed.update(chosen[-1], _spare_rewards(chosen[-1]))
        assert chosen == whole_chosen and resumed.best == whole.best


def test_a_search_that_stops_unpruned_ends_after_a_first_pruning_round_that_keeps_nothing():
    def trials(search, count):
        chosen = []
        for _ in range(count):
            chosen.append(search.choose())
            windows = (0.9, 0.8, 0.7, 0.6)[: len(chosen[-1][0]) - 1]
            search.update(chosen[-1], _w(1.0 if chosen[-1] == START else 0.0, *windows))
        return chosen

    stopping = LocalSearch(START, limit=200, prune=True, per_point=16, stop_unpruned=True)
    chosen = trials(stopping, 6)
    assert [len(p[0]) for p in chosen[1:4]] == [4, 4, 4]  # the start, then one removal of each interior point
    assert stopping.done and chosen[4:] == [START, START]  # then it replays the start
    plain = LocalSearch(START, limit=200, prune=True, per_point=16)
    chosen = trials(plain, 6)
    assert not plain.done and plain.phase is Phase.RELOCATE and chosen[4] != START  # without it, relocations follow


def test_a_search_that_stops_unpruned_polishes_on_once_a_point_went():
    def rewards(prims) -> Rewards:  # of two interior points, any is accepted and (14, 30) is best; one is not
        interior = prims[0][1:-1]
        whole = 1.0 if len(interior) == 3 else 0.0
        if len(interior) == 2:
            whole = 0.5 - 0.01 * float(np.abs(np.subtract(interior, (14, 30))).sum())
        return _w(whole, *np.linspace(0.9, 0.6, len(prims[0]) - 1))

    search = LocalSearch(START, limit=200, prune=True, per_point=16, stop_unpruned=True)
    chosen = []
    while not search.done:
        chosen.append(search.choose())
        search.update(chosen[-1], rewards(chosen[-1]))
    assert [(0, 20, 30, 40)] in chosen  # the calmest point, 10, went
    assert search.best == [(0, 14, 30, 40)]  # then the search moved the points left
    resumed = LocalSearch(START, limit=1, prune=True, stop_unpruned=True)
    resumed.load_state({k: v.copy() for k, v in search.state().items()})
    assert resumed.done and resumed.best == search.best


def test_stop_unpruned_needs_a_pruning_stage():
    with pytest.raises(InvalidInput, match="stop_unpruned needs prune"):
        Stage(10, 1, 5.0, reward="whole", settle=True, polish_trials_per_via=16, stop_unpruned=True)


def _merge_rewards(prims) -> Rewards:
    """No single point of START can go; its points 20 and 30 merged into 25 earn a reward, nothing else does."""
    whole = {(10, 20, 30): 1.0, (10, 25): 0.5}.get(tuple(prims[0][1:-1]), 0.0)
    return _w(whole, *np.linspace(0.9, 0.6, len(prims[0]) - 1))


def _prune_round(search: LocalSearch, rewards) -> list:
    chosen = [search.choose()]
    search.update(chosen[-1], rewards(chosen[-1]))
    while search.phase in (Phase.PRUNE, Phase.CLOSE) and not search.done:
        chosen.append(search.choose())
        search.update(chosen[-1], rewards(chosen[-1]))
    return chosen


def test_a_merging_pruning_merges_two_neighbours_into_one_where_no_single_point_can_go():
    search = LocalSearch(START, limit=200, prune=True, per_point=16, stop_unpruned=True, merges=True)
    chosen = _prune_round(search, _merge_rewards)
    removals = [[(0, 20, 30, 40)], [(0, 10, 30, 40)], [(0, 10, 20, 40)]]
    assert sorted(chosen[1:4]) == sorted(removals)  # every single removal first
    assert chosen[4:6] == [[(0, 15, 30, 40)], [(0, 10, 25, 40)]]  # then merges in writing order, until one is kept
    assert search.best == [(0, 10, 25, 40)] and not search.done  # and the search polishes on
    plain = LocalSearch(START, limit=200, prune=True, per_point=16, stop_unpruned=True)
    chosen = _prune_round(plain, _merge_rewards)
    assert len(chosen) == 5 and chosen[-1] == START and plain.done  # without merges: the removals, then a replay


def test_a_merging_pruning_that_keeps_nothing_ends_a_search_that_stops_unpruned():
    search = LocalSearch(START, limit=200, prune=True, per_point=16, stop_unpruned=True, merges=True)
    chosen = _prune_round(search, lambda prims: _w(1.0 if prims == START else 0.0, *[0.5] * (len(prims[0]) - 1)))
    assert len(chosen) == 1 + 3 + 2 + 1 and chosen[-1] == START and search.done  # 3 removals, 2 merges, a replay


def test_prune_merges_needs_a_pruning_stage():
    with pytest.raises(InvalidInput, match="prune_merges needs prune"):
        Stage(10, 1, 5.0, reward="whole", settle=True, polish_trials_per_via=16, prune_merges=True)


CLOSED = (0, 12, 22, 40)


def _closing_rewards(prims) -> Rewards:
    """START earns a reward, and so does CLOSED (START without 10, its neighbours 20 and 30 moved to 12 and
    22); no other movement does, but it scores the higher the nearer its two interior points lie to 12 and
    22."""
    p = prims[0]
    windows = np.linspace(0.9, 0.6, len(p) - 1)  # 10 is the calmest point, then 20, then 30
    if tuple(p) in (START[0], CLOSED):
        return _w(1.0 if p == START[0] else 0.5, *windows)
    scored = -abs(p[1] - 12) - abs(p[2] - 22) if len(p) == 4 else -100.0
    return Rewards(RewardKind.WHOLE_THEN_POINTS, (0.0,) * len(windows), whole=0.0, scored=float(scored))


def _closing(limit: int = 200, closings: bool = True, **params) -> LocalSearch:
    """A second pruning's search from START; its closings move the neighbours alone, from the calmest
    points' removals, unless ``params`` say otherwise."""
    params = SearchParams(**{"close_stretch": False, "close_by_score": False, "close_once": False, **params})
    return LocalSearch(START, limit, prune=True, per_point=16, params=params, stop_unpruned=True, closings=closings)


def _until_a_point_goes(search: LocalSearch, rewards=_closing_rewards) -> list:
    chosen = []
    while not chosen or (search.best == START and not search.done):
        chosen.append(search.choose())
        search.update(chosen[-1], rewards(chosen[-1]))
    return chosen


def test_a_closing_moves_the_gaps_neighbours_while_the_score_rises_until_a_trial_is_rewarded():
    search = _closing(close_tries=1)
    chosen = _until_a_point_goes(search)
    assert sorted(chosen[1:4]) == sorted([[(0, 20, 30, 40)], [(0, 10, 30, 40)], [(0, 10, 20, 40)]])  # removals
    # From the calmest point 10's removal (0, 20, 30, 40): 20 earlier by 8 scores higher, so the climb goes on
    # from there; 20 earlier again scores lower, later is the removal (tried: passed over without a trial);
    # 30 earlier by 8 is rewarded and kept.
    assert chosen[4:] == [[(0, 12, 30, 40)], [(0, 4, 30, 40)], [CLOSED]]
    assert search.best == [CLOSED] and search.phase is Phase.PRUNE and search.record.pruned == 1  # a new round
    assert search.limit == 200 + 3  # the closing's trials took nothing from the limit


def test_closings_come_only_with_the_flag_and_with_trials_to_take():
    for search in (_closing(closings=False), _closing(close_trials=0)):
        chosen = _until_a_point_goes(search)
        assert len(chosen) == 1 + 3 + 1 and search.done and search.best == START  # 3 removals, then a replay


def test_a_closing_runs_past_the_trial_limit():
    search = _closing(limit=5, close_tries=1)  # the start and 3 removals leave one trial
    assert _until_a_point_goes(search)[4:] == [[(0, 12, 30, 40)], [(0, 4, 30, 40)], [CLOSED]]
    assert search.best == [CLOSED]  # 7 trials of a limit of 5: the closing's 3 did not count


def test_a_rounds_closing_takes_at_most_close_trials_from_the_calmest_points_in_turn():
    def flat(prims):  # no move scores higher: each point's climb ends after its 4 moves at each of 2 steps
        r = _closing_rewards(prims)
        return r if r.whole else dataclasses.replace(r, scored=-100.0)

    def rising(prims):  # every movement scores higher than the last: a climb never ends by itself
        rising.calls += 1
        r = _closing_rewards(prims)
        return r if r.whole else dataclasses.replace(r, scored=float(rising.calls))

    rising.calls = 0
    for rewards, params, expected in (
        (flat, {"close_tries": 2}, [0] * 8 + [1] * 8),
        (flat, {"close_tries": 2, "close_trials": 10}, [0] * 8 + [1] * 2),
        (rising, {"close_tries": 2, "close_trials": 3}, [0, 0, 0]),
    ):
        search = _closing(**params)
        points = []
        search.update(search.choose(), rewards(START))
        while not search.done:
            probe = search.choose()
            if search.phase is Phase.CLOSE:
                points.append(search.record.point)
            search.update(probe, rewards(probe))
        assert points == expected and search.best == START


def test_a_search_restored_mid_closing_goes_on_as_the_uninterrupted_one():
    whole = _closing(close_tries=1)
    expected = _until_a_point_goes(whole)
    part = _closing(close_tries=1)
    chosen = [part.choose()]
    part.update(chosen[-1], _closing_rewards(chosen[-1]))
    while len(chosen) < 5:  # the start, 3 removals and the closing's first move
        chosen.append(part.choose())
        part.update(chosen[-1], _closing_rewards(chosen[-1]))
    assert part.phase is Phase.CLOSE and part.closing == [(0, 12, 30, 40)]
    resumed = _closing(close_tries=1)
    resumed.load_state({k: v.copy() for k, v in part.state().items()})
    assert resumed.closing == part.closing and resumed.closing_score == part.closing_score
    assert dict(resumed.scores) == dict(part.scores)
    chosen += _until_a_point_goes(resumed)
    assert chosen == expected and resumed.best == whole.best == [CLOSED]


def test_a_closing_stretches_into_the_gap_before_it_moves_the_neighbours():
    def rewards(prims):  # as _closing_rewards, but (0, 13, 22, 40) is rewarded, not CLOSED
        if prims == [(0, 13, 22, 40)]:
            return _w(0.5, 0.9, 0.8, 0.7)
        r = _closing_rewards(prims)
        return r if prims != [CLOSED] else Rewards(RewardKind.WHOLE_THEN_POINTS, (0.0,) * 3, whole=0.0, scored=-0.5)

    search = _closing(close_tries=1, close_stretch=True)
    chosen = _until_a_point_goes(search, rewards)
    # From 10's removal (0, 20, 30, 40), whose gap 0-20 begins at the start: 20 moves earlier by a third
    # of the gap (7 samples), anchored at 30 (20 alone), which scores higher; the climb goes on from there,
    # past 30 anchored at 40 and the neighbours by 8 samples, to 30 earlier by 8, which is rewarded.
    assert chosen[4:] == [[(0, 13, 30, 40)], [(0, 9, 30, 40)], [(0, 9, 29, 40)], [(0, 5, 30, 40)]] + [
        [(0, 21, 30, 40)],
        [(0, 13, 22, 40)],
    ]
    assert search.best == [(0, 13, 22, 40)] and search.record.pruned == 1


def test_a_closing_by_score_climbs_from_the_removal_that_scored_highest():
    def rewards(prims):  # as _closing_rewards, but 30's removal scores highest of the three
        r = _closing_rewards(prims)
        return dataclasses.replace(r, scored=-1.0) if prims == [(0, 10, 20, 40)] else r

    for by_score, first in ((False, (0, 20, 30, 40)), (True, (0, 10, 20, 40))):
        search = _closing(close_tries=1, close_by_score=by_score)
        search.update(search.choose(), rewards(START))
        while (probe := search.choose()) and search.phase is not Phase.CLOSE:
            search.update(probe, rewards(probe))
        assert search.closing == [first]  # the removal the first closing move starts from


def _phase_blocks(search: LocalSearch, rewards) -> list[Phase]:
    """Run ``search`` to its end; the phases of its trials, each run of one phase once."""
    phases = []
    while not search.done:
        probe = search.choose()
        phases.append(search.phase)
        search.update(probe, rewards(probe))
    return [phase for n, phase in enumerate(phases) if n == 0 or phase is not phases[n - 1]]


def _three_points_near(prims) -> Rewards:
    """Three interior points score by their distance from (12, 22, 31), so moves better them; two earn none."""
    p = prims[0]
    if len(p) == 5:
        return _w(1.0 - 0.01 * float(np.abs(np.subtract(p[1:4], (12, 22, 31))).sum()), 0.9, 0.8, 0.7, 0.6)
    return Rewards(RewardKind.WHOLE_THEN_POINTS, (0.0,) * (len(p) - 1), whole=0.0, scored=-float(len(p)))


def test_a_count_whose_closing_kept_nothing_is_not_closed_again_after_the_moves_better_it():
    rewards = _three_points_near
    search = LocalSearch(START, 400, prune=True, per_point=100, params=SearchParams(), closings=True)
    blocks = _phase_blocks(search, rewards)
    assert blocks.count(Phase.PRUNE) >= 2  # the moves bettered the movement: its count was pruned again
    assert blocks.count(Phase.CLOSE) == 1  # but closed once
    assert search.closed_at == {3}
    resumed = LocalSearch(START, 1, prune=True, per_point=100, closings=True)
    resumed.load_state(search.state())
    assert resumed.closed_at == {3}
    again = LocalSearch(START, 400, prune=True, per_point=100, params=SearchParams(close_once=False), closings=True)
    assert _phase_blocks(again, rewards).count(Phase.CLOSE) > 1  # without close_once, every such round closes


def test_without_late_closings_only_the_rounds_before_the_first_relocations_close():
    rewards = _three_points_near

    def search(late: bool) -> LocalSearch:
        params = SearchParams(close_once=False)  # every round at the count would close, but for late_closings
        return LocalSearch(START, 400, prune=True, per_point=100, params=params, closings=True, late_closings=late)

    blocks = _phase_blocks(search(late=False), rewards)
    assert blocks.count(Phase.PRUNE) >= 2  # the moves bettered the movement: its count was pruned again
    assert blocks.count(Phase.CLOSE) == 1 and blocks.index(Phase.CLOSE) < blocks.index(Phase.RELOCATE)
    assert _phase_blocks(search(late=True), rewards).count(Phase.CLOSE) > 1


def test_a_closing_kept_in_the_first_rounds_is_followed_by_another_without_late_closings():
    def rewards(prims):  # as _closing_rewards; one interior point is rewarded at 30, scored by its distance
        p = prims[0]
        if len(p) != 3:
            return _closing_rewards(prims)
        if p[1] == 30:
            return _w(0.25, 0.9, 0.6)
        return Rewards(RewardKind.WHOLE_THEN_POINTS, (0.0, 0.0), whole=0.0, scored=-float(abs(p[1] - 30)))

    params = SearchParams(close_tries=1, close_stretch=False, close_by_score=False, close_once=False)
    search = LocalSearch(START, 200, prune=True, per_point=16, params=params, closings=True, late_closings=False)
    blocks = _phase_blocks(search, rewards)
    # Two rounds in a row keep a closing, from 3 interior points to CLOSED's 2, then from CLOSED without 12
    # (0, 22, 40) to 22 later by 8: no round has kept nothing before them, so both may close.
    assert search.best == [(0, 30, 40)]
    assert blocks[:5] == [Phase.PRUNE, Phase.CLOSE, Phase.PRUNE, Phase.CLOSE, Phase.PRUNE]
    assert Phase.CLOSE not in blocks[5:]


def test_the_polish_agent_gives_its_search_the_stages_switches():
    for stage in DEFAULT_STAGES[3:]:
        agent = PolishAgent()
        agent.begin_stage(stage, np.array([[0, 40]]), 41, Handover(start=START))
        search = agent.search
        assert search is not None
        switches = (search.prune, search.stop_unpruned, search.merges, search.closings, search.late_closings)
        assert switches == (
            stage.prune,
            stage.stop_unpruned,
            stage.prune_merges,
            stage.prune_closings,
            stage.late_closings,
        )


def test_late_closings_is_a_switch_of_the_stage():
    # the polish, then the second pruning
    assert [s.late_closings for s in DEFAULT_STAGES if s.prune_closings] == [False, True]
    with pytest.raises(InvalidInput, match="stage late_closings must be true or false, got 'no'"):
        Stage(10, 1, 5.0, reward="whole", settle=True, polish_trials_per_via=16, prune=True, late_closings="no")


def test_a_stage_without_pruning_names_every_pruning_switch_left_on_and_how_to_turn_it_off():
    message = (
        "stage prune_merges, prune_closings need prune = true .*; "
        "to turn pruning off, set prune_merges = false and prune_closings = false too"
    )
    with pytest.raises(InvalidInput, match=message):
        dataclasses.replace(DEFAULT_STAGES[3], prune=False)
    off = dataclasses.replace(DEFAULT_STAGES[3], prune=False, prune_merges=False, prune_closings=False)
    assert not off.prune


def test_prune_closings_needs_a_pruning_stage():
    with pytest.raises(InvalidInput, match="prune_closings needs prune"):
        Stage(10, 1, 5.0, reward="whole", settle=True, polish_trials_per_via=16, prune_closings=True)


def test_a_closing_checkpoint_resumes_within_its_points_and_trials():
    part = _closing(close_tries=1)
    part.update(part.choose(), _closing_rewards(START))
    while part.phase is not Phase.CLOSE:
        probe = part.choose()
        part.update(probe, _closing_rewards(probe))
    state = part.state()
    for key, value, ok in (("close.point", 1, True), ("close.point", 2, False), ("close.used", 21, False)):
        resumed = _closing(close_tries=1)
        changed = {**{k: v.copy() for k, v in state.items()}, key: np.array(value)}
        if ok:
            resumed.load_state(changed)
            assert getattr(resumed.record, key.split(".")[1]) == value
        else:
            with pytest.raises(InvalidInput, match=f"{key} out of range"):
                resumed.load_state(changed)


def test_a_pruning_checkpoint_past_a_hundred_merges_on_a_long_movement_resumes():
    long = [tuple(range(0, 1220, 10))]  # 120 interior points: 100 removals tried, then 119 merges
    state = LocalSearch(long, limit=1000, prune=True, merges=True).state()
    state.update({"prune.pick": np.array(100 + 119)})  # every probe of the round spent
    resumed = LocalSearch(long, limit=1, prune=True, merges=True)
    resumed.load_state(state)
    assert resumed.record.pick == 219
    state.update({"prune.pick": np.array(100 + 120)})
    with pytest.raises(InvalidInput, match="prune.pick out of range"):
        LocalSearch(long, limit=1, prune=True, merges=True).load_state(state)


# -- stretch rounds ---------------------------------------------------------------------------------
STRETCH_START = [(0, 10, 20, 30, 40, 70)]
# Point 40's window is the worst, its longer side 40-70; then 10's (its side 0-10, whose first point is the start).
STRETCH_WINDOWS = (0.5, 0.9, 0.8, 0.1, 0.7)


def test_a_stretch_round_comes_first_and_moves_a_run_of_points_into_the_worst_side_in_proportion():
    search = LocalSearch(STRETCH_START, limit=200)
    search.update(search.choose(), _w(1.0, *STRETCH_WINDOWS))
    probes = []
    for _ in range(8):
        probes.append(search.choose()[0])
        assert search.phase is Phase.RELOCATE and search.record.arity == 0
        search.update([probes[-1]], _w(0.0, *STRETCH_WINDOWS))
    # 40 moves a third of the 30-sample side later; the points back to each anchor follow in proportion
    # to their distance from it: anchored at 30 (40 alone), 20, 10, then the start 0.
    assert probes[:4] == [
        (0, 10, 20, 30, 50, 70),
        (0, 10, 20, 35, 50, 70),
        (0, 10, 23, 37, 50, 70),
        (0, 12, 25, 38, 50, 70),
    ]
    assert probes[4:8] == [
        (0, 10, 20, 30, 45, 70),
        (0, 10, 20, 32, 45, 70),
        (0, 10, 22, 33, 45, 70),
        (0, 11, 22, 34, 45, 70),
    ]
    # The second worst window's longer side, 0-10, begins at the start, which stays: 10 moves earlier instead.
    assert search.choose() == [(0, 7, 20, 30, 40, 70)]  # anchored at 20; a third of 10 samples is 3


def test_a_kept_stretch_starts_a_new_stretch_round_and_one_that_keeps_nothing_moves_one_point():
    search = LocalSearch(STRETCH_START, limit=200)
    search.update(search.choose(), _w(1.0, *STRETCH_WINDOWS))
    probe = search.choose()
    search.update(probe, _w(2.0, *STRETCH_WINDOWS))
    assert search.best == probe and (search.record.rounds, search.record.arity, search.record.pair) == (1, 0, 0)
    while search.record.arity == 0:
        probe = search.choose()
        if search.record.arity == 0:
            assert len(set(probe[0]) - set(search.best[0])) >= 1
            search.update(probe, _w(0.0, *STRETCH_WINDOWS))
    assert search.record.arity == 1 and len(set(probe[0]) - set(search.best[0])) == 1  # a one-point relocation


def test_a_search_restored_inside_a_stretch_round_continues_exactly():
    whole = _run_below_start(LocalSearch(STRETCH_START, limit=200), 30, STRETCH_WINDOWS)
    first = LocalSearch(STRETCH_START, limit=200)
    part = _run_below_start(first, 6, STRETCH_WINDOWS)
    assert first.record.arity == 0 and first.record.pair == 5
    resumed = LocalSearch([(0, 70)], limit=1)
    resumed.load_state({k: v.copy() for k, v in first.state().items()})
    assert part + _run_below_start(resumed, 24, STRETCH_WINDOWS) == whole


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"stretch_windows": -1}, "search.stretch_windows must be an integer from 0 to 100, got -1"),
        (
            {"stretch_divisors": [3, 0]},
            r"search.stretch_divisors must be a non-empty list of integers >= 1, got \[3, 0\]",
        ),
    ],
)
def test_bad_stretch_params_are_refused_naming_them(kwargs, message):
    with pytest.raises(InvalidInput, match=message):
        SearchParams(**kwargs)


@pytest.mark.parametrize("name", ["block_shift", "close_stretch", "close_by_score", "close_once", "reprune"])
def test_a_search_switch_that_is_not_true_or_false_is_refused_naming_it(name):
    with pytest.raises(InvalidInput, match=f"search.{name} must be true or false, got 'yes'"):
        SearchParams(**{name: "yes"})
