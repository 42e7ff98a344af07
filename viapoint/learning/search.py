"""Local search on a movement's via-points, one trial per probe: the polish stage.

An actor-critic that has settled sits at a local optimum of its own rewards
(per-point rewards over short windows), which is not the whole letter's
error, with as many points as its stage gave it. The search starts from
that movement. With ``prune``, it first takes points out, the calmest first
(its window's reward highest), trying the ``PRUNE_TRIES`` calmest: a
removal is kept when the trial still earns a reward (the learner gives none
to a movement above the stage's threshold or illegible), and pruning ends
when none of them is kept. After the relocations that follow, a pruning
that took points out starts again, since the relocated points may spare
more; the sweeps come once the count holds. The relocations: it
takes a point out where its window's reward is highest (the error there is
smallest) and puts one in where a window's reward is lowest, trying the
first ``RELOCATE_TRIES`` distinct insertions, walking down from the worst
window (two neighbouring windows can share the side a point would go in),
against the ``RELOCATE_TRIES`` calmest points. When moving one point keeps
nothing, a round moves two together: the pairs among the first
``PAIR_TRIES`` insertions, and two points at the thirds of a worst window's
longer side (the first ``SPLIT_TRIES`` distinct such splits, walking down
from the worst window), against the pairs among the ``PAIR_TRIES`` calmest
points. Where the error needs more points than its neighbours, one more
point alone can make it worse. Then it moves one via-point at a time by
``step`` samples, earlier then later. A trial whose whole-letter reward
beats the best so far is kept. A kept relocation (of one point or two)
starts a new round of single-point relocations. Relocations end when a
two-point round keeps nothing, or after as many kept relocations as half the
number of points. When a sweep over every point keeps nothing, the step
shrinks; after the last step, or when the trial limit is spent, the search
plays its best movement from then on.

It is deterministic: no random draws, and the same rewards give the same
probes. Every probe is a trial, scored from the simulated pen like any other.
After pruning the number of points never changes (a relocation takes as
many out as it puts in), and the ends of every primitive stay where they are.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from viapoint.errors import InvalidInput

#: Calmest points a pruning round tries to take out, one trial each.
PRUNE_TRIES = 3
#: Sample steps of the sweeps, largest first.
STEPS = (2, 1)
#: Distinct insertions and calmest points a relocation round pairs (so at most this squared probes a round).
RELOCATE_TRIES = 5
#: Points a relocation moves at once: one, then (when moving one keeps nothing) two together.
RELOCATE_ARITY = 2
#: Insertions and calmest points that two-point relocations choose their pairs among.
PAIR_TRIES = 3
#: Splits a two-point round also tries: two points at the thirds of a worst window's longer side, the first
#: this many distinct ones walking down from the worst window (a side under 3 samples has no thirds).
SPLIT_TRIES = 2


class LocalSearch:
    """Coordinate search over the interior via-points of ``start``.

    Args:
        start: the primitives to start from (tuples of increasing sample indices).
        limit: trials the search may take, its first (which measures ``start``) included.
        prune: take points out first while the trials still earn a reward; when
            the relocations end after a pruning that took points out, prune again.
        per_point: with pruning, the limit shrinks when a pruning ends, to the
            trials so far plus this many per movable via-point left.
    """

    def __init__(self, start: list[tuple[int, ...]], limit: int, prune: bool = False,
                 per_point: float | None = None):
        self.best = [tuple(int(k) for k in p) for p in start]
        self.limit = int(limit)
        self.best_reward = -np.inf
        self.trials = 0
        self.step_index = 0
        self.cursor = 0  # index into the sweep's (point, direction) probes
        self.improved = False  # this sweep kept a probe
        self.done = False
        self.best_windows = np.zeros(0)  # the best movement's per-point rewards, in writing order
        self.per_point = per_point
        self.cap: int | None = None  # trials the run's budget leaves the search (set by the learner)
        self.pruning = bool(prune)
        self.prune_pick = 0  # index into this pruning round's calmest points
        self.pruned = 0  # points taken out in this cycle
        self.relocating = True
        self.rounds = 0  # relocations kept
        self.pair = 0  # index into this round's (insertions, calmest points) pairs
        self.arity = 1  # points this round's relocations move at once (RELOCATE_ARITY + 1 once they ended)
        self._probe: list[tuple[int, ...]] | None = None

    # (primitive, position) of every movable point, in writing order
    def _points(self) -> list[tuple[int, int]]:
        return [(i, j) for i, p in enumerate(self.best) for j in range(1, len(p) - 1)]

    def _move(self, probe: int) -> list[tuple[int, ...]] | None:
        """The ``probe``-th move of the sweep applied to the best movement, None if it breaks the order."""
        i, j = self._points()[probe // 2]
        p = list(self.best[i])
        p[j] += STEPS[self.step_index] * (1 if probe % 2 else -1)
        if not p[j - 1] < p[j] < p[j + 1]:
            return None
        return [tuple(p) if n == i else q for n, q in enumerate(self.best)]

    def _new_cycle(self) -> None:
        """Start again from pruning, with relocations of the fewer points to follow."""
        self.pruning, self.prune_pick, self.pruned = True, 0, 0
        self.relocating, self.rounds, self.pair, self.arity = True, 0, 0, 1

    def _calm(self, count: int) -> list[tuple[int, int]]:
        """The ``count`` calmest movable points (primitive, position): the highest per-point rewards first."""
        flat = [(i, j) for i, p in enumerate(self.best) for j in range(1, len(p))]  # the windows' points
        w = self.best_windows
        if len(w) != len(flat):
            return []  # no per-point rewards to place by
        interior = [n for n, (i, j) in enumerate(flat) if j < len(self.best[i]) - 1]
        return [flat[n] for n in sorted(interior, key=lambda n: (-w[n], n))[:count]]

    def _pruned(self, pick: int) -> list[tuple[int, ...]] | None:
        """The best movement without its ``pick``-th calmest point, None once the round's points are spent."""
        calm = self._calm(PRUNE_TRIES)
        if pick >= len(calm):
            return None
        i, j = calm[pick]
        return [p[:j] + p[j + 1:] if n == i else p for n, p in enumerate(self.best)]

    def _relocation_moves(self) -> tuple[list[tuple[int, int]], list[tuple[int, int]],
                                         list[tuple[tuple[int, int], tuple[int, int]]]]:
        """This round's insertions (primitive, new sample), removals (primitive, position) and splits.

        Insertions go in at the middle of the longer side of the worst windows,
        the first ``RELOCATE_TRIES`` distinct ones (neighbouring windows share
        a side); a split puts two points at the thirds of such a side, the
        first ``SPLIT_TRIES`` distinct ones (a side under 3 samples has none);
        removals take the calmest points.
        """
        flat = [(i, j) for i, p in enumerate(self.best) for j in range(1, len(p))]  # the windows' points
        w = self.best_windows
        if len(w) != len(flat):
            return [], [], []  # no per-point rewards to place by
        calm = self._calm(RELOCATE_TRIES)
        inserts: list[tuple[int, int]] = []
        splits: list[tuple[tuple[int, int], tuple[int, int]]] = []
        for n in sorted(range(len(flat)), key=lambda n: (w[n], n)):
            (ia, ja), qa = flat[n], self.best[flat[n][0]]
            left, right = qa[ja] - qa[ja - 1], (qa[ja + 1] - qa[ja] if ja + 1 < len(qa) else 0)
            lo, hi = (qa[ja - 1], qa[ja]) if left >= right else (qa[ja], qa[ja + 1])  # the longer side
            new = (lo + hi) // 2
            if new not in qa and (ia, new) not in inserts and len(inserts) < RELOCATE_TRIES:
                inserts.append((ia, new))
            thirds = ((ia, lo + (hi - lo) // 3), (ia, lo + 2 * (hi - lo) // 3))
            if lo < thirds[0][1] < thirds[1][1] < hi and thirds not in splits and len(splits) < SPLIT_TRIES:
                splits.append(thirds)
            if len(inserts) == RELOCATE_TRIES and len(splits) == SPLIT_TRIES:
                break
        return inserts, calm, splits

    def _relocation(self, pair: int) -> list[tuple[int, ...]] | None:
        """The ``pair``-th relocation of this round, None once the round's pairs are spent."""
        inserts, calm, splits = self._relocation_moves()
        if self.arity > 1:
            inserts, calm = (list(itertools.combinations(m[:PAIR_TRIES], self.arity)) for m in (inserts, calm))
            inserts += splits if self.arity == 2 else []
        else:
            inserts, calm = [(m,) for m in inserts], [(m,) for m in calm]
        if pair >= len(inserts) * len(calm):
            return None
        out = [list(p) for p in self.best]
        for ib, jb in sorted(calm[pair % len(calm)], reverse=True):  # the later first: positions stay valid
            del out[ib][jb]
        for ia, new in inserts[pair // len(calm)]:
            out[ia] = sorted(out[ia] + [new])
        return [tuple(p) for p in out]

    def choose(self) -> list[tuple[int, ...]]:
        """The next trial: the start (first), the next relocation or sweep probe, or the best once done."""
        self._probe = None
        if self.trials and not self._points():  # nothing to move
            self.done = True
        if self.trials == 0 or self.done:
            return list(self.best)
        if self.pruning:
            self._probe = self._pruned(self.prune_pick)
            if self._probe is not None:
                return self._probe
            self.pruning = False  # no calm point could go: the count is what the criteria need for now
            if self.per_point is not None:  # polish the fewer points at the same rate
                self.limit = min(self.limit, self.trials + search_limit(self.best, self.per_point))
            if not self._points():
                self.done = True
                return list(self.best)
        while self.relocating and self.rounds < len(self._points()) // 2 and self.arity <= RELOCATE_ARITY:
            self._probe = self._relocation(self.pair)
            if self._probe is not None:
                return self._probe
            self.arity, self.pair = self.arity + 1, 0  # moving this many kept nothing: move one more at once
        if self.relocating and self.pruned:  # the relocated points may spare more: prune and relocate again
            self._new_cycle()
            return self.choose()
        self.relocating = False
        while True:
            if self.cursor >= 2 * len(self._points()):  # the sweep is over
                self.cursor = 0
                if not self.improved:
                    self.step_index += 1
                    if self.step_index == len(STEPS):
                        self.done = True
                        return list(self.best)
                self.improved = False
            probe = self._move(self.cursor)
            if probe is not None:
                self._probe = probe
                return probe
            self.cursor += 1

    def update(self, primitives: list[tuple[int, ...]], rewards) -> float:
        """Keep ``primitives`` if it was the probe and beat the best; returns reward - best before.

        ``rewards``: the whole trial's reward, then (optionally) one per chosen
        point in writing order, which place the relocations.
        """
        primitives = [tuple(int(k) for k in p) for p in primitives]
        reward, windows = float(rewards[0]), np.asarray(rewards[1:], dtype=float)
        gain = float(reward - self.best_reward) if self.trials else 0.0
        if self.trials == 0:
            self.best_reward, self.best_windows = reward, windows
        elif self._probe is not None and primitives == self._probe and self.pruning:
            if reward > 0.0:  # a trial the learner still rewards: one point fewer is enough
                self.best, self.best_reward, self.best_windows = primitives, reward, windows
                self.prune_pick, self.pruned = 0, self.pruned + 1
            else:
                self.prune_pick += 1
        elif self._probe is not None and primitives == self._probe:
            kept = reward > self.best_reward
            if kept:
                self.best, self.best_reward, self.best_windows = primitives, reward, windows
            if self.relocating:
                self.rounds, self.pair, self.arity = (self.rounds + 1, 0, 1) if kept else \
                    (self.rounds, self.pair + 1, self.arity)
            else:
                self.improved = self.improved or kept
                self.cursor += 2 - self.cursor % 2 if kept else 1  # a kept move goes on to the next point
        self._probe = None
        self.trials += 1
        if self.trials >= min(self.limit, self.cap or self.limit):
            self.done = True
        return gain

    # -- checkpoint state -------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        lengths = np.array([len(p) for p in self.best], dtype=np.int64)
        return {"best": np.concatenate([np.asarray(p, dtype=np.int64) for p in self.best]), "lengths": lengths,
                "counters": np.array([self.limit, self.trials, self.step_index, self.cursor, self.improved,
                                      self.done, self.relocating, self.rounds, self.pair, self.arity,
                                      self.pruning, self.prune_pick, self.pruned],
                                     dtype=np.int64),
                "best_reward": np.array([self.best_reward]), "best_windows": self.best_windows.copy()}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        missing = {"best", "lengths", "counters", "best_reward", "best_windows"} - set(state)
        if missing:
            raise InvalidInput(f"search state: missing {sorted(missing)}")
        flat, lengths = np.asarray(state["best"], dtype=np.int64), np.asarray(state["lengths"], dtype=np.int64)
        if lengths.ndim != 1 or flat.ndim != 1 or int(lengths.sum()) != len(flat) or (lengths < 2).any():
            raise InvalidInput(f"search state: {len(flat)} points do not split into primitives of lengths {lengths.tolist()}")
        edges = np.concatenate([[0], np.cumsum(lengths)])
        self.best = [tuple(int(k) for k in flat[a:b]) for a, b in zip(edges[:-1], edges[1:])]
        counters = np.asarray(state["counters"], dtype=np.int64)
        two = math.comb(PAIR_TRIES, 2)
        pairs = max(RELOCATE_TRIES**2, (two + SPLIT_TRIES) * two)  # a single-point round's, a two-point round's
        if counters.shape != (13,) or (counters < 0).any() or counters[2] > len(STEPS) \
                or counters[3] > 2 * sum(max(n - 2, 0) for n in lengths.tolist()) or counters[8] > pairs \
                or not 1 <= counters[9] <= RELOCATE_ARITY + 1 or counters[10] > 1 or counters[11] > PRUNE_TRIES:
            raise InvalidInput(f"search state: counters {counters.tolist()} are out of range")
        (limit, trials, step_index, cursor, improved, done, relocating, rounds, pair,
         arity, pruning, prune_pick, pruned) = (int(v) for v in counters)
        self.relocating, self.rounds, self.pair, self.arity = bool(relocating), rounds, pair, arity
        self.pruning, self.prune_pick, self.pruned = bool(pruning), prune_pick, pruned
        self.best_windows = np.asarray(state["best_windows"], dtype=float).copy()
        self.limit, self.trials, self.step_index, self.cursor = limit, trials, step_index, cursor
        self.improved, self.done = bool(improved), bool(done)
        self.best_reward = float(np.asarray(state["best_reward"])[0])
        self._probe = None


def search_limit(start: list[tuple[int, ...]], per_point: float) -> int:
    """Trials of a search from ``start`` at ``per_point`` trials per movable via-point (at least one)."""
    points = sum(max(len(p) - 2, 0) for p in start)
    return max(1, int(np.ceil(per_point * points)))
