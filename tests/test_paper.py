"""The paper's results, reproduced by full default runs (issue 3, items a-e).

Seed 0 runs in the default suite (about 30 s); seeds 1-4 are `slow`.
"""

import pytest

from viapoint.learn import LearnConfig, learn, paper_criteria, read_trials
from viapoint.letters import letter


def _criteria(arm, seed, tmp_path):
    config = LearnConfig(seed=seed)
    learn(arm, letter("a", arm), config, tmp_path / f"seed{seed}", progress=False)
    return paper_criteria(read_trials(tmp_path / f"seed{seed}"), config)


def _assert_all(c):
    assert c["a_holds"], c  # stage-1 error falls >= 2x in 100 trials and stage 1 is left below threshold
    assert c["b_holds"], c  # one primitive covers the letter within 500 trials
    assert c["c_holds"], c  # with <= 12 via-points and <= 4 mm mean error
    assert c["d_holds"], c  # via-points needed fall from stage to stage
    assert c["e_holds"], c  # fewer speed minima at the end than at the start


def test_default_run_seed_0_reproduces_the_paper(arm, tmp_path):
    _assert_all(_criteria(arm, 0, tmp_path))


@pytest.mark.slow
def test_default_runs_seeds_1_to_4_reproduce_the_paper_on_at_least_three(arm, tmp_path):
    results = [_criteria(arm, seed, tmp_path) for seed in (1, 2, 3, 4)]
    holds = [all(c[k] for k in ("a_holds", "b_holds", "c_holds", "d_holds", "e_holds")) for c in results]
    assert sum(holds) >= 3, results
