"""Movement analysis: filter, minima, errors, recordings."""

import numpy as np
import pytest
from helpers import min_jerk_strokes

from viapoint.analysis.movement import (
    NUMPY_PEAKS_MAX,
    analyze,
    normalized_profile,
    prominent_peaks,
    shape_error,
    speed_minima,
    time_aligned_error,
    zero_phase_lowpass,
)
from viapoint.data.trajectory import Trajectory, load_recording
from viapoint.errors import InvalidInput
from viapoint.interp import interp_columns

DISPLACEMENTS = np.array([[0.03, 0.01], [-0.01, 0.03], [-0.03, -0.01], [0.02, -0.03], [0.03, 0.02]])


def test_prominent_peaks_are_scipys_find_peaks_with_prominence():
    from scipy.signal import find_peaks

    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(1, 400))
        x = np.cumsum(rng.normal(size=n))
        if trial % 3 == 0:
            x = np.round(x)  # flat peaks and flat valleys
        if trial % 5 == 0 and n > 2:
            x[rng.integers(0, n, 2)] = [np.nan, np.inf]  # NaN ends a peak's base, as in scipy
        threshold = float(rng.choice([0.0, 0.5, 2.0, 5.0]))
        expected, _ = find_peaks(x, prominence=threshold)
        np.testing.assert_array_equal(prominent_peaks(x, threshold), expected, err_msg=f"trial {trial}")
    assert prominent_peaks(np.array([0.0, 1.0, 1.0, 1.0, 0.0]), 1.0).tolist() == [2]  # middle of a flat peak
    for n in (NUMPY_PEAKS_MAX, NUMPY_PEAKS_MAX + 1):  # the longest numpy search, then scipy's
        long = np.cumsum(rng.normal(size=n))
        np.testing.assert_array_equal(prominent_peaks(long, 3.0), find_peaks(long, prominence=3.0)[0])


def test_filter_minus_3_db_point_sits_at_the_cut_off():
    fs, fc = 250.0, 10.0
    t = np.arange(0, 20, 1 / fs)
    for f, gain in ((fc, 1 / np.sqrt(2)), (2.0, 1.0), (40.0, 0.0)):
        x = np.sin(2 * np.pi * f * t)
        y = zero_phase_lowpass(x, fs, fc)
        inner = slice(len(t) // 4, -len(t) // 4)
        measured = np.sqrt(2 * np.mean(y[inner] ** 2))
        assert measured == pytest.approx(gain, abs=0.01), f
    # Zero phase: a filtered sine at the cut-off peaks where the input does.
    y = zero_phase_lowpass(np.sin(2 * np.pi * fc * t), fs, fc)
    lag = np.argmax(np.correlate(y[1000:1500], np.sin(2 * np.pi * fc * t[1000:1500]), "full")) - 499
    assert lag == 0


def test_detector_finds_exactly_the_true_minima_of_noisy_strokes():
    clean = min_jerk_strokes(DISPLACEMENTS, duration=0.5, onset_step=0.35)
    truth = speed_minima(clean.t, clean.pen)
    assert len(truth) == len(DISPLACEMENTS) - 1
    for seed in range(5):
        noisy = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35, noise_m=1e-4, rng=np.random.default_rng(seed))
        assert len(speed_minima(noisy.t, noisy.pen)) > 10  # raw noise makes spurious minima
        filtered = zero_phase_lowpass(noisy.pen, 250.0, 10.0)
        found = speed_minima(noisy.t, filtered)
        assert len(found) == len(truth)
        np.testing.assert_allclose(noisy.t[found], clean.t[truth], atol=0.02)


def test_time_aligned_error_matches_a_hand_computed_offset():
    t = np.linspace(0, 1, 101)
    teach = np.c_[t, np.zeros_like(t)]
    pen = teach + [0.0, 0.003]
    np.testing.assert_allclose(time_aligned_error(t, pen, t, teach), 0.003, atol=1e-15)
    # A recording twice as slow compares at the same normalized time.
    np.testing.assert_allclose(time_aligned_error(2 * t, teach, t, teach), 0.0, atol=1e-15)


