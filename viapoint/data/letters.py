"""Teaching trajectories of Hershey cursive letters and words, timed and placed.

Each pen-down stroke of the glyphs is smoothed by a cubic smoothing spline, kept
within :data:`MAX_STRAY` of the glyph, and timed along its path by the two-thirds
power law (speed proportional to curvature^(-1/3)). By default every text is written at one letter size, the
default 'a''s (130 mm wide, 76 mm tall: the paper's teaching pattern), so a
word is as wide as its letters need; a text that would leave the arm's
workspace at that size is written smaller, down to :data:`MIN_LETTER_HEIGHT`,
and refused below it. A given box instead scales the text uniformly into it.
The text is centred on the arm's writing centre (the pen at ``home``).
Strokes are joined by straight pen-up transits; a space is a pen lift over
the font's word gap. Unless a duration is given, the pen-down time
follows the path length at :data:`PEN_SPEED`, the mean speed of the default
'a', and samples are :data:`~viapoint.data.trajectory.SAMPLE_DT` apart, so
longer texts get more samples.
"""

from __future__ import annotations

import functools

import numpy as np

from viapoint.data.trajectory import BOX, SAMPLE_DT, Trajectory, fit_scale
from viapoint.errors import InvalidInput, Unreachable
from viapoint.interp import interp_columns
from viapoint.limits import MAX_TEACHING_SAMPLES, MIN_TEACHING_SAMPLES, check_at_most, limit_text

FONT = "scripts"
#: Points along each stroke's spline from which the samples are interpolated.
DENSE_POINTS = 2600
#: Mean pen-down speed [m/s]: the default 'a' (130 mm wide, a 0.387 m path) written in 2.58 s.
PEN_SPEED = 0.15
#: Curvature floor [1/m] so nearly straight parts do not get infinite speed.
MIN_CURVATURE = 5.0
#: Path length [m] over which the pen speeds up from rest and slows to rest.
RAMP_LENGTH = 0.015
#: Spline smoothing per glyph point, in squared font units.
SMOOTHING = 0.15
#: Farthest [font units] a smoothed stroke may stray from its glyph polyline (the font's x-height is 9).
#: The spline rounds the font's corners by up to 0.96 units over the 26 letters; after a sharp turn
#: into a long straight segment (the descenders of 'p' and 'j', the stems of 'd' and 't') it can swing
#: out by 3-33 units, which once made 'jumps' twice as tall as its glyphs.
MAX_STRAY = 1.0
#: Fits of one stroke at most while segments are split (each split halves a straying segment).
MAX_REFITS = 8
#: Largest gap [font units] between glyph strokes that still counts as joined (bridged by the spline).
JOIN_GAP = 4.0
#: Shortest pen-up transit [s] between strokes.
MIN_TRANSIT = 0.2
#: Smallest letter height [m] a text is shrunk to so that it fits the workspace: a third of the default
#: 'a''s 76 mm, where a letter still spans about 40 samples of 20 ms at the default pen speed.
MIN_LETTER_HEIGHT = 0.025
#: Smallest letter height [m] a given box may scale text to: about 17 samples of 20 ms per letter at the
#: default pen speed, the least that leaves a stroke's shape to its via-points.
MIN_BOX_LETTER_HEIGHT = 0.010
#: The size word of the default placement: every text at the default 'a''s letter size.
AUTO = "auto"


@functools.cache
def _font():
    from HersheyFonts import HersheyFonts

    font = HersheyFonts()
    font.load_default_font(FONT)
    return font


@functools.cache
def writable_characters() -> frozenset[str]:
    """The characters the font writes: those with a glyph of pen strokes, and the space (a word gap)."""
    font = _font()
    return frozenset(ch for ch in font.all_glyphs if ch == " " or list(font.strokes_for_text(ch)))


def check_text(text) -> None:
    """Raise InvalidInput, naming the character, unless the font writes every character of ``text``
    and at least one of them is not a space."""
    if not isinstance(text, str) or not text:
        raise InvalidInput("letter text is empty")
    check_at_most(len(text), "MAX_LETTER_CHARS", "letter text: a length of")
    for ch in text:
        if ch not in writable_characters():
            raise InvalidInput(f"the Hershey {FONT!r} font has no glyph for {ch!r}")
    if not text.strip(" "):
        raise InvalidInput(f"letter text {text!r} has no writable glyph, only spaces")


