"""The curriculum: a list of stages, each a small object, and the one definition of converged.

Stage 1 chains point-to-point primitives (the paper's section 3.1); later
stages let a primitive pass several via-points, until one primitive per
pen-down stroke writes the letter. A stage is left when the mean error of
its last ``window`` trials falls below its threshold.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.trial import REWARDS, TrialRecord


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of the curriculum.

    Attributes:
        slots: via-points per primitive (the last one is the primitive's end).
        cap: primitives per trial at most (the paper's S).
        threshold_mm: leave the stage when the mean error of the last
            ``window`` trials is below this [mm].
        reward: the reward shaping, a name in :data:`viapoint.learning.trial.REWARDS`.
        suppress: apply eq. (12) (make points far beyond a rewarded choice less likely).
        force_end: the last primitive the cap allows ends at the letter's end.
    """

    slots: int
    cap: int
    threshold_mm: float
    reward: str = "duration_normalized"
    suppress: bool = True
    force_end: bool = True

    def __post_init__(self):
        for name in ("slots", "cap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInput(f"stage {name} must be an integer >= 1, got {v!r}")
        if isinstance(self.threshold_mm, bool) or not (isinstance(self.threshold_mm, (int, float))
                                                      and np.isfinite(self.threshold_mm) and self.threshold_mm > 0):
            raise InvalidInput(f"stage threshold_mm must be a positive number, got {self.threshold_mm!r}")
        if self.reward not in REWARDS:
            raise InvalidInput(f"unknown stage reward {self.reward!r}; choose one of {sorted(REWARDS)}")
        for name in ("suppress", "force_end"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInput(f"stage {name} must be true or false, got {getattr(self, name)!r}")


#: The default curriculum: 30 x 1, 4 x 5, then 1 x 10 via-points (at most 30, 20, 10 per trial).
#: Stage 1 is the paper's literal eq. (5); later stages use the duration-normalized reward.
DEFAULT_STAGES: tuple[Stage, ...] = (
    Stage(slots=1, cap=30, threshold_mm=3.5, reward="eq5"),
    Stage(slots=5, cap=4, threshold_mm=4.0),
    Stage(slots=10, cap=1, threshold_mm=4.0),
)
#: Trials over which the mean error is compared with a stage's threshold.
WINDOW = 5


def check_stages(stages: Sequence[Stage]) -> tuple[Stage, ...]:
    stages = tuple(stages)
    if not stages or not all(isinstance(s, Stage) for s in stages):
        raise InvalidInput("stages must be a non-empty list of Stage")
    return stages


def window_passed(errors_mm: Sequence[float], stage: Stage, window: int = WINDOW) -> bool:
    """The mean of the last ``window`` errors [mm] is below the stage's threshold."""
    recent = list(errors_mm)[-window:]
    return len(recent) == window and float(np.mean(recent)) < stage.threshold_mm


def one_movement(record: TrialRecord, strokes: int = 1) -> bool:
    """The trial wrote the letter with one primitive per pen-down stroke, reaching its end."""
    return record.n_primitives == strokes and record.reached_end


def final_trial_passes(record: TrialRecord, final: Stage, strokes: int = 1) -> bool:
    """In the last stage, once its window passed: the trial is one movement per stroke under the threshold."""
    return one_movement(record, strokes) and record.mean_error_mm < final.threshold_mm


def converged(records: Sequence[TrialRecord], stages: Sequence[Stage], window: int = WINDOW, strokes: int = 1) -> bool:
    """A run converged when, in its last stage, the mean error of the last ``window`` trials is
    below the stage's threshold and the last trial wrote the letter as one movement per pen-down
    stroke, under that threshold itself.

    This is the one definition: the learner stops on it, and summaries and figures report it.
    """
    if not records or records[-1].stage != len(stages):
        return False
    last_stage = [r.mean_error_mm for r in records if r.stage == len(stages)]
    return window_passed(last_stage, stages[-1], window) and final_trial_passes(records[-1], stages[-1], strokes)
