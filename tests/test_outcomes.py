"""The learner's outcome rules on short cases: one legible movement per stroke, placed at least about
as well as greedy extraction with the same number of via-points, through no more via-points than
greedy extraction needs to be legible, and no degradation within a stage.

One short letter runs in the default suite; a two-stroke letter, a word and a LASA shape at
seeds the learner was not tuned on are `slow`.
"""

import dataclasses

import pytest

from viapoint.experiments.config import RunConfig, TeachingConfig
from viapoint.experiments.runs import learn, read_trials
from viapoint.experiments.suite import degradation
from viapoint.learning.extract import extract
from viapoint.learning.stages import Yardstick


def _outcome(source: str, seed: int, tmp_path):
    config = RunConfig(seed=seed, teaching=dataclasses.replace(TeachingConfig(), source=source))
    run = learn(config, tmp_path / "run", progress=False)
    records = read_trials(tmp_path / "run")
    final = records[-1]
    interior = final.interior_via
    greedy = extract(run.env, max_via=interior)
    return run, records, final, greedy


#: The rule not met yet (docs/results.md): on tall words and phrases the learner's thresholds follow the
#: letter height, stricter there than the legibility rule, so it keeps more points than greedy needs; on
#: 2 of 90 LASA runs no point of the polished movement can go, nor two neighbours be merged into one, nor
#: a gap be closed, one above greedy's count.
ECONOMY_OPEN = "via-point economy is not met yet on tall words, phrases and some LASA shapes"


def _assert_rules(run, records, final, greedy, economy_open: bool = False):
    assert run.learner.converged, final
    yardstick = Yardstick.of(run.teaching)
    assert yardstick.legible(final), (yardstick.percent(final.mean_error_mm), yardstick.percent(final.max_error_mm))
    assert final.n_primitives == len(run.teaching.strokes) and final.reached_end
    assert greedy.counts[-1] == final.interior_via  # the ratios below compare at the same count
    assert final.mean_error_mm <= 1.25 * greedy.mean_error_mm[-1], (final.mean_error_mm, greedy.mean_error_mm[-1])
    assert final.max_error_mm <= 1.5 * greedy.max_error_mm[-1], (final.max_error_mm, greedy.max_error_mm[-1])
    assert degradation(records) <= 1.25
    # Greedy extraction with fewer points than the learner's is never legible: the learner spends no more.
    fewer = [
        int(c)
        for c, m, x in zip(greedy.counts[:-1], greedy.mean_error_mm[:-1], greedy.max_error_mm[:-1])
        if yardstick.legible_errors(m, x)
    ]
    if fewer and economy_open:
        pytest.xfail(f"{ECONOMY_OPEN}: greedy is legible with {fewer[0]}, the learner keeps {final.interior_via}")
    assert not fewer, fewer


def test_default_learner_writes_c_as_one_movement_as_well_as_greedy_extraction(tmp_path):
    _assert_rules(*_outcome("c", 0, tmp_path))


#: Not met yet (docs/results.md): a one-movement stage that grew to 118 points leaves the polish hundreds of
#: pruning trials whose error rises, so its last 50 trials are 1.87x its best 50.
DEGRADATION_OPEN = "degradation in a polish stage that prunes from a much grown movement is not met yet"


@pytest.mark.slow
@pytest.mark.parametrize(
    "source, seed",
    [
        ("x", 111),
        ("brave", 112),
        ("lasa:Sshape", 113),
        pytest.param("sun moon", 114, marks=pytest.mark.xfail(reason=DEGRADATION_OPEN, strict=True)),
    ],
)
def test_default_learner_on_cases_it_was_not_tuned_on(source, seed, tmp_path):
    # Every other rule is asserted; economy may be an expected failure for the tall word and the phrase.
    _assert_rules(*_outcome(source, seed, tmp_path), economy_open=source in ("brave", "sun moon"))


def test_greedy_counts_the_points_the_rule_needs_and_those_the_learners_stricter_threshold_needs():
    from viapoint.experiments.config import assign
    from viapoint.experiments.runs import replay_env
    from viapoint.experiments.suite import greedy_extraction

    config = RunConfig(teaching=dataclasses.replace(TeachingConfig(), source="c"))
    env = replay_env(config)
    yardstick = Yardstick.of(env.teaching)
    _, legible_via, accepted_via = greedy_extraction(env, config, 0, 40)
    assert legible_via is not None and accepted_via == legible_via  # on 'c' the rule is the stricter one
    last = len(config.stages) - 1
    strict = assign(config, {f"stages.{last}.threshold_pct": 1.0})  # 1% of the letter height
    ex, legible_strict, accepted_strict = greedy_extraction(env, strict, 0, 40)
    assert legible_strict == legible_via and accepted_strict is not None and accepted_strict > legible_via
    threshold = yardstick.threshold_mm(strict.stages[last])
    errors = list(zip(ex.mean_error_mm, ex.max_error_mm))
    assert errors[accepted_strict][0] < threshold and yardstick.legible_errors(*errors[accepted_strict])
    assert not any(m < threshold and yardstick.legible_errors(m, x) for m, x in errors[:accepted_strict])
    env.close()