def glyph_strokes(text: str) -> list[np.ndarray]:
    """The Hershey ``scripts`` pen-down strokes of ``text``: polylines (n, 2), y up, in font units.

    Consecutive glyph strokes whose ends lie within ``JOIN_GAP`` font units
    are one stroke (the spline smooths the bridge); a larger gap is a pen lift.
    """
    check_text(text)
    font = _font()
    strokes: list[np.ndarray] = []
    for s in font.strokes_for_text(text):
        s = np.array(list(s), dtype=float)
        if strokes and np.linalg.norm(s[0] - strokes[-1][-1]) <= JOIN_GAP:
            gap = np.linalg.norm(s[0] - strokes[-1][-1])
            strokes[-1] = np.vstack([strokes[-1], s[1:] if gap == 0 else s])
        else:
            strokes.append(s)
    out = []
    for path in strokes:
        path[:, 1] *= -1.0  # the font's y points down
        keep = np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]
        out.append(path[keep])
    return out


def glyph_polyline(text: str) -> np.ndarray:
    """The polyline (n, 2) of a text written without lifting the pen; raises naming the lift otherwise."""
    strokes = glyph_strokes(text)
    if len(strokes) > 1:
        raise InvalidInput(f"{text!r} lifts the pen: it has {len(strokes)} strokes")
    return strokes[0]


def _smooth(poly: np.ndarray) -> np.ndarray:
    """``DENSE_POINTS`` points (n, 2) along the smoothing spline of a stroke polyline, within
    :data:`MAX_STRAY` of the polyline: a segment the spline strays from gets its midpoint, and the
    spline is fitted again."""
    k = min(3, len(poly) - 1)
    if k < 1:
        return np.repeat(poly[:1], DENSE_POINTS, axis=0)
    from scipy.interpolate import splev, splprep  # scipy.interpolate adds 0.4 s to every import of viapoint

    u_dense = np.linspace(0, 1, DENSE_POINTS)
    for _ in range(MAX_REFITS):
        tck, u = splprep(poly.T, s=SMOOTHING * len(poly) if k == 3 else 0.0, k=k)
        dense = np.array(splev(u_dense, tck)).T
        distance = _distance_to_polyline(dense, poly)
        stray = distance > MAX_STRAY
        if not stray.any():
            return dense
        split = np.unique(np.clip(np.searchsorted(u, u_dense[stray], side="right") - 1, 0, len(poly) - 2))
        poly = np.insert(poly, split + 1, 0.5 * (poly[split] + poly[split + 1]), axis=0)
    raise InvalidInput(  # no glyph of the font gets here (tests/test_letters.py tries every one)
        f"the glyph stroke from {poly[0].tolist()} strays {distance.max():.2f} font units from its polyline "
        f"after {MAX_REFITS} fits (MAX_REFITS), over MAX_STRAY = {MAX_STRAY}"
    )


def _distance_to_polyline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (n,) of each of ``points`` (n, 2) to the nearest segment of ``poly`` (m, 2)."""
    a, ab = poly[:-1], np.diff(poly, axis=0)
    along = np.einsum("nmd,md->nm", points[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(axis=1), 1e-300)
    nearest = a[None] + np.clip(along, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


@functools.cache
def _font_a_extent() -> tuple[float, float]:
    """(width, height) [font units] of the font's 'a', which sets the size every text is measured by."""
    width, height = np.ptp(_smooth(glyph_strokes("a")[0]), axis=0)
    return float(width), float(height)


def _font_letter_height() -> float:
    """Height [font units] of the font's 'a', the letter height every text's size is measured by."""
    return _font_a_extent()[1]


def default_scale() -> float:
    """Metres per font unit of the default placement: the 'a' fitted into :data:`BOX`."""
    return fit_scale(np.array(_font_a_extent()), BOX)


