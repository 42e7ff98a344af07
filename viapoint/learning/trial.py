"""The trial environment: via-point indices in, executed movements and their rewards out.

A trial writes the teaching trajectory as a chain of *primitives*. A primitive
is a tuple of teaching-sample indices ``(k_start, k_1, ..., k_end)``: one
movement that starts and ends at rest, passes the via-points at the teaching
samples' times, is planned by the chosen criterion and executed open-loop in
MuJoCo. It is scored against the teaching trajectory over its own time
interval (time-aligned), from the *simulated* pen. Between pen-down strokes
the arm makes a pen-up transit, planned and executed like any movement but
neither scored nor inked.

The environment owns the cache of executed primitives: in memory, and on
disk shared across runs (:mod:`viapoint.learning.store`). Planning and
simulation are deterministic, so a cached primitive equals a recomputed one
bit for bit, and a trial's new primitives can be computed by worker
processes without changing a bit. Nothing here chooses points: that is the
agent's job.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import multiprocessing
import weakref
from collections.abc import Callable
from pathlib import Path

import numpy as np

from viapoint.analysis.movement import speed_minima
from viapoint.data.trajectory import Trajectory
from viapoint.errors import InvalidInput, PlanningError, SimulationError
from viapoint.limits import MAX_TEACHING_SAMPLES, check_at_most
from viapoint.physics.arm import Arm
from viapoint.physics.planner import DEFAULT, Planner, PlannerSettings
from viapoint.physics.simulate import Simulator
from viapoint.reader import parse_json

log = logging.getLogger("viapoint.trial")

#: alpha of eq. (5) [1/(m s)], Table 1.
ALPHA = 800.0
#: Reference duration [s] of the duration-normalized reward: a stage-1 stroke.
TAU_REF = 0.1


# -- rewards ------------------------------------------------------------------
def eq5_reward(integral: float, duration: float, alpha: float, tau_ref: float) -> float:
    """Eq. (5): r = exp(-alpha * integral of the position error over the primitive)."""
    return float(np.exp(-alpha * integral))


def duration_normalized_reward(integral: float, duration: float, alpha: float, tau_ref: float) -> float:
    """Eq. (5) with the integral scaled by ``tau_ref / duration``: r = exp(-alpha tau_ref / T * integral).

    Eq. (5) vanishes for long primitives (2.6 s at 4 mm mean error gives
    3e-4), and favours short ones. Scaled, it is a function of the mean error
    alone, equal to eq. (5) for a primitive of ``tau_ref`` seconds.
    """
    return float(np.exp(-alpha * ((tau_ref / duration) * integral)))


class RewardKind(enum.Enum):
    """What an evaluation's rewards are."""

    PER_PRIMITIVE = "per_primitive"  # one per scored primitive
    PER_POINT = "per_point"  # one per chosen via-point, in writing order
    WHOLE_THEN_POINTS = "whole_then_points"  # one for the whole letter, then one per chosen via-point


@dataclasses.dataclass(frozen=True)
class Shaping:
    """A named reward shaping: its function of (integral [m s], duration [s], alpha, tau_ref), the kind
    of rewards it gives, the power mean its point rewards take of the error over their windows (1: the
    mean; None: the run's ``whole_point_power``), and whether a point's window runs to the stroke's end."""

    function: Callable[[float, float, float, float], float]
    kind: RewardKind
    power: int | None = 1
    to_go: bool = False


