"""Linear interpolation of sampled multi-column signals."""

from __future__ import annotations

import numpy as np


def interp_columns(x, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Each column of ``fp`` (n, d), sampled at ``xp`` (n,), linearly interpolated at ``x``.

    Returns (len(x), d) for an array ``x``, or (d,) for a scalar.
    """
    return np.stack([np.interp(x, xp, fp[:, i]) for i in range(fp.shape[1])], axis=-1)


def clamped_cubic(knots: np.ndarray, values: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The C2 cubic spline through ``values`` (m, d) at ``knots`` (m,) with zero end slopes, at ``x`` (n,).

    Returns (value, first, second derivative), each (n, d): the same spline as
    ``scipy.interpolate.CubicSpline(knots, values, bc_type="clamped")`` in a
    few numpy calls (it seeds every plan, so its cost counts).
    """
    knots, values, x = np.asarray(knots, float), np.asarray(values, float), np.asarray(x, float)
    h = np.diff(knots)
    delta = np.diff(values, axis=0) / h[:, None]
    m = len(knots)
    slopes = np.zeros_like(values)
    if m > 2:  # continuity of the second derivative at the inner knots
        A = np.zeros((m - 2, m - 2))
        i = np.arange(m - 2)
        A[i, i] = 2 * (h[:-1] + h[1:])
        A[i[1:], i[:-1]] = h[2:]
        A[i[:-1], i[1:]] = h[:-2]
        rhs = 3 * (h[1:, None] * delta[:-1] + h[:-1, None] * delta[1:])
        slopes[1:-1] = np.linalg.solve(A, rhs)
    return hermite(knots, values, slopes, x, derivatives=True)


def hermite(knots: np.ndarray, values: np.ndarray, slopes: np.ndarray, x: np.ndarray, derivatives: bool = False):
    """The cubic Hermite interpolant (n, d) of ``values`` and ``slopes`` (m, d) at ``knots`` (m,), at ``x`` (n,);
    with ``derivatives`` also its first and second derivative (each (n, d))."""
    k = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    hk = (knots[k + 1] - knots[k])[:, None]
    s = (x - knots[k])[:, None] / hk
    y0, y1, m0, m1 = values[k], values[k + 1], slopes[k] * hk, slopes[k + 1] * hk
    s2, s3 = s * s, s * s * s
    y = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * m1
    if not derivatives:
        return y
    dy = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * m0 + (6 * s - 6 * s2) * y1 + (3 * s2 - 2 * s) * m1) / hk
    ddy = ((12 * s - 6) * y0 + (6 * s - 4) * m0 + (6 - 12 * s) * y1 + (6 * s - 2) * m1) / hk**2
    return y, dy, ddy
