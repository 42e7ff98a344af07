"""The learner: an agent and the curriculum's stages, run trial after trial on a trial environment.

The learner holds no physics and no files: the :class:`~viapoint.learning.trial.TrialEnv`
executes and scores a trial, the agent chooses its via-points and learns
from its rewards, and :mod:`viapoint.experiments.runs` writes run folders.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from viapoint.learning.agent import TrialAgent
from viapoint.learning.stages import (WINDOW, Legibility, Stage, Yardstick, check_stages, final_trial_passes,
                                      settled_above, stage_met)
from viapoint.learning.trial import TrialEnv, TrialRecord, count_via


class Learner:
    """Runs the curriculum's trials.

    Args:
        env: the trial environment (teaching trajectory, arm, planner).
        agent: chooses primitives and learns (see :class:`~viapoint.learning.agent.TrialAgent`).
        stages: the curriculum; each stage starts the agent afresh.
        seed: seeds the one ``numpy.random.Generator`` of all choices.
        window: trials over which a stage's threshold is checked.
        legibility: the legibility rule; the thresholds and the rule are judged on the
            teaching trajectory's letter height and size (:class:`~viapoint.learning.stages.Yardstick`).
        budget: the run's trial budget, or None. A polish stage's search then
            stops early enough to replay its best movement for ``window``
            trials before the budget ends, so that the search itself does not
            run the run out of trials. On resume the cap follows the budget
            given now; a search that has already ended stays ended.
    """

    def __init__(self, env: TrialEnv, agent: TrialAgent, stages: Sequence[Stage], seed: int, window: int = WINDOW,
                 budget: int | None = None, legibility: Legibility = Legibility()):
        self.env, self.agent, self.stages, self.window = env, agent, check_stages(stages), int(window)
        self.yardstick = Yardstick.of(env.teaching, legibility)
        self.budget = None if budget is None else int(budget)
        self.rng = np.random.default_rng(seed)
        self.trial = 0
        self.stage = 0
        self.stage_trials = 0
        self.growths = 0  # times the current stage's slots grew
        self.stage_records: list[TrialRecord] = []  # this stage's trials (only their last ``window`` matter)
        self.converged = False
        self.agent.begin_stage(self.stages[0], env.strokes, env.K)

    @property
    def current(self) -> Stage:
        """The current stage, with its slots grown as often as it settled above its threshold."""
        return self.stages[self.stage].grown(self.growths)

    def step(self) -> TrialRecord:
        """Run one trial: choose, execute and score, learn, and move through the curriculum."""
        stage = self.current
        prims = self.agent.choose(self.rng)
        ev = self.env.evaluate(prims, stage.reward)
        rewards, slots = ev.rewards, stage.slots
        if stage.polish:
            slots = max(len(p) - 1 for p in prims)  # the points come from the movement it polishes
            # Never keep a movement that would not converge.
            if ev.mean_error_mm >= self.yardstick.threshold_mm(stage) or not self.yardstick.acceptable(ev):
                rewards = (0.0,) * len(rewards)
        td = self.agent.update(prims, rewards)
        self.trial += 1
        record = TrialRecord(
            trial=self.trial, stage=self.stage + 1, slots=slots,
            primitives=tuple(tuple(int(k) for k in p) for p in prims), n_primitives=len(prims),
            n_via=count_via(prims), reached_end=ev.reached_end, rewards=rewards, td_errors=tuple(td),
            mean_error_mm=ev.mean_error_mm, max_error_mm=ev.max_error_mm, speed_minima=ev.speed_minima,
            cost=ev.cost, failed=ev.failed,
        )
        self._advance(record)
        return record

    def _advance(self, record: TrialRecord) -> None:
        stage = self.current
        self.stage_records = self.stage_records[-(self.window - 1):] + [record] if self.window > 1 else [record]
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
        self.agent.begin_stage(self.current, self.env.strokes, self.env.K)
        self._cap_search()

    def _cap_search(self) -> None:
        """Cap a polish search's trials so that its best movement can settle before the budget."""
        search = getattr(self.agent, "search", None)
        if search is None or self.budget is None:
            return
        first = self.trial - self.stage_trials  # trials before this stage
        search.cap = max(1, self.budget - first - self.window)
        if search.trials >= min(search.limit, search.cap):
            search.done = True

    def done(self, budget: int) -> bool:
        return self.converged or self.trial >= budget

    # -- checkpoint state -------------------------------------------------------------
    def state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(scalars, arrays) that restore this learner exactly: JSON-able values and named arrays."""
        scalars = {"trial": self.trial, "stage": self.stage, "stage_trials": self.stage_trials, "growths": self.growths,
                   "converged": self.converged, "rng": self.rng.bit_generator.state,
                   "stage_records": [r.to_json() for r in self.stage_records]}
        arrays = {}
        arrays.update({f"agent.{k}": v for k, v in self.agent.state().items()})
        return scalars, arrays

    def load_state(self, scalars: dict, arrays: dict[str, np.ndarray]) -> None:
        self.trial, self.stage, self.converged = int(scalars["trial"]), int(scalars["stage"]), bool(scalars["converged"])
        self.stage_trials, self.growths = int(scalars["stage_trials"]), int(scalars["growths"])
        self.stage_records = [TrialRecord.from_json(r) for r in scalars["stage_records"]]
        self.agent.begin_stage(self.current, self.env.strokes, self.env.K)
        self.agent.load_state({k[len("agent."):]: v for k, v in arrays.items() if k.startswith("agent.")})
        self._cap_search()  # the budget may differ from the checkpointed run's
        self.rng.bit_generator.state = scalars["rng"]
