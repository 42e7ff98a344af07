"""Your own agent through the package's runner: files, determinism, resume, and the checks on what it chooses."""

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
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
        "agent": "own_agent.HillClimber",
        "polish": "own_agent.HillClimber",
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
    assert "was learned by agent=own_agent.HillClimber, polish=own_agent.HillClimber, not the configuration's" in err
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


def test_a_primitive_across_a_pen_lift_is_refused(arm):
    env = viapoint.TrialEnv(arm, viapoint.letter("i", arm))  # the stem, then the dot
    (a, b), (c, d) = env.strokes
    env.check_movement([(int(a), int(b)), (int(c), int(d))])
    with pytest.raises(InvalidInput, match=rf"crosses the pen lift after sample {b}"):
        env.check_movement([(int(a), int(c))])
    assert np.all(env.strokes[:, 0] < env.strokes[:, 1])
