"""The paper's findings (checks a-e) on the default 'a', for the paper's agent and for the default learner.

Seed 0 of each runs in the default suite; seeds 1-4 are `slow`.
"""

import dataclasses

import pytest

from viapoint.experiments.presets import preset
from viapoint.experiments.runs import build, learn, learn_in_memory, read_trials
from viapoint.experiments.summary import paper_criteria
from viapoint.learning.stages import Yardstick


def _criteria(seed, tmp_path, name="paper"):
    config = dataclasses.replace(preset(name), seed=seed)
    run = learn(config, tmp_path / f"{name}{seed}", progress=False)
    return paper_criteria(
        read_trials(tmp_path / f"{name}{seed}"), config, Yardstick.of(run.teaching, config.legibility)
    )


def _assert_all(c):
    assert c["a_holds"], c  # stage-1 error falls >= 2x in 100 trials and stage 1 is left below threshold
    assert c["b_holds"], c  # the run converges to one movement within 500 trials
    assert c["c_holds"], c  # with <= 12 via-points and <= 4 mm mean error
    assert c["d_holds"], c  # via-points needed fall from stage to stage
    assert c["e_holds"], c  # fewer speed minima at the end than at the start


def test_paper_preset_seed_0_reproduces_the_paper(tmp_path):
    _assert_all(_criteria(0, tmp_path))


def test_paper_preset_on_the_baseline_planner_repeats_the_first_versions_run(tmp_path):
    # The first version's seed-0 run: one movement at trial 131, 3.2499604739791135 mm. The baseline
    # planner's initial guess is now a numpy spline instead of scipy's, which moves the last digits.
    # The first version simulated at 1 ms with the constraint stage on (no constraint exists, so the
    # flag changes no number).
    import mujoco

    from viapoint.physics.arm import load_arm, with_timestep

    first_arm = with_timestep(load_arm(), 0.001, enable=mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    assert first_arm.timestep == 0.001 and first_arm.model.opt.disableflags != load_arm().model.opt.disableflags
    config = dataclasses.replace(preset("paper"), planner="baseline")
    run = build(config, workers=1, arm=first_arm)
    records = learn_in_memory(run)
    assert run.learner.converged and len(records) == 131
    assert records[-1].mean_error_mm == pytest.approx(3.2499604739791135, rel=1e-12)


def test_default_learner_seed_0_keeps_the_papers_findings(tmp_path):
    _assert_all(_criteria(0, tmp_path, "default"))


@pytest.mark.slow
def test_paper_preset_seeds_1_to_4_reproduce_the_paper_on_at_least_three(tmp_path):
    results = [_criteria(seed, tmp_path) for seed in (1, 2, 3, 4)]
    holds = [all(c[k] for k in ("a_holds", "b_holds", "c_holds", "d_holds", "e_holds")) for c in results]
    assert sum(holds) >= 3, results


@pytest.mark.slow
def test_default_learner_seeds_1_to_4_keep_the_papers_findings_on_at_least_three(tmp_path):
    results = [_criteria(seed, tmp_path, "default") for seed in (1, 2, 3, 4)]
    holds = [all(c[k] for k in ("a_holds", "b_holds", "c_holds", "d_holds", "e_holds")) for c in results]
    assert sum(holds) >= 3, results
