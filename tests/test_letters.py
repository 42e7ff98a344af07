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


def test_the_default_a_is_the_papers_130_mm_letter_and_every_letter_shares_its_size(arm):
    a, tall, flat = letter("a", arm), letter("l", arm), letter("m", arm)
    assert np.ptp(a.pen[:, 0]) == pytest.approx(0.13, abs=1e-5) and a.K == 130
    assert a.letter_height == pytest.approx(np.ptp(a.pen[:, 1]), rel=2e-3)  # 76 mm: the 'a' sets the size
    for other in (tall, flat):
        assert other.letter_height == pytest.approx(a.letter_height, rel=1e-12)
    # Written at one size, an 'l' is taller than the 'a' and an 'm' wider (it is no longer squeezed to 130 mm).
    assert 0.16 < np.ptp(tall.pen[:, 1]) < 0.17 and 0.20 < np.ptp(flat.pen[:, 0]) < 0.21
    # The duration follows the path length at the default 'a''s mean speed.
    assert tall.duration / a.duration == pytest.approx(tall.path_length() / a.path_length(), rel=0.03)


def test_a_word_is_as_wide_as_its_letters_need(arm):
    a, word = letter("a", arm), letter("hello", arm)
    assert word.letter_height == pytest.approx(a.letter_height, rel=1e-12)
    width, height = np.ptp(word.pen[word.pen_down], axis=0)
    assert 0.44 < width < 0.45 and word.letter_size == pytest.approx(height)  # its height is the smaller side


def test_a_smoothed_stroke_stays_within_a_font_unit_of_its_glyph(arm):
    from viapoint.data.letters import MAX_STRAY, _distance_to_polyline, _smooth, default_scale, glyph_strokes

    # After the sharp turn of 'p' into its long straight descender the spline once swung out by 5 font
    # units, and by 33 in 'jumps' (whose letters then shrank to keep the spike in the workspace).
    for text in ("p", "d", "t", "jumps", "apple"):
        for poly in glyph_strokes(text):
            assert _distance_to_polyline(_smooth(poly), poly).max() <= MAX_STRAY
    # Every glyph of the font gets there within MAX_REFITS fits (else _smooth raises naming the stroke).
    from HersheyFonts import HersheyFonts

    font = HersheyFonts()
    font.load_default_font("scripts")
    for ch in sorted(set(font.all_glyphs) - {" "}):
        for poly in glyph_strokes(ch) if list(font.strokes_for_text(ch)) else []:
            assert _distance_to_polyline(_smooth(poly), poly).max() <= MAX_STRAY, ch
    jumps = letter("jumps", arm)
    assert jumps.letter_height == pytest.approx(letter("a", arm).letter_height, rel=1e-12)
    font_height = np.ptp(np.vstack(glyph_strokes("jumps"))[:, 1])  # 26 units, from the j's dot to the descenders
    assert np.ptp(jumps.pen[jumps.pen_down, 1]) < (font_height + 2 * MAX_STRAY) * default_scale()


def test_a_stroke_the_spline_follows_is_fitted_once(arm):
    from scipy.interpolate import splev, splprep

    from viapoint.data.letters import DENSE_POINTS, SMOOTHING, _smooth, glyph_strokes

    (poly,) = glyph_strokes("a")  # the default 'a' keeps its teaching trajectory bit for bit
    tck, _ = splprep(poly.T, s=SMOOTHING * len(poly), k=3)
    np.testing.assert_array_equal(_smooth(poly), np.array(splev(np.linspace(0, 1, DENSE_POINTS), tck)).T)


def test_a_text_too_wide_for_the_workspace_gets_smaller_letters_that_just_fit(arm):
    word = letter("minimum", arm)
    assert word.letter_height < letter("a", arm).letter_height
    r = np.linalg.norm(word.pen, axis=1)
    assert arm.reach[1] - 2e-5 < r.max() <= arm.reach[1]  # as large as the workspace allows (the samples lie
    # on the 2600-point spline the fit is computed on, within 10 um)


def test_spaces_are_pen_lifts_with_a_word_gap(arm):
    two, one = letter("hi hi", arm), letter("hi", arm)
    assert len(two.strokes) == 2 * len(one.strokes)
    gap = two.pen[two.strokes[len(one.strokes)][0]][0] - two.pen[two.strokes[len(one.strokes) - 1][1]][0]
    assert gap > 0.5 * two.letter_height  # a word gap, not a letter's joining stroke
    with pytest.raises(InvalidInput, match="no writable glyph"):
        letter("   ", arm)


