"""The Gymnasium interface: registered, passes the env checker, seeded and equal to the trial environment."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import project

import viapoint  # noqa: F401  (registers viapoint/Letter-v0)
from viapoint.errors import InvalidInput
from viapoint.learning.gym_env import LetterEnv
from viapoint.learning.trial import TrialEnv


@pytest.fixture(scope="module")
def trials(arm):
    return TrialEnv(arm, viapoint.letter("a", arm))


def _episode(env, seed):
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    steps = [obs.tolist()]
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps.append((obs.tolist(), reward))
        if terminated or truncated:
            return steps, info


def test_env_is_registered_and_passes_the_gymnasium_checker(trials):
    env = gymnasium.make("viapoint/Letter-v0", env=trials)
    assert isinstance(env.unwrapped, LetterEnv)
    check_env(env.unwrapped)
    assert env.action_space.n == 30 and list(env.observation_space.nvec) == [130, 30, 1]


def test_an_action_outside_the_space_is_refused_naming_it(trials):
    env = LetterEnv(env=trials)
    env.reset(seed=0)
    with pytest.raises(InvalidInput, match=r"action 99 is not in Discrete\(30\)"):
        env.step(99)


def test_a_render_mode_or_a_stage_reward_it_cannot_give_is_refused_naming_it(trials):
    import dataclasses

    from viapoint.learning.stages import DEFAULT_STAGES

    with pytest.raises(InvalidInput, match="render_mode must be None or 'rgb_array', got 'human'"):
        LetterEnv(env=trials, render_mode="human")
    with pytest.raises(InvalidInput, match="stage reward 'local_l8' rewards via-points"):
        LetterEnv(env=trials, stage=dataclasses.replace(DEFAULT_STAGES[0], reward="local_l8"))
    with pytest.raises(InvalidInput, match="stage reward 'whole' rewards the whole letter"):
        LetterEnv(env=trials, stage=DEFAULT_STAGES[3])  # the polish's
    for reach in (0, -3, 2.5):
        with pytest.raises(InvalidInput, match=f"reach must be a positive integer of samples, got {reach}"):
            LetterEnv(env=trials, reach=reach)


def test_a_step_outside_an_episode_is_refused_and_says_to_reset(trials):
    env = LetterEnv(env=trials)
    with pytest.raises(InvalidInput, match=r"no episode is running .* call reset\(\)"):
        env.step(0)
    _episode(env, 0)  # to its end
    with pytest.raises(InvalidInput, match="no episode is running"):
        env.step(0)
    env.reset(seed=0)
    env.step(0)  # a new episode steps again


def test_same_seed_gives_the_same_episode(trials):
    env = LetterEnv(env=trials)
    a, info_a = _episode(env, 11)
    b, info_b = _episode(env, 11)
    c, _ = _episode(env, 12)
    assert a == b and info_a == info_b
    assert a != c


def test_episode_rewards_are_the_learner_rewards_of_its_primitives(trials):
    env = LetterEnv(env=trials)
    steps, info = _episode(env, 3)
    rewards = [r for _, r in steps[1:] if r != 0.0]
    ev = trials.evaluate(info["primitives"], env.stage.reward)
    np.testing.assert_allclose(rewards, ev.reward.values, rtol=0, atol=0)
    assert info["mean_error_mm"] == ev.mean_error_mm
    assert info["primitives"][0][0] == 0 and info["primitives"][-1][-1] == 129
    assert len(info["primitives"]) <= 30


def test_rgb_array_render_shows_the_last_movement(trials):
    env = LetterEnv(env=trials, render_mode="rgb_array", size=(160, 120))
    env.reset(seed=0)
    before = env.render().astype(int)  # the arm at the letter's start, the teaching trajectory, no ink
    for a in (5, 9, 14):
        env.step(a)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    motion = trials.path(env._primitives)
    assert motion.t[-1] > 0.3  # three primitives of ink
    pix = project(env._writer, motion.pen[:: max(1, len(motion.pen) // 40)]).round().astype(int)
    assert ((pix >= 0) & (pix < (160, 120))).all()
    after = frame.astype(int)
    inked = [
        np.abs(after[r - 1 : r + 2, c - 1 : c + 2] - before[r - 1 : r + 2, c - 1 : c + 2]).sum() > 60 for c, r in pix
    ]
    assert np.mean(inked) > 0.8  # the last movement's ink lies along its executed pen path
    env.close()
