"""The learner: an agent and the curriculum's stages, run trial after trial on a trial environment.

The learner holds no physics and no files: the :class:`~viapoint.learning.trial.TrialEnv`
executes and scores a trial, the agent chooses its via-points and learns
from its rewards, and :mod:`viapoint.experiments.runs` writes run folders.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.agent import Handover, TrialAgent
from viapoint.learning.search import PolishAgent
from viapoint.learning.stages import (
    WINDOW,
    Legibility,
    Stage,
    Yardstick,
    check_stages,
    final_trial_passes,
    settled_above,
    stage_met,
)
from viapoint.learning.trial import TrialEnv, TrialRecord, count_via


class Learner:
    """Runs the curriculum's trials.

    Args:
        env: the trial environment (teaching trajectory, arm, planner).
        agent: chooses primitives and learns in the learning stages (see
            :class:`~viapoint.learning.agent.TrialAgent`).
        stages: the curriculum; each stage starts its agent afresh.
        seed: seeds the one ``numpy.random.Generator`` of all choices.
        window: trials over which a stage's threshold is checked.
        legibility: the legibility rule; the thresholds and the rule are judged on the
            teaching trajectory's letter height and size (:class:`~viapoint.learning.stages.Yardstick`).
        budget: the run's trial budget, or None. A polish stage's search then
            stops early enough to replay its best movement for ``window``
            trials before the budget ends, so that the search itself does not
            run the run out of trials. On resume the cap follows the budget
            given now; a search that has already ended stays ended.
        polish: the agent of the polish stages (default a
            :class:`~viapoint.learning.search.PolishAgent` of the default search parameters).
            Each stage's agent gets a :class:`~viapoint.learning.agent.Handover`: the previous
            stage's last movement and the trials the budget leaves the stage. The learner gives a
            polish stage's agent no reward for a trial above the threshold or illegible, unless the
            agent sets ``raw_rewards = True`` (then it gets the rewards as scored, and the verdict in
            ``Rewards.accepted``); one that sets ``needs_start = False`` may polish from the first
            stage on. An agent with an ``upcoming()`` method names movements it will try next, which
            the trial environment computes ahead on its workers.
    """

    def __init__(
        self,
        env: TrialEnv,
        agent: TrialAgent,
        stages: Sequence[Stage],
        seed: int,
        window: int = WINDOW,
        budget: int | None = None,
        legibility: Legibility = Legibility(),
        polish: TrialAgent | None = None,
    ):
        self.polish: TrialAgent = PolishAgent() if polish is None else polish
        searching_first = not getattr(self.polish, "needs_start", True)
        self.env, self.agent, self.window = env, agent, int(window)
        self.stages = check_stages(stages, searching_first)
        self.yardstick = Yardstick.of(env.teaching, legibility)
        self.budget = None if budget is None else int(budget)
        self.rng = np.random.default_rng(seed)
        self.trial = 0
        self.stage = 0
        self.stage_trials = 0
        self.growths = 0  # times the current stage's slots grew
        self.stage_records: list[TrialRecord] = []  # this stage's trials (only their last ``window`` matter)
        self.converged = False
        self.last_movement: list[tuple[int, ...]] | None = None  # the last trial's primitives
        self._begin_stage()

    @property
    def current(self) -> Stage:
        """The current stage, with its slots grown as often as it settled above its threshold."""
        return self.stages[self.stage].grown(self.growths)

    @property
    def active(self) -> TrialAgent:
        """The current stage's agent: the polish agent in a polish stage, else the learning agent."""
        return self.polish if self.current.polish else self.agent

    def _begin_stage(self) -> None:
        """Start the current stage's agent, handing it the last movement and the trials the budget leaves."""
        cap = None
        if self.budget is not None:  # a polish search's best movement can then settle before the budget
            first = self.trial - self.stage_trials  # trials before this stage
            later = len(self.stages) - 1 - self.stage  # each stage after this one settles in a window too
            cap = max(1, self.budget - first - self.window * (1 + later))
        start = None if self.last_movement is None else list(self.last_movement)
        self.active.begin_stage(self.current, self.env.strokes, self.env.K, Handover(start=start, trial_cap=cap))

    def step(self) -> TrialRecord:
        """Run one trial: choose, execute and score, learn, and move through the curriculum."""
        stage = self.current
        agent = self.active
        try:
            prims = self.env.check_movement(agent.choose(self.rng))
        except InvalidInput as exc:
            raise InvalidInput(f"{type(agent).__name__}.choose: {exc}") from None
        self.last_movement = [tuple(int(k) for k in p) for p in prims]
        ahead = getattr(agent, "upcoming", None)
        if ahead is not None and self.env.workers > 1:  # independent candidates: computed on all workers at once
            self.env.prefetch([*prims, *(p for movement in ahead() for p in movement)])
        ev = self.env.evaluate(prims, stage.reward)
        rewards, slots = ev.reward, stage.slots
        if stage.polish:
            slots = max(len(p) - 1 for p in prims)  # the points come from the movement it polishes
            accepted = ev.mean_error_mm < self.yardstick.threshold_mm(stage) and self.yardstick.acceptable(ev)
            rewards = dataclasses.replace(rewards, accepted=accepted)
            if not accepted and not getattr(agent, "raw_rewards", False):
                rewards = rewards.zeroed()  # never keep a movement that would not converge
        td = agent.update(prims, rewards)
        if len(td) != len(rewards.flat):
            raise InvalidInput(
                f"{type(agent).__name__}.update returned {len(td)} TD errors for the {len(rewards.flat)} entries "
                "of rewards.flat; it returns one per entry"
            )
        self.trial += 1
        record = TrialRecord(
            trial=self.trial,
            stage=self.stage + 1,
            slots=slots,
            primitives=tuple(tuple(int(k) for k in p) for p in prims),
            n_primitives=len(prims),
            n_via=count_via(prims),
            reached_end=ev.reached_end,
            rewards=rewards.flat,
            td_errors=tuple(td),
            mean_error_mm=ev.mean_error_mm,
            max_error_mm=ev.max_error_mm,
            speed_minima=ev.speed_minima,
            cost=ev.cost,
            failed=ev.failed,
        )
        self._advance(record)
        return record

    def _advance(self, record: TrialRecord) -> None:
        stage = self.current
        self.stage_records = self.stage_records[-(self.window - 1) :] + [record] if self.window > 1 else [record]
        self.stage_trials += 1
        last = self.stage == len(self.stages) - 1
        met = stage_met(self.stage_records, stage, self.yardstick, self.window)
        if last:
            self.converged = met and final_trial_passes(record, stage, self.yardstick, len(self.env.strokes))
        if not met and settled_above(self.stage_records, stage, self.yardstick, self.window):
            self.growths += 1
        elif last or not (met or (stage.max_trials and self.stage_trials >= stage.max_trials)):
            return
        else:
            self.stage += 1
            self.growths = 0
        self.stage_records, self.stage_trials = [], 0
        self._begin_stage()

    def done(self, budget: int) -> bool:
        return self.converged or self.trial >= budget

    # -- checkpoint state -------------------------------------------------------------
    def state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(scalars, arrays) that restore this learner exactly: JSON-able values and named arrays."""
        scalars = {
            "trial": self.trial,
            "stage": self.stage,
            "stage_trials": self.stage_trials,
            "growths": self.growths,
            "converged": self.converged,
            "rng": self.rng.bit_generator.state,
            "stage_records": [r.to_json() for r in self.stage_records],
        }
        prefix = "polish." if self.current.polish else "agent."  # the current stage's agent
        return scalars, {f"{prefix}{k}": v for k, v in self.active.state().items()}

    def load_state(self, scalars: dict, arrays: dict[str, np.ndarray]) -> None:
        self.trial, self.stage = int(scalars["trial"]), int(scalars["stage"])
        self.converged = bool(scalars["converged"])
        self.stage_trials, self.growths = int(scalars["stage_trials"]), int(scalars["growths"])
        self.stage_records = [TrialRecord.from_json(r) for r in scalars["stage_records"]]
        self._begin_stage()  # the budget, and so the trial cap, may differ from the checkpointed run's
        prefix = "polish." if self.current.polish else "agent."
        self.active.load_state({k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)})
        self.rng.bit_generator.state = scalars["rng"]
