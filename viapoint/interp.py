"""Linear interpolation of sampled multi-column signals."""

from __future__ import annotations

import numpy as np


def interp_columns(x, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Each column of ``fp`` (n, d), sampled at ``xp`` (n,), linearly interpolated at ``x``.

    Returns (len(x), d) for an array ``x``, or (d,) for a scalar.
    """
    return np.stack([np.interp(x, xp, fp[:, i]) for i in range(fp.shape[1])], axis=-1)
