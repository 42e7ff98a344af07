"""Teaching trajectories from Hershey glyphs and files."""

import numpy as np
import pytest

from viapoint.errors import InvalidInput, Unreachable
from viapoint.letters import letter, load_trajectory


def test_default_a_is_130_mm_wide_130_samples_over_2_58_s(arm):
    T = letter("a", arm)
    assert T.K == 130
    assert T.duration == pytest.approx(2.58)
    np.testing.assert_allclose(np.diff(T.t), 0.02, atol=1e-12)
    assert np.ptp(T.pen[:, 0]) == pytest.approx(0.13, abs=5e-4)
    assert 0.06 < np.ptp(T.pen[:, 1]) < 0.09
    centre = 0.5 * (T.pen.min(axis=0) + T.pen.max(axis=0))
    np.testing.assert_allclose(centre, arm.home_pen, atol=1e-3)


def test_power_law_slows_the_pen_where_the_path_bends(arm):
    T = letter("a", arm)
    v = np.linalg.norm(np.gradient(T.pen, T.t, axis=0), axis=1)
    d1 = np.gradient(T.pen, axis=0)
    d2 = np.gradient(d1, axis=0)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3
    inner = slice(10, -10)
    assert np.corrcoef(np.log(kappa[inner]), np.log(v[inner]))[0, 1] < -0.5


def test_other_letters_and_joined_words_work(arm):
    for text in ("e", "l", "ae"):
        T = letter(text, arm, width=0.1)
        assert T.K == 130 and np.isfinite(T.pen).all()


def test_letter_the_font_lacks_is_rejected(arm):
    with pytest.raises(InvalidInput, match="no glyph for 'é'"):
        letter("\u00e9", arm)


def test_letter_outside_the_workspace_names_the_sample(arm):
    with pytest.raises(Unreachable, match="teaching sample [0-9]+ at"):
        letter("a", arm, width=0.9)


def test_csv_with_time_stamps_is_resampled_to_K(tmp_path, arm):
    t = np.linspace(0, 2.0, 400)
    xy = arm.home_pen + 0.05 * np.c_[np.cos(t), np.sin(t)]
    path = tmp_path / "rec.csv"
    np.savetxt(path, np.c_[t, xy], delimiter=",", header="t,x,y", comments="")
    T = load_trajectory(path, arm, K=130)
    assert T.K == 130 and T.duration == pytest.approx(2.0)
    np.testing.assert_allclose(T.pen[-1], xy[-1], atol=1e-12)


def test_npy_xy_needs_a_duration(tmp_path, arm):
    path = tmp_path / "rec.npy"
    np.save(path, arm.home_pen + np.zeros((200, 2)))
    with pytest.raises(InvalidInput, match="need a positive duration"):
        load_trajectory(path, arm)
    assert load_trajectory(path, arm, duration=1.5).duration == pytest.approx(1.5)


def test_file_errors_name_the_problem(tmp_path, arm):
    with pytest.raises(InvalidInput, match="not found"):
        load_trajectory(tmp_path / "none.csv", arm)
    short = tmp_path / "short.csv"
    np.savetxt(short, np.c_[np.linspace(0, 1, 50), np.full(50, 0.0), np.full(50, 0.4)], delimiter=",")
    with pytest.raises(InvalidInput, match="50 samples, fewer than the K = 130"):
        load_trajectory(short, arm)
    nan = tmp_path / "nan.csv"
    data = np.c_[np.linspace(0, 1, 200), np.full(200, 0.0), np.full(200, 0.4)]
    data[17, 1] = np.nan
    np.savetxt(nan, data, delimiter=",")
    with pytest.raises(InvalidInput, match="row 17 holds NaN"):
        load_trajectory(nan, arm)
