"""Normalized Gaussian RBF networks (AdaptiveGRBF), eqs. (1)-(3) and (7)-(9).

Units sit on the integer grid. A 2-D basis over (l, k) factorizes, because
the Gaussian of eq. (2) is a product and so is its normalizing sum:
``b_mn(l, k) = Bl[l, m] * Bk[k, n]`` with ``Bl``, ``Bk`` the row-normalized
1-D Gaussian matrices.
"""

from __future__ import annotations

import numpy as np


def normalized_gaussian(x: np.ndarray, centres: np.ndarray, shape: float) -> np.ndarray:
    """Normalized Gaussian activations.

    Parameters
    ----------
    x : (n,) inputs.
    centres : (c,) unit centres.
    shape : M of eq. (2)/(9): ``a = exp(-M (x - c)^2 / 2)``.

    Returns
    -------
    (n, c) array whose rows sum to 1.
    """
    x = np.asarray(x, dtype=float)
    centres = np.asarray(centres, dtype=float)
    if x.ndim != 1 or centres.ndim != 1 or len(centres) == 0:
        raise ValueError(f"x and centres must be 1-D and centres non-empty, got shapes {x.shape} and {centres.shape}")
    if not shape > 0:
        raise ValueError(f"shape M must be positive, got {shape}")
    d2 = (x[:, None] - centres[None, :]) ** 2
    # Subtracting the row minimum keeps exp from underflowing; it cancels in the ratio.
    a = np.exp(-0.5 * shape * (d2 - d2.min(axis=1, keepdims=True)))
    return a / a.sum(axis=1, keepdims=True)


class GridRBF2D:
    """Eqs. (1)-(3): Prob(l, k) = sum_mn w_mn b_mn(l, k) over an S x K grid of units.

    ``weights`` is (S, K); rows are primitives l = 1..S, columns candidates k = 1..K
    (stored 0-based).
    """

    def __init__(
        self,
        S: int,
        K: int,
        shape_l: float,
        shape_k: float,
        initial_weight: float,
        bases: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        # ``bases``: (Bl, Bk) shared by networks of one grid, which read and never write them (Bk is K x K).
        if bases is None:
            bases = (
                normalized_gaussian(np.arange(S), np.arange(S), shape_l),
                normalized_gaussian(np.arange(K), np.arange(K), shape_k),
            )
        self.Bl, self.Bk = bases  # (S, S), (K, K)
        self.weights = np.full((S, K), float(initial_weight))

    def prob_row(self, l: int) -> np.ndarray:
        """(K,) Prob(l, k) for every candidate k of primitive l (0-based)."""
        return (self.Bl[l] @ self.weights) @ self.Bk.T

    def basis_at(self, l: int, k: int) -> float:
        """b_lk(l, k): the basis of unit (l, k) at its own centre."""
        return float(self.Bl[l, l] * self.Bk[k, k])


class GridRBF1D:
    """Eqs. (7)-(9): V(i) = sum_m w_m b_m(i) over units at i = 1..S (stored 0-based)."""

    def __init__(self, S: int, shape: float):
        self.B = normalized_gaussian(np.arange(S), np.arange(S), shape)  # (S, S)
        self.weights = np.zeros(S)

    def value(self, i: int) -> float:
        return float(self.B[i] @ self.weights)