def test_a_text_that_fits_only_below_the_smallest_letter_height_is_refused_naming_the_limit(arm):
    with pytest.raises(
        Unreachable,
        match=r"'the quick brown fox jumps over' fits the arm's workspace \(reach "
        r"0.590 m\) only with letters [0-9.]+ mm tall, below the smallest letter "
        r"height of 25 mm",
    ):
        letter("the quick brown fox jumps over", arm)
    assert letter("the quick brown fox", arm).letter_height >= 0.025  # a shorter phrase fits


def test_a_size_changes_the_box(arm):
    T = letter("a", arm, size=(0.1, 0.25))
    assert np.ptp(T.pen[:, 0]) == pytest.approx(0.1, abs=5e-4)
    assert T.letter_height == pytest.approx(letter("a", arm).letter_height * 0.1 / 0.13, rel=1e-9)
    word = letter("hello", arm, size=(0.13, 0.25))  # a box still squeezes a word into it
    assert np.ptp(word.pen[:, 0]) == pytest.approx(0.13, abs=5e-4)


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
    with pytest.raises(InvalidInput, match=r"x,y data have no time column; give their duration \(--duration S"):
        teaching_trajectory(str(path), arm)


def test_file_errors_name_the_problem(tmp_path, arm):
    with pytest.raises(InvalidInput, match="not found"):
        teaching_trajectory(str(tmp_path / "none.csv"), arm)
    nan = tmp_path / "nan.csv"
    data = np.c_[np.linspace(0, 1, 200), np.full(200, 0.0), np.full(200, 0.4)]
    data[17, 1] = np.nan
    np.savetxt(nan, data, delimiter=",")
    with pytest.raises(InvalidInput, match="line 18 holds NaN or inf in its x"):
        teaching_trajectory(str(nan), arm)
    data[17, 1], data[2, 2] = 0.0, np.inf
    np.save(tmp_path / "inf.npy", data)
    with pytest.raises(InvalidInput, match=r"row 2 \(counting from 0\) holds NaN or inf in its y"):
        teaching_trajectory(str(tmp_path / "inf.npy"), arm)


def test_every_letter_of_the_alphabet_loads_at_the_default_size_and_is_reachable(arm):
    import string

    height = letter("a", arm).letter_height
    for ch in string.ascii_lowercase:
        T = letter(ch, arm)  # raises Unreachable if any sample leaves the workspace
        extent = np.ptp(T.pen[T.pen_down], axis=0)
        assert T.letter_height == pytest.approx(height, rel=1e-12), ch  # no letter is shrunk
        assert 0.4 * height < T.letter_size <= extent.min() + 1e-12, ch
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


@pytest.mark.parametrize(
    "source, message",
    [
        ("lasa:NoSuchShape", "unknown LASA shape 'NoSuchShape'"),
        ("lasa:Sshape:7", "from 0 to 6, got 7"),
        ("lasa:Sshape:x", "from 0 to 6, got 'x'"),
        ("lasa:", "lasa:SHAPE or lasa:SHAPE:DEMO"),
    ],
)
def test_bad_lasa_sources_are_rejected(arm, source, message):
    with pytest.raises(InvalidInput, match=message):
        teaching_trajectory(source, arm)


def test_stage_thresholds_scale_with_the_letter_height_and_keep_the_default_as_set(arm):
    from viapoint.experiments.config import RunConfig
    from viapoint.learning.stages import Yardstick

    stages = RunConfig().stages
    a = Yardstick.of(letter("a", arm))
    assert [round(a.threshold_mm(s), 2) for s in stages] == [3.5, 4.0, 4.0, 4.0, 4.0]  # set for the default 'a'
    small = Yardstick.of(letter("a", arm, size=(0.065, 0.125)))  # half the size: half the thresholds
    assert small.threshold_mm(stages[0]) == pytest.approx(a.threshold_mm(stages[0]) / 2, rel=1e-9)


def test_a_box_too_small_for_its_letters_is_refused_naming_the_size_and_the_limit(arm):
    with pytest.raises(
        InvalidInput,
        match=r"size 10 x 10 mm is too small for 'hello': its letters would be 1\.7 mm "
        r"tall, below the smallest letter height of 10 mm",
    ):
        letter("hello", arm, size=(0.01, 0.01))
    assert letter("a", arm, size=(0.02, 0.04)).letter_height >= 0.010  # an 'a' 20 mm wide is still written


def test_a_python_size_given_in_millimetres_is_refused_saying_it_is_metres_there(arm):
    with pytest.raises(InvalidInput, match=r"size 130000 x 76000 mm has a side over the limit of 1000 mm .* in metres"):
        letter("a", arm, size=(130, 76))
