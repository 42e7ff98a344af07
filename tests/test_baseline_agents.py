"""The baseline agents (random search, CMA-ES, PPO) on the learner's trial environment, and the comparison."""

import dataclasses
import importlib.util
import json

import numpy as np
import pytest

from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig, override, preset
from viapoint.experiments.runs import build, learn, learn_and_finish, learn_in_memory, read_trials
from viapoint.learning.agent import AgentParams
from viapoint.learning.baselines import BASELINE_STAGES, objective
from viapoint.learning.points import PointLayout, split_points, triangle
from viapoint.learning.stages import POLISH_STAGE

HAS_PPO = all(importlib.util.find_spec(m) for m in ("stable_baselines3", "torch"))
needs_ppo = pytest.mark.skipif(
    not HAS_PPO, reason="PPO needs the optional extra viapoint[ppo] (Stable-Baselines3 and torch)"
)
KINDS = ["random", "cma", "cma_count", pytest.param("ppo", marks=needs_ppo)]


def small(kind: str, trials: int = 24, seed: int = 0, **baseline) -> RunConfig:
    config = dataclasses.replace(preset(kind), trials=trials, seed=seed)
    return dataclasses.replace(config, baseline=dataclasses.replace(config.baseline, **baseline))


# -- the layout ---------------------------------------------------------------------------
def test_points_are_split_over_strokes_by_length_and_fit_them():
    assert split_points(10, [100, 50, 50]) == (5, 3, 2) or split_points(10, [100, 50, 50]) == (5, 2, 3)
    assert sum(split_points(7, [30, 3, 90])) == 7
    assert split_points(7, [30, 3, 90])[1] <= 1  # a stroke of 3 samples has one interior sample
    with pytest.raises(InvalidInput, match="do not fit"):
        split_points(5, [3, 4])


def test_the_zero_vector_is_an_even_spread_and_any_vector_a_valid_movement():
    layout = PointLayout.of(np.array([[0, 100], [110, 150]]), 6)
    assert layout.counts == (4, 2)
    assert layout.decode(np.zeros(6)) == [(0, 20, 40, 60, 80, 100), (110, 123, 137, 150)]
    rng = np.random.default_rng(3)
    for _ in range(200):
        movement = layout.decode(rng.normal(0, 5, 6))
        for (a, b), p, n in zip(layout.strokes, movement, layout.counts):
            assert p[0] == a and p[-1] == b and len(p) == n + 2 and all(x < y for x, y in zip(p, p[1:]))
    assert np.allclose(triangle([0.25, 1.25, -0.25, 2.25]), [0.25, 0.75, 0.25, 0.25])


def test_random_movements_have_the_count_and_follow_the_generator():
    layout = PointLayout.of(np.array([[0, 60]]), 5)
    a, b = (layout.random(np.random.default_rng(7)) for _ in range(2))
    assert a == b and len(a[0]) == 7 and a[0][0] == 0 and a[0][-1] == 60


# -- the agents on 'a' ------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_a_baseline_is_deterministic_by_seed(kind):
    runs = [learn_in_memory(build(small(kind, seed=s), store=None)) for s in (0, 0, 1)]
    assert [r.to_json() for r in runs[0]] == [r.to_json() for r in runs[1]]
    assert [r.primitives for r in runs[0]] != [r.primitives for r in runs[2]]
    assert all(r.stage == 1 and r.n_primitives == 1 for r in runs[0])  # one movement per stroke, every trial


@pytest.mark.parametrize("kind", KINDS)
def test_a_baseline_resumes_bit_for_bit(kind, tmp_path):
    config = small(kind, trials=30)
    learn(config, tmp_path / "whole", progress=False, store=None)
    learn(config, tmp_path / "cut", progress=False, store=None, stop_after=11)
    learn(config, tmp_path / "cut", resume=True, progress=False, store=None, stop_after=8)
    learn(config, tmp_path / "cut", resume=True, progress=False, store=None)
    assert (tmp_path / "whole/trials.jsonl").read_bytes() == (tmp_path / "cut/trials.jsonl").read_bytes()


@pytest.mark.parametrize("kind", KINDS)
def test_a_baseline_run_folder_is_read_by_render_and_report(kind, tmp_path):
    from viapoint.cli import main

    sweep = tmp_path / "sweep"
    spec = tmp_path / "spec.toml"
    spec.write_text(f'preset = "{kind}"\n[base]\ntrials = 12\n[axes]\nseed = [0]\n')
    assert main(["sweep", str(spec), "--out", str(sweep), "--quiet", "--jobs", "1"]) == 0
    run = next((sweep / "runs").iterdir())
    summary = json.loads((run / "summary.json").read_text())
    assert summary["trials"] == 12 and (run / "final_ink.png").stat().st_size > 0
    assert main(["report", str(sweep)]) == 0
    video = tmp_path / "last.mp4"
    assert main(["render", str(run), "--trial", "last", "--size", "160x120", "--fps", "5", "--out", str(video)]) == 0
    assert video.stat().st_size > 0


def test_cma_at_a_given_count_improves_on_its_first_generation():
    # Seeds 0-3 measured: after 95 trials the best objective is 0.60-0.76 of the first generation's best.
    records = learn_in_memory(build(small("cma", trials=100, points=9), store=None))
    f = np.array([-np.log(r.rewards[0]) for r in records])
    popsize = 10  # cma's default for 9 points: 4 + 3 ln 9
    assert f[:95].min() <= 0.85 * f[:popsize].min()
    assert min(r.mean_error_mm for r in records) < 0.8 * min(r.mean_error_mm for r in records[:popsize])


def test_a_baseline_replays_its_best_movement_before_the_budget_ends():
    config = small("random", trials=40, points=6)
    run = build(config, store=None)
    records = learn_in_memory(run)
    y, stage, window = run.learner.yardstick, config.stages[0], config.window

    def rank(r):  # accepted (under the threshold and legible) first, then the highest whole-letter reward
        return (not (r.mean_error_mm < y.threshold_mm(stage) and y.acceptable(r)), -r.rewards[0])

    assert all(r.primitives == records[-1].primitives for r in records[-window:])
    assert records[-1].primitives == min(records[:-window], key=rank).primitives


def test_cma_count_grows_its_count_until_a_movement_is_accepted():
    # From one point, grown by half each time ten generations find nothing accepted: 1, 2, 3, 5, 8.
    records = learn_in_memory(build(small("cma_count", trials=300), store=None))
    counts = [r.interior_via for r in records]
    assert counts[0] == 1
    grown = list(dict.fromkeys(counts))
    assert grown[:4] == [1, 2, 3, 5]
    assert all(b > a for a, b in zip(grown, grown[1:]))


def test_the_learner_hands_a_baseline_raw_rewards_and_its_verdict():
    run = build(small("random", trials=8, points=4), store=None)
    seen = []
    agent = run.learner.polish
    update = agent.update

    def spy(primitives, rewards):
        seen.append(rewards)
        return update(primitives, rewards)

    agent.update = spy
    learn_in_memory(run)
    assert all(r.accepted is not None for r in seen)
    assert any(r.accepted is False and r.whole > 0 for r in seen)  # rejected, yet its reward as scored


# -- configuration ------------------------------------------------------------------------
def test_a_baseline_kind_on_the_learners_curriculum_is_refused_naming_the_preset():
    with pytest.raises(InvalidInput, match="agent.kind 'cma' is a baseline.*preset 'cma'"):
        RunConfig(agent=AgentParams(kind="cma"))
    with pytest.raises(InvalidInput, match="first stage cannot polish"):
        RunConfig(stages=BASELINE_STAGES)
    plain = dataclasses.replace(POLISH_STAGE, polish_trials_per_via=0, reward="local_l8", prune=False)
    with pytest.raises(InvalidInput, match="got stages.0.polish_trials_per_via = 0"):
        RunConfig(agent=AgentParams(kind="random"), stages=(plain,))


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("baseline.points", "-1", 'baseline.points must be an integer >= 0 or "auto"'),
        ("baseline.popsize", "1", "baseline.popsize must be 0 .cma's default. or at least 2, got 1"),
        ("baseline.sigma", "0", "baseline.sigma must be a number from"),
        ("baseline.ppo_steps", "1", "baseline.ppo_steps must be an integer >= 2"),
        ("baseline.ppo_epochs", "1000", "baseline.ppo_epochs must be an integer from 1 to 100"),
        ("agent.kind", '"adam"', "unknown agent kind 'adam'"),
    ],
)
def test_bad_baseline_settings_are_refused_naming_the_value(key, value, match):
    with pytest.raises(InvalidInput, match=match):
        override(preset("cma"), [f"{key}={value}"])


