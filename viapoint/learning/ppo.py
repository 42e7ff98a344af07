"""PPO (Stable-Baselines3, an optional extra) as a baseline agent: the movement's via-points as one action.

A standard RL agent cannot learn the letter through ``viapoint/Letter-v0`` within a learner's budget:
there an episode is one trial and a step one via-point choice, so 500 trials are 500 episodes of a
30-step credit-assignment problem with a reward only when a primitive ends. This agent poses the task
so that PPO can learn it: an episode is one trial of one step, whose continuous action is every
interior via-point of the movement at once (their displacements from an even spread, in spacings:
:class:`~viapoint.learning.points.PointLayout`), and whose reward is the log of the whole-letter
reward, ``-alpha tau_ref (mean + w max)``. The observation is constant, so the policy is a Gaussian
over movements that PPO's clipped updates move towards better ones: a bandit, which is what choosing
one movement's via-points is.

Stable-Baselines3 builds the policy, the rollout buffer and the update (``PPO.train``); the agent
hands it one trial at a time, because here the learner, not the algorithm, runs the trials. Its
actions are drawn from the agent's own generator, its minibatches shuffled from a seed that generator
gives, and its network initialized under its seed, so that a run is deterministic and a resumed one
(which replays its history) is bit for bit the same. Torch runs on one thread here: a run uses one
core, as the learner does, and its sums are taken in one order.
"""

from __future__ import annotations

import contextlib

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.baselines import BaselineAgent, BaselineParams

#: Hidden layers of the policy and value networks (Stable-Baselines3's default MLP).
NET_ARCH = (64, 64)


def _import():
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3
        import torch
    except ImportError:
        raise InvalidInput(
            "agent.kind 'ppo' needs Stable-Baselines3 and torch: pip install 'viapoint[ppo]' (where PyPI's "
            "torch is a CUDA build, take the CPU wheel first: pip install torch==2.13.0 "
            "--index-url https://download.pytorch.org/whl/cpu)"
        ) from None
    return stable_baselines3, torch


class PPOAgent(BaselineAgent):
    """PPO over one movement's via-points: every trial one action, an update every ``ppo_steps`` trials."""

    def __init__(self, params: BaselineParams = BaselineParams()):
        super().__init__(params)
        _import()  # the optional extra, checked when the run is built

    def _seeded(self, seed: int) -> None:
        sb3, torch = _import()
        import gymnasium
        from gymnasium import spaces
        from stable_baselines3.common.logger import configure

        n = max(self.layout.size, 1)  # a movement with no points still gets a (meaningless) action

        class Spaces(gymnasium.Env):  # what PPO needs of an env to build its networks and buffer
            observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
            action_space = spaces.Box(-10.0, 10.0, (n,), np.float32)  # bounds PPO asks for; never clipped here

        torch.set_num_threads(1)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed % 2**63)
            self.model = sb3.PPO(
                "MlpPolicy",
                Spaces(),
                learning_rate=self.params.ppo_learning_rate,
                n_steps=self.params.ppo_steps,
                batch_size=self.params.ppo_steps,
                n_epochs=self.params.ppo_epochs,
                gamma=0.0,  # an episode is one step: its return is its reward
                gae_lambda=1.0,
                policy_kwargs={"log_std_init": self.params.ppo_log_std, "net_arch": list(NET_ARCH)},
                device="cpu",
                verbose=0,
            )
        self.model.set_logger(configure(None, []))
        self._torch = torch
        self._rng = np.random.default_rng(seed)
        self._obs = np.ones((1, 1), dtype=np.float32)
        self._action = np.zeros(n)

    def _propose(self) -> list[tuple[int, ...]]:
        torch, policy = self._torch, self.model.policy
        with torch.no_grad():
            dist = policy.get_distribution(torch.as_tensor(self._obs)).distribution
            mean, std = dist.mean.numpy()[0].astype(float), dist.stddev.numpy()[0].astype(float)
        self._action = mean + std * self._rng.standard_normal(len(mean))
        return self.layout.decode(self._action[: self.layout.size])

    def _learn(self, value: float, accepted: bool) -> None:
        torch, model = self._torch, self.model
        obs = torch.as_tensor(self._obs)
        action = np.asarray(self._action, dtype=np.float32)[None]
        with torch.no_grad():
            values, log_prob, _ = model.policy.evaluate_actions(obs, torch.as_tensor(action))
        buffer = model.rollout_buffer
        buffer.add(self._obs, action, np.array([-value]), np.array([True]), values.flatten(), log_prob)
        if not buffer.full:
            return
        buffer.compute_returns_and_advantage(last_values=torch.zeros(1), dones=np.array([True]))
        with _numpy_seed(int(self._rng.integers(2**32))):  # SB3 shuffles minibatches with numpy's global generator
            model.train()
        buffer.reset()


@contextlib.contextmanager
def _numpy_seed(seed: int):
    """Seed numpy's global generator for a block, then give it back its state."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def letter_env_ppo(source: str = "a", episodes: int = 476, seed: int = 0, n_steps: int = 256) -> dict:
    """Stable-Baselines3's PPO as it comes (``MlpPolicy``, ``learn``) on ``viapoint/Letter-v0``'s stage 1:
    one episode per trial, one step per via-point choice. Stops after ``episodes`` episodes (the
    rollout then in progress is not trained on), then writes the letter with its deterministic policy.

    Returns the episodes trained, the best and last training episodes' mean error [mm], and the
    deterministic policy's mean error and primitives, to set beside the learner's at the same trials.
    """
    sb3, torch = _import()
    from stable_baselines3.common.callbacks import BaseCallback

    from viapoint.learning.gym_env import LetterEnv

    torch.set_num_threads(1)
    env = LetterEnv(source)
    errors: list[float] = []

    class Episodes(BaseCallback):
        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "mean_error_mm" in info:
                    errors.append(float(info["mean_error_mm"]))
            return len(errors) < episodes

    model = sb3.PPO("MlpPolicy", env, n_steps=n_steps, batch_size=64, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=10**7, callback=Episodes())
    obs, _ = env.reset(seed=seed)
    info: dict = {}
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(int(action))
        done = terminated or truncated
    return {
        "source": source,
        "seed": seed,
        "episodes": len(errors),
        "best_training_mean_error_mm": min(errors),
        "last_training_mean_error_mm": errors[-1],
        "policy_mean_error_mm": info["mean_error_mm"],
        "policy_max_error_mm": info["max_error_mm"],
        "policy_primitives": len(info["primitives"]),
        "policy_reached_end": not truncated,
    }
