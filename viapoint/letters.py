"""Teaching trajectories: Hershey cursive glyphs or user recordings, timed and placed.

A teaching trajectory is K samples equally spaced in time (MODEL.md 2.2).
Glyph polylines are smoothed by a cubic smoothing spline, timed along the path
by the two-thirds power law (speed proportional to curvature^(-1/3)), scaled to
a width and centred on the arm's writing centre (the pen at ``home``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.interpolate import splev, splprep

from viapoint.arm import Arm
from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns

DEFAULT_K = 130
DEFAULT_SAMPLE_DT = 0.02  # s; K = 130 -> 2.58 s
DEFAULT_WIDTH = 0.13  # m
FONT = "scripts"
#: Curvature floor [1/m] so nearly straight parts do not get infinite speed.
MIN_CURVATURE = 5.0
#: Path length [m] over which the pen speeds up from rest and slows to rest.
RAMP_LENGTH = 0.015
#: Spline smoothing per glyph point, in squared font units.
SMOOTHING = 0.15
#: Largest gap [font units] between glyph strokes that still counts as joined.
JOIN_GAP = 4.0


@dataclasses.dataclass(frozen=True, eq=False)
class Teaching:
    """A teaching trajectory of K samples.

    Attributes:
        t: (K,) sample times [s], from 0, equally spaced.
        pen: (K, 2) pen positions [m].
        name: the letter(s) or the file it came from.
    """

    t: np.ndarray
    pen: np.ndarray
    name: str

    @property
    def K(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def glyph_polyline(text: str) -> np.ndarray:
    """The Hershey ``scripts`` polyline of ``text`` (n, 2), y up, in font units.

    The strokes of consecutive glyphs must join: the end of one within
    ``JOIN_GAP`` font units of the start of the next (the gap is bridged by a
    straight line that the spline smooths); a word that lifts the pen further
    is rejected.
    """
    from HersheyFonts import HersheyFonts

    if not text:
        raise InvalidInput("letter text is empty")
    font = HersheyFonts()
    font.load_default_font(FONT)
    for ch in text:
        if ch not in font.all_glyphs or not list(font.strokes_for_text(ch)):
            raise InvalidInput(f"the Hershey {FONT!r} font has no glyph for {ch!r}")
    strokes = [np.array(list(s), dtype=float) for s in font.strokes_for_text(text)]
    path = strokes[0]
    for s in strokes[1:]:
        gap = np.linalg.norm(s[0] - path[-1])
        if gap > JOIN_GAP:
            raise InvalidInput(
                f"{text!r} is not one continuous stroke: the pen lifts between {path[-1].tolist()} and "
                f"{s[0].tolist()} (gap {gap:.1f} font units)"
            )
        path = np.vstack([path, s[1:] if gap == 0 else s])
    path[:, 1] *= -1.0  # the font's y points down
    keep = np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]
    return path[keep]


def _power_law_times(curve: np.ndarray, duration: float) -> np.ndarray:
    """Times (n,) along a dense curve (n, 2) [m] by the two-thirds power law."""
    d1 = np.gradient(curve, axis=0)
    d2 = np.gradient(d1, axis=0)
    ds = np.linalg.norm(d1, axis=1)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(ds, 1e-15) ** 3
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    to_end = np.minimum(s, s[-1] - s)
    ramp = np.clip(np.sin(0.5 * np.pi * np.minimum(to_end / RAMP_LENGTH, 1.0)), 0.15, 1.0)
    speed = np.maximum(kappa, MIN_CURVATURE) ** (-1.0 / 3.0) * ramp
    seg = np.diff(s) / (0.5 * (speed[1:] + speed[:-1]))
    t = np.concatenate([[0.0], np.cumsum(seg)])
    return t * duration / t[-1]


def _resample(t: np.ndarray, pen: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    tk = np.linspace(t[0], t[-1], K)
    return tk - tk[0], interp_columns(tk, t, pen)


def _check_K(K) -> int:
    if not isinstance(K, (int, np.integer)) or K < 3:
        raise InvalidInput(f"K must be an integer >= 3, got {K!r}")
    return int(K)


def _finish(arm: Arm | None, t, pen, name) -> Teaching:
    if arm is not None:
        try:
            arm.check_reachable(pen, what="teaching sample")
        except InvalidInput as exc:
            raise type(exc)(f"{name}: {exc}") from None
    return Teaching(t=t, pen=pen, name=name)


def letter(
    text: str = "a",
    arm: Arm | None = None,
    K: int = DEFAULT_K,
    width: float = DEFAULT_WIDTH,
    sample_dt: float = DEFAULT_SAMPLE_DT,
    centre: np.ndarray | None = None,
) -> Teaching:
    """The teaching trajectory of a Hershey cursive letter or joined word.

    Args:
        text: one letter or a word whose glyphs join ("a" by default).
        arm: used for the centre (its home pen position) and the reach check.
        K: number of samples.
        width: width of the bounding box [m].
        sample_dt: time between samples [s]; duration = (K - 1) * sample_dt.
        centre: (2,) centre of the bounding box [m]; default the arm's home pen.
    """
    K = _check_K(K)
    if not (width > 0 and sample_dt > 0):
        raise InvalidInput(f"width and sample_dt must be positive, got {width!r} and {sample_dt!r}")
    poly = glyph_polyline(text)
    if len(poly) < 4:
        raise InvalidInput(f"glyph {text!r} has {len(poly)} points; a spline needs at least 4")
    tck, _ = splprep(poly.T, s=SMOOTHING * len(poly), k=3)
    dense = np.array(splev(np.linspace(0, 1, 20 * K), tck)).T
    scale = width / np.ptp(dense[:, 0])
    if centre is None:
        centre = arm.home_pen if arm is not None else np.zeros(2)
    dense = (dense - 0.5 * (dense.min(axis=0) + dense.max(axis=0))) * scale + np.asarray(centre, dtype=float)
    t_dense = _power_law_times(dense, (K - 1) * sample_dt)
    t, pen = _resample(t_dense, dense, K)
    return _finish(arm, t, pen, text)


def load_trajectory(path: str | Path, arm: Arm | None = None, K: int = DEFAULT_K, duration: float | None = None) -> Teaching:
    """A user trajectory from CSV (header optional) or NPY: columns ``t,x,y`` or ``x,y``.

    ``x,y`` data need ``duration`` [s] and are taken as equally spaced in time.
    The recording is resampled to K samples equally spaced in time; it must
    hold at least K samples (downsampling only).
    """
    K = _check_K(K)
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"trajectory file not found: {path}")
    if path.suffix == ".npy":
        data = np.load(path)
    else:
        try:
            data = np.loadtxt(path, delimiter=",", ndmin=2, skiprows=_header_rows(path))
        except ValueError as exc:
            raise InvalidInput(f"{path}: not a numeric CSV of t,x,y or x,y: {exc}") from None
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] not in (2, 3):
        raise InvalidInput(f"{path}: expected columns t,x,y or x,y, got shape {data.shape}")
    if len(data) < K:
        raise InvalidInput(f"{path}: {len(data)} samples, fewer than the K = {K} the teaching trajectory needs")
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise InvalidInput(f"{path}: row {int(np.flatnonzero(bad)[0])} holds NaN or inf")
    if data.shape[1] == 3:
        t, pen = data[:, 0], data[:, 1:]
        if np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise InvalidInput(f"{path}: time stamps must increase strictly, row {i + 1} has t = {t[i + 1]} after {t[i]}")
    else:
        if duration is None or not duration > 0:
            raise InvalidInput(f"{path}: x,y data need a positive duration, got {duration!r}")
        t, pen = np.linspace(0.0, duration, len(data)), data
    t, pen = _resample(t, pen, K)
    return _finish(arm, t, pen, path.name)


def _header_rows(path: Path) -> int:
    first = path.read_text().split("\n", 1)[0]
    try:
        [float(v) for v in first.split(",")]
        return 0
    except ValueError:
        return 1