def test_a_count_that_does_not_fit_the_strokes_is_refused_when_the_run_is_built(tmp_path):
    for kind in ("cma", "random"):
        with pytest.raises(InvalidInput, match="baseline.points = 5000: 5000 interior via-points do not fit"):
            build(small(kind, points=5000), store=None)
        with pytest.raises(InvalidInput, match="do not fit"):
            learn(small(kind, points=5000), tmp_path / kind, progress=False, store=None)
        assert not (tmp_path / kind).exists()  # nothing written


def test_the_objective_is_the_mean_plus_weighted_max_error():
    from viapoint.learning.trial import RewardKind, Rewards

    assert objective(Rewards(RewardKind.WHOLE_THEN_POINTS, (0.5,), whole=np.exp(-0.3))) == pytest.approx(0.3)
    with pytest.raises(InvalidInput, match="whole-letter reward"):
        objective(Rewards(RewardKind.PER_POINT, (0.5,)))


def test_a_given_count_of_zero_is_kept_and_not_read_as_auto():
    records = learn_in_memory(build(small("cma", trials=12, points=0), store=None))
    assert {r.interior_via for r in records} == {0}


def test_a_search_that_played_its_best_stays_ended_when_resumed_with_more_trials(tmp_path):
    learn(small("random", trials=20, points=4), tmp_path / "run", progress=False, store=None)
    learn(small("random", trials=30, points=4), tmp_path / "run", resume=True, progress=False, store=None)
    records = read_trials(tmp_path / "run")
    assert len(records) == 30 and all(r.primitives == records[15].primitives for r in records[15:])


# -- the comparison --------------------------------------------------------------------------
def test_every_agent_gets_the_learners_trial_count_and_the_given_count_its_points():
    from viapoint.experiments.compare import _agent_runs
    from viapoint.experiments.suite import suite_runs

    reference = suite_runs(["a", "b"], [0, 101], preset("default"))
    rows = [
        {"trials": 476, "final_via": 9, "final_primitives": 1},
        {"error": "PlanningError: boom"},
        {"trials": 900, "final_via": 12, "final_primitives": 1},
        {"trials": 700, "final_via": 10, "final_primitives": 1},
    ]
    runs = _agent_runs(reference, rows, ["paper", "cma", "cma_count"], None)
    assert len(runs) == 9  # the failed reference run gives no budget
    by = {(r.varied["agent"], r.varied["teaching.source"], r.config.seed): r.config for r in runs}
    assert by[("cma", "a", 0)].trials == 476 and by[("cma", "a", 0)].baseline.points == 8
    assert by[("paper", "b", 0)].trials == 900 and by[("paper", "b", 0)].agent.kind == "paper"
    assert by[("cma_count", "b", 101)].baseline.points == "auto"  # it searches the count itself
    fixed = _agent_runs(reference, rows, ["default"], 1000)
    assert {c.config.trials for c in fixed} == {1000}


def test_the_comparison_tables_give_medians_per_case_and_agent(tmp_path):
    from viapoint.experiments.compare import markdown, overall, summarize
    from viapoint.media.sweep_figures import write_comparison_figure

    rows = [
        {
            "budget": "equal",
            "agent": agent,
            "source": "a",
            "seed": seed,
            "converged": True,
            "legible": seed != 2,
            "trials": 400 + seed,
            "interior_via": 8,
            "final_mean_error_mm": m + seed,
            "final_max_error_mm": 5.0,
            "trials_to_legible": None if seed == 2 else 100,
            "wall_s": 10.0,
            "cpu_s": 4.0 + seed,
            "curve": [None, 5.0, m + seed],
        }
        for agent, m in (("default", 1.0), ("cma", 2.0))
        for seed in (0, 1, 2)
    ]
    rows.append({"budget": "equal", "agent": "cma", "source": "a", "seed": 3, "error": "PlanningError: x"})
    for r in rows:
        r.setdefault("error", "")
    s = {x["agent"]: x for x in summarize(rows)}
    assert s["default"]["final_mean_error_mm"] == 2.0 and s["default"]["legible"] == 2
    assert s["cma"]["failed"] == 1 and s["cma"]["never_legible"] == 1 and s["cma"]["trials"] == 401
    text = markdown(rows)
    assert "| cma | 4 (1 failed) | 3 | 2 | 401 | 8 | 3.00 / 5.00 | 100 (1 never) | 10 | 5.0 |" in text
    o = {x["agent"]: x for x in overall(rows)}
    assert o["cma"]["median_mean_ratio"] == pytest.approx(1.5) and o["cma"]["lower_mean"] == 0
    assert (o["cma"]["runs"], o["cma"]["failed"], o["cma"]["legible"], o["cma"]["paired"]) == (4, 1, 2, 3)
    assert "| the learner's trial count | cma | 4 (1 failed) | 2 | 1.50 | 0 of 3 | 0 / 0 | 100 |" in text
    path = write_comparison_figure(rows, tmp_path / "c.png", "test")
    assert path.stat().st_size > 10_000