#: The named reward shapings a stage can use: the one table from the configuration's spelling to a
#: shaping and a kind. "local..." give one reward per chosen via-point: the duration-normalized reward
#: of the error between its two neighbouring points, the part of the letter that moving it changes
#: (credit where the choice acts, instead of one reward shared by every via-point of a primitive);
#: "_lN" takes the N-power mean of the error over the window. "whole" scores the mean plus
#: ``whole_max_weight`` times the maximum of the pen-down error, so that a search on it keeps both low,
#: and then gives each chosen point's window reward (its power ``whole_point_power``), so that the
#: search knows where the error is.
SHAPINGS: dict[str, Shaping] = {
    "eq5": Shaping(eq5_reward, RewardKind.PER_PRIMITIVE),
    "duration_normalized": Shaping(duration_normalized_reward, RewardKind.PER_PRIMITIVE),
    "local": Shaping(duration_normalized_reward, RewardKind.PER_POINT),
    "local_rms": Shaping(duration_normalized_reward, RewardKind.PER_POINT, power=2),
    "local_l4": Shaping(duration_normalized_reward, RewardKind.PER_POINT, power=4),
    "local_l8": Shaping(duration_normalized_reward, RewardKind.PER_POINT, power=8),
    "local_l16": Shaping(duration_normalized_reward, RewardKind.PER_POINT, power=16),
    "to_go": Shaping(duration_normalized_reward, RewardKind.PER_POINT, to_go=True),
    "whole": Shaping(duration_normalized_reward, RewardKind.WHOLE_THEN_POINTS, power=None),
}
#: The reward names a stage can use.
REWARDS: tuple[str, ...] = tuple(SHAPINGS)
#: Weight of the maximum error in the "whole" reward: the maximum of a handwriting movement is
#: typically 4-8x its mean, so 0.2 gives it about as much say as the mean.
WHOLE_MAX_WEIGHT = 0.2
#: The power mean of the error the "whole" reward's point rewards take over their windows (as "local_l8").
WHOLE_POINT_POWER = 8


def shaping(name: str) -> Shaping:
    """The shaping of the reward ``name``; raises InvalidInput naming the choices."""
    if name not in SHAPINGS:
        raise InvalidInput(f"unknown reward {name!r}; choose one of {sorted(SHAPINGS)}")
    return SHAPINGS[name]


@dataclasses.dataclass(frozen=True)
class Rewards:
    """What a trial's rewards mean.

    Attributes:
        kind: per primitive, per chosen point, or a whole-letter reward then per chosen point.
        values: one per scored primitive (``PER_PRIMITIVE``) or one per chosen point in writing order.
        whole: the whole-letter reward (``WHOLE_THEN_POINTS``), else None.
        accepted: in a searching stage, the learner's verdict on the trial (under the stage's threshold
            and legible where required); None elsewhere.
        scored: for rewards the learner zeroed (a trial it does not reward), the whole-letter reward
            the trial scored; None elsewhere. A search may climb on it toward a movement it rewards.
    """

    kind: RewardKind
    values: tuple[float, ...]
    whole: float | None = None
    accepted: bool | None = None
    scored: float | None = None

    def __post_init__(self):
        if (self.whole is None) == (self.kind is RewardKind.WHOLE_THEN_POINTS):
            raise InvalidInput(
                f"{self.kind.value} rewards {'need' if self.whole is None else 'take no'} whole-letter reward"
            )

    @property
    def flat(self) -> tuple[float, ...]:
        """The rewards as ``trials.jsonl`` lists them: the whole-letter reward (if any) first, then the values."""
        return self.values if self.whole is None else (self.whole, *self.values)

    def zeroed(self) -> Rewards:
        """The same kind and count of rewards, all zero (a trial that earns nothing); ``scored`` keeps
        the whole-letter reward as scored."""
        zero = None if self.whole is None else 0.0
        return Rewards(self.kind, (0.0,) * len(self.values), zero, self.accepted, self.whole)


