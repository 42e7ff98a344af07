"""Your own agent through the package's runner: files, determinism, resume, and the checks on what it chooses."""

import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest

import viapoint
from viapoint.cli import main
from viapoint.errors import InvalidInput

_spec = importlib.util.spec_from_file_location("own_agent", Path(__file__).parents[1] / "scripts" / "own_agent.py")
own_agent = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(own_agent)

TRIALS = 60
CONFIG = dataclasses.replace(viapoint.preset("random"), seed=3, trials=TRIALS)


def _learn(out, **kwargs):
    agent = own_agent.HillClimber(points=6)
    return viapoint.learn(CONFIG, out, progress=False, agent=agent, polish=agent, **kwargs)


def test_an_agent_of_your_own_runs_through_the_runner_and_is_named_in_the_folder(tmp_path):
    assert isinstance(own_agent.HillClimber(), viapoint.TrialAgent)
    run = _learn(tmp_path / "run")
    assert run.learner.trial == TRIALS
    assert json.loads((tmp_path / "run" / "agents.json").read_text()) == {
        "agent": "HillClimber",
        "polish": "HillClimber",
    }
    records = [json.loads(line) for line in (tmp_path / "run" / "trials.jsonl").read_text().splitlines()]
    assert len(records) == TRIALS and all(r["n_primitives"] == 1 and r["n_via"] == 7 for r in records)
    # It kept only moves that raised the whole reward: its best error falls from the even spread's.
    assert min(r["mean_error_mm"] for r in records) < 0.8 * records[0]["mean_error_mm"]


def test_your_agent_s_run_is_deterministic_and_resumes_bit_for_bit(tmp_path):
    _learn(tmp_path / "whole")
    _learn(tmp_path / "again")
    assert _learn(tmp_path / "halves", stop_after=TRIALS // 2).learner.trial == TRIALS // 2
    _learn(tmp_path / "halves", resume=True)  # with a new agent of the same class, from the checkpoint
    trials = {name: (tmp_path / name / "trials.jsonl").read_bytes() for name in ("whole", "again", "halves")}
    assert trials["whole"] == trials["again"] == trials["halves"]


def test_a_run_of_your_agent_is_not_resumed_by_another(tmp_path, capsys):
    _learn(tmp_path / "run", stop_after=10)
    assert main(["learn", "--out", str(tmp_path / "run"), "--resume"]) == 2  # with the folder's configuration
    err = capsys.readouterr().err
    assert "was learned by agent=HillClimber, polish=HillClimber, not the configuration's agents" in err
    assert "resume it from Python, with agents of those classes" in err

    class Other(own_agent.HillClimber):
        pass

    with pytest.raises(InvalidInput, match=r"not agent=.*Other, polish=.*Other"):
        viapoint.learn(CONFIG, tmp_path / "run", resume=True, progress=False, agent=Other(), polish=Other())


class _Bad(own_agent.HillClimber):
    def __init__(self, movement=None, errors=None):
        super().__init__(points=6)
        self.movement, self.errors = movement, errors

    def choose(self, rng):
        return self.movement if self.movement is not None else super().choose(rng)

    def update(self, primitives, rewards):
        td = super().update(primitives, rewards)
        return td if self.errors is None else self.errors


@pytest.mark.parametrize(
    "agent, message",
    [
        (_Bad(movement=[(0, 64, 129), (0, 129)]), r"_Bad.choose: primitive 1 \[0, 129\] starts at sample 0; .* 129"),
        (_Bad(movement=[(5, 129)]), r"primitive 0 \[5, 129\] starts at sample 5; the chain needs it to start at 0"),
        (_Bad(movement=[(0, 64.5, 129)]), r"sample indices must be integers, got \[0, 64.5, 129\]"),
        (_Bad(errors=[]), r"_Bad.update returned 0 TD errors for the 8 entries of rewards.flat; it returns one"),
    ],
)
def test_what_your_agent_returns_is_checked_and_named(tmp_path, agent, message):
    with pytest.raises(InvalidInput, match=message):
        viapoint.learn(CONFIG, tmp_path / "run", progress=False, agent=agent, polish=agent)


def test_a_run_written_by_the_script_resumes_with_the_class_imported(tmp_path):
    import subprocess
    import sys

    script = Path(__file__).parents[1] / "scripts" / "own_agent.py"
    out = tmp_path / "hill"
    subprocess.run([sys.executable, str(script), "--trials", "20", "--points", "6", "--out", str(out)], check=True)
    assert json.loads((out / "agents.json").read_text())["agent"] == "HillClimber"  # not __main__.HillClimber
    _, summary = own_agent.run("a", 0, 40, 6, str(out), resume=True)
    assert summary["trials"] == 40


def test_an_object_that_is_not_an_agent_is_refused_naming_what_it_lacks(tmp_path):
    class Half:
        def choose(self, rng):
            return [(0, 129)]

    with pytest.raises(InvalidInput, match="agent=Half is not a TrialAgent: it lacks begin_stage, update, state"):
        viapoint.learn(CONFIG, tmp_path / "run", progress=False, agent=Half())
    assert not (tmp_path / "run").exists()


def test_a_primitive_across_a_pen_lift_is_refused_and_a_stroke_left_early_is_not(arm):
    env = viapoint.TrialEnv(arm, viapoint.letter("i", arm))  # the stem, then the dot
    (a, b), (c, d) = (tuple(int(k) for k in row) for row in env.strokes)
    env.check_movement([(a, b), (c, d)])
    env.check_movement([(a, (a + b) // 2), (c, d)])  # a stage without force_end leaves a stroke when its cap is spent
    with pytest.raises(InvalidInput, match=rf"primitive 0 \[{a}, {c}\] crosses the pen lift after sample {b}"):
        env.check_movement([(a, c)])


def test_the_package_s_agents_leave_a_stroke_early_without_force_end_and_the_movement_is_accepted(tmp_path):
    from viapoint.learning.stages import Stage

    stage = Stage(slots=1, cap=2, threshold_pct=1.0, force_end=False)  # a stroke is left when its cap is spent
    for kind in ("paper", "local_credit"):
        config = dataclasses.replace(
            viapoint.preset("paper"),
            trials=20,
            stages=(stage, viapoint.preset("paper").stages[-1]),
            teaching=dataclasses.replace(viapoint.preset("paper").teaching, source="i"),
            agent=dataclasses.replace(viapoint.preset("paper").agent, kind=kind),
        )
        run = viapoint.learn(config, tmp_path / kind, progress=False)
        assert run.learner.trial == 20


def test_the_paper_s_agent_with_per_point_rewards_is_refused_with_its_configuration():
    with pytest.raises(InvalidInput, match=r"agent.kind 'paper' learns from one reward per primitive, but stages.1"):
        dataclasses.replace(
            viapoint.preset("default"), agent=dataclasses.replace(viapoint.preset("default").agent, kind="paper")
        )