def test_suite_agents_refuses_a_preset_beside_it(capsys):
    from viapoint.cli import main

    assert main(["suite", "a", "--agents", "cma", "--preset", "paper"]) == 2
    assert "--agents compares presets as they are" in capsys.readouterr().err
    assert main(["suite", "a", "--agents", "adam"]) == 2
    assert "unknown agent 'adam'" in capsys.readouterr().err


def test_learn_and_finish_on_a_baseline_writes_the_learners_files(tmp_path):
    run, summary = learn_and_finish(small("cma", trials=15), tmp_path / "run", progress=False, store=None)
    assert summary["trials"] == 15 and len(read_trials(tmp_path / "run")) == 15
    assert {"converged", "legibility", "final"} <= set(summary)


def test_suite_agents_runs_each_baseline_at_the_learners_trial_count(tmp_path):
    # The whole loop: the learner on 'a', then two baselines at its trial count and its final count of points.
    from viapoint.cli import main
    from viapoint.experiments.summary import read_summary

    out = tmp_path / "compare"
    assert (
        main(["suite", "a", "--seeds", "0", "--agents", "default", "cma", "random", "--out", str(out)] + ["--quiet"])
        == 0
    )
    learner = read_summary(next((out / "reference/runs").iterdir()) / "summary.json")
    assert learner["converged"] and learner["legibility"]["legible"]
    interior = learner["final"]["n_via"] - learner["final"]["n_primitives"]
    for kind in ("cma", "random"):
        run = out / "equal/runs" / f"{kind}_source-a_seed-0"
        summary = read_summary(run / "summary.json")
        assert summary["trials"] <= learner["trials"]  # CMA-ES may stop early, never later
        assert summary["final"]["n_via"] - summary["final"]["n_primitives"] == interior
        assert len(read_trials(run)) == summary["trials"]
    text = (out / "compare.md").read_text()
    assert "### a" in text and "| cma | 1 |" in text and "| random | 1 |" in text
    assert (out / "compare_equal.png").stat().st_size > 10_000
    assert main(["report", str(out / "equal")]) == 0


@needs_ppo
def test_stable_baselines3_accepts_the_letter_env():
    from stable_baselines3.common.env_checker import check_env

    from viapoint.learning.gym_env import LetterEnv

    check_env(LetterEnv("a"), warn=False)


@needs_ppo
@pytest.mark.slow
def test_ppo_as_it_comes_on_the_letter_env_is_far_from_the_learner_at_its_budget():
    # Measured on seeds 0-2: 12.4-28.3 mm mean error after 476 episodes; the learner's 'a' ends at 1.42 mm.
    from viapoint.learning.ppo import letter_env_ppo

    result = letter_env_ppo("a", episodes=476, seed=0)
    assert result["episodes"] == 476
    assert result["policy_mean_error_mm"] > 5 * 1.42


def test_cma_count_refuses_a_given_count_and_a_learner_kind_on_a_baseline_stage_names_itself():
    with pytest.raises(InvalidInput, match="'cma_count' searches the count itself: baseline.points must be \"auto\""):
        override(preset("cma_count"), ["baseline.points=8"])
    with pytest.raises(InvalidInput, match="agent.kind 'paper' learns a curriculum"):
        override(preset("cma"), ['agent.kind="paper"'])
