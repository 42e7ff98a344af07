"""A fixed number of interior via-points per pen-down stroke, and the maps between them and numbers.

The baseline agents search over movements of one primitive per stroke with a given number of interior
via-points. :class:`PointLayout` holds that number per stroke and turns a real vector (what CMA-ES and a
Gaussian policy propose) into such a movement, or draws one at random.

A vector entry is a displacement of its point from an even spread over its stroke, in units of that
spread's spacing: the zero vector is the even spread, and one unit moves a point onto its neighbour's
place. Positions outside the stroke are reflected back into it (a triangle wave, so that no region of
the search space is flat), sorted, rounded to samples and pushed apart to distinct samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.errors import InvalidInput


def _room(lengths: np.ndarray) -> np.ndarray:
    """Samples strictly inside each stroke of ``lengths`` samples: where its interior points can go."""
    return np.maximum(lengths - 2, 0)


def stroke_room(strokes) -> int:
    """Interior samples of all ``strokes`` (s, 2): the most interior points a movement can have."""
    return int(_room(np.array([b - a + 1 for a, b in np.asarray(strokes)], dtype=np.int64)).sum())


def split_points(total: int, lengths) -> tuple[int, ...]:
    """``total`` interior points split over strokes in proportion to their ``lengths`` [samples] (largest
    remainders first), none with more than its stroke's interior samples."""
    lengths = np.asarray(lengths, dtype=np.int64)
    room = _room(lengths)
    if isinstance(total, bool) or not isinstance(total, (int, np.integer)) or total < 0:
        raise InvalidInput(f"an interior via-point count must be an integer >= 0, got {total!r}")
    if total > int(room.sum()):
        raise InvalidInput(f"{total} interior via-points do not fit strokes with {int(room.sum())} interior samples")
    share = total * lengths / lengths.sum()
    counts = np.minimum(np.floor(share).astype(np.int64), room)
    while counts.sum() < total:  # the largest remainders first, where there is room
        order = np.argsort(-(share - counts), kind="stable")
        i = next(int(i) for i in order if counts[i] < room[i])
        counts[i] += 1
    return tuple(int(c) for c in counts)


def triangle(x: np.ndarray) -> np.ndarray:
    """The identity on [0, 1], reflected outside it (period 2): every real maps into [0, 1]."""
    return np.abs(np.mod(np.asarray(x, dtype=float) - 1.0, 2.0) - 1.0)


@dataclasses.dataclass(frozen=True)
class PointLayout:
    """Interior via-points per pen-down stroke.

    Attributes:
        strokes: (s, 2) first and last teaching sample of each stroke.
        counts: (s,) interior via-points of each stroke's one primitive.
    """

    strokes: tuple[tuple[int, int], ...]
    counts: tuple[int, ...]

    @classmethod
    def of(cls, strokes, total: int) -> PointLayout:
        """``total`` points split over ``strokes`` by length (:func:`split_points`)."""
        strokes = tuple((int(a), int(b)) for a, b in np.asarray(strokes))
        return cls(strokes, split_points(total, [b - a + 1 for a, b in strokes]))

    @property
    def size(self) -> int:
        """Interior points in all: the length of a vector :meth:`decode` takes."""
        return int(sum(self.counts))

    def _parts(self, x: np.ndarray):
        edges = np.cumsum([0, *self.counts])
        return [(a, b, n, x[lo:hi]) for (a, b), n, lo, hi in zip(self.strokes, self.counts, edges[:-1], edges[1:])]

    def decode(self, x) -> list[tuple[int, ...]]:
        """The movement (one primitive per stroke) of a vector of :attr:`size` displacements [spacings]."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if len(x) != self.size or not np.all(np.isfinite(x)):
            raise InvalidInput(f"a layout of {self.size} points takes {self.size} finite numbers, got {x.tolist()[:8]}")
        movement = []
        for a, b, n, part in self._parts(x):
            even = np.arange(1, n + 1) / (n + 1)
            u = np.sort(triangle(even + part / (n + 1)))
            movement.append((a, *_distinct(a + np.rint(u * (b - a)).astype(np.int64), a, b), b))
        return movement

    def random(self, rng: np.random.Generator) -> list[tuple[int, ...]]:
        """A movement whose points are drawn uniformly without replacement from each stroke's interior samples."""
        movement = []
        for (a, b), n in zip(self.strokes, self.counts):
            inner = np.sort(rng.choice(np.arange(a + 1, b), size=n, replace=False)) if n else np.zeros(0, np.int64)
            movement.append((a, *(int(k) for k in inner), b))
        return movement


def _distinct(k: np.ndarray, a: int, b: int) -> tuple[int, ...]:
    """Sorted samples pushed apart to distinct ones strictly inside (a, b) (there is room: see split_points)."""
    k = np.clip(np.sort(k), a + 1, b - 1)
    for i in range(1, len(k)):  # forward: each after the one before
        k[i] = max(k[i], k[i - 1] + 1)
    for i in range(len(k) - 1, -1, -1):  # backward: each before the one after (or the stroke's end)
        k[i] = min(k[i], (k[i + 1] if i + 1 < len(k) else b) - 1)
    return tuple(int(v) for v in k)
