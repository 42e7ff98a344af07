"""The evaluator: reward of eq. (5) and per-trial metrics, from the simulated pen.

A primitive from teaching sample ``k_s`` to ``k_e`` lasts ``t[k_e] - t[k_s]``
and is compared instant by instant with the teaching trajectory over that
interval, interpolated to the simulation's time grid (MODEL.md 2.3).
"""

from __future__ import annotations

import numpy as np

from viapoint.analysis import speed_minima
from viapoint.interp import interp_columns
from viapoint.letters import Teaching
from viapoint.simulate import Execution

#: alpha of eq. (5) [1/(m s)], Table 1.
ALPHA = 800.0


def teaching_at(teaching: Teaching, times: np.ndarray) -> np.ndarray:
    """Teaching pen (len(times), 2) [m] at absolute ``times`` [s], linearly interpolated."""
    return interp_columns(times, teaching.t, teaching.pen)


def error_integral(teaching: Teaching, k_start: int, run: Execution) -> float:
    """Integral over the primitive of ||p(t) - p~(t)|| dt [m s] (trapezoid on the sim grid)."""
    err = np.linalg.norm(run.pen - teaching_at(teaching, teaching.t[k_start] + run.t), axis=1)
    return float(np.sum(0.5 * (err[1:] + err[:-1]) * np.diff(run.t)))


def reward(integral: float, alpha: float = ALPHA) -> float:
    """Eq. (5): r = exp(-alpha * integral of the position error)."""
    return float(np.exp(-alpha * integral))


def stitched_path(teaching: Teaching, starts: list[int], runs: list[Execution]) -> tuple[np.ndarray, np.ndarray]:
    """The executed pen of consecutive primitives on one time line: (t (n,), pen (n, 2))."""
    ts, pens = [], []
    for i, (k, run) in enumerate(zip(starts, runs)):
        cut = slice(1, None) if i else slice(None)
        ts.append(teaching.t[k] + run.t[cut])
        pens.append(run.pen[cut])
    return np.concatenate(ts), np.vstack(pens)


def path_errors(teaching: Teaching, t: np.ndarray, pen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Time-aligned error [m] of an executed path over the whole letter.

    The part of the letter after the path's last time, which the trial never
    reached, is scored too: the pen is taken to rest at its last position.
    Returns (times (n,), errors (n,)) on the path's grid extended to the end.
    """
    dt = np.median(np.diff(t)) if len(t) > 1 else teaching.t[1] - teaching.t[0]
    if t[-1] < teaching.duration - 1e-9:
        extra = np.arange(t[-1] + dt, teaching.duration + 0.5 * dt, dt)
        t = np.concatenate([t, extra])
        pen = np.vstack([pen, np.repeat(pen[-1:], len(extra), axis=0)])
    return t, np.linalg.norm(pen - teaching_at(teaching, t), axis=1)


def speed_minima_count(t: np.ndarray, pen: np.ndarray) -> int:
    """Number of tangential-speed minima of an executed path (see :mod:`viapoint.analysis`)."""
    return int(len(speed_minima(t, pen)))
