"""Turn a teaching source (a letter or word, a recording file, a LASA shape) into a placed teaching trajectory.

A source is a string:

* ``"a"``, ``"hello"``: Hershey ``scripts`` letters (:mod:`viapoint.data.letters`);
* ``"path/to/file.csv"`` or ``.npy``: a recording of ``t,x,y`` or ``x,y`` [s, m];
* ``"lasa:Sshape"`` or ``"lasa:Sshape:3"``: a LASA demonstration (0 to 6, default 0).

By default ("auto") text is written at the default 'a''s letter size
(:mod:`viapoint.data.letters`) and recordings are scaled uniformly into
:data:`~viapoint.data.trajectory.BOX`; a given box scales any source into it.
Every source is centred on the arm's writing centre and sampled every
``sample_dt``; recordings and LASA shapes keep their own timing unless a
duration is given.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from pathlib import Path

from viapoint.data import lasa
from viapoint.data.letters import AUTO, check_reachable, letter
from viapoint.data.trajectory import BOX, SAMPLE_DT, Trajectory, check_box, load_recording, place, resample
from viapoint.errors import InvalidInput
from viapoint.limits import MAX_TEACHING_SAMPLES, MIN_TEACHING_SAMPLES, check_at_most, limit_text, show

RECORDING_SUFFIXES = (".csv", ".npy")
LASA_PREFIX = "lasa:"
#: What makes a source a file path rather than text: a path separator, or a file extension at its end.
_PATH_LIKE = re.compile(r"[/\\]|\.[A-Za-z][A-Za-z0-9]{0,5}$")


def is_recording(source: str) -> bool:
    return Path(source).suffix.lower() in RECORDING_SUFFIXES


def source_label(source: str) -> str:
    """The name a run gets from its teaching source: a recording's file stem, else the source with ":" as "-",
    made one safe path component (:func:`viapoint.io.safe_component`), so a run folder named after a source
    never leaves the folder it is made in."""
    from viapoint.io import safe_component

    text = Path(source).stem if is_recording(source) else str(source).replace(":", "-")
    return safe_component(text, fallback="source")


def is_lasa(source: str) -> bool:
    """A LASA source, its prefix in any case ("lasa:", "LASA:")."""
    return source[: len(LASA_PREFIX)].lower() == LASA_PREFIX


def check_source(source) -> str:
    """``source`` as viapoint keeps it (the LASA prefix in lower case); raises InvalidInput for an empty
    or over-long source, or one that looks like a file path but is not a .csv or .npy recording.

    Refused rather than written as handwriting: ``rec.txt`` or ``data/run`` is a mistyped file, not text.
    """
    if not isinstance(source, str) or not source:
        raise InvalidInput(f"teaching source must be a non-empty string, got {source!r}")
    check_at_most(len(source), "MAX_STRING_CHARS", "teaching source: a length of")
    if is_lasa(source):
        return LASA_PREFIX + source[len(LASA_PREFIX) :]
    if is_recording(source):
        return source
    shown = repr(source) if len(source) <= 60 else repr(source[:60]) + "..."
    if _PATH_LIKE.search(source):
        if os.path.isdir(source):
            raise InvalidInput(
                f"{shown} is a folder, not a recording: a recording is a .csv or .npy file of t,x,y or x,y rows "
                "(for a LASA shape write lasa:SHAPE)"
            )
        raise InvalidInput(
            f"teaching source {shown} looks like a file path, but a recording is a .csv or .npy "
            f"file (for a LASA shape write lasa:SHAPE); letters and words hold no '/' and end in no "
            "file extension"
        )
    check_at_most(len(source), "MAX_LETTER_CHARS", f"letter text {shown}: a length of")
    return source


def check_timing(duration, sample_dt: float) -> None:
    """Raise InvalidInput unless ``duration`` [s] (None: the source's own) gives from MIN_TEACHING_SAMPLES
    to MAX_TEACHING_SAMPLES samples ``sample_dt`` [s] apart, within MAX_DURATION_S."""
    if isinstance(sample_dt, bool) or not (
        isinstance(sample_dt, (int, float)) and math.isfinite(sample_dt) and sample_dt > 0
    ):
        raise InvalidInput(f"sample_dt must be a positive number of seconds, got {sample_dt!r}")
    check_at_most(sample_dt, "MAX_DURATION_S", "sample_dt [s]")
    if duration is None:
        return
    if isinstance(duration, bool) or not (
        isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0
    ):
        raise InvalidInput(f"duration must be a positive number of seconds, got {duration!r}")
    check_at_most(duration, "MAX_DURATION_S", "duration [s]")
    least = (MIN_TEACHING_SAMPLES - 1) * sample_dt
    if duration < least * (1 - 1e-9):
        raise InvalidInput(
            f"duration {show(float(duration))} s is too short: a teaching trajectory needs at least "
            f"{limit_text('MIN_TEACHING_SAMPLES')} {sample_dt:g} s apart, {least:g} s"
        )
    samples = duration / sample_dt + 1
    if samples > MAX_TEACHING_SAMPLES:
        raise InvalidInput(
            f"duration {show(float(duration))} s with samples {sample_dt:g} s apart makes "
            f"{samples:.4g} teaching samples, over the limit of {limit_text('MAX_TEACHING_SAMPLES')}"
        )


def check_size_m(size) -> None:
    """Raise InvalidInput unless ``size`` is (width, height) [m] within MAX_SIZE_MM (None: native; "auto")."""
    if size is None or size == AUTO:
        return
    w, h = check_box(size)
    check_at_most(max(w, h) * 1e3, "MAX_SIZE_MM", "size: a side [mm] of")


def teaching_trajectory(
    source: str,
    arm,
    size: tuple[float, float] | str | None = AUTO,
    duration: float | None = None,
    sample_dt: float = SAMPLE_DT,
) -> Trajectory:
    """The teaching trajectory of ``source`` for ``arm``.

    Args:
        source: see the module docstring.
        arm: its home pen position is the centre; every sample is reach-checked.
        size: (width, height) box [m]; "auto" (see the module); ``None`` keeps
            a recording's own coordinates.
        duration: pen-down time [s]; default: letters follow their path
            length, recordings and LASA shapes keep their own clock.
        sample_dt: time between teaching samples [s].
    """
    source = check_source(source)
    check_timing(duration, sample_dt)
    check_size_m(size)
    if not (is_lasa(source) or is_recording(source)):
        if size is None:
            raise InvalidInput("letters have no own size: give size=(width, height)")
        return _within_samples(letter(source, arm, size=size, duration=duration, sample_dt=sample_dt))
    if is_lasa(source):
        raw = lasa.demonstration(*_lasa_spec(source))
    else:
        raw = load_recording(source, duration=duration)
    if duration is not None:
        raw = dataclasses.replace(raw, t=(raw.t - raw.t[0]) * duration / raw.duration)
    traj = resample(raw, sample_dt)
    if size is not None:
        # check_size_m refused every str but AUTO
        traj = place(traj, arm.home_pen, BOX if isinstance(size, str) else size)
    return check_reachable(traj, arm)


def _within_samples(traj: Trajectory) -> Trajectory:
    """``traj`` if its samples, pen-up transits included, are within MAX_TEACHING_SAMPLES (the learner's
    tables grow with them)."""
    if traj.K > MAX_TEACHING_SAMPLES:
        raise InvalidInput(
            f"{traj.name}: {traj.K} teaching samples with its pen-up transits, over the limit of "
            f"{limit_text('MAX_TEACHING_SAMPLES')}; give a shorter --duration or a smaller --size"
        )
    return traj


def _lasa_spec(source: str) -> tuple[str, int]:
    parts = source.split(":")
    if len(parts) not in (2, 3) or not parts[1]:
        raise InvalidInput(f"a LASA source is lasa:SHAPE or lasa:SHAPE:DEMO, got {source!r}")
    shape = parts[1]
    if shape not in lasa.shapes():  # a shape written in another case means the one it names
        same = [s for s in lasa.shapes() if s.lower() == shape.lower()]
        shape = same[0] if len(same) == 1 else shape
    if len(parts) == 2:
        return shape, 0
    try:
        return shape, int(parts[2])
    except ValueError:
        raise InvalidInput(
            f"LASA demonstration must be an integer from 0 to {lasa.DEMOS - 1}, got {parts[2]!r}"
        ) from None