# -- value types --------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Primitive:
    """One executed primitive through teaching samples ``indices``.

    Attributes:
        indices: (k_start, via..., k_end) teaching-sample indices.
        t: (n,) time from the primitive's start [s] (MuJoCo's grid).
        q: (n, 2) executed joint angles [rad].
        pen: (n, 2) executed pen [m].
        integral: integral of the time-aligned pen error over the primitive [m s].
        cost: the criterion's cost of the plan (NaN if it failed).
        failed: why planning or simulation failed, else None; a failed
            primitive is scored as the pen resting at its start.
    """

    indices: tuple[int, ...]
    t: np.ndarray
    q: np.ndarray
    pen: np.ndarray
    integral: float
    cost: float
    failed: str | None = None


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """What a trial's primitives earned.

    Attributes:
        reward: the trial's rewards and what they mean (:class:`Rewards`).
        reached_end: the last primitive ends at the teaching trajectory's last sample.
        mean_error_mm, max_error_mm: time-aligned pen error over the pen-down
            part of the letter, on the simulation grid [mm].
        speed_minima: tangential-speed minima of the executed pen-down path.
        cost: summed criterion cost of the primitives.
        failed: the primitives whose planning or simulation failed.
    """

    reward: Rewards
    reached_end: bool
    mean_error_mm: float
    max_error_mm: float
    speed_minima: int
    cost: float
    failed: tuple[tuple[int, ...], ...]


@dataclasses.dataclass(frozen=True)
class TrialRecord:
    """One line of a run's ``trials.jsonl``.

    ``primitives`` are the scored primitives (pen-up transits are implied by
    the teaching trajectory's strokes); ``rewards`` and ``td_errors`` have
    one entry per primitive, or per chosen via-point under a point reward
    ("local"), as :attr:`Rewards.flat` lists them. Errors in mm.
    """

    trial: int
    stage: int
    slots: int
    primitives: tuple[tuple[int, ...], ...]
    n_primitives: int
    n_via: int
    reached_end: bool
    rewards: tuple[float, ...]
    td_errors: tuple[float, ...]
    mean_error_mm: float
    max_error_mm: float
    speed_minima: int
    cost: float
    failed: tuple[tuple[int, ...], ...]

    @property
    def counts(self) -> str:
        """ "1 primitive, 10 via-points": the trial's size as a caption says it."""
        plural = "" if self.n_primitives == 1 else "s"
        return f"{self.n_primitives} primitive{plural}, {self.n_via} via-points"

    @property
    def interior_via(self) -> int:
        """Via-points between the primitives' ends (:attr:`n_via` counts each primitive's end too)."""
        return interior_points(self.primitives)

    def to_json(self) -> str:
        d = dataclasses.asdict(self)
        for key in ("primitives", "failed"):
            d[key] = [list(p) for p in d[key]]
        for key in ("rewards", "td_errors"):
            d[key] = list(d[key])
        return json.dumps(d)

    @classmethod
    def from_json(cls, line: str) -> TrialRecord:
        """Parse one JSON line; raises InvalidInput naming what is wrong."""
        d = parse_json(line, "the trial record", "MAX_RECORD_LINE_BYTES")
        if not isinstance(d, dict):
            raise InvalidInput(f"a trial record is a JSON object, got {type(d).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        missing, extra = set(names) - set(d), set(d) - set(names)
        if missing or extra:
            raise InvalidInput(f"trial record fields differ: missing {sorted(missing)}, unknown {sorted(extra)}")
        if isinstance(d["primitives"], list):  # counted before each is converted
            check_at_most(len(d["primitives"]), "MAX_PRIMITIVES_PER_RECORD", "field primitives: a count of")
        try:
            record = cls(
                trial=_int(d["trial"]),
                stage=_int(d["stage"]),
                slots=_int(d["slots"]),
                primitives=tuple(tuple(_int(k) for k in p) for p in d["primitives"]),
                n_primitives=_int(d["n_primitives"]),
                n_via=_int(d["n_via"]),
                reached_end=_bool(d["reached_end"]),
                rewards=tuple(_float(r) for r in d["rewards"]),
                td_errors=tuple(_float(e) for e in d["td_errors"]),
                mean_error_mm=_float(d["mean_error_mm"]),
                max_error_mm=_float(d["max_error_mm"]),
                speed_minima=_int(d["speed_minima"]),
                cost=_float(d["cost"]),
                failed=tuple(tuple(_int(k) for k in p) for p in d["failed"]),
            )
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"a trial record field has the wrong type: {exc}") from None
        record.check()
        return record

    def check(self, K: int | None = None, stages: int | None = None) -> None:
        """Raise InvalidInput naming the field unless the record is one a run could write: trial and
        stage from 1 (at most ``stages``), at least one primitive, each increasing sample indices
        from 0 (below ``K``)."""
        if self.trial < 1:
            raise InvalidInput(f"field trial is {self.trial}; trials count from 1")
        if self.stage < 1 or (stages is not None and self.stage > stages):
            raise InvalidInput(f"field stage is {self.stage}; the run has stages 1 to {stages or 'N'}")
        if not self.primitives:
            raise InvalidInput("field primitives is empty; a trial has at least one primitive")
        top = MAX_TEACHING_SAMPLES if K is None else K
        for i, p in enumerate(self.primitives):
            if len(p) < 2 or any(b <= a for a, b in zip(p, p[1:])) or p[0] < 0:
                raise InvalidInput(
                    f"field primitives: entry {i} is not increasing sample indices from 0: {list(p)[:8]}"
                )
            if p[-1] >= top:
                raise InvalidInput(
                    f"field primitives: entry {i} holds sample index {p[-1]}, beyond the last "
                    f"sample {top - 1}" + ("" if K is not None else " of any trajectory")
                )


def _int(v) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"expected an integer, got {v!r}")
    return v


def _float(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"expected a number, got {v!r}")
    return float(v)


def _bool(v) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"expected true or false, got {v!r}")
    return v


@dataclasses.dataclass(frozen=True, eq=False)
class Motion:
    """The executed motion of a whole trial on one time line, transits included.

    Attributes:
        t: (n,) time [s]; q: (n, 2) joint angles [rad]; pen: (n, 2) pen [m].
        pen_down: (n,) False during pen-up transits (no ink).
        via: (v,) teaching-sample indices the trial's primitives passed or ended at.
    """

    t: np.ndarray
    q: np.ndarray
    pen: np.ndarray
    pen_down: np.ndarray
    via: np.ndarray


# -- the environment ------------------------------------------------------------
def default_workers() -> int:
    """Processes that compute a trial's new primitives by default: 1, this process.

    A primitive now plans and executes in a few milliseconds, less than it
    costs to send it to a worker process and back: on the default run two
    workers ran at 0.64-0.92x the speed of one process (``scripts/bench.py``).
    ``workers=N`` remains for slow primitives (e.g. a long recording).
    """
    return 1


class TrialEnv:
    """Executes and scores trials on one teaching trajectory.

    Args:
        arm: the arm.
        teaching: the teaching trajectory (equally spaced samples).
        criterion: the planner's criterion ("ctc" by default).
        alpha: eq. (5)'s alpha [1/(m s)].
        tau_ref: reference duration [s] of the duration-normalized reward.
        workers: processes that plan and execute a trial's new primitives
            (1: in this process). The results do not depend on it.
        store: folder of the on-disk primitive store shared across runs
            (:func:`viapoint.learning.store.default_store_dir`), or None.
        settings: the planner's settings.
        whole_max_weight: weight of the maximum error in the "whole" reward.
        whole_point_power: power mean of the error in the "whole" reward's point rewards.
    """

    def __init__(
        self,
        arm: Arm,
        teaching: Trajectory,
        criterion: str = "ctc",
        alpha: float = ALPHA,
        tau_ref: float = TAU_REF,
        workers: int = 1,
        store: Path | None = None,
        settings: PlannerSettings = DEFAULT,
        whole_max_weight: float = WHOLE_MAX_WEIGHT,
        whole_point_power: int = WHOLE_POINT_POWER,
    ):
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise InvalidInput(f"workers must be a positive integer, got {workers!r}")
        check_at_most(workers, "MAX_PROCESSES", "workers:")
        spacing = np.diff(teaching.t)
        off_steps = np.abs(spacing / arm.timestep - np.round(spacing / arm.timestep))
        if len(off_steps) and off_steps.max() > 1e-6:
            # A primitive between samples would end between simulation steps, off the next one's start.
            raise InvalidInput(
                f"{teaching.name}: sample spacing {spacing[off_steps.argmax()]:.6g} s is not a "
                f"multiple of the simulation step {arm.timestep:g} s"
            )
        self.arm, self.teaching = arm, teaching
        self.alpha, self.tau_ref = float(alpha), float(tau_ref)
        self.whole_max_weight, self.whole_point_power = float(whole_max_weight), int(whole_point_power)
        self.planner = Planner(arm, criterion, settings=settings)
        self.simulator = Simulator(arm)
        self.cache: dict[tuple[int, ...], Primitive] = {}
        self.workers = int(workers)
        self._pool = None
        self.store = None
        if store is not None:
            from viapoint.learning.store import PrimitiveStore

            context = {
                "teaching": teaching.fingerprint(),
                "model": arm.fingerprint(),
                "criterion": criterion,
                "planner": dataclasses.asdict(self.planner.settings),
                "max_iter": self.planner.max_iter,
                "jit": self.planner.jit,
            }
            self.store = PrimitiveStore(store, context)

    @property
    def K(self) -> int:
        return self.teaching.K

    @property
    def strokes(self) -> np.ndarray:
        """(s, 2) first and last sample of each pen-down stroke."""
        return self.teaching.strokes

    def check_movement(self, primitives) -> list[tuple[int, ...]]:
        """``primitives`` as tuples of ints, if they write the letter as a chain: the first starts at the first
        stroke's start, each next one where the one before ended or at the next stroke's start (a stage
        without ``force_end`` leaves a stroke when its cap is spent, wherever its last primitive ended), and
        none crosses a pen lift or the letter's end (a trial may stop short of it). Raises InvalidInput naming
        the first primitive that breaks the chain."""
        if not primitives:
            raise InvalidInput("a trial needs at least one primitive")
        chain = [self._checked(p) for p in primitives]
        starts, ends = [int(a) for a, _ in self.strokes], [int(b) for _, b in self.strokes]
        stroke = 0
        for i, p in enumerate(chain):
            if i == 0 and p[0] != starts[0]:
                raise InvalidInput(
                    f"primitive 0 {list(p)} starts at sample {p[0]}; the chain needs it to start at {starts[0]}, "
                    "the first stroke's start"
                )
            if i > 0 and p[0] != chain[i - 1][-1]:
                if not (stroke + 1 < len(starts) and p[0] == starts[stroke + 1]):
                    following = (
                        f" or at {starts[stroke + 1]}, the next stroke's start" if stroke + 1 < len(starts) else ""
                    )
                    raise InvalidInput(
                        f"primitive {i} {list(p)} starts at sample {p[0]}; the chain needs it to start at "
                        f"{chain[i - 1][-1]}, where the one before it ended{following}"
                    )
                stroke += 1
            if p[-1] > ends[stroke]:
                past = "the letter's end" if stroke + 1 == len(ends) else "the pen lift"
                raise InvalidInput(
                    f"primitive {i} {list(p)} crosses {past} after sample {ends[stroke]}: a primitive writes "
                    "within one pen-down stroke"
                )
        return chain

    def _checked(self, indices) -> tuple[int, ...]:
        indices = tuple(indices)  # once: an iterator would be spent by the first pass
        if not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) for k in indices):
            raise InvalidInput(f"sample indices must be integers, got {list(indices)}")
        indices = tuple(int(k) for k in indices)
        K = self.teaching.K
        if len(indices) < 2 or any(b <= a for a, b in zip(indices, indices[1:])) or indices[0] < 0 or indices[-1] >= K:
            raise InvalidInput(f"a primitive must be increasing sample indices in [0, {K - 1}], got {list(indices)}")
        return indices

    def primitive(self, indices: tuple[int, ...]) -> Primitive:
        """Plan and execute the movement through ``indices`` (cached in memory and in the store)."""
        hit = self.cache.get(tuple(int(k) for k in indices))
        if hit is not None:
            return hit
        indices = self._checked(indices)
        prim = self._stored(indices)
        if prim is None:
            prim = self._add(self._compute(indices))
        return prim

    def prefetch(self, primitives) -> None:
        """Compute the primitives of ``primitives`` that are not cached yet, on the workers."""
        todo = []
        for p in primitives:
            key = tuple(int(k) for k in p)
            if key not in self.cache and key not in todo:
                key = self._checked(key)
                if self._stored(key) is None:
                    todo.append(key)
        if self.workers > 1 and len(todo) > 1:
            results = self._workers().map(_compute_in_worker, todo, chunksize=1)
        else:
            results = [self._compute(k) for k in todo]
        for prim in results:
            self._add(prim)

    def _stored(self, indices: tuple[int, ...]) -> Primitive | None:
        """The primitive from the disk store (now also in memory), or None."""
        if self.store is None:
            return None
        entry = self.store.load(indices)
        if entry is None:
            return None
        t, q, pen, integral, cost, failed = entry
        prim = self.cache[indices] = Primitive(indices, t, q, pen, integral, cost, failed)
        return prim

    def _add(self, prim: Primitive) -> Primitive:
        """Cache a newly computed primitive in memory and in the store."""
        if prim.failed:
            # One bad primitive must not end a long run: it is logged and scored as the pen resting at its start.
            log.warning("primitive %s failed: %s", list(prim.indices), prim.failed)
        self.cache[prim.indices] = prim
        if self.store is not None:
            self.store.save(prim.indices, prim.t, prim.q, prim.pen, prim.integral, prim.cost, prim.failed)
        return prim

    def _compute(self, indices: tuple[int, ...]) -> Primitive:
        T, idx = self.teaching, list(indices)
        try:
            plan = self.planner.plan(T.pen[idx], times=T.t[idx] - T.t[idx[0]])
            run = self.simulator.execute(plan, inverse=False)
            return Primitive(indices, run.t, run.q, run.pen, self._integral(idx[0], run.t, run.pen), plan.cost)
        except (PlanningError, SimulationError) as exc:
            t = np.arange(0.0, T.t[idx[-1]] - T.t[idx[0]] + 1e-12, self.arm.timestep)
            pen = np.repeat(T.pen[idx[:1]], len(t), axis=0)
            q = np.repeat(self.arm.inverse_kinematics(T.pen[idx[:1]]), len(t), axis=0)
            return Primitive(indices, t, q, pen, self._integral(idx[0], t, pen), float("nan"), failed=str(exc))

    def _workers(self):
        if self._pool is None:
            global _WORKER_ENV
            methods = multiprocessing.get_all_start_methods()
            if "fork" in methods:  # the workers inherit this environment, compiled NLPs included
                _WORKER_ENV = self
                pool = multiprocessing.get_context("fork").Pool(self.workers)
                _WORKER_ENV = None
            else:
                args = (
                    self.arm.path,
                    self.arm.fingerprint(),
                    self.teaching,
                    self.planner.criterion,
                    self.alpha,
                    self.tau_ref,
                    self.planner.settings,
                )
                pool = multiprocessing.get_context("spawn").Pool(self.workers, _init_worker, args)
            self._pool = pool
            self._finalizer = weakref.finalize(self, pool.terminate)
        return self._pool

    def close(self) -> None:
        """Stop the worker processes (a later trial starts them again)."""
        if self._pool is not None:
            self._finalizer()
            self._pool = None

    def _integral(self, k_start: int, t: np.ndarray, pen: np.ndarray) -> float:
        """Integral of ||p(t) - p~(t)|| dt over a primitive [m s] (trapezoid on the simulation grid)."""
        err = np.linalg.norm(pen - self.teaching.pen_at(self.teaching.t[k_start] + t), axis=1)
        return float(np.sum(0.5 * (err[1:] + err[:-1]) * np.diff(t)))

    def transits(self) -> list[tuple[int, int]]:
        """The pen-up transits (end of stroke, start of next stroke) of every trial."""
        s = self.strokes
        return [(int(s[i, 1]), int(s[i + 1, 0])) for i in range(len(s) - 1)]

    def path(self, primitives: list[tuple[int, ...]]) -> Motion:
        """The executed motion of ``primitives``, pen-up transits inserted, on one time line."""
        T = self.teaching
        pieces = sorted(
            [(p, True) for p in primitives] + [(p, False) for p in self.transits() if p[1] <= primitives[-1][-1]]
        )
        ts, qs, pens, downs = [], [], [], []
        for i, (p, down) in enumerate(pieces):
            res = self.primitive(p)
            cut = slice(1, None) if i else slice(None)
            ts.append(T.t[p[0]] + res.t[cut])
            qs.append(res.q[cut])
            pens.append(res.pen[cut])
            flags = np.full(len(res.t[cut]), down)
            flags[-1] = True  # a transit's last sample is the next stroke's first
            downs.append(flags)
        via = np.array(sorted({k for p in primitives for k in p[1:]}), dtype=int)
        return Motion(np.concatenate(ts), np.vstack(qs), np.vstack(pens), np.concatenate(downs), via)

    def errors(self, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
        """Time-aligned pen error [m] over the pen-down part of the letter: (times (n,), errors (n,)).

        The part of the letter after the motion's last time, which the trial
        never reached, is scored too, with the pen resting at its last position.
        """
        T = self.teaching
        t, pen = motion.t, motion.pen
        dt = np.median(np.diff(t)) if len(t) > 1 else T.t[1] - T.t[0]
        if t[-1] < T.t[-1] - 1e-9:
            extra = np.arange(t[-1] + dt, T.t[-1] + 0.5 * dt, dt)
            t = np.concatenate([t, extra])
            pen = np.vstack([pen, np.repeat(pen[-1:], len(extra), axis=0)])
        down = T.down_at(t) if len(T.strokes) > 1 else np.ones(len(t), dtype=bool)
        return t[down], np.linalg.norm(pen[down] - T.pen_at(t[down]), axis=1)

    def primitive_reward(self, primitive: tuple[int, ...], reward: str) -> float:
        """The per-primitive reward ``reward`` of one executed primitive (no unreached rest charged)."""
        T, res = self.teaching, self.primitive(primitive)
        return shaping(reward).function(res.integral, T.t[primitive[-1]] - T.t[primitive[0]], self.alpha, self.tau_ref)

    def evaluate(self, primitives: list[tuple[int, ...]], reward: str = "eq5") -> Evaluation:
        """Execute ``primitives`` (cached) and score them with the named reward shaping.

        If the trial stops short of the letter's end, the unreached rest is
        charged to its last primitive as error (the pen resting there).
        """
        shape = shaping(reward)
        primitives = self.check_movement(primitives)
        T, f = self.teaching, shape.function
        last = primitives[-1][-1]
        self.prefetch(list(primitives) + [p for p in self.transits() if p[1] <= last])
        results = [self.primitive(p) for p in primitives]
        motion = self.path(primitives)
        t_all, err = self.errors(motion)
        reached = primitives[-1][-1] == T.K - 1
        rest_integral = rest_duration = 0.0
        if not reached:
            last_t = motion.t[-1]
            rest = t_all > last_t
            before = err[~rest][-1] if (~rest).any() else err[0]
            rest_integral = float(np.trapezoid(np.r_[before, err[rest]], np.r_[last_t, t_all[rest]]))
            rest_duration = T.t[-1] - last_t
        whole, values = None, []
        # The error over the whole letter as one integral over its duration.
        if shape.kind is RewardKind.WHOLE_THEN_POINTS:
            duration = float(T.t[-1] - T.t[0])
            whole = f(
                float(np.mean(err) + self.whole_max_weight * np.max(err)) * duration, duration, self.alpha, self.tau_ref
            )
        if shape.kind is RewardKind.PER_PRIMITIVE:
            for i, (p, res) in enumerate(zip(primitives, results)):
                integral, duration = res.integral, T.t[p[-1]] - T.t[p[0]]
                if rest_duration and i == len(primitives) - 1:
                    integral, duration = integral + rest_integral, duration + rest_duration
                values.append(f(integral, duration, self.alpha, self.tau_ref))
        else:  # a whole reward's point rewards say where the error is
            power = self.whole_point_power if shape.power is None else shape.power
            for integral, duration in self._point_windows(
                primitives, t_all, err, rest_integral, rest_duration, to_go=shape.to_go, power=power
            ):
                values.append(f(integral, duration, self.alpha, self.tau_ref))
        down = motion.pen_down
        return Evaluation(
            reward=Rewards(shape.kind, tuple(values), whole),
            reached_end=bool(reached),
            mean_error_mm=float(np.mean(err) * 1e3),
            max_error_mm=float(np.max(err) * 1e3),
            speed_minima=sum(int(len(speed_minima(motion.t[a:b], motion.pen[a:b]))) for a, b in _runs(down)),
            cost=float(sum(r.cost for r in results)),
            failed=tuple(p for p, r in zip(primitives, results) if r.failed),
        )

    def _point_windows(self, primitives, t_all, err, rest_integral, rest_duration, to_go=False, power=1):
        """(integral [m s], duration [s]) of the error between each chosen point's two neighbours.

        Points are taken in order within each pen-down stroke; the stroke's
        start and end bound the first and last windows. The unreached rest of
        a letter is charged to the trial's last point.
        """
        T = self.teaching
        e = err**power
        out = []
        for first, last in T.strokes:
            chain = [int(first)] + [k for p in primitives if first <= p[0] < last for k in p[1:]]
            ends = [chain[-1] if to_go else chain[min(i + 1, len(chain) - 1)] for i in range(1, len(chain))]
            starts, ends = T.t[chain[:-1]], T.t[ends]
            e_start, e_end = np.interp(starts, t_all, e), np.interp(ends, t_all, e)
            lo, hi = np.searchsorted(t_all, starts, "right"), np.searchsorted(t_all, ends, "left")
            for a, b, ea, eb, i, j in zip(
                starts.tolist(), ends.tolist(), e_start.tolist(), e_end.tolist(), lo.tolist(), hi.tolist()
            ):
                # Each window on its own: a difference of one running integral of err**p would lose a
                # quiet window beside large errors to rounding.
                value = float(
                    np.trapezoid(np.concatenate(([ea], e[i:j], [eb])), np.concatenate(([a], t_all[i:j], [b])))
                )
                if power != 1:  # as an integral of the power mean, so the shaping sees exp(-alpha tau_ref mean_p)
                    value = float((max(value, 0.0) / (b - a)) ** (1.0 / power)) * (b - a)
                out.append([value, b - a])
        if rest_duration:
            out[-1][0] += rest_integral
            out[-1][1] += rest_duration
        return out

    def replay(self, record: TrialRecord) -> Motion:
        """The executed motion of a recorded trial (re-planned and re-executed: deterministic)."""
        return self.path([tuple(p) for p in record.primitives])


# -- worker processes -------------------------------------------------------------
_WORKER_ENV: TrialEnv | None = None


def _init_worker(path, fingerprint, teaching, criterion, alpha, tau_ref, settings) -> None:
    """A spawned worker's environment (where processes cannot be forked)."""
    global _WORKER_ENV
    from viapoint.physics.arm import load_arm

    arm = load_arm(path)
    if arm.fingerprint() != fingerprint:
        raise InvalidInput(f"{path} changed since the run started: the workers would simulate another arm")
    _WORKER_ENV = TrialEnv(arm, teaching, criterion, alpha, tau_ref, settings=settings)


def _compute_in_worker(indices: tuple[int, ...]) -> Primitive:
    assert _WORKER_ENV is not None, "the pool's initializer sets the worker's environment"
    return _WORKER_ENV._compute(indices)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) slices of the True runs of ``mask``."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def count_via(primitives) -> int:
    """Via-points of a trial: every point its primitives chose (each primitive's end included)."""
    return int(sum(len(p) - 1 for p in primitives))


def interior_points(primitives) -> int:
    """Via-points of a trial between its primitives' ends: the points a search may move."""
    return int(sum(max(len(p) - 2, 0) for p in primitives))
