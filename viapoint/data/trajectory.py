"""Pen trajectories: the one type for teaching data and recordings, its loader, placement and resampling.

A :class:`Trajectory` is a sampled pen path with its time stamps and its
pen-down strokes. Letters, words, LASA demonstrations and user files all
become one; the learner needs it equally spaced in time (:func:`resample`),
placed in the arm's writing area (:func:`place`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import Path

import numpy as np

from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns
from viapoint.limits import (
    MAX_DURATION_S,
    MAX_RECORDING_ROWS,
    MAX_SIZE_MM,
    MAX_TEACHING_SAMPLES,
    MIN_TEACHING_SAMPLES,
    limit_text,
)
from viapoint.reader import check_size, npy_header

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
        font_letter_height: for text, the height of the font's 'a' at the
            text's scale [m]; None for recordings (see :attr:`letter_height`).
    """

    t: np.ndarray
    pen: np.ndarray
    name: str
    strokes: np.ndarray = None  # type: ignore[assignment]
    font_letter_height: float | None = None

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

    @property
    def letter_size(self) -> float:
        """The legibility rule's yardstick [m]: the smaller side of the pen-down samples' bounding box.

        For a word this is its height with ascenders, descenders and dots.
        """
        down = self.pen[self.pen_down]
        return float((down.max(axis=0) - down.min(axis=0)).min())

    @property
    def letter_height(self) -> float:
        """The height of one letter as written [m], the scale of the learner's stage thresholds:
        the font's 'a' at the text's scale for text, :attr:`letter_size` for recordings."""
        return self.letter_size if self.font_letter_height is None else float(self.font_letter_height)

    def path_length(self) -> float:
        """Pen-down path length [m]."""
        return float(sum(np.linalg.norm(np.diff(self.pen[a : b + 1], axis=0), axis=1).sum() for a, b in self.strokes))


