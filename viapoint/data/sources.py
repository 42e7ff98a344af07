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
from pathlib import Path

import numpy as np

from viapoint.data import lasa
from viapoint.data.letters import AUTO, check_reachable, letter
from viapoint.data.trajectory import BOX, SAMPLE_DT, Trajectory, load_recording, place, resample
from viapoint.errors import InvalidInput

RECORDING_SUFFIXES = (".csv", ".npy")


def is_recording(source: str) -> bool:
    return Path(source).suffix.lower() in RECORDING_SUFFIXES


def source_label(source: str) -> str:
    """The name a run gets from its teaching source: a recording's file stem, else the source with ":" as "-",
    made one safe path component (:func:`viapoint.io.safe_component`), so a run folder named after a source
    never leaves the folder it is made in."""
    from viapoint.io import safe_component

    text = Path(source).stem if is_recording(source) else str(source).replace(":", "-")
    return safe_component(text, fallback="source")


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
    if not isinstance(source, str) or not source:
        raise InvalidInput(f"teaching source must be a non-empty string, got {source!r}")
    if not (source.startswith("lasa:") or is_recording(source)):
        if size is None:
            raise InvalidInput("letters have no own size: give size=(width, height)")
        return letter(source, arm, size=size, duration=duration, sample_dt=sample_dt)
    if source.startswith("lasa:"):
        raw = lasa.demonstration(*_lasa_spec(source))
    else:
        raw = load_recording(source, duration=duration)
    if duration is not None:
        if not (isinstance(duration, (int, float)) and np.isfinite(duration) and duration > 0):
            raise InvalidInput(f"duration must be a positive number of seconds, got {duration!r}")
        raw = dataclasses.replace(raw, t=(raw.t - raw.t[0]) * duration / raw.duration)
    traj = resample(raw, sample_dt)
    if size is not None:
        traj = place(traj, arm.home_pen, BOX if size == AUTO else size)
    return check_reachable(traj, arm)


def _lasa_spec(source: str) -> tuple[str, int]:
    parts = source.split(":")
    if len(parts) not in (2, 3) or not parts[1]:
        raise InvalidInput(f"a LASA source is lasa:SHAPE or lasa:SHAPE:DEMO, got {source!r}")
    if len(parts) == 2:
        return parts[1], 0
    try:
        return parts[1], int(parts[2])
    except ValueError:
        raise InvalidInput(f"LASA demonstration must be an integer from 0 to {lasa.DEMOS - 1}, got {parts[2]!r}") from None
