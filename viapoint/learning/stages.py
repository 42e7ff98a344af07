"""The curriculum: a list of stages, each a small object, and the one definition of converged.

Stage 1 chains point-to-point primitives (the paper's section 3.1); later
stages let a primitive pass several via-points, until one primitive per
pen-down stroke writes the letter. A stage is left when the mean error of
its last ``window`` trials falls below its threshold.

Errors are judged against the size of what is written (:class:`Yardstick`):
a stage's threshold is a percentage of the teaching trajectory's letter
height, and a movement is *legible* when its mean and maximum errors are
within fixed percentages of its letter size (the smaller side of the
pen-down teaching box). A stage that waits for its movement to settle also
waits for it to be legible, and grows its via-points until it is.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.trial import REWARDS, SHAPINGS, Evaluation, RewardKind, TrialRecord
from viapoint.limits import check_at_most


def grow_count(count: int, fraction: float) -> int:
    """``count`` grown by ``fraction`` (rounded up), and by one at least."""
    return max(count + 1, math.ceil(count * (1 + fraction)))


#: The true-or-false fields of a :class:`Stage`.
STAGE_SWITCHES: tuple[str, ...] = (
    "suppress",
    "force_end",
    "settle",
    "prune",
    "stop_unpruned",
    "prune_merges",
    "prune_closings",
    "late_closings",
)
#: The switches that only a pruning stage (``prune = true``) may turn on, and why.
PRUNING_SWITCHES = {
    "stop_unpruned": "it stops a search whose pruning took nothing out",
    "prune_merges": "merging two points is a pruning",
    "prune_closings": "a closed gap follows a removal",
}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of the curriculum.

    Attributes:
        slots: via-points per primitive (the last one is the primitive's end).
        cap: primitives per pen-down stroke at most (the paper's S).
        threshold_pct: leave the stage when the mean error of the last
            ``window`` trials is below this percentage of the letter height
            (:attr:`Yardstick.letter_height_mm`; 4.6% and 5.25% are 3.5 mm
            and 4.0 mm on the default 'a', the thresholds set for it).
        reward: the reward shaping, a name in :data:`viapoint.learning.trial.REWARDS`.
        suppress: apply eq. (12) (make points far beyond a rewarded choice less likely).
        force_end: the last primitive the cap allows ends at the stroke's end.
        per_samples: 0: ``slots`` and ``cap`` are as given; N > 0: they are
            per N samples of a stroke and scale with its length, rounded up
            (the paper's numbers are for its K = 130): a longer stroke gets
            more primitives, or, in a stage of one movement per stroke
            (cap 1), more via-points in that movement.
        max_trials: leave the stage after this many trials even above its
            threshold (0: never); a safeguard for intermediate stages.
        settle: the stage is met only once its last ``window`` trials chose
            the same via-points, so the result is what the learned policy
            does, not a lucky draw, and (where the yardstick requires it) that
            movement is legible.
        grow: when a ``settle`` stage settles above its threshold or
            illegible, its slots grow by this fraction (at least by one) and
            it starts again, as the paper raises the via-points per primitive
            until one movement reproduces the pattern; 0: never.
        polish_trials_per_via: 0: the agent learns as usual; N > 0: the stage searches
            locally from the previous stage's final movement
            (:class:`~viapoint.learning.search.PolishAgent`): first points
            relocated, out of the calmest windows and into the worst (by the
            per-point rewards that follow the whole-letter reward), one at
            a time, or two together once moving one keeps nothing, then one
            via-point moved by a few samples per trial; a trial is kept if its
            whole-letter reward beat the best so far; the step shrinks
            after a sweep over every point that keeps nothing, and the search
            ends after such a sweep at its smallest step, after N trials per
            movable via-point, or a ``window`` before the run's budget (the
            learner's ``budget``); then it plays its best movement. A trial above
            the threshold earns no reward, so the search never keeps a
            movement that would not converge (nor an illegible one, where the
            yardstick requires legibility). It moves points and never changes
            their number, unless it prunes. It needs a ``window`` of 2 or more: with 1,
            the start is already settled and the stage is met at its first trial.
        prune: a polish stage first takes points out while its trials still earn
            a reward (under the threshold and legible): the movement keeps as
            few via-points as the criteria need.
        stop_unpruned: with ``prune``, the search ends when its first pruning round
            takes nothing out: a stage after a polish, whose movement is polished
            already, spends its trials only where a point could go.
        prune_merges: with ``prune``, a pruning round that could take out no single point goes on to
            merge each pair of neighbouring interior points into one at their middle sample, in
            writing order: where no point can go alone, two that share a feature can often be one.
        prune_closings: with ``prune``, a pruning round in which no removal or merge is kept goes back to
            the removals that scored highest (``search.close_tries``, ``search.close_by_score``) and moves
            points into the removed point's gap while the reward each trial scored rises
            (``search.close_trials``, ``search.close_stretch``): a removal that
            alone leaves too large a gap can still write the letter once its neighbours share it. These
            trials come on top of ``polish_trials_per_via``, so that they take none from the polish after a
            kept pruning.
        late_closings: with ``prune_closings``, every pruning round may close, also those that come
            again after relocations or sweeps; false: only the rounds before the stage's first
            relocations close. A late closing's probes (a point fewer, rewarded none until one is
            kept) fall among the stage's last trials, which should lie close to its best movement.
    """

    slots: int
    cap: int
    threshold_pct: float
    reward: str = "duration_normalized"
    suppress: bool = True
    force_end: bool = True
    per_samples: int = 0
    max_trials: int = 0
    settle: bool = False
    grow: float = 0.0
    polish_trials_per_via: float = 0.0
    prune: bool = False
    stop_unpruned: bool = False
    prune_merges: bool = False
    prune_closings: bool = False
    late_closings: bool = True

    @property
    def polish(self) -> bool:
        """The stage polishes the previous stage's movement (``polish_trials_per_via`` > 0)."""
        return bool(self.polish_trials_per_via)

    @property
    def polish_name(self) -> str:
        """What a polish stage does, as figures and captions name it."""
        return "prune again" if self.stop_unpruned else "polish"

    @property
    def reward_kind(self) -> RewardKind:
        """What the stage's rewards are (:data:`~viapoint.learning.trial.SHAPINGS`)."""
        return SHAPINGS[self.reward].kind

    def __post_init__(self):
        for name in ("slots", "cap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInput(f"stage {name} must be an integer >= 1, got {v!r}")
            check_at_most(v, "MAX_STAGE_COUNT", f"stage {name}")
        if isinstance(self.threshold_pct, bool) or not (
            isinstance(self.threshold_pct, (int, float))
            and np.isfinite(self.threshold_pct)
            and 0 < self.threshold_pct <= 100
        ):
            raise InvalidInput(f"stage threshold_pct must be a percentage in (0, 100], got {self.threshold_pct!r}")
        if self.reward not in REWARDS:
            raise InvalidInput(f"unknown stage reward {self.reward!r}; choose one of {sorted(REWARDS)}")
        for name in STAGE_SWITCHES:
            if not isinstance(getattr(self, name), bool):
                raise InvalidInput(f"stage {name} must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.grow, bool) or not (isinstance(self.grow, (int, float)) and 0 <= self.grow <= 10):
            raise InvalidInput(f"stage grow must be a number from 0 to 10, got {self.grow!r}")
        if self.grow and not self.settle:
            raise InvalidInput("stage grow needs settle = true: a stage grows when it settles above its threshold")
        v = self.polish_trials_per_via
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and 0 <= v <= 1000):
            raise InvalidInput(
                f"stage polish_trials_per_via must be a number of trials per via-point from 0 to 1000, got {v!r}"
            )
        whole = sorted(n for n, s in SHAPINGS.items() if s.kind is RewardKind.WHOLE_THEN_POINTS)
        if self.polish and self.reward_kind is not RewardKind.WHOLE_THEN_POINTS:
            raise InvalidInput(
                f"a polish stage compares whole trials: its reward must be one of {whole}, got {self.reward!r}"
            )
        if self.reward_kind is RewardKind.WHOLE_THEN_POINTS and not self.polish:
            raise InvalidInput(
                f"reward {self.reward!r} scores a whole trial, which only a polish stage compares "
                f"(set polish_trials_per_via > 0 or choose a per-primitive or per-point reward)"
            )
        if self.prune and not self.polish:
            raise InvalidInput("stage prune needs polish_trials_per_via > 0: the polish search takes the points out")
        needing = [name for name in PRUNING_SWITCHES if getattr(self, name)] if not self.prune else []
        if needing:
            raise InvalidInput(
                f"stage {', '.join(needing)} need{'s' * (len(needing) == 1)} prune = true "
                f"({'; '.join(f'{name}: {PRUNING_SWITCHES[name]}' for name in needing)}); "
                f"to turn pruning off, set {' and '.join(f'{name} = false' for name in needing)} too"
            )
        if self.polish and (not self.settle or self.grow):
            raise InvalidInput(
                "a polish stage needs settle = true and grow = 0: it ends by replaying its best movement"
            )
        for name in ("per_samples", "max_trials"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InvalidInput(f"stage {name} must be an integer >= 0, got {v!r}")
            check_at_most(v, "MAX_STAGE_COUNT" if name == "per_samples" else "MAX_TRIALS", f"stage {name}")

    def grown(self, times: int) -> Stage:
        """This stage after its slots grew ``times`` times."""
        slots = self.slots
        for _ in range(times):
            slots = grow_count(slots, self.grow)
        return dataclasses.replace(self, slots=slots)

    def slots_for(self, samples: int) -> int:
        """Via-points per primitive on a stroke of ``samples`` samples (scaled only for one movement per stroke)."""
        if not self.per_samples or self.cap != 1:
            return self.slots
        return max(1, math.ceil(self.slots * samples / self.per_samples))

    def cap_for(self, samples: int) -> int:
        """Primitives at most on a stroke of ``samples`` samples."""
        if not self.per_samples or self.cap == 1:
            return self.cap
        return max(1, math.ceil(self.cap * samples / self.per_samples))


@dataclasses.dataclass(frozen=True)
class Legibility:
    """The legibility rule: a movement reads as its teaching trajectory when its errors are small
    beside the letter size.

    Attributes:
        mean_pct: the mean error may be at most this percentage of the letter size.
        max_pct: the largest error may be at most this percentage of the letter size.
        required: a run converges only on a legible movement, and its settling
            stages grow until their movement is legible (the paper-literal preset
            does not require it; it still reports it).
    """

    mean_pct: float = 2.5
    max_pct: float = 12.0
    required: bool = True

    def __post_init__(self):
        for name in ("mean_pct", "max_pct"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v) and 0 < v <= 100):
                raise InvalidInput(f"legibility.{name} must be a percentage in (0, 100], got {v!r}")
        if not isinstance(self.required, bool):
            raise InvalidInput(f"legibility.required must be true or false, got {self.required!r}")


@dataclasses.dataclass(frozen=True)
class Yardstick:
    """How a run's errors are judged, in millimetres of its teaching trajectory.

    Attributes:
        letter_height_mm: the scale of the stage thresholds
            (:attr:`~viapoint.data.trajectory.Trajectory.letter_height`).
        letter_size_mm: the legibility rule's yardstick
            (:attr:`~viapoint.data.trajectory.Trajectory.letter_size`).
        rule: the legibility rule.
    """

    letter_height_mm: float
    letter_size_mm: float
    rule: Legibility = Legibility()

    @classmethod
    def of(cls, teaching, rule: Legibility = Legibility()) -> Yardstick:
        """The yardstick of a teaching :class:`~viapoint.data.trajectory.Trajectory`."""
        return cls(teaching.letter_height * 1e3, teaching.letter_size * 1e3, rule)

    def threshold_mm(self, stage: Stage) -> float:
        """``stage``'s threshold [mm] on this trajectory."""
        return stage.threshold_pct / 100.0 * self.letter_height_mm

    def percent(self, error_mm: float) -> float:
        """An error [mm] as a percentage of the letter size."""
        return 100.0 * float(error_mm) / self.letter_size_mm

    def legible(self, record: TrialRecord | Evaluation) -> bool:
        """The trial's mean and maximum errors are within the rule's percentages of the letter size."""
        return self.legible_errors(record.mean_error_mm, record.max_error_mm)

    def legible_errors(self, mean_error_mm: float, max_error_mm: float) -> bool:
        """A mean and a maximum error [mm] within the rule's percentages of the letter size."""
        return self.percent(mean_error_mm) <= self.rule.mean_pct and self.percent(max_error_mm) <= self.rule.max_pct

    def acceptable(self, record: TrialRecord | Evaluation) -> bool:
        """Legible, where the rule requires it."""
        return not self.rule.required or self.legible(record)


#: The paper's curriculum as the first version read it: 30 x 1, 4 x 5, then 1 x 10 via-points
#: (at most 30, 20, 10 per trial); stage 1 is the literal eq. (5), later stages use the
#: duration-normalized reward.
PAPER_STAGES: tuple[Stage, ...] = (
    Stage(slots=1, cap=30, threshold_pct=4.6, reward="eq5"),
    Stage(slots=5, cap=4, threshold_pct=5.25),
    Stage(slots=10, cap=1, threshold_pct=5.25),
)
#: A polish: a local search that prunes and moves the settled movement's via-points, a single point
#: at a time (the default curriculum's polish and second pruning add merges and closings).
POLISH_STAGE = Stage(
    slots=10,
    cap=1,
    threshold_pct=5.25,
    reward="whole",
    per_samples=130,
    settle=True,
    polish_trials_per_via=16,
    prune=True,
)
#: The default curriculum: the paper's numbers per 130 samples of each stroke (its K), local
#: credit after stage 1, a safeguard on the intermediate stages' length, a one-movement stage
#: that ends only when the learned policy has settled, and grows its via-points if it settled
#: above its threshold or illegible, then the polish, then a second pruning of the polished
#: movement (the polish's moves often make a point spare that its first pruning needed). Both
#: merge two neighbouring points where no single one can go, or close the gap a removal leaves by
#: moving its neighbours (the polish only before its first relocations, so that its last trials
#: lie close to its best); the second pruning polishes again, at 8 trials per via-point, only
#: where a point went.
DEFAULT_STAGES: tuple[Stage, ...] = (
    Stage(slots=1, cap=30, threshold_pct=4.6, reward="eq5", per_samples=130, max_trials=150),
    Stage(slots=5, cap=4, threshold_pct=5.25, reward="local_l8", per_samples=130, max_trials=150),
    Stage(slots=10, cap=1, threshold_pct=5.25, reward="local_l8", per_samples=130, settle=True, grow=0.5),
    dataclasses.replace(POLISH_STAGE, prune_merges=True, prune_closings=True, late_closings=False),
    dataclasses.replace(
        POLISH_STAGE, polish_trials_per_via=8, stop_unpruned=True, prune_merges=True, prune_closings=True
    ),
)
#: Trials over which the mean error is compared with a stage's threshold.
WINDOW = 5


def check_stages(stages: Sequence[Stage], searching_first: bool = False) -> tuple[Stage, ...]:
    """``stages`` as a tuple, checked; ``searching_first``: the first stage may be a searching (polish)
    stage, for an agent that needs no movement handed over (the baselines)."""
    stages = tuple(stages)
    if not stages or not all(isinstance(s, Stage) for s in stages):
        raise InvalidInput("stages must be a non-empty list of Stage")
    if stages[0].polish and not searching_first:
        raise InvalidInput(
            "the first stage cannot polish: a polish stage moves the points of the stage before it "
            "(a polish agent that sets needs_start = False searches from the first stage)"
        )
    return stages


def window_passed(errors_mm: Sequence[float], threshold_mm: float, window: int = WINDOW) -> bool:
    """The mean of the last ``window`` errors [mm] is below ``threshold_mm``."""
    recent = list(errors_mm)[-window:]
    return len(recent) == window and float(np.mean(recent)) < threshold_mm


def settled(primitives: Sequence, stage: Stage, window: int = WINDOW) -> bool:
    """For a ``settle`` stage: the last ``window`` trials chose the same primitives (else always True)."""
    if not stage.settle:
        return True
    recent = list(primitives)[-window:]
    return len(recent) == window and all(p == recent[0] for p in recent)


def stage_met(records: Sequence[TrialRecord], stage: Stage, yardstick: Yardstick, window: int = WINDOW) -> bool:
    """The stage's threshold holds over the last ``window`` of ``records`` (all of one stage); a ``settle``
    stage has also settled, on a movement the yardstick accepts."""
    return (
        window_passed([r.mean_error_mm for r in records], yardstick.threshold_mm(stage), window)
        and settled([r.primitives for r in records], stage, window)
        and (not stage.settle or yardstick.acceptable(records[-1]))
    )


def settled_above(records: Sequence[TrialRecord], stage: Stage, yardstick: Yardstick, window: int = WINDOW) -> bool:
    """A growing stage settled without meeting its threshold or legibility: time to grow."""
    return (
        bool(stage.grow)
        and settled([r.primitives for r in records], stage, window)
        and not stage_met(records, stage, yardstick, window)
    )


def one_movement(record: TrialRecord, strokes: int = 1) -> bool:
    """The trial wrote the letter with one primitive per pen-down stroke, reaching its end."""
    return record.n_primitives == strokes and record.reached_end


def final_trial_passes(record: TrialRecord, final: Stage, yardstick: Yardstick, strokes: int = 1) -> bool:
    """In the last stage, once its window passed: the trial is one movement per stroke under the threshold,
    and legible where the yardstick requires it."""
    return (
        one_movement(record, strokes)
        and record.mean_error_mm < yardstick.threshold_mm(final)
        and yardstick.acceptable(record)
    )


def converged(
    records: Sequence[TrialRecord],
    stages: Sequence[Stage],
    yardstick: Yardstick,
    window: int = WINDOW,
    strokes: int = 1,
) -> bool:
    """A run converged when, in its last stage, the mean error of the last ``window`` trials is
    below the stage's threshold and the last trial wrote the letter as one movement per pen-down
    stroke, under that threshold itself and legible (where the yardstick requires it).

    This is the one definition: the learner stops on it, and summaries and figures report it.
    """
    if not records or records[-1].stage != len(stages):
        return False
    last_stage = [r for r in records if r.stage == len(stages)]
    return stage_met(last_stage, stages[-1], yardstick, window) and final_trial_passes(
        records[-1], stages[-1], yardstick, strokes
    )
