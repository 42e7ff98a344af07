"""Teaching trajectories from Hershey glyphs and files."""

import numpy as np
import pytest

from viapoint.data.letters import letter
from viapoint.data.sources import teaching_trajectory
from viapoint.errors import InvalidInput, Unreachable


def test_default_a_is_130_mm_wide_130_samples_over_2_58_s(arm):
    T = letter("a", arm)
    assert T.K == 130
    assert T.duration == pytest.approx(2.58)
    np.testing.assert_allclose(np.diff(T.t), 0.02, atol=1e-12)
    assert np.ptp(T.pen[:, 0]) == pytest.approx(0.13, abs=5e-4)
    assert 0.06 < np.ptp(T.pen[:, 1]) < 0.09
    centre = 0.5 * (T.pen.min(axis=0) + T.pen.max(axis=0))
    np.testing.assert_allclose(centre, arm.home_pen, atol=1e-3)
    assert T.strokes.tolist() == [[0, 129]]


def test_power_law_slows_the_pen_where_the_path_bends(arm):
    T = letter("a", arm)
    v = np.linalg.norm(np.gradient(T.pen, T.t, axis=0), axis=1)
    d1 = np.gradient(T.pen, axis=0)
    d2 = np.gradient(d1, axis=0)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.linalg.norm(d1, axis=1) ** 3
    inner = slice(10, -10)
    assert np.corrcoef(np.log(kappa[inner]), np.log(v[inner]))[0, 1] < -0.5


def test_tall_letter_fits_the_box_by_its_height_and_takes_longer(arm):
    a, tall = letter("a", arm), letter("l", arm)
    assert np.ptp(tall.pen[:, 1]) == pytest.approx(0.25, abs=1e-3)
    assert np.ptp(tall.pen[:, 0]) < 0.13
    # The duration follows the path length at the default 'a''s mean speed.
    assert tall.duration / a.duration == pytest.approx(tall.path_length() / a.path_length(), rel=0.03)


def test_a_size_changes_the_box(arm):
    T = letter("a", arm, size=(0.1, 0.25))
    assert np.ptp(T.pen[:, 0]) == pytest.approx(0.1, abs=5e-4)


def test_letter_the_font_lacks_is_rejected(arm):
    with pytest.raises(InvalidInput, match="no glyph for 'é'"):
        letter("\u00e9", arm)


def test_empty_text_is_rejected(arm):
    with pytest.raises(InvalidInput, match="empty"):
        letter("", arm)


def test_letter_outside_the_workspace_names_the_sample(arm):
    with pytest.raises(Unreachable, match="teaching sample [0-9]+ at"):
        letter("a", arm, size=(0.9, 0.9))


def test_csv_with_time_stamps_keeps_its_clock_at_20_ms(tmp_path, arm):
    t = np.linspace(0, 2.0, 400)
    xy = arm.home_pen + 0.05 * np.c_[np.cos(t), np.sin(t)]
    path = tmp_path / "rec.csv"
    np.savetxt(path, np.c_[t, xy], delimiter=",", header="t,x,y", comments="")
    T = teaching_trajectory(str(path), arm, size=None)
    assert T.K == 101 and T.duration == pytest.approx(2.0)
    np.testing.assert_allclose(T.pen[-1], xy[-1], atol=1e-12)
    placed = teaching_trajectory(str(path), arm)
    assert max(np.ptp(placed.pen, axis=0) / np.array([0.13, 0.25])) == pytest.approx(1.0)


def test_npy_xy_needs_a_duration(tmp_path, arm):
    path = tmp_path / "rec.npy"
    np.save(path, arm.home_pen + np.c_[np.linspace(0, 0.05, 200), np.zeros(200)])
    with pytest.raises(InvalidInput, match="need a positive duration"):
        teaching_trajectory(str(path), arm)


