"""Pen trajectories: the one type for teaching data and recordings, its loader, placement and resampling.

A :class:`Trajectory` is a sampled pen path with its time stamps and its
pen-down strokes. Letters, words, LASA demonstrations and user files all
become one; the learner needs it equally spaced in time (:func:`resample`),
placed in the arm's writing area (:func:`place`).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns

#: Time between teaching samples [s] (the paper's K = 130 samples of the 'a' over 2.58 s).
SAMPLE_DT = 0.02
#: Box a trajectory is scaled into, width x height [m]: the paper's teaching pattern, 130 mm x 250 mm.
BOX = (0.13, 0.25)


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled pen path.

    Attributes:
        t: (n,) time [s], strictly increasing, from 0 for teaching trajectories.
        pen: (n, 2) pen position [m].
        name: the letter(s), shape or file it came from.
        strokes: (s, 2) first and last sample index of each pen-down stroke,
            in order; the samples between two strokes are a pen-up transit.
            One stroke over all samples when the pen never lifts.
    """

    t: np.ndarray
    pen: np.ndarray
    name: str
    strokes: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self):
        if self.strokes is None:
            object.__setattr__(self, "strokes", np.array([[0, len(self.t) - 1]]))

    @property
    def K(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def pen_down(self) -> np.ndarray:
        """(n,) True on the samples of a pen-down stroke."""
        down = np.zeros(self.K, dtype=bool)
        for first, last in self.strokes:
            down[first : last + 1] = True
        return down

    def pen_at(self, times: np.ndarray) -> np.ndarray:
        """Pen (len(times), 2) [m] at ``times`` [s], linearly interpolated."""
        return interp_columns(times, self.t, self.pen)

    def down_at(self, times: np.ndarray) -> np.ndarray:
        """(len(times),) True where ``times`` [s] fall inside a pen-down stroke."""
        times = np.asarray(times, dtype=float)
        down = np.zeros(times.shape, dtype=bool)
        for first, last in self.strokes:
            down |= (times >= self.t[first] - 1e-9) & (times <= self.t[last] + 1e-9)
        return down

    def fingerprint(self) -> str:
        """SHA-256 of the samples (times, pen, strokes): equal trajectories, equal prints."""
        h = hashlib.sha256()
        for a in (self.t, self.pen, self.strokes):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return h.hexdigest()

    def path_length(self) -> float:
        """Pen-down path length [m]."""
        return float(sum(np.linalg.norm(np.diff(self.pen[a : b + 1], axis=0), axis=1).sum() for a, b in self.strokes))


def _header_rows(first_line: str) -> int:
    try:
        [float(v) for v in first_line.split(",")]
        return 0
    except ValueError:
        return 1


def load_recording(path: str | Path, duration: float | None = None) -> Trajectory:
    """A pen recording from CSV (one header line allowed) or NPY: columns ``t,x,y`` or ``x,y``.

    Units are seconds and metres. ``x,y`` data need ``duration`` [s] and are
    taken as equally spaced in time. Every row must be finite and the time
    stamps must increase strictly; errors name the row.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"trajectory file not found: {path}")
    if path.suffix == ".npy":
        try:
            data = np.load(path, allow_pickle=False)
        except ValueError as exc:
            raise InvalidInput(f"{path}: not a numeric .npy array: {exc}") from None
    else:
        data = _read_csv(path)
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] not in (2, 3):
        raise InvalidInput(f"{path}: expected columns t,x,y or x,y, got shape {data.shape}")
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise InvalidInput(f"{path}: rows {rows[0]}..{rows[-1]} ({len(rows)} rows) hold NaN or inf; fill or cut them first")
    if data.shape[1] == 3:
        t, pen = data[:, 0], data[:, 1:]
        dt = np.diff(t)
        if np.any(dt == 0):
            i = int(np.flatnonzero(dt == 0)[0])
            raise InvalidInput(f"{path}: duplicate time stamp {t[i]} at rows {i} and {i + 1}")
        if np.any(dt < 0):
            i = int(np.flatnonzero(dt < 0)[0])
            raise InvalidInput(f"{path}: time stamps go back at row {i + 1}: {t[i + 1]} after {t[i]}")
    else:
        if duration is None or not duration > 0:
            raise InvalidInput(f"{path}: x,y data need a positive duration, got {duration!r}")
        t, pen = np.linspace(0.0, duration, len(data)), data
    return Trajectory(t=t, pen=pen, name=path.name)


def _read_csv(path: Path) -> np.ndarray:
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InvalidInput(f"{path}: not a text CSV file (it holds bytes that are not UTF-8)") from None
    lines = text.splitlines()
    if not lines or not any(line.strip() for line in lines):
        raise InvalidInput(f"{path}: the file is empty")
    skip = _header_rows(lines[0])
    rows = []
    for i, line in enumerate(lines[skip:], start=skip):
        if not line.strip():
            continue
        try:
            rows.append([float(v) for v in line.split(",")])
        except ValueError:
            raise InvalidInput(f"{path}: line {i + 1} is not numeric: {line[:60]!r}") from None
    if not rows:
        raise InvalidInput(f"{path}: no data rows after the header")
    if len({len(r) for r in rows}) != 1:
        raise InvalidInput(f"{path}: rows have different numbers of columns")
    return np.array(rows)


def resample(traj: Trajectory, sample_dt: float = SAMPLE_DT) -> Trajectory:
    """``traj`` on times ``sample_dt`` apart [s] from 0, its duration rounded to a whole number of samples."""
    if not (np.isfinite(sample_dt) and sample_dt > 0):
        raise InvalidInput(f"sample_dt must be a positive number of seconds, got {sample_dt!r}")
    if len(traj.strokes) != 1:
        raise InvalidInput(f"{traj.name}: resample a trajectory with pen lifts stroke by stroke")
    K = int(round(traj.duration / sample_dt)) + 1
    if K < 3:
        raise InvalidInput(f"{traj.name}: {traj.duration:.3f} s is under 3 samples of {sample_dt} s")
    # Sample the whole recording; its clock is stretched by under half a sample to keep the spacing exact.
    tk = np.linspace(traj.t[0], traj.t[-1], K)
    return Trajectory(t=np.arange(K) * sample_dt, pen=interp_columns(tk, traj.t, traj.pen), name=traj.name)


def fit_scale(extent: np.ndarray, box: tuple[float, float] = BOX) -> float:
    """The uniform scale that fits a shape of ``extent`` (width, height) into ``box`` [m], aspect kept."""
    box = _check_box(box)
    extent = np.asarray(extent, dtype=float)
    with np.errstate(divide="ignore"):
        scales = np.where(extent > 0, np.array(box) / np.maximum(extent, 1e-300), np.inf)
    if not np.isfinite(scales).any():
        raise InvalidInput("the shape has no extent: every sample is the same point")
    return float(scales.min())


def _check_box(box) -> tuple[float, float]:
    try:
        w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise InvalidInput(f"size must be (width, height) in metres, got {box!r}") from None
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        raise InvalidInput(f"size must be positive and finite, got {w!r} x {h!r} m")
    return w, h


def place(traj: Trajectory, centre: np.ndarray, box: tuple[float, float] = BOX) -> Trajectory:
    """``traj`` scaled uniformly to fit ``box`` (width, height) [m] and centred on ``centre`` (2,) [m]."""
    lo, hi = traj.pen.min(axis=0), traj.pen.max(axis=0)
    scale = fit_scale(hi - lo, box)
    pen = (traj.pen - 0.5 * (lo + hi)) * scale + np.asarray(centre, dtype=float)
    return dataclasses.replace(traj, pen=pen)