def _workspace_scale(offsets: np.ndarray, centre: np.ndarray, outer: float) -> float:
    """The largest scale s at which every ``centre + s * offsets`` (n, 2) lies within radius ``outer``."""
    b = offsets @ centre
    a = np.einsum("ij,ij->i", offsets, offsets)
    c = float(centre @ centre) - outer**2  # < 0: the centre itself is inside
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.where(a > 0, (-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a, np.inf)
    return float(roots.min())


def _power_law_clock(curve: np.ndarray) -> np.ndarray:
    """Cumulative time (n,) along a dense curve (n, 2) [m] at speed kappa^(-1/3), in the law's own units."""
    d1 = np.gradient(curve, axis=0)
    d2 = np.gradient(d1, axis=0)
    ds = np.linalg.norm(d1, axis=1)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(ds, 1e-15) ** 3
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    to_end = np.minimum(s, s[-1] - s)
    ramp = np.clip(np.sin(0.5 * np.pi * np.minimum(to_end / RAMP_LENGTH, 1.0)), 0.15, 1.0)
    speed = np.maximum(kappa, MIN_CURVATURE) ** (-1.0 / 3.0) * ramp
    seg = np.diff(s) / (0.5 * (speed[1:] + speed[:-1]))
    return np.concatenate([[0.0], np.cumsum(seg)])


def _samples(duration: float, sample_dt: float) -> int:
    return max(2, int(round(duration / sample_dt)) + 1)


def _check_samples(text: str, duration: float, least_share: float, sample_dt: float) -> None:
    """Raise InvalidInput, before sampling, if the stroke of ``least_share`` of the pen-down time would get
    under MIN_TEACHING_SAMPLES samples, or the letter over MAX_TEACHING_SAMPLES."""
    least = (MIN_TEACHING_SAMPLES - 1) * sample_dt / least_share
    if duration < least * (1 - 1e-9):
        raise InvalidInput(
            f"duration {duration:g} s is too short for {text!r}: its shortest stroke needs at least "
            f"{limit_text('MIN_TEACHING_SAMPLES')} {sample_dt:g} s apart; give at least {least:.3g} s"
        )
    if duration / sample_dt + 1 > MAX_TEACHING_SAMPLES:
        raise InvalidInput(
            f"{text!r} over {duration:g} s makes {duration / sample_dt + 1:.4g} samples "
            f"{sample_dt:g} s apart, over the limit of {limit_text('MAX_TEACHING_SAMPLES')}"
        )


def letter(
    text: str = "a",
    arm=None,
    size: tuple[float, float] | str = AUTO,
    duration: float | None = None,
    sample_dt: float = SAMPLE_DT,
    centre: np.ndarray | None = None,
) -> Trajectory:
    """The teaching trajectory of a Hershey cursive letter or word.

    Args:
        text: letters of the ``scripts`` font ("a" by default); pen lifts
            become pen-up transits between strokes.
        arm: gives the centre (its home pen position) and the reach check.
        size: (width, height) [m] of the box the text is scaled into, aspect
            kept, or "auto": the default 'a''s letter size, smaller only
            where the text would leave the arm's workspace (see the module).
        duration: pen-down writing time [s]; default path length / ``PEN_SPEED``.
        sample_dt: time between samples [s].
        centre: (2,) centre of the bounding box [m]; default the arm's home pen.

    Raises:
        InvalidInput: unknown glyph, empty text, bad size or duration.
        Unreachable: a sample falls outside the arm's workspace at this size,
            or an "auto" text fits it only below :data:`MIN_LETTER_HEIGHT`.
    """
    if not (isinstance(sample_dt, (int, float)) and np.isfinite(sample_dt) and sample_dt > 0):
        raise InvalidInput(f"sample_dt must be a positive number of seconds, got {sample_dt!r}")
    if duration is not None and not (
        isinstance(duration, (int, float)) and not isinstance(duration, bool) and np.isfinite(duration) and duration > 0
    ):
        raise InvalidInput(f"duration must be a positive number of seconds, got {duration!r}")
    dense = [_smooth(p) for p in glyph_strokes(text)]
    lo, hi = np.vstack(dense).min(axis=0), np.vstack(dense).max(axis=0)
    if centre is None:
        centre = arm.home_pen if arm is not None else np.zeros(2)
    centre = np.asarray(centre, dtype=float)
    if isinstance(size, str):
        if size != AUTO:
            raise InvalidInput(f"size must be (width, height) in metres or {AUTO!r}, got {size!r}")
        scale = _auto_scale(text, np.vstack(dense) - 0.5 * (lo + hi), centre, arm)
    else:
        scale = fit_scale(hi - lo, size)
        height = _font_letter_height() * scale
        if height < MIN_BOX_LETTER_HEIGHT:
            raise InvalidInput(
                f"size {size[0] * 1e3:g} x {size[1] * 1e3:g} mm is too small for {text!r}: its letters would be "
                f"{height * 1e3:.1f} mm tall, below the smallest letter height of {MIN_BOX_LETTER_HEIGHT * 1e3:g} mm "
                f"(MIN_BOX_LETTER_HEIGHT); give a larger --size, or leave it out for the default letter size"
            )
    dense = [(d - 0.5 * (lo + hi)) * scale + centre for d in dense]
    if duration is None:
        duration = sum(float(np.linalg.norm(np.diff(d, axis=0), axis=1).sum()) for d in dense) / PEN_SPEED
    # Each stroke gets the share of the pen-down time that one power law gives it.
    clocks = [_power_law_clock(d) for d in dense]
    total = sum(c[-1] for c in clocks)
    _check_samples(text, duration, min(c[-1] for c in clocks) / total, sample_dt)
    times: list[np.ndarray] = []
    pens: list[np.ndarray] = []
    strokes: list[list[int]] = []
    for i, (d, clock) in enumerate(zip(dense, clocks)):
        K = _samples(duration * clock[-1] / total, sample_dt)
        t_dense = clock * ((K - 1) * sample_dt) / clock[-1]
        tk = np.linspace(t_dense[0], t_dense[-1], K)
        pen = interp_columns(tk, t_dense, d)
        offset = 0.0
        if i:
            transit = _transit(pens[-1][-1], pen[0], sample_dt)
            offset = times[-1][-1] + sample_dt
            times.append(offset + np.arange(len(transit)) * sample_dt)
            pens.append(transit)
            offset = times[-1][-1] + sample_dt if len(transit) else offset
        start = sum(len(p) for p in pens)
        strokes.append([start, start + K - 1])
        times.append(offset + tk - tk[0])
        pens.append(pen)
    traj = Trajectory(
        t=np.concatenate(times),
        pen=np.vstack(pens),
        name=text,
        strokes=np.array(strokes),
        font_letter_height=_font_letter_height() * scale,
    )
    try:
        return check_reachable(traj, arm)
    except Unreachable as exc:
        if isinstance(size, str):
            raise
        raise Unreachable(
            f"{exc}: at size {size[0] * 1e3:g} x {size[1] * 1e3:g} mm the text leaves the workspace; "
            "give a smaller --size, or leave it out for the default placement"
        ) from None


def _auto_scale(text: str, offsets: np.ndarray, centre: np.ndarray, arm) -> float:
    """The default placement's scale: the default 'a''s, or the largest that keeps ``text`` in the workspace."""
    scale = default_scale()
    if arm is None:
        return scale
    fits = _workspace_scale(offsets, centre, arm.reach[1]) * (1 - 1e-9)  # strictly inside after rounding
    if fits >= scale:
        return scale
    height, smallest = _font_letter_height() * fits, MIN_LETTER_HEIGHT
    if height < smallest:
        raise Unreachable(
            f"{text!r} fits the arm's workspace (reach {arm.reach[1]:.3f} m) only with letters {height * 1e3:.1f} mm "
            f"tall, below the smallest letter height of {smallest * 1e3:.0f} mm: learn it in shorter pieces, "
            f"or give a box with --size WxH"
        )
    return fits


def _transit(a: np.ndarray, b: np.ndarray, sample_dt: float) -> np.ndarray:
    """Interior samples (m, 2) of a pen-up straight move from ``a`` to ``b`` with a minimum-jerk profile."""
    duration = max(MIN_TRANSIT, float(np.linalg.norm(b - a)) / PEN_SPEED)
    s = np.linspace(0.0, 1.0, _samples(duration, sample_dt))[1:-1]
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5
    return a + np.outer(profile, b - a)


def check_reachable(traj: Trajectory, arm) -> Trajectory:
    """``traj`` if every sample is inside ``arm``'s workspace (with margin); raises naming the sample."""
    if arm is not None:
        try:
            arm.check_reachable(traj.pen, what="teaching sample")
        except InvalidInput as exc:
            raise type(exc)(f"{traj.name}: {exc}") from None
    return traj