#: A recording whose samples are this far apart or more [s] is slower than any pen tablet samples: its
#: time stamps are likely milliseconds read as seconds, which a refusal then asks about.
SLOW_STEP_S = 1.0
#: Largest magnitude a recording's value may have (metres, millimetres or pixels all fit; far enough
#: below float overflow that squares, speeds and filters stay finite).
MAX_ABS_VALUE = 1e6
#: A time step longer than this many median steps is a gap in the recording, not jitter.
MAX_GAP_STEPS = 10.0
#: The names a CSV header may give a recording's columns (any case, in any order), and their units:
#: a name may carry its unit, as in ``t [s]``, ``x (m)`` or ``y_m``; another unit is refused, not converted.
COLUMN_NAMES = {"t": "t", "time": "t", "x": "x", "y": "y"}
COLUMN_UNITS = {"t": "s", "x": "m", "y": "m"}
#: The spellings of those units a header may use.
UNIT_SPELLINGS = {
    "s": ("s", "sec", "secs", "second", "seconds"),
    "m": ("m", "metre", "metres", "meter", "meters"),
}
#: Said where a line holds a semicolon or a tab: a CSV of another separator reads as one odd column.
SEPARATOR_HINT = " (cells are separated by commas, with a decimal point)"
#: Byte-order marks of the text encodings a CSV may use (what spreadsheet programs export).
_BOMS = ((b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


def load_recording(path: str | Path, duration: float | None = None) -> Trajectory:
    """A pen recording from CSV (one header line allowed) or NPY: columns ``t,x,y`` or ``x,y``.

    Units are seconds and metres. ``x,y`` data need ``duration`` [s] and are
    taken as equally spaced in time. A CSV is UTF-8, or UTF-16 with a
    byte-order mark. Every value must be a finite number of magnitude at most
    ``MAX_ABS_VALUE``, there must be at least 2 samples, and the time stamps
    must increase strictly, with no step over ``MAX_GAP_STEPS`` median steps;
    errors name the line (CSV) or row (NPY) and the column, never the text in
    the file (a file that is not a recording, or a link to one, stays unread).
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(f"trajectory file not found: {path}")
    if path.suffix.lower() == ".npy":
        data, header = _read_npy(path), None

        def where(i: int) -> str:
            return f"row {i} (counting from 0)"
    else:
        data, where, header = _read_csv(path)
    if data.ndim != 2 or data.shape[1] not in (2, 3):
        raise InvalidInput(f"{path}: expected columns t,x,y or x,y, got shape {data.shape}")
    if header is not None:
        if len(header) != data.shape[1]:
            other_separator = any(sep in cell for cell in header for sep in (";", "\t"))
            raise InvalidInput(
                f"{path}: line 1 names {len(header)} column{'s' if len(header) != 1 else ''}, the data rows hold "
                f"{data.shape[1]}{SEPARATOR_HINT if other_separator else ''}"
            )
        data = data[:, _column_order(path, header)]
    if len(data) < 2:
        raise InvalidInput(f"{path}: {len(data)} sample{'' if len(data) == 1 else 's'}; a recording needs at least 2")
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        names = "txy"[3 - data.shape[1] :]  # the columns in t, x, y order, as read
        column = names[int(np.flatnonzero(~np.isfinite(data[rows[0]]))[0])]
        more = f" ({len(rows)} rows in all, the last at {where(rows[-1])})" if len(rows) > 1 else ""
        raise InvalidInput(f"{path}: {where(rows[0])} holds NaN or inf in its {column}{more}; fill or cut them first")
    huge = (np.abs(data) > MAX_ABS_VALUE).any(axis=1)
    if huge.any():
        i = int(np.flatnonzero(huge)[0])
        raise InvalidInput(
            f"{path}: {where(i)} holds {data[i].tolist()}, beyond the largest magnitude "
            f"{MAX_ABS_VALUE:g} a recording value may have"
        )
    if data.shape[1] == 3:
        t, pen = data[:, 0], data[:, 1:]
        _check_times(path, t, where)
    else:
        if duration is None or not duration > 0:
            raise InvalidInput(
                f"{path}: x,y data have no time column; give their duration (--duration S, or duration= from "
                f"Python), {'none given' if duration is None else f'got {duration!r}'}"
            )
        t, pen = np.linspace(0.0, duration, len(data)), data
    return Trajectory(t=t, pen=pen, name=path.name)


def _check_times(path: Path, t: np.ndarray, where) -> None:
    dt = np.diff(t)
    if np.any(dt == 0):
        i = int(np.flatnonzero(dt == 0)[0])
        raise InvalidInput(f"{path}: duplicate time stamp {t[i]} at {where(i)} and {where(i + 1)}")
    if np.any(dt < 0):
        i = int(np.flatnonzero(dt < 0)[0])
        raise InvalidInput(f"{path}: time stamps go back at {where(i + 1)}: {t[i + 1]} after {t[i]}")
    step = float(np.median(dt))
    gaps = np.flatnonzero(dt > MAX_GAP_STEPS * step)
    if len(gaps):
        i = int(gaps[0])
        raise InvalidInput(
            f"{path}: a gap of {dt[i]:.6g} s in the time stamps between {where(i)} (t = {t[i]:.6g}) "
            f"and {where(i + 1)} (t = {t[i + 1]:.6g}), over {MAX_GAP_STEPS:g} times the median step "
            f"{step:.3g} s{f' ({len(gaps)} gaps in all)' if len(gaps) > 1 else ''}; "
            "split the recording there"
        )


def _read_npy(path: Path) -> np.ndarray:
    check_size(path.stat().st_size, str(path), "MAX_RECORDING_BYTES")
    with path.open("rb") as f:  # the shape from the header, before numpy allocates it
        shape, _, size = npy_header(f, str(path))
        rest = path.stat().st_size - f.tell()
    if shape and shape[0] > MAX_RECORDING_ROWS:
        raise InvalidInput(
            f"{path}: its header claims {shape[0]} rows, over the limit of {limit_text('MAX_RECORDING_ROWS')}"
        )
    if size > rest:
        raise InvalidInput(f"{path}: its header claims shape {shape} ({size} bytes), but only {rest} bytes follow")
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        # numpy's own words about pickles are fixed text; its other messages may quote the file's header
        why = str(exc) if "allow_pickle" in str(exc) else "not a valid .npy file"
        raise InvalidInput(f"{path}: not a numeric .npy array: {why}") from None
    if not isinstance(data, np.ndarray):
        raise InvalidInput(f"{path}: holds a {type(data).__name__}, not a single .npy array")
    if data.dtype.kind not in "iuf":
        raise InvalidInput(f"{path}: holds {data.dtype} values, not numbers")
    return data.astype(float)


def _decode(path: Path, raw: bytes) -> tuple[str, str]:
    """(text, encoding) of a CSV file's bytes; raises InvalidInput for binary or undecodable files."""
    encoding = next((name for bom, name in _BOMS if raw.startswith(bom)), None)
    if encoding is None:
        encoding = "utf-8"
        if b"\x00" in raw[:65536]:
            raise InvalidInput(
                f"{path}: not a text CSV file (it holds NUL bytes: binary data, or UTF-16 without a byte-order mark)"
            )
    try:
        return raw.decode(encoding), encoding
    except UnicodeDecodeError as exc:
        raise InvalidInput(f"{path}: not a text CSV file (byte {exc.start} is not {encoding})") from None


def _read_csv(path: Path):
    """(data (n, c), where(i) naming data row i's file line, the header's cells or None); parsed by numpy,
    checked line by line on error."""
    check_size(path.stat().st_size, str(path), "MAX_RECORDING_BYTES")
    text, encoding = _decode(path, path.read_bytes())
    if not re.search(r"\S", text):
        raise InvalidInput(f"{path}: the file is empty")
    n_lines = text.count("\n")
    if n_lines > MAX_RECORDING_ROWS + 1:  # a header line besides the rows
        raise InvalidInput(f"{path}: {n_lines} lines, over the limit of {limit_text('MAX_RECORDING_ROWS')}")
    end = text.find("\n")
    first_line = text[: end if end >= 0 else len(text)]
    skip = _header_rows(path, first_line)
    if skip and (end < 0 or not re.search(r"\S", text[end:])):
        raise InvalidInput(f"{path}: no data rows after the header")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=skip, comments=None, ndmin=2, encoding=encoding)
    except ValueError as exc:
        _explain_csv(path, text, skip)  # names the line and cell
        raise InvalidInput(f"{path}: not a numeric CSV{_numpy_cell(exc, text, skip)}") from None
    if len(data) == 0:
        raise InvalidInput(f"{path}: no data rows after the header")
    lines: list[int] = []

    def where(i: int) -> str:
        if not lines:  # the file lines of the data rows, only when an error needs one
            lines.extend(n for n, line in enumerate(text.splitlines()[skip:], start=skip + 1) if line.strip())
        return f"line {lines[i]}"

    return data, where, (first_line.split(",") if skip else None)


def _column_order(path: Path, cells: list[str]) -> list[int]:
    """The file's column of t, x and y (or x and y), in that order, from its header's names
    (:data:`COLUMN_NAMES`); raises InvalidInput naming the column (not quoting the file) for a name
    that is none of them, one given twice, or a unit other than seconds and metres."""
    columns = []
    for c, cell in enumerate(cells, start=1):
        found = re.fullmatch(  # a name, then an optional unit of letters (any script: um is a unit too)
            r"([a-z]+)\s*(?:[\[(]\s*([^\W\d_]+)\s*[\])]|_([^\W\d_]+))?", cell.strip().strip("\"'").strip().lower()
        )
        column = COLUMN_NAMES.get(found.group(1)) if found else None
        if found is None or column is None:
            raise InvalidInput(
                f"{path}: line 1, column {c} is not a column name viapoint reads; a header names the columns "
                "t (or time), x and y, or x and y, in any order, each with an optional unit as in t [s] or x_m"
            )
        unit = found.group(2) or found.group(3)
        if unit and unit not in UNIT_SPELLINGS[COLUMN_UNITS[column]]:
            raise InvalidInput(
                f"{path}: line 1, column {c} gives {column} in a unit other than {COLUMN_UNITS[column]}; "
                "recordings are read in seconds and metres: convert the column"
            )
        if column in columns:
            raise InvalidInput(f"{path}: line 1, column {c} names {column} a second time")
        columns.append(column)
    wanted = ["t", "x", "y"] if "t" in columns else ["x", "y"]
    missing = [name for name in wanted if name not in columns]
    if missing or len(columns) != len(wanted):
        raise InvalidInput(
            f"{path}: line 1 names no column {', '.join(missing) or 't'}; a recording's columns are t,x,y or x,y"
        )
    return [columns.index(name) for name in wanted]


def _numpy_cell(exc: ValueError, text: str, skip: int) -> str:
    """ " at line N, column C" from numpy's parse error (whose message quotes the cell: never shown), or ""."""
    found = re.search(r"at row (\d+), column (\d+)", str(exc))
    if not found:
        return ""
    row, column = int(found.group(1)), int(found.group(2))
    lines = [n for n, line in enumerate(text.splitlines()[skip:], start=skip + 1) if line.strip()]
    return f" at line {lines[row]}, column {column}" if row < len(lines) else f", column {column}"


def _header_rows(path: Path, first_line: str) -> int:
    """1 if the first line names the columns (none is a number, as in ``t,x,y``), 0 if it is data.

    A line of numbers with a cell that is not one is a damaged data row, not a header: it is refused
    (naming the column, not quoting the file) rather than dropped.
    """
    cells = first_line.split(",")
    numeric = [_is_number(c) for c in cells]
    if all(numeric):
        return 0
    named = [bool(re.match(r"[A-Za-z_\"']", c.strip())) for c in cells]  # a name starts with a letter
    if all(named):
        return 1
    c = (numeric.index(False) if any(numeric) else named.index(False)) + 1
    if not cells[c - 1].strip():
        end = " (a comma at the end of the line?)" if c == len(cells) else ""
        rule = "a data row holds a number in every column" if any(numeric) else "a header names every column, as t,x,y"
        raise InvalidInput(f"{path}: line 1, column {c} is empty{end}; {rule}")
    raise InvalidInput(
        f"{path}: line 1, column {c} is not a number, but line 1 is not a header either (a header "
        "names every column, as in t,x,y; a data row holds only numbers)"
        + (SEPARATOR_HINT if ";" in first_line or "\t" in first_line else "")
    )


def _is_number(cell: str) -> bool:
    try:
        float(cell)
        return True
    except ValueError:
        return False


def _explain_csv(path: Path, text: str, skip: int) -> None:
    """Raise InvalidInput naming the first line of ``text`` that is not a row of numbers like the first."""
    width = None
    for n, line in enumerate(text.splitlines()[skip:], start=skip + 1):
        if not line.strip():
            continue
        cells = line.split(",")
        for c, cell in enumerate(cells, start=1):
            try:
                float(cell)
            except ValueError:  # the cell's text is not shown: the file may be anything
                what = "is empty" if not cell.strip() else "is not a number"
                # Said, not shown: a semicolon-separated file, or decimal commas, reads as one odd column.
                hint = SEPARATOR_HINT if ";" in line or "\t" in line else ""
                raise InvalidInput(f"{path}: line {n}, column {c} {what}{hint}") from None
        if width is None:
            width = len(cells)
        elif len(cells) != width:
            raise InvalidInput(f"{path}: line {n} has {len(cells)} columns, the lines before it {width}")


def resample(traj: Trajectory, sample_dt: float = SAMPLE_DT) -> Trajectory:
    """``traj`` on times ``sample_dt`` apart [s] from 0, its duration rounded to a whole number of samples."""
    if not (np.isfinite(sample_dt) and sample_dt > 0):
        raise InvalidInput(f"sample_dt must be a positive number of seconds, got {sample_dt!r}")
    if len(traj.strokes) != 1:
        raise InvalidInput(f"{traj.name}: resample a trajectory with pen lifts stroke by stroke")
    if not traj.duration <= MAX_DURATION_S:  # its one movement must stay plannable
        step = float(np.median(np.diff(traj.t))) if len(traj.t) > 1 else 0.0
        hint = (
            f"; its samples are {step:g} s apart: are the time stamps in milliseconds?" if step >= SLOW_STEP_S else ""
        )
        raise InvalidInput(
            f"{traj.name}: {traj.duration:.6g} s is over the limit of {limit_text('MAX_DURATION_S')}; "
            f"give a shorter --duration{hint}"
        )
    samples = traj.duration / sample_dt + 1  # checked as a float: a long recording must not reach int() or linspace
    if not samples <= MAX_TEACHING_SAMPLES:
        raise InvalidInput(
            f"{traj.name}: {traj.duration:.6g} s at samples {sample_dt:g} s apart makes {samples:.3g} "
            f"teaching samples, over the limit of {limit_text('MAX_TEACHING_SAMPLES')}"
        )
    K = int(round(traj.duration / sample_dt)) + 1
    if K < MIN_TEACHING_SAMPLES:
        raise InvalidInput(
            f"{traj.name}: {traj.duration:.3g} s gives {K} samples {sample_dt:g} s apart, under the "
            f"{limit_text('MIN_TEACHING_SAMPLES')} a teaching trajectory needs; give a longer --duration"
        )
    # Sample the whole recording; its clock is stretched by under half a sample to keep the spacing exact.
    tk = np.linspace(traj.t[0], traj.t[-1], K)
    return Trajectory(t=np.arange(K) * sample_dt, pen=interp_columns(tk, traj.t, traj.pen), name=traj.name)


def fit_scale(extent: np.ndarray, box: tuple[float, float] = BOX) -> float:
    """The uniform scale that fits a shape of ``extent`` (width, height) into ``box`` [m], aspect kept."""
    box = check_box(box)
    extent = np.asarray(extent, dtype=float)
    with np.errstate(divide="ignore"):
        scales = np.where(extent > 0, np.array(box) / np.maximum(extent, 1e-300), np.inf)
    if not np.isfinite(scales).any():
        raise InvalidInput("the shape has no extent: every sample is the same point")
    return float(scales.min())


def check_box(box) -> tuple[float, float]:
    """``box`` as (width, height) [m], both positive and finite; InvalidInput naming it otherwise."""
    try:
        w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise InvalidInput(f"size must be (width, height) in metres, got {box!r}") from None
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        raise InvalidInput(f"size must be positive and finite, got {w!r} x {h!r} m")
    if not max(w, h) <= MAX_SIZE_MM / 1e3:
        raise InvalidInput(
            f"size {w * 1e3:g} x {h * 1e3:g} mm has a side over the limit of {limit_text('MAX_SIZE_MM')} "
            "(a size given from Python is in metres, the command line's --size in millimetres)"
        )
    return w, h


def place(traj: Trajectory, centre: np.ndarray, box: tuple[float, float] = BOX) -> Trajectory:
    """``traj`` scaled uniformly to fit ``box`` (width, height) [m] and centred on ``centre`` (2,) [m]."""
    lo, hi = traj.pen.min(axis=0), traj.pen.max(axis=0)
    try:
        scale = fit_scale(hi - lo, box)
    except InvalidInput as exc:
        raise InvalidInput(f"{traj.name}: {exc}") from None
    pen = (traj.pen - 0.5 * (lo + hi)) * scale + np.asarray(centre, dtype=float)
    return dataclasses.replace(traj, pen=pen)
