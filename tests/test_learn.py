"""The trial loop end to end: files, determinism, resume, curriculum, errors."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from viapoint.cli import main
from viapoint.errors import InvalidInput
from viapoint.experiments.config import RunConfig
from viapoint.experiments.runs import is_converged, learn, read_trials
from viapoint.learning.stages import Legibility, Stage


def test_short_learn_run_writes_trials_checkpoint_final_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["learn", "--trials", "8", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "NOT converged: stopped at its trial budget after 8 trials" in printed
    records = read_trials(out)
    assert [r.trial for r in records] == list(range(1, 9))
    first = records[0]
    assert first.stage == 1 and first.slots == 1
    assert first.primitives[0][0] == 0 and first.primitives[-1][-1] == 129
    assert len(first.rewards) == first.n_primitives == len(first.td_errors)
    assert all(0 < r <= 1 for r in first.rewards)
    assert 1.0 < first.mean_error_mm < 30.0
    for name in (
        "config.toml",
        "checkpoint.npz",
        "final.npz",
        "summary.json",
        "fig7_stage1_error.png",
        "fig8_stage1_paths.png",
        "fig10_whole_run_error.png",
        "fig11_via_per_stage.png",
        "fig12_speed.png",
    ):
        assert (out / name).stat().st_size > 0, name
    final = np.load(out / "final.npz", allow_pickle=False)
    assert final["teaching_pen"].shape == (130, 2)
    np.testing.assert_allclose(final["executed_t"][-1], 2.58, atol=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 8 and summary["converged"] is False and summary["stopped"] == "at its trial budget"


def test_same_seed_gives_identical_trials(tmp_path):
    config = RunConfig(seed=5, trials=6)
    learn(config, tmp_path / "a", progress=False)
    learn(config, tmp_path / "b", progress=False)
    assert (tmp_path / "a" / "trials.jsonl").read_bytes() == (tmp_path / "b" / "trials.jsonl").read_bytes()
    other = learn(RunConfig(seed=6, trials=6), tmp_path / "c", progress=False)
    assert (tmp_path / "c" / "trials.jsonl").read_bytes() != (tmp_path / "a" / "trials.jsonl").read_bytes()
    assert other.learner.trial == 6


def test_resumed_run_equals_uninterrupted_run_bit_for_bit(tmp_path):
    config = RunConfig(seed=2, trials=8)
    learn(config, tmp_path / "whole", progress=False)
    learn(config, tmp_path / "split", progress=False, stop_after=3)
    assert len(read_trials(tmp_path / "split")) == 3
    learn(config, tmp_path / "split", progress=False, resume=True)
    assert (tmp_path / "split" / "trials.jsonl").read_bytes() == (tmp_path / "whole" / "trials.jsonl").read_bytes()


def _loose(polish_threshold_pct: float = 100.0) -> tuple[Stage, ...]:
    """The default stages up to the polish with thresholds so loose that each is met after its 5-trial
    window (the second pruning, which this polish does not prune for, is left out)."""
    return tuple(
        Stage(
            s.slots,
            s.cap,
            polish_threshold_pct if s.polish else 100.0,
            s.reward,
            settle=bool(s.polish),
            polish_trials_per_via=s.polish_trials_per_via,
        )
        for s in RunConfig().stages[:4]
    )


#: A rule every movement meets, so that the loose stages are met after their windows.
ANY = Legibility(mean_pct=100.0, max_pct=100.0)


@pytest.mark.parametrize("stop", [15, 24])  # at the stage boundary, and 9 trials into the search
def test_a_run_resumed_inside_the_polish_stage_equals_the_uninterrupted_run(tmp_path, stop):
    config = RunConfig(seed=3, trials=40, stages=_loose(), legibility=ANY)
    learn(config, tmp_path / "whole", progress=False)
    learn(config, tmp_path / "split", progress=False, stop_after=stop)
    assert read_trials(tmp_path / "split")[-1].stage == (3 if stop == 15 else 4)
    learn(config, tmp_path / "split", progress=False, resume=True)
    assert (tmp_path / "split" / "trials.jsonl").read_bytes() == (tmp_path / "whole" / "trials.jsonl").read_bytes()


def test_the_polish_keeps_no_movement_above_its_threshold(tmp_path):
    learn(
        RunConfig(seed=0, trials=45, stages=_loose(polish_threshold_pct=0.01), legibility=ANY),
        tmp_path / "run",
        progress=False,
    )
    records = read_trials(tmp_path / "run")
    start, polish = records[14], records[15:]
    assert [r.stage for r in polish] == [4] * 30 and all(r.mean_error_mm > 0.01 for r in polish)
    assert all(set(r.rewards) == {0.0} for r in polish)  # every trial is above the threshold: none earns a reward
    # The search stops 5 trials (a window) before the budget of 45 and replays its best: the start.
    for r in polish[1:-5]:  # so every probe moves one point of the start (or relocates it): nothing was kept
        (p,), (q,) = r.primitives, start.primitives
        assert len(p) == len(q) and len(set(p) ^ set(q)) == 2
    assert all(r.primitives == start.primitives for r in polish[-5:])


def test_a_polish_stage_stops_searching_in_time_to_converge_within_the_budget(tmp_path, caplog):
    # Stages 1-3 take 15 trials; a search of 16 trials per via-point would outlast a budget of 30.
    config = RunConfig(seed=0, trials=30, stages=_loose(), legibility=ANY)
    run = learn(config, tmp_path / "run", progress=False)
    records = read_trials(tmp_path / "run")
    assert records[15].stage == 4 and len(records) <= 30
    assert run.learner.converged and is_converged(records, run.config, run.teaching)
    assert len({r.primitives for r in records[-5:]}) == 1
    # A converged run resumed with a larger budget says so, learns nothing more and keeps its budget.
    again = learn(dataclasses.replace(config, trials=40), tmp_path / "run", progress=False, resume=True)
    assert again.learner.trial == len(records) and read_trials(tmp_path / "run") == records
    assert f"converged at trial {len(records)} already: nothing to learn" in caplog.text
    assert again.config.trials == 30 and "trials = 30\n" in (tmp_path / "run" / "config.toml").read_text()


@pytest.mark.parametrize("first, then", [(60, 30), (30, 60)])
def test_a_run_resumed_with_another_budget_inside_the_polish_equals_a_run_on_that_budget(tmp_path, first, then):
    whole = RunConfig(seed=0, trials=then, stages=_loose(), legibility=ANY)
    learn(whole, tmp_path / "whole", progress=False)
    learn(dataclasses.replace(whole, trials=first), tmp_path / "split", progress=False, stop_after=20)
    assert read_trials(tmp_path / "split")[-1].stage == 4  # 5 trials into the search
    learn(whole, tmp_path / "split", progress=False, resume=True)
    assert (tmp_path / "split" / "trials.jsonl").read_bytes() == (tmp_path / "whole" / "trials.jsonl").read_bytes()


def test_curriculum_moves_through_every_stage_to_one_primitive(tmp_path):
    run = learn(RunConfig(seed=0, trials=300, stages=_loose(), legibility=ANY), tmp_path / "run", progress=False)
    records = read_trials(tmp_path / "run")
    stages = [r.stage for r in records]
    assert stages[:5] == [1] * 5 and stages[5:10] == [2] * 5 and stages[10:15] == [3] * 5 and set(stages[15:]) == {4}
    assert all(r.n_primitives == 1 for r in records[10:])
    assert all(len(p) - 1 <= 5 for r in records[5:10] for p in r.primitives)
    assert run.learner.converged and records[-1].reached_end and records[-1].n_via <= 10
    # The polish moves the last stage-3 movement's points, adds none, and ends no worse on its reward.
    start, polish = records[14], records[15:]
    assert polish[0].primitives == start.primitives and {r.n_via for r in polish} == {start.n_via}
    assert len({r.primitives for r in polish}) > 10 and polish[-1].primitives == polish[-5].primitives
    assert polish[-1].mean_error_mm + 0.2 * polish[-1].max_error_mm < start.mean_error_mm + 0.2 * start.max_error_mm


def test_existing_run_is_not_overwritten_and_resume_needs_a_run(tmp_path):
    config = RunConfig(seed=0, trials=2)
    learn(config, tmp_path / "run", progress=False)
    with pytest.raises(
        InvalidInput,
        match=r"already holds a run; resume it \(--resume, or resume=True from Python\) or choose another folder "
        r"\(--out, or out from Python\), such as .*run-2$",
    ):
        learn(config, tmp_path / "run", progress=False)
    (tmp_path / "run-2").mkdir()
    with pytest.raises(InvalidInput, match=r", such as .*run-3$"):
        learn(config, tmp_path / "run", progress=False)
    with pytest.raises(InvalidInput, match="no run to resume"):
        learn(config, tmp_path / "empty", progress=False, resume=True)
    with pytest.raises(InvalidInput, match=r"another configuration; differing fields: seed: 0 -> 1"):
        learn(RunConfig(seed=1, trials=2), tmp_path / "run", progress=False, resume=True)
    with pytest.raises(InvalidInput, match=r"a budget of 1 trials: the run in .* has done 2 already"):
        learn(RunConfig(seed=0, trials=1), tmp_path / "run", progress=False, resume=True)


def test_a_new_run_in_a_folder_of_other_files_is_refused_and_leaves_them_as_they_were(tmp_path):
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "summary.json").write_text("mine")
    with pytest.raises(InvalidInput, match=r"holds no run but 1 other entries \('summary.json' first\)"):
        learn(RunConfig(seed=0, trials=2), folder, progress=False)
    assert sorted(p.name for p in folder.iterdir()) == ["summary.json"]
    assert (folder / "summary.json").read_text() == "mine"
    (tmp_path / "empty").mkdir()
    learn(RunConfig(seed=0, trials=2), tmp_path / "empty", progress=False)  # an empty folder is fine


def test_a_new_run_goes_where_a_killed_one_left_only_the_temporary_file_of_its_first_write(tmp_path):
    folder = tmp_path / "killed"
    folder.mkdir()
    (folder / ".config.toml.543a1399.tmp").write_text("[teach")  # killed before its rename
    run = learn(RunConfig(seed=0, trials=2), folder, progress=False)
    assert run.learner.trial == 2 and (folder / "config.toml").is_file()


def test_bad_config_is_rejected():
    with pytest.raises(InvalidInput, match="exactly one primitive"):
        RunConfig(stages=(Stage(1, 30, 3.5), Stage(5, 2, 4.0)))
    with pytest.raises(InvalidInput, match="trials must be a positive integer"):
        RunConfig(trials=0)
    with pytest.raises(InvalidInput, match="seed must be an integer >= 0"):
        RunConfig(seed=-1)
    with pytest.raises(InvalidInput, match="stage slots must be an integer"):
        Stage(0, 3, 1.0)


def test_read_trials_of_a_folder_without_results_raises(tmp_path):
    with pytest.raises(InvalidInput, match="not a learn run folder"):
        read_trials(tmp_path)


def test_a_failing_primitive_is_logged_and_the_run_goes_on(caplog, monkeypatch):
    from viapoint.errors import PlanningError
    from viapoint.experiments.runs import build

    run = build(RunConfig(seed=0, trials=3), workers=1)
    planner = run.env.planner
    real_plan = planner.plan
    calls = {"n": 0}

    def flaky(points, times=None, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise PlanningError("synthetic solver failure", status="Restoration_Failed")
        return real_plan(points, times=times, **kw)

    monkeypatch.setattr(planner, "plan", flaky)
    with caplog.at_level("WARNING", logger="viapoint.trial"):
        record = run.learner.step()
    assert record.failed == (record.primitives[1],)
    assert "synthetic solver failure" in caplog.text
    assert record.n_primitives >= 2 and np.isfinite(record.mean_error_mm)
    assert run.learner.step().trial == 2


class _ProtocolOnly:
    """An agent with the TrialAgent methods and nothing else (no ``search`` for a learner to reach into)."""

    __slots__ = ("_inner",)

    def __init__(self, inner):
        self._inner = inner

    def begin_stage(self, stage, strokes, K, handover=None):
        self._inner.begin_stage(stage, strokes, K, handover)

    def choose(self, rng):
        return self._inner.choose(rng)

    def update(self, primitives, rewards):
        return self._inner.update(primitives, rewards)

    def state(self):
        return self._inner.state()

    def load_state(self, state):
        self._inner.load_state(state)


def test_the_learner_hands_the_polish_stage_to_its_agent_through_the_protocol(tmp_path):
    from viapoint.experiments.runs import build
    from viapoint.learning.agent import make_agent
    from viapoint.learning.learner import Learner
    from viapoint.learning.search import PolishAgent

    config = RunConfig(seed=3, trials=30, stages=_loose(), legibility=ANY)
    learn(config, tmp_path / "plain", progress=False)
    env = build(config).env
    learner = Learner(
        env,
        _ProtocolOnly(make_agent(config.agent)),
        config.stages,
        config.seed,
        config.window,
        config.budget(env.K),
        config.legibility,
        polish=_ProtocolOnly(PolishAgent(config.search)),
    )
    records = []
    while not learner.done(config.budget(env.K)):
        records.append(learner.step())
    assert [r.to_json() for r in records] == [r.to_json() for r in read_trials(tmp_path / "plain")]
    assert records[-1].stage == 4
    assert all(k.startswith("polish.search.") for k in learner.state()[1])  # saved under its own names


def test_a_run_resumed_without_its_config_file_goes_on_and_writes_it_again(tmp_path):
    config = RunConfig(seed=0, trials=4)
    learn(config, tmp_path / "run", progress=False, stop_after=2)
    (tmp_path / "run" / "config.toml").unlink()
    run = learn(config, tmp_path / "run", progress=False, resume=True)
    assert run.learner.trial == 4 and len(read_trials(tmp_path / "run")) == 4
    assert "trials = 4\n" in (tmp_path / "run" / "config.toml").read_text()


def test_the_free_folder_hint_of_a_refusal_is_a_sibling_and_nothing_for_the_root(tmp_path, monkeypatch):
    from viapoint.experiments.runs import _free_sibling

    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "a-seed0-2").mkdir(parents=True)
    assert _free_sibling(Path("runs/a-seed0")) == ", such as runs/a-seed0-3"
    assert _free_sibling(Path(".")) == f", such as ../{tmp_path.name}-2"
    assert _free_sibling(Path("/")) == ""
