import os

import numpy as np
import pytest

import viapoint

# Tests compute every primitive; the on-disk store is tested on its own folders.
os.environ.setdefault("VIAPOINT_PRIMITIVE_CACHE", "off")


@pytest.fixture(scope="session")
def arm():
    return viapoint.load_arm()


@pytest.fixture(scope="session")
def letter_points(arm):
    """11 points (start, 9 via-points, end) of a 130 mm loopy stroke."""
    th = np.linspace(0, 2 * np.pi, 11)
    offsets = np.c_[0.06 * np.cos(th) + np.linspace(-0.05, 0.05, 11), 0.035 * np.sin(2 * th)]
    return arm.home_pen + offsets
