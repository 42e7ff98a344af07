"""Movement analysis of recorded or simulated pen data (the paper's section 2).

Zero-phase Butterworth low-pass, tangential speed, speed minima with a
prominence threshold, time-aligned and shape-based position error, and
normalized time/speed profiles (Fig. 3).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from viapoint.data.trajectory import MAX_GAP_STEPS, Trajectory
from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns

#: Default low-pass cut-off [Hz] and order (the paper: 4th order at 10 Hz, 250 Hz data).
CUTOFF_HZ = 10.0
ORDER = 4
#: A speed minimum counts when its prominence is at least this fraction of the peak speed.
MIN_PROMINENCE = 0.05
#: The movement spans the samples faster than this fraction of the peak speed.
MOVING_FRACTION = 0.1
#: Below this peak speed [m/s] the pen is at rest: the speed is noise and has no minima to count
#: (handwriting moves at 50-300 mm/s; a resting pen's tablet noise, low-passed, is about 1 mm/s).
MIN_MOVING_SPEED = 0.005
#: Above this peak speed [m/s] a recording is not of a hand: handwriting peaks under about 0.5 m/s and the
#: fastest arm movements under about 5 m/s. Positions in millimetres read as metres go a thousand times faster.
MAX_PEN_SPEED = 10.0
#: Longest signal :func:`prominent_peaks` searches in numpy (longer ones go to scipy.signal).
NUMPY_PEAKS_MAX = 20_000
#: Points of one chunk of :func:`shape_error` (bounds its working memory to a few tens of MB).
SHAPE_ERROR_CHUNK = 65_536
#: Largest deviation of a time step from the median step, as a fraction of it, for which a recording is
#: filtered as sampled evenly; past it (a tablet's jitter, or time stamps rounded to fewer digits than
#: the rate needs), it is filtered on an even grid of its median step and taken back to its own time stamps.
JITTER_FRACTION = 1e-3


def check_cutoff(cutoff, fs: float | None = None) -> float:
    """``cutoff`` [Hz] if it is a number from MIN_CUTOFF_HZ to below the Nyquist frequency of rate ``fs``
    (when given); raises InvalidInput naming both bounds."""
    from viapoint.limits import MIN_CUTOFF_HZ, limit_text

    nyquist = "" if fs is None else f" and below the Nyquist frequency {fs / 2:g} Hz"
    if (
        isinstance(cutoff, bool)
        or not isinstance(cutoff, (int, float, np.integer, np.floating))
        or not (cutoff >= MIN_CUTOFF_HZ and (fs is None or cutoff < fs / 2))
    ):
        raise InvalidInput(f"cut-off {cutoff!r} Hz must be at least {limit_text('MIN_CUTOFF_HZ')}{nyquist}")
    return float(cutoff)


def zero_phase_lowpass(x: np.ndarray, fs: float, cutoff: float = CUTOFF_HZ, order: int = ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 whose -3 dB point is ``cutoff``.

    Forward-backward filtering squares the magnitude response, so the design
    frequency is moved up until the squared response is -3 dB at ``cutoff``
    (computed in the bilinear transform's pre-warped frequency).

    Parameters
    ----------
    x : (n, ...) samples at rate ``fs`` [Hz].
    """
    if not (fs > 0 and np.isfinite(fs)):
        raise InvalidInput(f"sampling rate {fs!r} Hz must be positive and finite")
    check_cutoff(cutoff, fs)
    from scipy.signal import butter, sosfiltfilt  # scipy.signal takes about a second to import

    x = np.asarray(x, dtype=float)
    warped = np.tan(np.pi * cutoff / fs) / (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    design = np.arctan(warped) * fs / np.pi
    if design >= fs / 2:
        raise InvalidInput(f"cut-off {cutoff} Hz is too close to the Nyquist frequency {fs / 2} Hz")
    # Second-order sections: the transfer-function form loses its precision, and the filter its
    # stability, once the cut-off is a small fraction of the rate (below about 1e-4 of it).
    sos = butter(order, design, fs=fs, output="sos")
    padlen = 3 * (order + 1)
    if len(x) <= padlen:
        raise InvalidInput(f"{len(x)} samples are too few for the order-{order} filter; it needs more than {padlen}")
    # Even extension: no artificial slope at a noisy first or last sample.
    return sosfiltfilt(sos, x, axis=0, padtype="even", padlen=min(len(x) - 1, 3 * padlen))


def tangential_speed(t: np.ndarray, pen: np.ndarray) -> np.ndarray:
    """Speed (n,) [m/s] of a pen path (n, 2) sampled at times t (n,)."""
    return np.linalg.norm(np.gradient(pen, t, axis=0), axis=1)


def speed_minima(t: np.ndarray, pen: np.ndarray, prominence: float = MIN_PROMINENCE) -> np.ndarray:
    """Indices of tangential-speed minima with prominence >= ``prominence`` x peak speed.

    Only minima inside the movement count: from the first to the last sample
    above ``MOVING_FRACTION`` of the peak speed, so that noise while the pen
    rests before and after the movement is not taken for via-points. A pen
    that never reaches ``MIN_MOVING_SPEED`` does not move and has none.
    """
    speed = tangential_speed(t, pen)
    if not speed.max() >= MIN_MOVING_SPEED:
        return np.zeros(0, dtype=int)
    peaks = prominent_peaks(-speed, prominence * speed.max())
    moving = np.flatnonzero(speed > MOVING_FRACTION * speed.max())
    return peaks[(peaks > moving[0]) & (peaks < moving[-1])]


def prominent_peaks(x: np.ndarray, min_prominence: float) -> np.ndarray:
    """Indices of the local maxima of ``x`` (n,) whose prominence is at least ``min_prominence``.

    The same peaks as ``scipy.signal.find_peaks(x, prominence=min_prominence)``
    (a flat peak is its middle sample; the end samples are never peaks). Up to
    ``NUMPY_PEAKS_MAX`` samples (a simulated movement) in numpy, because
    importing scipy.signal costs about a second per process; longer signals
    (recordings) go to scipy, since the search below is quadratic in the worst case.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise InvalidInput(f"peaks are found in a 1-D signal, got shape {x.shape}")
    n = len(x)
    if n > NUMPY_PEAKS_MAX:
        from scipy.signal import find_peaks

        return find_peaks(x, prominence=min_prominence)[0]
    peaks = _local_maxima(x)
    kept = []
    for peak in peaks:
        # A peak's base on each side: the lowest sample before x first rises above the peak.
        higher = np.flatnonzero(~(x[:peak] <= x[peak]))  # written so that NaN stops the search, as in scipy
        left = x[(higher[-1] + 1 if len(higher) else 0) : peak + 1].min()
        higher = np.flatnonzero(~(x[peak + 1 :] <= x[peak]))
        right = x[peak : (peak + 1 + higher[0] if len(higher) else n)].min()
        if x[peak] - max(left, right) >= min_prominence:
            kept.append(peak)
    return np.asarray(kept, dtype=int)


def _local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the samples of ``x`` (n,) higher than both neighbours, a flat top counted once at its middle.

    Runs of equal samples are compared with the runs beside them; a run at
    either end is never a maximum, and NaN, equal to nothing, is a run of its own.
    """
    n = len(x)
    if n < 3:
        return np.zeros(0, dtype=int)
    first = np.flatnonzero(np.concatenate(([True], ~(x[1:] == x[:-1]))))  # where each run of equal samples begins
    last = np.append(first[1:] - 1, n - 1)
    value = x[first]
    inner = np.flatnonzero((value[1:-1] > value[:-2]) & (value[1:-1] > value[2:])) + 1
    return (first[inner] + last[inner]) // 2


def time_aligned_error(t: np.ndarray, pen: np.ndarray, teach_t: np.ndarray, teach_pen: np.ndarray) -> np.ndarray:
    """Distance (n,) [m] to the teaching position at the same normalized time."""
    tau = (t - t[0]) / (t[-1] - t[0]) * (teach_t[-1] - teach_t[0]) + teach_t[0]
    ref = interp_columns(tau, teach_t, teach_pen)
    return np.linalg.norm(pen - ref, axis=1)


def shape_error(pen: np.ndarray, teach_pen: np.ndarray) -> np.ndarray:
    """Distance (n,) [m] from each point to the nearest point of the teaching polyline (exact).

    Long segments are split (which leaves the polyline as it is) so that no
    piece is much longer than the typical one. The nearest piece's midpoint
    then lies within ``d0 + h`` of a point, where ``d0`` is the distance to
    the nearest midpoint and ``h`` the longest half-length, so a KD-tree's
    k nearest midpoints hold it once the k-th is farther; k doubles for the
    points where it is not. Points go in chunks, so memory stays bounded.
    """
    from scipy.spatial import cKDTree

    pen, teach_pen = np.asarray(pen, dtype=float), np.asarray(teach_pen, dtype=float)
    if len(teach_pen) == 1:
        return np.linalg.norm(pen - teach_pen[0], axis=1)
    a, ab = _split_segments(teach_pen[:-1], np.diff(teach_pen, axis=0))
    length2 = np.maximum((ab**2).sum(axis=1), 1e-30)
    half = 0.5 * float(np.sqrt(length2.max()))
    tree = cKDTree(a + 0.5 * ab)
    out = np.empty(len(pen))
    for i in range(0, len(pen), SHAPE_ERROR_CHUNK):
        p = pen[i : i + SHAPE_ERROR_CHUNK]
        todo = np.arange(len(p))
        k = min(8, len(a))
        while len(todo):
            d, idx = tree.query(p[todo], k=k)
            d, idx = d.reshape(len(todo), k), idx.reshape(len(todo), k)
            q = p[todo, None, :]
            s = np.clip(((q - a[idx]) * ab[idx]).sum(axis=2) / length2[idx], 0.0, 1.0)
            out[i + todo] = np.linalg.norm(q - (a[idx] + s[..., None] * ab[idx]), axis=2).min(axis=1)
            if k == len(a):
                break
            todo = todo[d[:, -1] <= d[:, 0] + half]  # the nearest piece may lie beyond the k-th midpoint
            k = min(2 * k, len(a))
    return out


def _split_segments(a: np.ndarray, ab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segments ``a + s ab`` (s in [0, 1]) cut into pieces no longer than the median segment
    (or than 1/10 of the mean when that would make over 10 pieces per segment)."""
    length = np.linalg.norm(ab, axis=1)
    positive = length[length > 0]
    if not len(positive):
        return a, ab
    piece = max(float(np.median(positive)), float(length.sum()) / (10 * len(length)))
    parts = np.maximum(1, np.ceil(length / piece)).astype(int)
    seg = np.repeat(np.arange(len(a)), parts)
    first = np.cumsum(parts) - parts
    j = np.arange(len(seg)) - np.repeat(first, parts)
    step = ab[seg] / parts[seg, None]
    return a[seg] + j[:, None] * step, step


def normalized_profile(t: np.ndarray, pen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 3: (time / duration, speed / peak speed)."""
    speed = tangential_speed(t, pen)
    return (t - t[0]) / (t[-1] - t[0]), speed / speed.max()


@dataclasses.dataclass(frozen=True)
class TrialAnalysis:
    """Numbers of one analysed trial (errors in mm, None without a teaching trajectory)."""

    name: str
    duration_s: float
    minima: int
    peak_speed_m_s: float
    time_aligned_error_mm: float | None
    shape_error_mm: float | None


def analyze(rec: Trajectory, teaching: Trajectory | None = None, cutoff: float = CUTOFF_HZ):
    """Filter a recording and measure it: returns (TrialAnalysis, filtered pen (n, 2), minima indices).

    With ``teaching`` the recording is also compared with it, time-aligned and by shape.
    """
    if len(rec.t) < 2:
        raise InvalidInput(
            f"{rec.name}: {len(rec.t)} sample{'' if len(rec.t) == 1 else 's'}; a recording needs at least 2"
        )
    step = float(np.median(np.diff(rec.t)))
    if not step > 0:
        raise InvalidInput(f"{rec.name}: the time stamps must increase, got a median step of {step!r} s")
    even = np.abs(np.diff(rec.t) - step).max() <= JITTER_FRACTION * step
    # The filter assumes even samples; uneven ones are filtered on an even grid and taken back.
    grid_samples = (rec.t[-1] - rec.t[0]) / step + 1  # a float: bounded before it is allocated
    if not even and grid_samples > MAX_GAP_STEPS * len(rec.t):
        raise InvalidInput(
            f"{rec.name}: its median time step {step:.3g} s is under a tenth of its mean step; "
            "the samples are too uneven to filter"
        )
    grid = rec.t if even else np.linspace(rec.t[0], rec.t[-1], int(round(grid_samples)))
    try:
        fs = 1.0 / step if even else (len(grid) - 1) / (grid[-1] - grid[0])
        pen = zero_phase_lowpass(rec.pen if even else interp_columns(grid, rec.t, rec.pen), fs, cutoff)
    except InvalidInput as exc:
        # A cut-off over the Nyquist frequency of a rate of a few hertz: time stamps in milliseconds read as
        # seconds, or an x,y recording given too long a duration.
        slow = 1.0 / step <= 2 * cutoff
        hint = (
            f"; the samples are {step:g} s apart: are the time stamps in milliseconds (or the duration of x,y "
            "data too long)?"
            if slow
            else ""
        )
        raise InvalidInput(f"{rec.name}: {exc}{hint}") from None
    if not even:
        pen = interp_columns(rec.t, grid, pen)
    if not np.isfinite(pen).all():
        raise InvalidInput(
            f"{rec.name}: the filtered pen is not finite (values too large, up to {np.abs(rec.pen).max():.3g})"
        )
    if rec.t[-1] - rec.t[0] < 1.0 / cutoff:  # the low-pass would flatten the whole movement
        raise InvalidInput(
            f"{rec.name}: {rec.t[-1] - rec.t[0]:.3g} s is shorter than one period of the {cutoff:g} Hz cut-off, "
            "which would flatten the movement; give a higher --cutoff (or the duration of x,y data)"
        )
    peak = float(tangential_speed(rec.t, pen).max())
    if peak > MAX_PEN_SPEED:
        raise InvalidInput(
            f"{rec.name}: the pen's peak speed is {peak:.4g} m/s (low-passed at {cutoff:g} Hz), over the "
            f"{MAX_PEN_SPEED:g} m/s of any hand movement; recordings are in metres and seconds: are the positions "
            "in millimetres?"
        )
    minima = speed_minima(rec.t, pen)
    aligned = shape = None
    if teaching is not None:
        aligned = float(time_aligned_error(rec.t, pen, teaching.t, teaching.pen).mean() * 1e3)
        shape = float(shape_error(pen, teaching.pen).mean() * 1e3)
    result = TrialAnalysis(
        name=rec.name,
        duration_s=float(rec.t[-1] - rec.t[0]),
        minima=int(len(minima)),
        peak_speed_m_s=peak,
        time_aligned_error_mm=aligned,
        shape_error_mm=shape,
    )
    return result, pen, minima
