"""Your own agent behind the ``TrialAgent`` protocol, run by the package's runner: a hill-climber.

Usage: python scripts/own_agent.py [--letter a] [--seed 0] [--trials 400] [--points 10] [--out runs/hill-a-seed0]

The agent writes each pen-down stroke as one movement through ``--points``
interior via-points, first spread evenly over the stroke's samples. Each
trial moves one interior point of the best movement so far by 1-4 samples;
a move is kept when it raises the whole-letter reward, and once the trials
the budget leaves the stage are spent, it plays its best movement. It searches the one
polish stage of the ``random`` preset's curriculum, given to the runner as
both the learning and the polish agent, so the run folder holds what any run
writes (``config.toml``, ``trials.jsonl``, ``checkpoint.npz``,
``summary.json``, the figures) and ``agents.json``, which names this class:
``--resume``, or ``viapoint.learn(..., resume=True, agent=..., polish=...)``
with a ``HillClimber`` imported from this file, goes on bit for bit.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import viapoint

#: Largest move of a point in one trial [samples].
MAX_STEP = 4


class HillClimber:
    """A ``viapoint.TrialAgent`` that searches one movement per stroke by moving one point at a time."""

    needs_start = False  # it searches from the first stage, with no movement handed over
    raw_rewards = True  # it compares every trial's whole reward, accepted or not

    def __init__(self, points: int = 10):
        self.points = int(points)

    def begin_stage(self, stage, strokes, K, handover=None) -> None:
        # As many points as each stroke holds samples between its ends, at most.
        self.best = [
            tuple(int(round(k)) for k in np.linspace(a, b, min(self.points, b - a - 1) + 2))
            for a, b in np.asarray(strokes)
        ]
        self.best_score = -np.inf  # the first trial measures the even spread
        self.trials = 0
        # The trials the budget leaves before the stage's final window, in which the best is played.
        self.cap = None if handover is None else handover.trial_cap

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        if self.best_score == -np.inf or (self.cap is not None and self.trials >= self.cap):
            return self.best
        i = int(rng.integers(len(self.best)))
        p = list(self.best[i])
        j = int(rng.integers(1, len(p) - 1))
        p[j] += int(rng.choice([-1, 1])) * int(rng.integers(1, MAX_STEP + 1))
        if not p[j - 1] < p[j] < p[j + 1]:
            return self.best  # a move past a neighbour: measure the best again
        return [*self.best[:i], tuple(p), *self.best[i + 1 :]]

    def update(self, primitives: list[tuple[int, ...]], rewards: viapoint.Rewards) -> list[float]:
        self.trials += 1
        if rewards.whole > self.best_score:
            self.best, self.best_score = [tuple(p) for p in primitives], rewards.whole
        return [0.0] * len(rewards.flat)  # no TD errors: it keeps no value estimates

    def state(self) -> dict[str, np.ndarray]:
        return {
            "best": np.array([k for p in self.best for k in p]),
            "lengths": np.array([len(p) for p in self.best]),
            "score": np.array([self.best_score]),
            "trials": np.array([self.trials]),
        }

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        parts = np.split(state["best"].astype(int), np.cumsum(state["lengths"].astype(int))[:-1])
        self.best = [tuple(int(k) for k in part) for part in parts]
        self.best_score = float(state["score"][0])
        self.trials = int(state["trials"][0])


def run(letter: str, seed: int, trials: int, points: int, out: str, resume: bool = False):
    """Learn ``letter`` with a HillClimber in folder ``out``: (run, summary)."""
    from viapoint.experiments.runs import learn_and_finish

    base = viapoint.preset("random")
    config = dataclasses.replace(
        base, seed=seed, trials=trials, teaching=dataclasses.replace(base.teaching, source=letter)
    )
    agent = HillClimber(points)
    return learn_and_finish(config, out, resume=resume, progress=False, agent=agent, polish=agent)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--letter", default="a", help="text or recording (default a)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--trials", type=int, default=400, help="trial budget (default 400)")
    parser.add_argument("--points", type=int, default=10, help="interior via-points per stroke (default 10)")
    parser.add_argument("--out", default=None, help="run folder (default runs/hill-LETTER-seedSEED)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    args = parser.parse_args()
    out = args.out or f"runs/hill-{args.letter}-seed{args.seed}"
    _, summary = run(args.letter, args.seed, args.trials, args.points, out, args.resume)
    final, rule = summary["final"], summary["legibility"]
    print(
        f"{out}: trial {final['trial']}, {final['n_via']} via-points, mean error {final['mean_error_mm']:.2f} mm "
        f"({rule['mean_error_pct']:.2f}%), max {final['max_error_mm']:.2f} mm ({rule['max_error_pct']:.1f}%): "
        f"{'legible' if rule['legible'] else 'NOT legible'}"
    )


if __name__ == "__main__":
    main()
