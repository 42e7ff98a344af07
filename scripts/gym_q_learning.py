"""A standard agent from outside the package: tabular Q-learning through the Gymnasium interface.

Usage: python scripts/gym_q_learning.py [--letter a] [--trials 150] [--seed 0]

The environment is ``viapoint/Letter-v0`` on its default stage (the paper's
stage 1: point-to-point primitives, at most 30). The Q-table is indexed by
the observation's (sample k, primitive l) and the action (offset to the
next point); epsilon-greedy exploration decays over the trials. Beside it,
the paper's actor-critic runs the same stage for the same number of trials
on the same trial environment. Both are printed: mean error of the last 10
trials and the best trial.
"""

from __future__ import annotations

import argparse
import dataclasses

import gymnasium
import numpy as np

import viapoint


def q_learning(env: gymnasium.Env, trials: int, seed: int, alpha: float = 0.5, gamma: float = 0.9) -> list[float]:
    """Errors [mm] of each trial of an epsilon-greedy tabular Q-learner."""
    K, S, _ = env.observation_space.nvec
    q = np.zeros((K, S, env.action_space.n))
    rng = np.random.default_rng(seed)
    errors = []
    obs, _ = env.reset(seed=seed)
    for trial in range(trials):
        epsilon = max(0.05, 1.0 - trial / (0.6 * trials))
        done = False
        while not done:
            k, level, _ = obs
            a = int(rng.integers(env.action_space.n)) if rng.random() < epsilon else int(np.argmax(q[k, level]))
            nxt, r, terminated, truncated, info = env.step(a)
            done = terminated or truncated
            target = r if done else r + gamma * q[nxt[0], nxt[1]].max()
            q[k, level, a] += alpha * (target - q[k, level, a])
            obs = nxt
        errors.append(info["mean_error_mm"])
        obs, _ = env.reset()
    return errors


def paper_agent(trials_env: viapoint.TrialEnv, stage: viapoint.Stage, trials: int, seed: int) -> list[float]:
    """Errors [mm] of the paper's actor-critic on the same single stage (it never leaves it)."""
    stay = dataclasses.replace(stage, threshold_pct=1e-9)
    learner = viapoint.Learner(trials_env, viapoint.PaperAgent(), [stay], seed=seed)
    return [learner.step().mean_error_mm for _ in range(trials)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--letter", default="a", help="text or recording (default a)")
    parser.add_argument("--trials", type=int, default=150, help="episodes (default 150)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args()

    env = gymnasium.make("viapoint/Letter-v0", letter=args.letter)
    shared = env.unwrapped.trial_env  # one trial environment, one primitive cache, for both agents
    stage = env.unwrapped.stage
    results = {
        "tabular Q-learning (gymnasium)": q_learning(env, args.trials, args.seed),
        "paper actor-critic (same stage)": paper_agent(shared, stage, args.trials, args.seed),
    }
    print(
        f"letter {args.letter!r}, stage: {stage.slots} via-point(s) per primitive, at most {stage.cap} "
        f"primitives, {args.trials} trials, seed {args.seed}"
    )
    print(f"{'agent':36s} {'last 10 trials [mm]':>20s} {'best trial [mm]':>16s}")
    for name, errors in results.items():
        print(f"{name:36s} {np.mean(errors[-10:]):20.2f} {min(errors):16.2f}")


if __name__ == "__main__":
    main()