def test_file_errors_name_the_problem(tmp_path, arm):
    with pytest.raises(InvalidInput, match="not found"):
        teaching_trajectory(str(tmp_path / "none.csv"), arm)
    nan = tmp_path / "nan.csv"
    data = np.c_[np.linspace(0, 1, 200), np.full(200, 0.0), np.full(200, 0.4)]
    data[17, 1] = np.nan
    np.savetxt(nan, data, delimiter=",")
    with pytest.raises(InvalidInput, match="line 18 holds NaN or inf"):
        teaching_trajectory(str(nan), arm)


def test_every_letter_of_the_alphabet_loads_fits_the_box_and_is_reachable(arm):
    import string

    for ch in string.ascii_lowercase:
        T = letter(ch, arm)  # raises Unreachable if any sample leaves the workspace
        extent = np.ptp(T.pen[T.pen_down], axis=0)
        assert extent[0] <= 0.13 + 1e-6 and extent[1] <= 0.25 + 1e-6, ch
        assert max(extent[0] / 0.13, extent[1] / 0.25) == pytest.approx(1.0, abs=2e-3), ch
        np.testing.assert_allclose(np.diff(T.t), 0.02, atol=1e-9)
        r = np.linalg.norm(T.pen, axis=1)
        assert r.min() > arm.reach[0] + 0.05 and r.max() < arm.reach[1] - 0.02, ch


def test_pen_lifts_become_strokes_joined_by_pen_up_transits(arm):
    i = letter("i", arm)  # the dot, then the stem
    assert len(i.strokes) == 2
    (a0, a1), (b0, b1) = i.strokes
    assert a0 == 0 and b1 == i.K - 1 and a1 < b0 - 1
    transit = i.pen[a1 : b0 + 1]
    # A straight pen-up line from the end of one stroke to the start of the next.
    direction = (transit[-1] - transit[0]) / np.linalg.norm(transit[-1] - transit[0])
    offsets = (transit - transit[0]) @ np.array([-direction[1], direction[0]])
    assert np.abs(offsets).max() < 1e-12
    assert not i.pen_down[a1 + 1 : b0].any() and i.pen_down[: a1 + 1].all() and i.pen_down[b0:].all()


def test_a_lasa_shape_loads_with_its_own_timing(arm):
    from viapoint.data import lasa

    raw = lasa.demonstration("Sshape", 3)
    assert raw.K == 1000 and raw.duration == pytest.approx(4.860087, abs=1e-6)
    T = teaching_trajectory("lasa:Sshape:3", arm)
    assert T.K == round(raw.duration / 0.02) + 1
    assert max(np.ptp(T.pen, axis=0) / np.array([0.13, 0.25])) == pytest.approx(1.0)
    # Its own clock: the pen's progress along the path follows the recording, not a power law of ours.
    s_raw = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(raw.pen, axis=0), axis=1))])
    s_T = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(T.pen, axis=0), axis=1))])
    frac = np.interp(T.t * raw.duration / T.duration, raw.t, s_raw / s_raw[-1])
    np.testing.assert_allclose(s_T / s_T[-1], frac, atol=0.01)


@pytest.mark.parametrize("source, message", [
    ("lasa:NoSuchShape", "unknown LASA shape 'NoSuchShape'"),
    ("lasa:Sshape:7", "from 0 to 6, got 7"),
    ("lasa:Sshape:x", "from 0 to 6, got 'x'"),
    ("lasa:", "lasa:SHAPE or lasa:SHAPE:DEMO"),
])
def test_bad_lasa_sources_are_rejected(arm, source, message):
    with pytest.raises(InvalidInput, match=message):
        teaching_trajectory(source, arm)


def test_stage_thresholds_warn_only_where_they_are_large_beside_the_letter(arm):
    import string

    from viapoint.experiments.config import RunConfig
    from viapoint.experiments.presets import preset
    from viapoint.experiments.runs import threshold_warning

    for config in (RunConfig(), preset("paper")):
        for ch in string.ascii_lowercase:  # the default box: every letter is learned, no warning
            assert threshold_warning(config, letter(ch, arm)) is None, ch
    message = threshold_warning(RunConfig(), letter("a", arm, size=(0.01, 0.01)))
    assert message is not None and "41% of the 9.7 mm" in message and "stages.N.threshold_mm" in message
