"""Baseline agents: general-purpose searches over the via-points of one movement per stroke.

Each is a :class:`~viapoint.learning.agent.TrialAgent` for a run of one searching stage (the
``search`` preset stages, :data:`BASELINE_STAGES`): every candidate it proposes is one trial of the
run's budget, executed and scored from the simulated pen by the same trial environment as the
learner's. Their objective is the stage's whole-letter reward, ``exp(-alpha tau_ref (mean + w max))``,
so they minimize the mean plus ``w`` times the maximum pen error. They get each trial's rewards as
scored, and whether the learner accepts it (under the stage's threshold and legible).

* :class:`RandomSearchAgent`: movements with given interior via-point counts per stroke, the points
  drawn uniformly without replacement from each stroke's samples.
* :class:`CMAAgent`: CMA-ES (the ``cma`` package, an optional extra) over the points' displacements
  from an even spread (:class:`~viapoint.learning.points.PointLayout`). With the count given it knows
  what the learner has to find; with ``search_count`` it starts at one point per stroke and restarts
  at a count grown by half whenever a count has not found an accepted movement.
* :class:`~viapoint.learning.ppo.PPOAgent` (Stable-Baselines3, an optional extra), on the same layout.

All keep the best movement (an accepted one before any other, then the lowest objective) and, once
their search is over or the trials the budget leaves them are spent, play it: a run converges on it
as on the learner's final movement. Every choice follows from one seed (drawn from the learner's
generator at the first trial) and the rewards so far, so a checkpoint holds the seed and those
rewards, and a resumed agent replays them to the same state bit for bit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import typing

import numpy as np

from viapoint.errors import InvalidInput, LearningError
from viapoint.learning.agent import Handover
from viapoint.learning.points import PointLayout, stroke_room
from viapoint.learning.stages import POLISH_STAGE, Stage, grow_count
from viapoint.learning.trial import RewardKind, Rewards
from viapoint.limits import check_at_most


@dataclasses.dataclass(frozen=True)
class BaselineParams:
    """The baseline agents' settings (the ``[baseline]`` block).

    Attributes:
        points: interior via-points of the movement in all [points], split over the strokes by length;
            "auto": the searching stage's slots (per its ``per_samples``) less each primitive's end, the
            count the learner's one-movement stage starts with. ``cma_count`` ignores it.
        sigma: CMA-ES's initial step [spacings of an even spread]: 0.8 moves a point most of the way to
            its neighbour's place.
        popsize: CMA-ES candidates per generation [trials], at least 2; 0: cma's default, 4 + 3 ln n for
            n points.
        restart_generations: generations ``cma_count`` gives a count to find an accepted movement before
            it grows the count by half [generations].
        ppo_steps: trials per PPO update (Stable-Baselines3's ``n_steps``) [trials].
        ppo_epochs: passes over each update's trials (``n_epochs``).
        ppo_learning_rate: Adam's step of the policy and value networks.
        ppo_log_std: the Gaussian policy's initial log standard deviation [log spacings]: -0.5 is 0.6
            spacings, about CMA-ES's first step.
    """

    points: int | typing.Literal["auto"] = "auto"
    sigma: float = 0.8
    popsize: int = 0
    restart_generations: int = 10
    ppo_steps: int = 16
    ppo_epochs: int = 10
    ppo_learning_rate: float = 3e-3
    ppo_log_std: float = -0.5

    def __post_init__(self):
        if self.points != "auto" and (
            isinstance(self.points, bool) or not isinstance(self.points, (int, np.integer)) or self.points < 0
        ):
            raise InvalidInput(f'baseline.points must be an integer >= 0 or "auto", got {self.points!r}')
        if self.points != "auto":
            check_at_most(self.points, "MAX_TRIALS", "baseline.points: a count of")
        if self.popsize == 1:
            raise InvalidInput("baseline.popsize must be 0 (cma's default) or at least 2, got 1")
        for name, low in (("popsize", 0), ("restart_generations", 1), ("ppo_steps", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise InvalidInput(f"baseline.{name} must be an integer >= {low}, got {v!r}")
            check_at_most(v, "MAX_TRIALS", f"baseline.{name}: a count of")
        v = self.ppo_epochs
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 100:
            raise InvalidInput(f"baseline.ppo_epochs must be an integer from 1 to 100, got {v!r}")
        for name, low, high in (("sigma", 1e-3, 10.0), ("ppo_learning_rate", 1e-6, 1.0), ("ppo_log_std", -5.0, 2.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and low <= v <= high):
                raise InvalidInput(f"baseline.{name} must be a number from {low:g} to {high:g}, got {v!r}")


#: The searching stage of a baseline run: the learner's polish stage (one movement per stroke, scored by the
#: whole-letter reward) without its pruning, converged when its best movement, replayed, is under the
#: threshold and legible. Its slots per 130 samples give the "auto" count (``BaselineParams.points``).
BASELINE_STAGES: tuple[Stage, ...] = (dataclasses.replace(POLISH_STAGE, prune=False),)


#: How much ``cma_count`` grows its count at a restart [fraction]: by half, as the default curriculum's
#: one-movement stage grows its slots (its ``grow``).
COUNT_GROWTH = 0.5


def objective(rewards: Rewards) -> float:
    """What a baseline minimizes: minus the log of the whole-letter reward (alpha tau_ref (mean + w max))."""
    if rewards.kind is not RewardKind.WHOLE_THEN_POINTS or rewards.whole is None:
        raise InvalidInput(f"a baseline agent needs a whole-letter reward, got {rewards.kind.value} rewards")
    return -math.log(max(float(rewards.whole), 1e-300))


def stage_points(stage: Stage, strokes: np.ndarray) -> int:
    """Interior points of one movement per stroke that ``stage``'s slots give: the learner's starting count."""
    return int(sum(stage.slots_for(int(b - a + 1)) - 1 for a, b in np.asarray(strokes)))


class BaselineAgent:
    """What the baselines share: a seed, the history of rewards, the best movement and its replay.

    A subclass proposes movements (:meth:`_propose`) and learns from the objective of each
    (:meth:`_learn`); it sets ``self.finished`` when its search is over.
    """

    #: The learner hands a searching stage's rewards as scored, with its verdict in ``Rewards.accepted``.
    raw_rewards = True
    #: The searching stage may be a run's first: a baseline starts from nothing handed over.
    needs_start = False

    def __init__(self, params: BaselineParams = BaselineParams()):
        self.params = params
        self._stage: Stage | None = None

    # -- the protocol ----------------------------------------------------------------
    def begin_stage(self, stage: Stage, strokes: np.ndarray, K: int, handover: Handover | None = None) -> None:
        if not stage.polish:
            raise InvalidInput(
                f"a baseline agent runs a searching stage (polish_trials_per_via > 0, reward 'whole'), got {stage}"
            )
        handover = handover or Handover()
        self._stage, self.strokes, self.cap = stage, np.asarray(strokes), handover.trial_cap
        self.layout = self._first_layout()  # a count that does not fit is refused before the first trial
        self.seed: int | None = None
        self.history: list[tuple[float, bool, bool]] = []  # (objective, accepted, explored) per trial
        self.best: list[tuple[int, ...]] | None = None
        self.best_key = (True, math.inf)  # (not accepted, objective): accepted first, then lowest
        self.finished = False
        self._pending: list[tuple[int, ...]] | None = None

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        if self.seed is None:
            self._start(int(rng.integers(2**62)))
        return self._next()

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> list[float]:
        """Learn from one trial; returns the objective's gain over the best so far, then zeros."""
        before, value = self.best_key[1], objective(rewards)
        movement = [tuple(int(k) for k in p) for p in primitives]
        self._observe(movement, value, rewards.accepted is not False)
        gain = before - value if math.isfinite(before) else 0.0
        return [gain] + [0.0] * len(rewards.values)

    def state(self) -> dict[str, np.ndarray]:
        """The seed and every trial's (objective, accepted, explored): enough to replay to this state."""
        h = np.array(self.history, dtype=float).reshape(-1, 3)
        return {
            "seed": np.array(-1 if self.seed is None else self.seed, dtype=np.int64),
            "objective": h[:, 0].copy(),
            "accepted": h[:, 1].astype(np.int8),
            "explored": h[:, 2].astype(np.int8),
        }

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        missing = {"seed", "objective", "accepted", "explored"} - set(state)
        if missing:
            raise InvalidInput(f"baseline state: missing {sorted(missing)}")
        f, accepted, explored = (np.asarray(state[k]).reshape(-1) for k in ("objective", "accepted", "explored"))
        seed = int(np.asarray(state["seed"]).reshape(-1)[0])
        if not len(f) == len(accepted) == len(explored) or (seed < 0 and len(f)):
            raise InvalidInput(f"baseline state: {len(f)} objectives, {len(accepted)} verdicts, seed {seed}")
        if not np.all(np.isfinite(f)):
            raise InvalidInput("baseline state: an objective is not finite")
        assert self._stage is not None, "begin_stage comes first"
        cap = self.cap
        self.begin_stage(self._stage, self.strokes, 0, Handover(trial_cap=cap))
        if seed < 0:
            return
        self._start(seed)
        for value, ok, probe in zip(f.tolist(), accepted.tolist(), explored.tolist()):
            movement = self._propose() if probe else self._best()
            self._pending = movement if probe else None
            self._observe(movement, float(value), bool(ok))
        if not all(explored):  # it played its best: its search ended, and stays ended whatever the budget now
            self.finished = True

    # -- shared mechanics --------------------------------------------------------------
    def _start(self, seed: int) -> None:
        self.seed = seed
        self._seeded(seed)

    def _exploring(self) -> bool:
        return not self.finished and (self.cap is None or len(self.history) < self.cap)

    def _next(self) -> list[tuple[int, ...]]:
        self._pending = self._propose() if self._exploring() else None
        return self._best() if self._pending is None else self._pending

    def _best(self) -> list[tuple[int, ...]]:
        if self.best is None:
            raise LearningError("a baseline agent ran out of trials before its first")
        return list(self.best)

    def _observe(self, movement: list[tuple[int, ...]], value: float, accepted: bool) -> None:
        probe = self._pending is not None and movement == self._pending
        self.history.append((value, accepted, probe))
        key = (not accepted, value)
        if key < self.best_key:
            self.best, self.best_key = movement, key
        if probe:
            self._learn(value, accepted)
        self._pending = None

    def given_points(self) -> int:
        """The movement's interior points: ``baseline.points``, or the searching stage's count ("auto")."""
        assert self._stage is not None, "begin_stage comes first"
        points = self.params.points
        return stage_points(self._stage, self.strokes) if points == "auto" else int(points)

    def _first_layout(self) -> PointLayout:
        """The layout the search starts on; raises InvalidInput naming the count if it does not fit."""
        total = self.given_points()
        try:
            return PointLayout.of(self.strokes, total)
        except InvalidInput as exc:
            where = "" if self.params.points == "auto" else "baseline.points = "
            raise InvalidInput(f"{where}{total}: {exc}") from None

    def upcoming(self) -> list[list[tuple[int, ...]]]:
        """Movements the agent will propose next whatever their rewards (computed ahead on all cores)."""
        return []

    # -- what a subclass defines ----------------------------------------------------------
    def _seeded(self, seed: int) -> None:
        raise NotImplementedError

    def _propose(self) -> list[tuple[int, ...]]:
        raise NotImplementedError

    def _learn(self, value: float, accepted: bool) -> None:
        raise NotImplementedError


class RandomSearchAgent(BaselineAgent):
    """Random search: every trial a movement of the given count whose points are drawn uniformly."""

    def _seeded(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def _propose(self) -> list[tuple[int, ...]]:
        return self.layout.random(self._rng)

    def _learn(self, value: float, accepted: bool) -> None:
        pass  # nothing to learn: the best is kept by every baseline


class CMAAgent(BaselineAgent):
    """CMA-ES over a layout's displacements (:class:`~viapoint.learning.points.PointLayout`).

    Args:
        params: the ``[baseline]`` block.
        search_count: start at one point per stroke and grow the count by half (as the learner's
            growing stage does) when a count has spent ``restart_generations`` generations, or CMA-ES has
            stopped, without an accepted movement; otherwise the count is given (``params.points``).
    """

    def __init__(self, params: BaselineParams = BaselineParams(), search_count: bool = False):
        super().__init__(params)
        self.search_count = search_count
        try:
            import cma  # noqa: F401 - the optional extra, checked when the run is built
        except ImportError:
            kind = "cma_count" if search_count else "cma"
            raise InvalidInput(
                f"agent.kind {kind!r} needs the cma package: pip install 'viapoint[baselines]'"
            ) from None

    def given_points(self) -> int:
        """One point per stroke to start from when it searches the count, else the given count."""
        return len(self.strokes) if self.search_count else super().given_points()

    def _seeded(self, seed: int) -> None:
        self._gen = np.random.default_rng(seed)  # CMA-ES's every normal draw: never numpy's global generator
        self._restart(self.layout)

    def _restart(self, layout: PointLayout) -> None:
        import cma

        self.layout = layout
        self.generation, self.count_accepted = 0, False
        self._population: list[np.ndarray] = []
        self._values: list[float] = []
        self.es = None
        if self.layout.size:
            options = {
                "randn": lambda *shape: self._gen.standard_normal(shape),
                "seed": np.nan,  # with its own randn, cma seeds nothing
                "verbose": -9,
            }
            if self.params.popsize:
                options["popsize"] = self.params.popsize
            with _quiet():
                self.es = cma.CMAEvolutionStrategy(np.zeros(self.layout.size), self.params.sigma, options)

    def _propose(self) -> list[tuple[int, ...]]:
        if self.es is None:  # no points to place: the strokes' ends alone
            return self.layout.decode(np.zeros(0))
        if not self._population:
            with _quiet():
                self._population = [np.asarray(x, dtype=float) for x in self.es.ask()]
            self._values = []
        return self.layout.decode(self._population[len(self._values)])

    def upcoming(self) -> list[list[tuple[int, ...]]]:
        if not self._exploring():
            return []
        left = self._population[len(self._values) + 1 :]
        if self.cap is not None:  # not past the trials the budget leaves the search
            left = left[: max(self.cap - len(self.history) - 1, 0)]
        return [self.layout.decode(x) for x in left]

    def _learn(self, value: float, accepted: bool) -> None:
        self.count_accepted |= accepted
        if self.es is None:  # nothing to search at this count
            self.finished = not self.search_count or self.count_accepted or not self._grow()
            return
        self._values.append(value)
        if len(self._values) < len(self._population):
            return
        with _quiet():
            self.es.tell(self._population, self._values)
            stopped = bool(self.es.stop())
        self._population, self.generation = [], self.generation + 1
        if self.search_count and not self.count_accepted:
            if stopped or self.generation >= self.params.restart_generations:
                self.finished = not self._grow()
        elif stopped:
            self.finished = True

    def _grow(self) -> bool:
        """Restart at a count grown by half; False when the strokes hold no more points."""
        n, room = self.layout.size, stroke_room(self.strokes)
        if n >= room:
            return False
        self._restart(PointLayout.of(self.strokes, min(room, grow_count(n, COUNT_GROWTH))))
        return True


@contextlib.contextmanager
def _quiet():
    """cma's warnings (e.g. on a one-dimensional search) are for interactive use, not run logs."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield
