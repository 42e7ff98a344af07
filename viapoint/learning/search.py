"""Local search on a movement's via-points, one trial per probe: the polish stage.

An actor-critic that has settled sits at a local optimum of its own rewards
(per-point rewards over short windows), which is not the whole letter's
error, with as many points as its stage gave it. The search starts from
that movement. With ``prune``, it first takes points out, the calmest first
(its window's reward highest), trying the ``prune_tries`` calmest: a
removal is kept when the trial still earns a reward (the learner gives none
to a movement above the stage's threshold or illegible), and pruning ends
when none of them is kept (with ``merges``, a round then tries each pair of
neighbouring interior points merged into one at their middle sample; with
``closings``, then a climb from the ``close_tries`` removals that scored
highest in turn, which closes the gap a removal leaves: the points on each
side stretch into it and the two neighbours on each side of the gap move by
``close_steps`` while the trial's whole-letter reward as scored rises, at most
``close_trials`` trials a round, once for each count of points, and without
``late_closings`` only in the rounds before the first relocations; the learner
rewards none of these probes until one is kept, so the climb follows the
reward each trial scored. The closing's trials are trials that the limit does
not count; the round ends when none of them is kept either). After the
relocations that follow, a pruning that took points out starts again, since
the relocated points may spare more; the sweeps come once the count holds. With ``reprune``, a pruning
round also comes again after relocations or a sweep over the points that
bettered the movement the last round left, until the sweeps' half of the
trials begins. The relocations: a stretch round first moves the point next
to a worst window's longer side into it, and the points back to an anchor in
proportion (``stretch_windows``, ``stretch_divisors``); then it
takes a point out where its window's reward is highest (the error there is
smallest) and puts one in where a window's reward is lowest, trying the
first ``relocate_tries`` distinct insertions, walking down from the worst
window (two neighbouring windows can share the side a point would go in),
against the ``relocate_tries`` calmest points. When moving one point keeps
nothing, a round moves two together: the pairs among the first
``pair_tries`` insertions, and two points at the thirds of a worst window's
longer side (the first ``split_tries`` distinct such splits, walking down
from the worst window), against the pairs among the ``pair_tries`` calmest
points. Where the error needs more points than its neighbours, one more
point alone can make it worse. Then it moves one via-point at a time by
``step`` samples, earlier then later (with ``block_shift``, each sweep then moves
every run of three neighbouring interior points of one primitive together, the
same way). A trial whose whole-letter reward
beats the best so far is kept. A kept relocation (a stretch, or of one point or two)
starts a new stretch round. Relocations end when a
two-point round keeps nothing, after as many kept relocations as half the
number of points, or when only the sweeps' share of the trial limit is left
(half of what the limit gives the points left), so that the search ends on
fine moves and its last trials lie close to its best. When a sweep over
every point keeps nothing, the step shrinks; after the last step, or when
the trial limit is spent, the search plays its best movement from then on.

Its phases are explicit (:class:`Phase`): PRUNE, CLOSE, RELOCATE, SWEEP and DONE,
each with its own small record of counters (:class:`Prune`, :class:`Close`,
:class:`Relocate`, :class:`Sweep`, :class:`Done`), saved by name in checkpoints. Its tries and steps
are the ``[search]`` configuration block (:class:`SearchParams`). The polish stage's
agent is :class:`PolishAgent`, which the learner hands a polish stage to.

It is deterministic: no random draws, and the same rewards give the same
probes. Every probe is a trial, scored from the simulated pen like any other,
and no movement is tried twice: a probe tried before would earn the same
reward and keep nothing, so it is passed over without a trial.
After pruning the number of points never changes (a relocation takes as
many out as it puts in), and the ends of every primitive stay where they are.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import itertools
import math
from typing import Any, ClassVar

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.learning.agent import Handover
from viapoint.learning.stages import Stage
from viapoint.learning.trial import RewardKind, Rewards, interior_points


@dataclasses.dataclass(frozen=True)
class SearchParams:
    """The polish search's tries and steps (the ``[search]`` block).

    Attributes:
        steps: sample steps of the sweeps, largest first [samples]: the first moves a point far enough
            to leave a shallow optimum, the last is one sample, the finest a movement can take.
        relocate_tries: distinct insertions and calmest points a single-point relocation round pairs
            [probes per side]: at most its square in probes a round, enough to reach past the neighbours
            of the worst window.
        relocate_arity: points a relocation moves at most at once [points]: one, then (when moving one
            keeps nothing) two together, where the error needs more points than its neighbours.
        pair_tries: insertions and calmest points that relocations of several points choose their sets among
            [probes per side]: fewer than ``relocate_tries``, since the sets grow combinatorially.
        split_tries: splits a two-point round also tries [splits]: two points at the thirds of a worst
            window's longer side, the first this many distinct ones from the worst window.
        close_tries: removals a closing pruning round (``closings``) climbs from, in turn [points]: those
            that scored highest (``close_by_score``), else the calmest points'.
        close_trials: trials a closing round may take [trials]: from the first removal (then, while trials
            are left, the next), the points on each side of the gap stretch into it (``close_stretch``) and
            the two neighbours on each side of the gap move by ``close_steps`` while the trial's whole-letter
            reward as scored rises, until a trial earns a reward. One to three neighbours often must move
            together: of the final movements of 4 runs whose gaps fixed fractions of the gap could not close,
            a climb from the calmest removal closed 3, in 16-19 trials. 0: no closings.
        close_steps: the closing's steps, largest first [samples]: a fifth to a third of the gaps it closes.
        prune_tries: calmest points a pruning round tries to take out [trials]: 100, every point of the
            movements the suite writes, since on a long word the calmest few are often the ones its shape
            needs while busier windows can spare one (3 left 'minimum' 8 points above greedy extraction's
            count); a round that keeps nothing then costs a trial per point, once per count (probes are
            never repeated).
        block_shift: a sweep, after its single points, also moves each run of three neighbouring interior
            points of one primitive together by its step, earlier then later: where the error wants a stretch
            of the letter earlier or later, which single moves reach only through worse movements. Off by
            default (the sweeps of every earlier run).
        stretch_windows: worst windows whose longer side a stretch round stretches into [windows]. A stretch
            round is a relocation phase's first round, and the first again after each kept relocation: the
            point next to that side moves into it and the points between it and an anchor point follow in
            proportion, for every anchor of the primitive, nearest first, on both sides. Where a run of points
            is spaced too closely for the letter and leaves a long side beyond it, every point of the run must
            move by a different amount, which no move of one or a few points reaches without passing worse
            movements. 0: no stretch rounds.
        stretch_divisors: how far the point next to the side moves into it, as the side's length over each
            divisor in turn [divisors]: 3 then 6, a third then a sixth of the side.
        close_stretch: a closing's step also stretches into the gap, as a stretch round does, by the gap's
            length over the step's ``stretch_divisors``, before it moves the neighbours: the points of one
            side of the gap often must all spread into it. False: the neighbours' moves alone.
        close_by_score: a closing round climbs from the removals whose plain trials scored highest, not
            from the calmest points' removals. False: the calmest.
        close_once: a count of points is closed once: a later pruning round at the same count (after the
            moves bettered the movement) ends without a closing, since small moves rarely open a gap the
            last closing could not close, and its probes, a point fewer and rewarded none, would fill the
            stage's last trials. False: every round that keeps nothing closes.
        reprune: with pruning, a pruning round comes again whenever the moves since the last round that
            kept nothing have raised the best reward (after the relocations, and after a sweep over the
            points), before the sweeps' half of the trials: a movement that the moves have bettered can
            often spare a point its first placement needed (on the 78 letter runs at the 2 ms step, 73
            instead of 70 need no more points than greedy extraction). False: the search of earlier versions.
    """

    steps: tuple[int, ...] = (2, 1)
    relocate_tries: int = 5
    relocate_arity: int = 2
    pair_tries: int = 3
    split_tries: int = 2
    prune_tries: int = 100
    close_tries: int = 3
    close_trials: int = 20
    close_steps: tuple[int, ...] = (8, 4)
    block_shift: bool = False
    stretch_windows: int = 2
    stretch_divisors: tuple[int, ...] = (3, 6)
    close_stretch: bool = True
    close_by_score: bool = True
    close_once: bool = True
    reprune: bool = True

    def __post_init__(self):
        for name in ("steps", "close_steps", "stretch_divisors"):
            steps = tuple(getattr(self, name))
            if not steps or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 for v in steps):
                raise InvalidInput(f"search.{name} must be a non-empty list of integers >= 1, got {list(steps)!r}")
            object.__setattr__(self, name, tuple(int(v) for v in steps))
        tries = ("relocate_tries", "relocate_arity", "pair_tries", "split_tries", "prune_tries", "close_tries")
        tries += ("stretch_windows",)
        for name in (*tries, "close_trials"):
            v = getattr(self, name)
            low = 1 if name == "relocate_arity" else 0
            high = 1000 if name == "prune_tries" else 100  # a pruning round's tries go one by one
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low <= v <= high:
                raise InvalidInput(f"search.{name} must be an integer from {low} to {high}, got {v!r}")
        for name in ("block_shift", "close_stretch", "close_by_score", "close_once", "reprune"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise InvalidInput(f"search.{name} must be true or false, got {getattr(self, name)!r}")
            object.__setattr__(self, name, bool(getattr(self, name)))

    @property
    def first_arity(self) -> int:
        """The arity of a relocation phase's first round, and of the round after a kept relocation: 0, a
        stretch round, with ``stretch_windows``; else 1."""
        return 0 if self.stretch_windows else 1


#: Neighbouring interior points a block shift (``SearchParams.block_shift``) moves together.
BLOCK = 3


class Phase(enum.Enum):
    """What the search does next."""

    PRUNE = "prune"
    CLOSE = "close"
    RELOCATE = "relocate"
    SWEEP = "sweep"
    DONE = "done"


@dataclasses.dataclass(frozen=True)
class Prune:
    """Taking points out. ``pick``: index into this round's calmest points; ``pruned``: points taken out
    in this cycle (a relocation phase after a pruning that took some out prunes again)."""

    phase: ClassVar[Phase] = Phase.PRUNE
    pick: int = 0
    pruned: int = 0


@dataclasses.dataclass(frozen=True)
class Close:
    """Closing the gap a removal leaves, once no removal or merge of the round was kept: a climb.
    ``point``: index into the round's closing points (``LocalSearch._closing_points``); ``step``: index
    into the closing's steps (``close_steps``, and ``stretch_divisors`` with ``close_stretch``);
    ``cursor``: index into the step's moves of the closing movement (its stretches, then each
    neighbour's two directions); ``used``: trials the round's closing took; ``pruned``: as
    :class:`Prune`'s."""

    phase: ClassVar[Phase] = Phase.CLOSE
    point: int = 0
    step: int = 0
    cursor: int = 0
    used: int = 0
    pruned: int = 0


@dataclasses.dataclass(frozen=True)
class Relocate:
    """Moving points out of calm windows into bad ones. ``rounds``: relocations kept; ``pair``: index into
    this round's (insertions, removals) pairs, or its stretches; ``arity``: points this round moves at once,
    0 for a stretch round (with ``stretch_windows``); ``pruned``: as :class:`Prune`'s."""

    phase: ClassVar[Phase] = Phase.RELOCATE
    rounds: int = 0
    pair: int = 0
    arity: int = 1
    pruned: int = 0


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Moving one point at a time (then, with ``block_shift``, each run of three) by ``steps[step]``
    samples. ``cursor``: index into the sweep's (move, direction) probes; ``improved``: this sweep kept
    a probe."""

    phase: ClassVar[Phase] = Phase.SWEEP
    step: int = 0
    cursor: int = 0
    improved: bool = False


@dataclasses.dataclass(frozen=True)
class Done:
    """The search is over: it replays its best movement."""

    phase: ClassVar[Phase] = Phase.DONE


#: Each phase's record class.
RECORDS = {cls.phase: cls for cls in (Prune, Close, Relocate, Sweep, Done)}


class LocalSearch:
    """Coordinate search over the interior via-points of ``start``.

    Args:
        start: the primitives to start from (tuples of increasing sample indices).
        limit: trials the search may take, its first (which measures ``start``) included.
        prune: take points out first while the trials still earn a reward; when
            the relocations end after a pruning that took points out, prune again.
        per_point: with pruning, the limit shrinks when a pruning ends, to the
            trials so far plus this many per movable via-point left.
        params: the search's tries and steps.
        stop_unpruned: with pruning, end the search when its first pruning round
            takes nothing out (``start`` is polished already).
        merges: with pruning, a round tries, after every single removal, each pair of neighbouring
            interior points merged into one at their middle sample.
        closings: with pruning, a round then tries the removals of its ``close_tries`` calmest points
            again, climbing to close the gap each leaves (``close_trials``); the limit grows by each such
            trial, so a round whose closing keeps nothing leaves the search as it was.
        late_closings: with closings, the rounds after the first relocations close too; false: only
            those before them.
    """

    def __init__(
        self,
        start: list[tuple[int, ...]],
        limit: int,
        prune: bool = False,
        per_point: float | None = None,
        params: SearchParams = SearchParams(),
        stop_unpruned: bool = False,
        merges: bool = False,
        closings: bool = False,
        late_closings: bool = True,
    ):
        self.params = params
        self.stop_unpruned = bool(stop_unpruned)
        self.merges = bool(merges)
        self.closings = bool(closings)
        self.late_closings = bool(late_closings)
        self.best = [tuple(int(k) for k in p) for p in start]
        self.limit = int(limit)
        self.best_reward = -np.inf
        self.trials = 0
        self.best_windows = np.zeros(0)  # the best movement's per-point rewards, in writing order
        self.per_point = per_point
        self.cap: int | None = None  # trials the run's budget leaves the search (set by the learner)
        self.record: Prune | Close | Relocate | Sweep | Done = Prune() if prune else Relocate(arity=params.first_arity)
        self.prune = bool(prune)
        self.pruned_reward = -np.inf  # the best reward when the last pruning round kept nothing
        self._probe: list[tuple[int, ...]] | None = None
        # The whole-letter reward as scored of every movement this search has tried, by key (:func:`movement_key`).
        self.scores: dict[bytes, float] = {}
        self.closing: list[tuple[int, ...]] | None = None  # the movement a closing climbs from, once it begins
        self.closed_at: set[int] = set()  # the interior via-point counts whose pruning rounds have closed

    @property
    def tried(self):
        """The keys of every movement this search has tried."""
        return self.scores.keys()

    @property
    def closing_score(self) -> float:
        """The whole-letter reward as scored of the closing movement (-inf if none, or none known)."""
        return -np.inf if self.closing is None else self.scores.get(movement_key(self.closing), -np.inf)

    @property
    def _first_cycle(self) -> bool:
        """No pruning round has kept nothing yet: with pruning, the search is still in its first rounds,
        before its first relocations."""
        return self.pruned_reward == -np.inf

    @property
    def phase(self) -> Phase:
        return self.record.phase

    @property
    def done(self) -> bool:
        return self.record.phase is Phase.DONE

    def finish(self) -> None:
        """End the search: it replays its best movement from now on."""
        self.record = Done()

    # (primitive, position) of every movable point, in writing order
    def _points(self) -> list[tuple[int, int]]:
        return [(i, j) for i, p in enumerate(self.best) for j in range(1, len(p) - 1)]

    def _sweep_moves(self, best: list[tuple[int, ...]]) -> list[tuple[int, int, int]]:
        """A sweep's moves (primitive, first position, points moved) in order: every movable point, then
        with ``block_shift`` every run of :data:`BLOCK` neighbouring interior points of one primitive."""
        moves = [(i, j, 1) for i, p in enumerate(best) for j in range(1, len(p) - 1)]
        if self.params.block_shift:
            moves += [(i, j, BLOCK) for i, p in enumerate(best) for j in range(1, len(p) - BLOCK)]
        return moves

    def _move(self, sweep: Sweep) -> list[tuple[int, ...]] | None:
        """The sweep's ``cursor``-th move applied to the best movement, None if it breaks the order."""
        i, j, width = self._sweep_moves(self.best)[sweep.cursor // 2]
        p = list(self.best[i])
        for m in range(j, j + width):
            p[m] += self.params.steps[sweep.step] * (1 if sweep.cursor % 2 else -1)
        if not (p[j - 1] < p[j] and p[j + width - 1] < p[j + width]):  # the moved keep their order among themselves
            return None
        return self._best_with(i, p)

    def _best_with(self, i: int, primitive) -> list[tuple[int, ...]]:
        """The best movement with its ``i``-th primitive replaced by ``primitive``."""
        return _replaced(self.best, i, primitive)

    def _best_without(self, i: int, j: int) -> list[tuple[int, ...]]:
        """The best movement without the ``j``-th point of its ``i``-th primitive."""
        return self._best_with(i, self.best[i][:j] + self.best[i][j + 1 :])

    def _window_points(self) -> list[tuple[int, int]]:
        """The point (primitive, position) of each per-point reward of the best movement, in writing order:
        every point but a primitive's start. Empty where it has no such rewards to place by."""
        flat = [(i, j) for i, p in enumerate(self.best) for j in range(1, len(p))]
        return flat if len(self.best_windows) == len(flat) else []

    def _worst_first(self) -> list[tuple[int, int]]:
        """:meth:`_window_points`, the lowest per-point reward (the worst window) first."""
        flat, w = self._window_points(), self.best_windows
        return [flat[n] for n in sorted(range(len(flat)), key=lambda n: (w[n], n))]

    def _calm(self, count: int) -> list[tuple[int, int]]:
        """The ``count`` calmest movable points (primitive, position): the highest per-point rewards first."""
        flat, w = self._window_points(), self.best_windows
        interior = [n for n, (i, j) in enumerate(flat) if j < len(self.best[i]) - 1]
        return [flat[n] for n in sorted(interior, key=lambda n: (-w[n], n))[:count]]

    def _pruned(self, pick: int) -> list[tuple[int, ...]] | None:
        """This round's ``pick``-th probe: the best movement without one of its calmest points, then (with
        ``merges``) with a pair of neighbouring interior points merged into one at their middle; None once
        the round's probes are spent."""
        calm = self._calm(self.params.prune_tries)
        if pick < len(calm):
            i, j = calm[pick]
            return self._best_without(i, j)
        pick -= len(calm)
        pairs = self._merge_pairs(self.best) if calm else []
        if pick < len(pairs):
            i, j = pairs[pick]
            p = self.best[i]
            return self._best_with(i, p[:j] + ((p[j] + p[j + 1]) // 2,) + p[j + 2 :])
        return None

    def _pruning_probe(self) -> list[tuple[int, ...]] | None:
        """This round's next pruning probe (a removal, a merge, then with ``closings`` a closing's move);
        None once the round has nothing left to try."""
        if isinstance(self.record, Prune):
            probe = self._pruned(self.record.pick)
            if probe is not None or not (self.closings and self.params.close_trials):
                return probe
            if not self.late_closings and not self._first_cycle:  # a round after relocations
                return None
            count = interior_points(self.best)
            if self.params.close_once and count in self.closed_at:  # closed once already (``close_once``)
                return None
            self.closed_at.add(count)
            self.record, self.closing = Close(pruned=self.record.pruned), None
        return self._closing_probe()

    def _closing_points(self) -> list[tuple[int, int]]:
        """The points whose removals a closing round climbs from, in turn (primitive, position): the
        ``close_tries`` whose plain removal scored highest in the round (``close_by_score``), else the
        calmest. The best movement stays while a closing runs, so the order does too."""
        p = self.params
        calm = self._calm(p.prune_tries)
        if p.close_by_score:
            removed = [self.scores.get(movement_key(self._best_without(i, j)), -np.inf) for i, j in calm]
            calm = [calm[n] for n in sorted(range(len(calm)), key=lambda n: (-removed[n], n))]
        return calm[: p.close_tries]

    def _closing_moves(self, i: int, j: int, step: int) -> list[tuple[int, ...]]:
        """A closing step's moves of the closing movement's ``i``-th primitive, whose gap lies between its
        positions ``j - 1`` and ``j``: with ``close_stretch``, the stretches into the gap by its length over
        the step's divisor (as a stretch round makes them); then each of the two neighbours on each side of
        the gap by the step's ``close_steps``, earlier then later."""
        assert self.closing is not None, "the closing movement is set before its moves"
        p, q = self.params, self.closing[i]
        moves = (
            _stretches_into(q, j - 1, p.stretch_divisors[step])
            if p.close_stretch and step < len(p.stretch_divisors)
            else []
        )
        if step < len(p.close_steps):
            for a in range(j - 2, j + 2):
                for d in (-1, 1):
                    if 0 < a < len(q) - 1:
                        moved = list(q)
                        moved[a] += d * p.close_steps[step]
                        moves.append(tuple(moved))
        return moves

    def _closing_steps(self) -> int:
        p = self.params
        return max(len(p.close_steps), len(p.stretch_divisors) if p.close_stretch else 0)

    def _closing_probe(self) -> list[tuple[int, ...]] | None:
        """The closing's next move (:meth:`_closing_moves`), from the closing movement.

        The closing movement starts as the plain removal (tried already). A move tried before is not
        tried again: its reward as scored is known, and it becomes the closing movement where it scores
        higher. None once the round's closing is over.
        """
        p = self.params
        points = self._closing_points()
        while True:
            record = self.record
            assert isinstance(record, Close)
            if record.point >= len(points) or record.used >= p.close_trials:
                return None
            i, j = points[record.point]
            if self.closing is None:
                self.closing = self._best_without(i, j)
            if record.step >= self._closing_steps():  # no step scores higher: the next point's removal
                self.record, self.closing = Close(point=record.point + 1, used=record.used, pruned=record.pruned), None
                continue
            moves = self._closing_moves(i, j, record.step)
            if record.cursor >= len(moves):  # no move of this step scores higher: a finer step
                self.record = dataclasses.replace(record, step=record.step + 1, cursor=0)
                continue
            q = moves[record.cursor]
            probe = _replaced(self.closing, i, q)
            known = self.scores.get(movement_key(probe)) if all(a < b for a, b in zip(q, q[1:])) else -np.inf
            if known is None:
                return probe
            if known > self.closing_score:
                self.closing = probe
                self.record = dataclasses.replace(record, cursor=0)
            else:
                self.record = dataclasses.replace(record, cursor=record.cursor + 1)

    def _merge_pairs(self, best: list[tuple[int, ...]]) -> list[tuple[int, int]]:
        """With ``merges``, the (primitive, first position) of every pair of neighbouring interior points of
        ``best`` in writing order, which a pruning round merges; else none."""
        return [(i, j) for i, p in enumerate(best) for j in range(1, len(p) - 2)] if self.merges else []

    def _relocation_moves(
        self,
    ) -> tuple[list[tuple[int, int]], list[tuple[int, int]], list[tuple[tuple[int, int], tuple[int, int]]]]:
        """This round's insertions (primitive, new sample), removals (primitive, position) and splits.

        Insertions go in at the middle of the longer side of the worst windows,
        the first ``relocate_tries`` distinct ones (neighbouring windows share
        a side); a split puts two points at the thirds of such a side, the
        first ``split_tries`` distinct ones (a side under 3 samples has none);
        removals take the calmest points.
        """
        tries, split_tries = self.params.relocate_tries, self.params.split_tries
        calm = self._calm(tries)
        inserts: list[tuple[int, int]] = []
        splits: list[tuple[tuple[int, int], tuple[int, int]]] = []
        for ia, ja in self._worst_first():
            qa = self.best[ia]
            side = _longer_side(qa, ja)
            lo, hi = qa[side], qa[side + 1]
            new = (lo + hi) // 2
            if new not in qa and (ia, new) not in inserts and len(inserts) < tries:
                inserts.append((ia, new))
            thirds = ((ia, lo + (hi - lo) // 3), (ia, lo + 2 * (hi - lo) // 3))
            if lo < thirds[0][1] < thirds[1][1] < hi and thirds not in splits and len(splits) < split_tries:
                splits.append(thirds)
            if len(inserts) == tries and len(splits) == split_tries:
                break
        return inserts, calm, splits

    def _stretches(self) -> list[list[tuple[int, ...]]]:
        """A stretch round's probes, in order.

        For each of the ``stretch_windows`` first distinct longer sides of the worst windows (as the
        insertions find them), for each divisor: the point before the side moves later by the side's length
        over the divisor, and the points between it and an anchor follow in proportion to their distance
        from the anchor, for each anchor from the nearest to the primitive's start; then the same from the
        point after the side, towards the primitive's end. A primitive's ends stay.
        """
        if not self.params.stretch_windows:
            return []
        sides: list[tuple[int, int]] = []  # (primitive, position of the side's first point)
        for i, j in self._worst_first():
            side = (i, _longer_side(self.best[i], j))
            if side not in sides:
                sides.append(side)
            if len(sides) == self.params.stretch_windows:
                break
        return [
            _replaced(self.best, i, q)
            for i, u in sides
            for divisor in self.params.stretch_divisors
            for q in _stretches_into(self.best[i], u, divisor)
        ]

    def _relocation(self, round_: Relocate) -> list[tuple[int, ...]] | None:
        """The ``pair``-th relocation of this round, None once the round's pairs are spent."""
        if round_.arity == 0:
            stretches = self._stretches()
            return stretches[round_.pair] if round_.pair < len(stretches) else None
        insert_moves, calm_moves, splits = self._relocation_moves()
        # Each entry: the (primitive, sample) insertions, or the (primitive, position) removals, made together.
        inserts: list[tuple[tuple[int, int], ...]]
        calm: list[tuple[tuple[int, int], ...]]
        if round_.arity > 1:
            inserts, calm = (
                list(itertools.combinations(m[: self.params.pair_tries], round_.arity))
                for m in (insert_moves, calm_moves)
            )
            inserts += splits if round_.arity == 2 else []
        else:
            inserts, calm = [(m,) for m in insert_moves], [(m,) for m in calm_moves]
        if round_.pair >= len(inserts) * len(calm):
            return None
        out = [list(p) for p in self.best]
        for ib, jb in sorted(calm[round_.pair % len(calm)], reverse=True):  # the later first: positions stay valid
            del out[ib][jb]
        for ia, new in inserts[round_.pair // len(calm)]:
            out[ia] = sorted(out[ia] + [new])
        return [tuple(p) for p in out]

    def choose(self) -> list[tuple[int, ...]]:
        """The next trial: the start (first), the next relocation or sweep probe, or the best once done.

        A probe of a movement already tried is passed over as kept-nothing without a trial: its
        reward is the same (the physics is deterministic), and it would keep nothing again, since
        the best reward at one count only rises and a pruning tried before earned no reward.
        """
        while True:
            movement = self._next()
            if self._probe is None or movement_key(self._probe) not in self.tried:
                return movement
            self._keep_nothing()

    def _next(self) -> list[tuple[int, ...]]:
        self._probe = None
        if self.trials and not self._points():  # nothing to move
            self.finish()
        if self.trials == 0 or self.done:
            return list(self.best)
        if isinstance(self.record, (Prune, Close)):
            self._probe = self._pruning_probe()
            if self._probe is not None:
                return self._probe
            # No calm point could go: the count is what the criteria need for now.
            first_round = self._first_cycle
            self.pruned_reward = self.best_reward
            if self.stop_unpruned and first_round and not self.record.pruned:
                self.finish()
                return list(self.best)
            if self.per_point is not None:  # polish the fewer points at the same rate
                self.limit = min(self.limit, self.trials + search_limit(self.best, self.per_point))
            self.record = Relocate(arity=self.params.first_arity, pruned=self.record.pruned)
            if not self._points():
                self.finish()
                return list(self.best)
        if isinstance(self.record, Relocate):
            round_ = self.record
            while (
                round_.rounds < len(self._points()) // 2
                and round_.arity <= self.params.relocate_arity
                and self.trials < self._sweeps_from()
            ):
                self._probe = self._relocation(round_)
                if self._probe is not None:
                    self.record = round_
                    return self._probe
                # Moving this many kept nothing: move one more at once.
                round_ = dataclasses.replace(round_, arity=round_.arity + 1, pair=0)
            if round_.pruned or self._may_prune_again():
                self.record = Prune()
                return self._next()
            self.record = Sweep()
        sweep = self.record
        assert isinstance(sweep, Sweep)
        while True:
            if sweep.cursor >= 2 * len(self._sweep_moves(self.best)):  # the sweep is over
                if self._may_prune_again():
                    self.record = Prune()
                    return self._next()
                sweep = dataclasses.replace(sweep, cursor=0)
                if not sweep.improved:
                    sweep = dataclasses.replace(sweep, step=sweep.step + 1)
                    if sweep.step == len(self.params.steps):
                        self.finish()
                        return list(self.best)
                sweep = dataclasses.replace(sweep, improved=False)
            probe = self._move(sweep)
            if probe is not None:
                self.record, self._probe = sweep, probe
                return probe
            sweep = dataclasses.replace(sweep, cursor=sweep.cursor + 1)

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> float:
        """Keep ``primitives`` if it was the probe and beat the best; returns reward - best before.

        ``rewards``: a whole-letter reward, then (optionally) one per chosen
        point in writing order, which place the relocations.
        """
        if rewards.kind is not RewardKind.WHOLE_THEN_POINTS:
            raise InvalidInput(
                f"the polish search compares whole trials: it needs a whole-letter reward, "
                f"got {rewards.kind.value} rewards"
            )
        assert rewards.whole is not None, "Rewards holds a whole-letter reward exactly when its kind has one"
        primitives = [tuple(int(k) for k in p) for p in primitives]
        reward, windows = float(rewards.whole), np.asarray(rewards.values, dtype=float)
        scored = reward if rewards.scored is None else float(rewards.scored)
        gain = float(reward - self.best_reward) if self.trials else 0.0
        record, probed = self.record, self._probe is not None and primitives == self._probe
        self.scores[movement_key(primitives)] = scored
        if self.trials == 0:
            self.best_reward, self.best_windows = reward, windows
        elif probed and isinstance(record, Prune):
            if reward > 0.0:  # a trial the learner still rewards: one point fewer is enough
                self.best, self.best_reward, self.best_windows = primitives, reward, windows
                self.record = Prune(pick=0, pruned=record.pruned + 1)
            else:
                self._keep_nothing()
        elif probed and isinstance(record, Close):
            self.limit += 1  # a closing is a trial beyond the stage's per-via-point share
            if reward > 0.0:  # the closing reached a movement the learner rewards: one point fewer
                self.best, self.best_reward, self.best_windows = primitives, reward, windows
                self.record, self.closing = Prune(pick=0, pruned=record.pruned + 1), None
            elif scored > self.closing_score:  # higher: the climb goes on from here, from its first move
                self.closing = primitives
                self.record = dataclasses.replace(record, cursor=0, used=record.used + 1)
            else:
                self.record = dataclasses.replace(record, cursor=record.cursor + 1, used=record.used + 1)
        elif probed and reward > self.best_reward:
            self.best, self.best_reward, self.best_windows = primitives, reward, windows
            if isinstance(record, Relocate):
                self.record = Relocate(record.rounds + 1, arity=self.params.first_arity, pruned=record.pruned)
            elif isinstance(record, Sweep):  # a kept move goes on to the next point
                self.record = Sweep(record.step, record.cursor + 2 - record.cursor % 2, True)
        elif probed:
            self._keep_nothing()
        self._probe = None
        self.trials += 1
        self._check_limit()
        return gain

    def _sweeps_from(self) -> float:
        """The trial from which the sweeps have the rest: with ``per_point``, half of what the limit
        gives the points left (coarse moves first, fine moves last), else the limit."""
        end = min(self.limit, self.cap or self.limit)
        if self.per_point is None:
            return end
        return end - search_limit(self.best, self.per_point) / 2

    def _may_prune_again(self) -> bool:
        """With ``reprune``: the moves since the last pruning round that kept nothing have raised the best
        reward, so a point may go now, and the sweeps' half has not begun (a pruning, like a relocation, is
        a coarse move: the search ends on fine ones)."""
        return (
            self.params.reprune
            and self.prune
            and self.best_reward > self.pruned_reward
            and self.trials <= self._sweeps_from()
        )

    def _keep_nothing(self) -> None:
        """Go on past a probe that kept nothing: the next pick, pair or move."""
        record = self.record
        if isinstance(record, Prune):
            self.record = dataclasses.replace(record, pick=record.pick + 1)
        elif isinstance(record, Close):
            self.record = dataclasses.replace(record, cursor=record.cursor + 1)
        elif isinstance(record, Relocate):
            self.record = dataclasses.replace(record, pair=record.pair + 1)
        elif isinstance(record, Sweep):
            self.record = dataclasses.replace(record, cursor=record.cursor + 1)

    def _check_limit(self) -> None:
        if self.trials >= min(self.limit, self.cap or self.limit):
            self.finish()

    # -- checkpoint state -------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """Named arrays: the best movement and its rewards, the trial counts, the phase by name and its
        record's fields as ``PHASE.FIELD`` (``prune.pick``, ``relocate.arity``, ``sweep.cursor``)."""
        tried = sorted(self.scores)
        closing = self.closing or []
        out = {
            "best": _flat(self.best),
            "lengths": np.array([len(p) for p in self.best], dtype=np.int64),
            "limit": np.array(self.limit, dtype=np.int64),
            "trials": np.array(self.trials, dtype=np.int64),
            "phase": np.array(self.phase.value),
            "best_reward": np.array([self.best_reward]),
            "best_windows": self.best_windows.copy(),
            "pruned_reward": np.array([self.pruned_reward]),
            "tried": np.array(tried, dtype=f"S{KEY_BYTES}").view(np.uint8).reshape(-1, KEY_BYTES),
            "scores": np.array([self.scores[k] for k in tried], dtype=float),
            "closing": _flat(closing),
            "closing_lengths": np.array([len(p) for p in closing], dtype=np.int64),
            "closed_at": np.array(sorted(self.closed_at), dtype=np.int64),
        }
        for f in dataclasses.fields(self.record):
            out[f"{self.phase.value}.{f.name}"] = np.array(int(getattr(self.record, f.name)), dtype=np.int64)
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        missing = {"best", "lengths", "limit", "trials", "phase", "best_reward", "best_windows"} - set(state)
        if missing:
            raise InvalidInput(f"search state: missing {sorted(missing)}")
        best = _primitives(state["best"], state["lengths"])
        name = str(np.asarray(state["phase"]))
        phases = {p.value: p for p in Phase}
        if name not in phases:
            raise InvalidInput(f"search state: unknown phase {name[:40]!r}; one of {sorted(phases)}")
        cls = RECORDS[phases[name]]
        values: dict[str, Any] = {}  # ints, for the record's int and bool fields
        for f in dataclasses.fields(cls):
            key = f"{name}.{f.name}"
            if key not in state:
                raise InvalidInput(f"search state: missing {key!r}")
            values[f.name] = int(np.asarray(state[key], dtype=np.int64).reshape(-1)[0])
        limit, trials = (int(np.asarray(state[k], dtype=np.int64).reshape(-1)[0]) for k in ("limit", "trials"))
        record = cls(**values)
        problem = self._out_of_range(record, best) or ("trials or limit" if min(limit, trials) < 0 else None)
        if problem:
            raise InvalidInput(
                f"search state: {problem} out of range in {name} {values} (limit {limit}, trials {trials})"
            )
        self.best, self.limit, self.trials = best, limit, trials
        self.record = (
            dataclasses.replace(record, improved=bool(record.improved)) if isinstance(record, Sweep) else record
        )
        self.best_windows = np.asarray(state["best_windows"], dtype=float).copy()
        self.best_reward = float(np.asarray(state["best_reward"])[0])
        self.pruned_reward = float(np.asarray(state.get("pruned_reward", [-np.inf])).reshape(-1)[0])
        tried = np.asarray(state.get("tried", np.zeros((0, KEY_BYTES), dtype=np.uint8)))
        if tried.dtype != np.uint8 or tried.ndim != 2 or tried.shape[1] != KEY_BYTES:
            raise InvalidInput(f"search state: 'tried' must be (n, {KEY_BYTES}) bytes, got {tried.dtype} {tried.shape}")
        # A checkpoint from before the closings climbed holds no scores: its tries then climb nowhere.
        scores = np.asarray(state.get("scores", np.full(len(tried), -np.inf)), dtype=float).reshape(-1)
        if len(scores) != len(tried):
            raise InvalidInput(f"search state: {len(scores)} scores for {len(tried)} movements tried")
        self.scores = {bytes(row): float(v) for row, v in zip(tried, scores)}
        closing = _primitives(state.get("closing", np.zeros(0)), state.get("closing_lengths", np.zeros(0)))
        self.closing = closing if isinstance(record, Close) and closing else None
        self.closed_at = {int(k) for k in np.asarray(state.get("closed_at", np.zeros(0)), dtype=np.int64).reshape(-1)}
        self._probe = None

    def _out_of_range(self, record, best) -> str | None:
        """The first field of ``record`` that no search on ``best`` with these params could hold, or None."""
        p = self.params
        longest = max(map(len, best), default=0)  # points of the longest primitive
        if any(int(getattr(record, f.name)) < 0 for f in dataclasses.fields(record)):
            return "a negative counter"
        if isinstance(record, Prune) and record.pick > p.prune_tries + len(self._merge_pairs(best)):
            return "prune.pick"
        if isinstance(record, Close):
            for name, high in (("point", p.close_tries), ("step", self._closing_steps()), ("used", p.close_trials)):
                if int(getattr(record, name)) > high:
                    return f"close.{name}"
            if record.cursor > 8 + 2 * longest:  # four neighbours' two directions, a stretch an anchor
                return "close.cursor"
        if isinstance(record, Relocate):
            several = math.comb(p.pair_tries, 2)
            if record.arity == 0:  # a stretch round: per side and divisor, an anchor a sample
                pairs = 2 * p.stretch_windows * len(p.stretch_divisors) * longest
            else:
                pairs = max(
                    p.relocate_tries**2,
                    (several + p.split_tries) * several,
                    max(math.comb(p.pair_tries, a) ** 2 for a in range(1, p.relocate_arity + 1)),
                )
            if record.pair > pairs:
                return "relocate.pair"
            if not p.first_arity <= record.arity <= p.relocate_arity + 1:
                return "relocate.arity"
        if isinstance(record, Sweep):
            if record.step > len(p.steps):
                return "sweep.step"
            if record.cursor > 2 * len(self._sweep_moves(best)):
                return "sweep.cursor"
            if int(record.improved) > 1:
                return "sweep.improved"
        return None


def _replaced(movement, i: int, primitive) -> list[tuple[int, ...]]:
    """``movement`` with its ``i``-th primitive replaced by ``primitive``."""
    return [tuple(primitive) if n == i else p for n, p in enumerate(movement)]


def _longer_side(q: tuple[int, ...], j: int) -> int:
    """The position of the first point of the longer of the two sides of ``q``'s ``j``-th point (the side
    before it where the two are as long, and where it is the primitive's end)."""
    left, right = q[j] - q[j - 1], (q[j + 1] - q[j] if j + 1 < len(q) else 0)
    return j - 1 if left >= right else j


def _stretches_into(q: tuple[int, ...], u: int, divisor: int) -> list[tuple[int, ...]]:
    """``q`` stretched into its side between positions ``u`` and ``u + 1`` by the side's length over
    ``divisor``: the point before the side moves later, anchored at each point before it, nearest first;
    then the point after the side moves earlier, anchored at each point after it. A primitive's ends
    stay; none where the move would reach the side's other end. Each keeps the samples increasing."""
    length = q[u + 1] - q[u]
    move = max(1, round(length / divisor))
    if move >= length:
        return []
    out = []
    for point, anchors, shift in ((u, range(u - 1, -1, -1), move), (u + 1, range(u + 2, len(q)), -move)):
        if 0 < point < len(q) - 1:
            out += [_stretched(q, a, point, shift) for a in anchors]
    return out


def _stretched(q: tuple[int, ...], anchor: int, point: int, shift: int) -> tuple[int, ...]:
    """``q`` with its ``point``-th sample moved by ``shift`` and the samples between it and the ``anchor``-th
    (which stays) moved in proportion to their distance from the anchor."""
    scale = (q[point] + shift - q[anchor]) / (q[point] - q[anchor])
    between = range(min(anchor, point), max(anchor, point) + 1)
    return tuple(q[anchor] + round((k - q[anchor]) * scale) if m in between else k for m, k in enumerate(q))


def _flat(primitives) -> np.ndarray:
    """A movement's sample indices, end to end (its primitives' lengths say where each ends)."""
    return np.concatenate([np.asarray(p, dtype=np.int64) for p in primitives]) if primitives else np.zeros(0, np.int64)


def _primitives(flat, lengths) -> list[tuple[int, ...]]:
    """The movement that :func:`_flat` and its primitives' ``lengths`` wrote."""
    flat, lengths = np.asarray(flat, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    if lengths.ndim != 1 or flat.ndim != 1 or int(lengths.sum()) != len(flat) or (lengths < 2).any():
        raise InvalidInput(
            f"search state: {len(flat)} points do not split into primitives of lengths {lengths.tolist()}"
        )
    edges = np.concatenate([[0], np.cumsum(lengths)])
    return [tuple(int(k) for k in flat[a:b]) for a, b in zip(edges[:-1], edges[1:])]


#: Bytes of a movement's key: a 128-bit BLAKE2b digest, so two movements of a search never share one.
KEY_BYTES = 16


def movement_key(primitives) -> bytes:
    """A movement's key: a digest of its primitives' sample indices, each primitive delimited."""
    flat = np.concatenate([np.r_[len(p), np.asarray(p, dtype=np.int64)] for p in primitives]).astype(np.int64)
    return hashlib.blake2b(flat.tobytes(), digest_size=KEY_BYTES).digest()


def search_limit(start: list[tuple[int, ...]], per_point: float) -> int:
    """Trials of a search from ``start`` at ``per_point`` trials per movable via-point (at least one)."""
    return max(1, int(np.ceil(per_point * interior_points(start))))


class PolishAgent:
    """The polish stage's agent (a :class:`~viapoint.learning.agent.TrialAgent`): a :class:`LocalSearch`
    from the movement the learner hands over (the previous stage's last), capped at the trials the
    run's budget leaves it.

    Args:
        params: the search's tries and steps (the ``[search]`` block).
    """

    def __init__(self, params: SearchParams = SearchParams()):
        self.params = params
        self.search: LocalSearch | None = None

    @property
    def _search(self) -> LocalSearch:
        """The stage's search: :meth:`begin_stage` builds it before anything reads it."""
        assert self.search is not None, "begin_stage comes first"
        return self.search

    def begin_stage(self, stage: Stage, strokes: np.ndarray, K: int, handover: Handover | None = None) -> None:
        handover = handover or Handover()
        start = handover.start or [tuple(int(k) for k in s) for s in np.asarray(strokes)]
        per_via = stage.polish_trials_per_via
        self.search = LocalSearch(
            start,
            search_limit(start, per_via),
            stage.prune,
            per_via,
            self.params,
            stop_unpruned=stage.stop_unpruned,
            merges=stage.prune_merges,
            closings=stage.prune_closings,
            late_closings=stage.late_closings,
        )
        self.search.cap = handover.trial_cap
        if handover.trial_cap is not None:
            self.search._check_limit()

    def choose(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        return self._search.choose()

    def update(self, primitives: list[tuple[int, ...]], rewards: Rewards) -> list[float]:
        """One TD-like number per reward: the gain over the best so far, then zeros."""
        return [self._search.update(primitives, rewards)] + [0.0] * len(rewards.values)

    def state(self) -> dict[str, np.ndarray]:
        return {f"search.{k}": v for k, v in self._search.state().items()}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        search = self._search
        search.load_state({k[len("search.") :]: v for k, v in state.items() if k.startswith("search.")})
        if search.cap is not None:  # the budget may differ from the checkpointed run's
            search._check_limit()
