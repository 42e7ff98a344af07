"""Movement analysis of recorded or simulated pen data (the paper's section 2).

Zero-phase Butterworth low-pass, tangential speed, speed minima with a
prominence threshold, time-aligned and shape-based position error, and
normalized time/speed profiles (Fig. 3).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks

from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns

#: Default low-pass cut-off [Hz] and order (the paper: 4th order at 10 Hz, 250 Hz data).
CUTOFF_HZ = 10.0
ORDER = 4
#: A speed minimum counts when its prominence is at least this fraction of the peak speed.
MIN_PROMINENCE = 0.05
#: The movement spans the samples faster than this fraction of the peak speed.
MOVING_FRACTION = 0.1


def zero_phase_lowpass(x: np.ndarray, fs: float, cutoff: float = CUTOFF_HZ, order: int = ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 whose -3 dB point is ``cutoff``.

    Forward-backward filtering squares the magnitude response, so the design
    frequency is moved up until the squared response is -3 dB at ``cutoff``
    (computed in the bilinear transform's pre-warped frequency).

    Parameters
    ----------
    x : (n, ...) samples at rate ``fs`` [Hz].
    """
    x = np.asarray(x, dtype=float)
    if not (fs > 0 and 0 < cutoff < fs / 2):
        raise InvalidInput(f"cut-off {cutoff} Hz must lie between 0 and the Nyquist frequency {fs / 2} Hz")
    warped = np.tan(np.pi * cutoff / fs) / (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    design = np.arctan(warped) * fs / np.pi
    if design >= fs / 2:
        raise InvalidInput(f"cut-off {cutoff} Hz is too close to the Nyquist frequency {fs / 2} Hz")
    b, a = butter(order, design, fs=fs)
    padlen = 3 * max(len(a), len(b))
    if len(x) <= padlen:
        raise InvalidInput(f"{len(x)} samples are too few for the order-{order} filter; it needs more than {padlen}")
    # Even extension: no artificial slope at a noisy first or last sample.
    return filtfilt(b, a, x, axis=0, padtype="even", padlen=min(len(x) - 1, 3 * padlen))


def tangential_speed(t: np.ndarray, pen: np.ndarray) -> np.ndarray:
    """Speed (n,) [m/s] of a pen path (n, 2) sampled at times t (n,)."""
    return np.linalg.norm(np.gradient(pen, t, axis=0), axis=1)


def speed_minima(t: np.ndarray, pen: np.ndarray, prominence: float = MIN_PROMINENCE) -> np.ndarray:
    """Indices of tangential-speed minima with prominence >= ``prominence`` x peak speed.

    Only minima inside the movement count: from the first to the last sample
    above ``MOVING_FRACTION`` of the peak speed, so that noise while the pen
    rests before and after the movement is not taken for via-points.
    """
    speed = tangential_speed(t, pen)
    peaks, _ = find_peaks(-speed, prominence=prominence * speed.max())
    moving = np.flatnonzero(speed > MOVING_FRACTION * speed.max())
    return peaks[(peaks > moving[0]) & (peaks < moving[-1])]


def time_aligned_error(t: np.ndarray, pen: np.ndarray, teach_t: np.ndarray, teach_pen: np.ndarray) -> np.ndarray:
    """Distance (n,) [m] to the teaching position at the same normalized time."""
    tau = (t - t[0]) / (t[-1] - t[0]) * (teach_t[-1] - teach_t[0]) + teach_t[0]
    ref = interp_columns(tau, teach_t, teach_pen)
    return np.linalg.norm(pen - ref, axis=1)


def shape_error(pen: np.ndarray, teach_pen: np.ndarray) -> np.ndarray:
    """Distance (n,) [m] from each point to the nearest point of the teaching polyline."""
    a, b = teach_pen[:-1], teach_pen[1:]
    ab = b - a
    length2 = np.maximum((ab**2).sum(axis=1), 1e-30)
    s = np.clip(((pen[:, None, :] - a[None]) * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    nearest = a[None] + s[..., None] * ab[None]
    return np.linalg.norm(pen[:, None, :] - nearest, axis=2).min(axis=1)


def normalized_profile(t: np.ndarray, pen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 3: (time / duration, speed / peak speed)."""
    speed = tangential_speed(t, pen)
    return (t - t[0]) / (t[-1] - t[0]), speed / speed.max()


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """A pen recording: t (n,) [s], pen (n, 2) [m], and its name."""

    t: np.ndarray
    pen: np.ndarray
    name: str


def load_recording(path: str | Path) -> Recording:
    """A CSV of ``t,x,y`` (metres, seconds; one header line allowed), checked."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"recording not found: {path}")
    lines = path.read_text().splitlines()
    skip = 0
    if lines:
        try:
            [float(v) for v in lines[0].split(",")]
        except ValueError:
            skip = 1
    try:
        data = np.genfromtxt(path, delimiter=",", skip_header=skip, ndmin=2)
    except ValueError as exc:
        raise InvalidInput(f"{path}: not a CSV of t,x,y: {exc}") from None
    if data.ndim != 2 or data.shape[1] != 3:
        raise InvalidInput(f"{path}: expected 3 columns t,x,y, got shape {data.shape}")
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise InvalidInput(f"{path}: NaN gap at rows {rows[0]}..{rows[-1]} ({len(rows)} rows); fill or cut it first")
    t = data[:, 0]
    dt = np.diff(t)
    if np.any(dt == 0):
        i = int(np.flatnonzero(dt == 0)[0])
        raise InvalidInput(f"{path}: duplicate time stamp {t[i]} at rows {i} and {i + 1}")
    if np.any(dt < 0):
        i = int(np.flatnonzero(dt < 0)[0])
        raise InvalidInput(f"{path}: time stamps go back at row {i + 1}: {t[i + 1]} after {t[i]}")
    return Recording(t=t, pen=data[:, 1:], name=path.name)


@dataclasses.dataclass(frozen=True)
class TrialAnalysis:
    """Numbers of one analysed trial (errors in mm)."""

    name: str
    duration_s: float
    minima: int
    time_aligned_error_mm: float
    shape_error_mm: float


def analyze(rec: Recording, teach_t: np.ndarray, teach_pen: np.ndarray, cutoff: float = CUTOFF_HZ):
    """Filter a recording and measure it: returns (TrialAnalysis, filtered pen (n, 2), minima indices)."""
    fs = 1.0 / np.median(np.diff(rec.t))
    pen = zero_phase_lowpass(rec.pen, fs, cutoff)
    minima = speed_minima(rec.t, pen)
    result = TrialAnalysis(
        name=rec.name,
        duration_s=float(rec.t[-1] - rec.t[0]),
        minima=int(len(minima)),
        time_aligned_error_mm=float(time_aligned_error(rec.t, pen, teach_t, teach_pen).mean() * 1e3),
        shape_error_mm=float(shape_error(pen, teach_pen).mean() * 1e3),
    )
    return result, pen, minima


def min_jerk_strokes(
    displacements: np.ndarray, duration: float, onset_step: float, fs: float = 250.0, noise_m: float = 0.0,
    rng: np.random.Generator | None = None, rest: float = 0.3,
) -> Recording:
    """A synthetic recording: a sum of minimum-jerk strokes (Flash & Henis superposition).

    Stroke i moves the pen by ``displacements[i]`` (s, 2) [m] over ``duration`` s,
    starting at ``rest + i * onset_step`` s, with the pen at rest for ``rest`` s
    before and after; ``noise_m`` adds white position noise drawn from ``rng``.
    """
    displacements = np.asarray(displacements, dtype=float)
    total = (len(displacements) - 1) * onset_step + duration + 2 * rest
    t = np.arange(0.0, total + 0.5 / fs, 1.0 / fs)
    pen = np.zeros((len(t), 2))
    for i, d in enumerate(displacements):
        s = np.clip((t - rest - i * onset_step) / duration, 0.0, 1.0)
        pen += np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, d)
    if noise_m:
        if rng is None:
            raise InvalidInput("noise needs a numpy.random.Generator for reproducibility")
        pen = pen + rng.normal(0.0, noise_m, pen.shape)
    return Recording(t=t, pen=pen, name="synthetic")
