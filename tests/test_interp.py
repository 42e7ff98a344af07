"""The plan's splines against scipy's and against exact cubics."""

import numpy as np
from scipy.interpolate import CubicSpline

from viapoint.interp import clamped_cubic, hermite


def test_clamped_cubic_equals_scipys_clamped_spline_and_its_derivatives():
    rng = np.random.default_rng(4)
    for m in (2, 3, 7):
        knots = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.4, m - 1))])
        values = rng.normal(size=(m, 2))
        x = np.linspace(0.0, knots[-1], 97)
        reference = CubicSpline(knots, values, bc_type="clamped")
        for ours, nu in zip(clamped_cubic(knots, values, x), (0, 1, 2)):
            np.testing.assert_allclose(ours, reference(x, nu), rtol=0, atol=1e-9)


def test_hermite_reproduces_a_cubic_and_its_derivatives_exactly():
    knots = np.array([0.0, 0.3, 1.0])
    f = lambda t: np.c_[2 * t**3 - t + 1, -(t**3) + 4 * t**2]  # noqa: E731
    df = lambda t: np.c_[6 * t**2 - 1, -3 * t**2 + 8 * t]  # noqa: E731
    ddf = lambda t: np.c_[12 * t, -6 * t + 8]  # noqa: E731
    x = np.linspace(0.0, 1.0, 41)
    y, dy, ddy = hermite(knots, f(knots), df(knots), x, derivatives=True)
    np.testing.assert_allclose(y, f(x), atol=1e-12)
    np.testing.assert_allclose(dy, df(x), atol=1e-11)
    np.testing.assert_allclose(ddy, ddf(x), atol=1e-10)
    assert np.array_equal(hermite(knots, f(knots), df(knots), x), y)