def test_shape_error_is_distance_to_the_nearest_point_of_the_polyline():
    square = np.array([[0, 0], [1, 0], [1, 1]], dtype=float)
    pen = np.array([[0.5, 0.2], [1.3, 0.5], [2.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(shape_error(pen, square), [0.2, 0.3, np.sqrt(2), 0.0], atol=1e-15)


def test_normalized_profile_runs_from_zero_to_one():
    rec = min_jerk_strokes(DISPLACEMENTS[:1], 0.5, 0.35)
    tn, vn = normalized_profile(rec.t, rec.pen)
    assert tn[0] == 0 and tn[-1] == 1 and vn.max() == 1
    assert abs(tn[np.argmax(vn)] - 0.5) < 0.01  # min-jerk speed is bell shaped, peak mid-way


def _write(path, data, header="t,x,y"):
    np.savetxt(path, data, delimiter=",", header=header, comments="")
    return path


def test_a_tablet_s_jittered_time_stamps_give_the_minima_of_even_sampling():
    fine = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35, fs=5000.0)
    rng = np.random.default_rng(3)
    t = np.arange(0.0, fine.t[-1] - 0.01, 1 / 200)
    t[1:-1] += rng.uniform(-1e-3, 1e-3, len(t) - 2)  # +-1 ms on a 5 ms step, still increasing
    pen = interp_columns(t, fine.t, fine.pen) + rng.normal(0.0, 5e-5, (len(t), 2))
    result, filtered, minima = analyze(Trajectory(t=t, pen=pen, name="jittered"))
    assert result.minima == len(DISPLACEMENTS) - 1  # filtered as if even, the jitter made dozens
    assert filtered.shape == pen.shape
    np.testing.assert_allclose(filtered, interp_columns(t, fine.t, fine.pen), atol=3e-4)


def test_time_stamps_too_uneven_for_an_even_grid_are_refused_before_it_is_allocated():
    t = np.r_[np.arange(150) * 1e-4, 1.0 + np.arange(50)]  # the median step: 0.1 ms of a 50 s span
    with pytest.raises(InvalidInput, match="median time step 0.0001 s is under a tenth of its mean step"):
        analyze(Trajectory(t=t, pen=np.zeros((200, 2)), name="odd"))


def test_a_cut_off_far_below_the_sample_rate_filters_stably():
    fast = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35, fs=300_000.0)  # 10 Hz is 3e-5 of the rate
    result, filtered, _ = analyze(fast)
    assert result.minima == len(DISPLACEMENTS) - 1
    np.testing.assert_allclose(filtered, fast.pen, atol=2e-4)


def test_recording_round_trip_and_analysis(tmp_path):
    rec = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35, noise_m=5e-5, rng=np.random.default_rng(0))
    path = _write(tmp_path / "trial.csv", np.c_[rec.t, rec.pen])
    loaded = load_recording(path)
    np.testing.assert_allclose(loaded.pen, rec.pen)
    result, _, minima = analyze(loaded, rec)
    assert result.minima == 4 and result.shape_error_mm < 0.1


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.__setitem__((5, 0), d[4, 0]), "duplicate time stamp"),
        (lambda d: d.__setitem__((5, 0), d[3, 0]), "time stamps go back at line 7"),
        (
            lambda d: d.__setitem__((slice(10, 14), 1), np.nan),
            r"line 12 holds NaN or inf in its x \(4 rows in all, the last at line 15\)",
        ),
    ],
)
def test_bad_recordings_are_rejected_with_the_file_line(tmp_path, mutate, message):
    rec = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35)
    data = np.c_[rec.t, rec.pen]
    mutate(data)
    with pytest.raises(InvalidInput, match=message):
        load_recording(_write(tmp_path / "bad.csv", data))


@pytest.mark.parametrize(
    "header", ["t,y,x", "x,y,t", "Time [s],Y (m),X_m", '"t","x","y"', "t (sec),x [metres],y [meters]", "y,x"]
)
def test_a_header_s_names_place_the_columns_in_any_order(tmp_path, header):
    rec = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35)
    by_name = {"t": rec.t, "time": rec.t, "x": rec.pen[:, 0], "y": rec.pen[:, 1]}
    names = [c.strip('"').split()[0].split("_")[0].lower() for c in header.split(",")]
    columns = np.c_[tuple(by_name[n] for n in names)]
    loaded = load_recording(_write(tmp_path / "named.csv", columns, header=header), duration=float(rec.t[-1]))
    np.testing.assert_allclose(loaded.t, rec.t, atol=1e-12)
    np.testing.assert_allclose(loaded.pen, rec.pen)


@pytest.mark.parametrize(
    "header, message",
    [
        ("t,x_mm,y_mm", r"line 1, column 2 gives x in a unit other than m; .* convert the column"),
        ("t [ms],x,y", r"line 1, column 1 gives t in a unit other than s"),
        ("t,posx,posy", r"line 1, column 2 is not a column name viapoint reads"),
        ("t,x [\u00b5m],y", r"line 1, column 2 gives x in a unit other than m"),
        ("t,x,x", r"line 1, column 3 names x a second time"),
        ("x,y", r"line 1 names 2 columns, the data rows hold 3"),
    ],
)
def test_a_header_naming_other_columns_or_units_is_refused_naming_the_column(tmp_path, header, message):
    rec = min_jerk_strokes(DISPLACEMENTS, 0.5, 0.35)
    with pytest.raises(InvalidInput, match=message):
        load_recording(_write(tmp_path / "named.csv", np.c_[rec.t, rec.pen], header=header))


def test_wrong_columns_and_too_short_recordings_are_rejected(tmp_path):
    with pytest.raises(InvalidInput, match="expected columns t,x,y or x,y"):
        load_recording(_write(tmp_path / "four.csv", np.zeros((50, 4)), header="t,x,y,z"))
    short = np.c_[np.arange(12) / 250.0, np.zeros((12, 2))]
    rec = load_recording(_write(tmp_path / "short.csv", short))
    with pytest.raises(InvalidInput, match="12 samples are too few for the order-4 filter"):
        analyze(rec, rec)
