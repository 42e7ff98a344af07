"""Every class of bad input gets a viapoint.errors error naming the problem, or a correct result."""

import dataclasses
import tracemalloc
import warnings

import numpy as np
import pytest
from helpers import min_jerk_strokes

import viapoint
from viapoint.analysis.movement import analyze, shape_error
from viapoint.cli import main
from viapoint.data.trajectory import MAX_ABS_VALUE, load_recording
from viapoint.errors import InvalidInput, PlanningError
from viapoint.physics import planner as planner_module
from viapoint.physics.planner import MAX_JOINT_TORQUE, SOLVED, Planner, check_solution

FIVE = ((-0.06, -0.02), (-0.02, 0.03), (0.02, -0.01), (0.05, 0.025), (0.07, -0.02))


# -- planner --------------------------------------------------------------------------
def test_a_duration_too_short_for_the_grid_names_the_shortest_allowed(arm):
    pts = arm.home_pen + np.array(FIVE)
    with pytest.raises(
        InvalidInput,
        match=r"duration 0.001 s is too short for the planner's grid: 4 segments of 8 "
        r"intervals need at least 0.0032 s \(MIN_INTERVAL_S = 0.0001 s",
    ):
        viapoint.plan(arm, pts, duration=0.001)
    with pytest.raises(
        InvalidInput,
        match=r"segment 1 \(times\[1\]=0.5 to times\[2\]=0.501\) lasts 0.001 s, too short "
        r"for the planner's grid: with 12 intervals it must last at least 0.0012 s",
    ):
        viapoint.plan(arm, pts, times=[0.0, 0.5, 0.501, 1.0, 1.5])
    with pytest.raises(InvalidInput, match=r"must span at least 2 simulation steps of 0.004 s, 0.008 s"):
        viapoint.plan(arm, pts, duration=0.001, criterion="hand_jerk")
    with pytest.raises(InvalidInput, match=r"must span at least 2 simulation steps of 0.004 s, 0.008 s"):
        viapoint.plan(arm, pts, duration=0.0064)  # long enough for the grid, not for the simulation
    assert viapoint.plan(arm, pts, duration=0.008).solver.status in SOLVED  # the named shortest works


def test_check_with_a_sub_millisecond_duration_exits_with_the_error(tmp_path, capsys):
    for criterion in ("ctc", "tc", "hand_jerk", "angle_jerk"):
        assert main(["check", "--duration", "0.001", "--criterion", criterion, "--out", str(tmp_path)]) == 2
        assert "too short" in capsys.readouterr().err


@pytest.mark.parametrize(
    "points, message",
    [
        ("0.1,0.4", r"points must hold real numbers, got <U7 values: '0.1,0.4'"),
        (
            [[0.1, 0.4], [0.1]],
            r"points must be a rectangular array of numbers, got the ragged \[\[0.1, 0.4\], \[0.1\]\]",
        ),
        ([["a", "b"], ["c", "d"]], r"points must hold real numbers, got <U1 values"),
        ([[0.1 + 1j, 0.4], [0.1, 0.4]], r"points must hold real numbers, got complex128 values"),
    ],
)
def test_points_that_are_not_a_numeric_array_are_invalid_input(arm, points, message):
    with pytest.raises(InvalidInput, match=message):
        viapoint.plan(arm, points, duration=1.0)


@pytest.mark.parametrize("duration", [True, "1", [1.0]])
def test_a_duration_that_is_not_a_number_is_invalid_input(arm, duration):
    message = r"duration must be a number of seconds, got " + repr(duration).replace("[", r"\[")
    with pytest.raises(InvalidInput, match=message):
        viapoint.plan(arm, arm.home_pen + np.array(FIVE[:2]), duration=duration)


def test_execute_without_a_plan_is_invalid_input(arm):
    with pytest.raises(InvalidInput, match="execute needs a Plan, got NoneType"):
        viapoint.execute(arm, None)


def test_a_sample_spacing_off_the_simulation_steps_is_invalid_input(arm):
    from viapoint.data.sources import teaching_trajectory
    from viapoint.learning.trial import TrialEnv

    with pytest.raises(
        InvalidInput, match=r"a: sample spacing 0.01 s is not a multiple of the simulation step 0.004 s"
    ):
        TrialEnv(arm, teaching_trajectory("a", arm, sample_dt=0.01))
    assert TrialEnv(arm, teaching_trajectory("a", arm, sample_dt=0.016)).K > 0


def test_an_acceptable_only_plan_beyond_the_torque_bound_is_a_planning_error(arm):
    # The input check rejects this 1 ms movement, so the solver is called directly, as before the check.
    planner = Planner(arm)
    pts = arm.home_pen + np.array([[-0.05, 0.0], [0.05, 0.0]])
    with pytest.raises(
        PlanningError,
        match=r"reached only IPOPT's acceptable level, with joint torques up to "
        r"\d\.\d+e\+05 N m, beyond the physiological bound of 100 N m",
    ) as info:
        planner._solve(pts, arm.inverse_kinematics(pts), np.array([0.001]), planner_module.MIN_INTERVALS, free=False)
    assert info.value.status == "Solved_To_Acceptable_Level"


def test_the_torque_bound_applies_to_acceptable_plans_only(arm):
    good = viapoint.plan(arm, arm.home_pen + np.array(FIVE), duration=1.6)
    assert np.abs(good.tau).max() < MAX_JOINT_TORQUE
    acceptable = dataclasses.replace(good, solver=dataclasses.replace(good.solver, status=planner_module.ACCEPTABLE))
    check_solution(acceptable, "a plan")  # within the bound: a success
    big = dataclasses.replace(acceptable, tau=acceptable.tau * 1e3)
    with pytest.raises(PlanningError, match="beyond the physiological bound"):
        check_solution(big, "a plan")
    check_solution(dataclasses.replace(big, solver=good.solver), "a plan")  # converged: the model's answer


# -- recordings and analyze -------------------------------------------------------------
def _recording(tmp_path, name="rec.csv", pen=None, t=None, encoding="utf-8"):
    rec = min_jerk_strokes(np.array([[0.03, 0.01], [-0.01, 0.03], [0.02, -0.02]]), 0.5, 0.35)
    t = rec.t if t is None else t
    pen = rec.pen + [0.0, 0.4] if pen is None else pen
    path = tmp_path / name
    rows = "".join(f"{float(a)!r},{float(x)!r},{float(y)!r}\n" for a, (x, y) in zip(t, pen))
    path.write_bytes(("t,x,y\n" + rows).encode(encoding))
    return path


def _recording_with_line(tmp_path, index: int, line: str):
    """The default recording with its line ``index`` (0 is the header) replaced by ``line``."""
    path = _recording(tmp_path)
    lines = path.read_text().splitlines()
    lines[index] = line
    path.write_text("\n".join(lines) + "\n")
    return path


def _analyze_error(path, capsys):
    assert main(["analyze", str(path), "--out", str(path.parent / "out")]) == 2
    return capsys.readouterr().err


def test_binary_and_random_files_are_not_text(tmp_path, capsys):
    rng = np.random.default_rng(0)
    (tmp_path / "random.csv").write_bytes(rng.bytes(4096))
    (tmp_path / "nul.csv").write_bytes(b"t,x,y\n0,\x00,1\n")
    latin = "t,x,y\n0,0.1,0.4 café\n".encode("latin-1")  # no NUL, not UTF-8
    (tmp_path / "latin.csv").write_bytes(latin)
    assert "random.csv: not a text CSV file (it holds NUL bytes" in _analyze_error(tmp_path / "random.csv", capsys)
    assert "nul.csv: not a text CSV file (it holds NUL bytes" in _analyze_error(tmp_path / "nul.csv", capsys)
    err = _analyze_error(tmp_path / "latin.csv", capsys)
    assert f"latin.csv: not a text CSV file (byte {latin.index(0xE9)} is not utf-8)" in err


def test_utf16_and_utf8_bom_files_read_like_utf8(tmp_path):
    plain = load_recording(_recording(tmp_path))
    for encoding in ("utf-16", "utf-8-sig"):
        other = load_recording(_recording(tmp_path, f"{encoding}.csv", encoding=encoding))
        np.testing.assert_array_equal(other.t, plain.t)
        np.testing.assert_array_equal(other.pen, plain.pen)


def test_values_beyond_the_largest_magnitude_are_rejected_naming_the_line(tmp_path, capsys):
    err = _analyze_error(_recording_with_line(tmp_path, 5, "0.016,1e300,0.4"), capsys)
    assert f"line 6 holds [0.016, 1e+300, 0.4], beyond the largest magnitude {MAX_ABS_VALUE:g}" in err


def test_a_motionless_pen_has_no_speed_minima(tmp_path):
    t = np.arange(0, 2, 0.004)
    still = np.tile([0.1, 0.4], (len(t), 1))
    noisy = still + np.random.default_rng(1).normal(0, 1e-4, still.shape)  # 0.1 mm of tablet noise
    for name, pen in (("still.csv", still), ("noisy.csv", noisy)):
        result, _, minima = analyze(load_recording(_recording(tmp_path, name, pen, t)))
        assert result.minima == 0 and len(minima) == 0, name
        assert result.peak_speed_m_s < 0.005
    moving, _, _ = analyze(load_recording(_recording(tmp_path)))
    assert moving.minima == 2  # three strokes: the pen still slows down twice


def test_a_gap_in_the_time_stamps_is_rejected_naming_the_lines(tmp_path, capsys):
    rec = min_jerk_strokes(np.array([[0.03, 0.01]]), 0.5, 0.35)
    t = rec.t.copy()
    t[100:] += 1000.0
    err = _analyze_error(_recording(tmp_path, t=t, pen=rec.pen + [0, 0.4]), capsys)
    assert "a gap of 1000 s in the time stamps between line 101 (t = 0.396) and line 102 (t = 1000.4)" in err
    assert "over 10 times the median step 0.004 s" in err


def test_a_non_numeric_cell_is_named_as_such_not_as_a_nan_gap(tmp_path, capsys):
    err = _analyze_error(_recording_with_line(tmp_path, 20, "0.076,abc,0.4"), capsys)
    assert "line 21, column 2 is not a number" in err and "abc" not in err and "NaN" not in err


def test_units_off_by_a_thousand_are_refused_with_the_likely_cause(tmp_path, capsys):
    rec = min_jerk_strokes(np.array([[0.03, 0.01], [-0.01, 0.03], [0.02, -0.02]]), 0.5, 0.35)
    mm = _recording(tmp_path, "mm.csv", pen=(rec.pen + [0.0, 0.4]) * 1e3)
    err = _analyze_error(mm, capsys)
    assert "mm.csv: the pen's peak speed is" in err and "are the positions in millimetres?" in err
    assert main(["learn", "--letter", str(mm), "--size", "native", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "outside the reachable annulus" in err and "positions are in metres: are these in millimetres?" in err
    ms = _recording(tmp_path, "ms.csv", t=rec.t * 1e3)
    assert "the samples are 4 s apart: are the time stamps in milliseconds" in _analyze_error(ms, capsys)


def test_x_y_recordings_are_analysed_with_their_duration_and_nothing_is_printed_before_a_bad_file(tmp_path, capsys):
    good = _recording(tmp_path, "good.csv")
    xy = tmp_path / "xy.csv"
    xy.write_text("".join(line.split(",", 1)[1] + "\n" for line in good.read_text().splitlines()[1:]))
    assert main(["analyze", str(good), str(xy), "--out", str(tmp_path / "out")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "xy.csv: x,y data have no time column; give their duration (--duration S" in err
    assert "or duration= from Python), none given" in err
    assert not (tmp_path / "out").exists()
    assert main(["analyze", str(xy), "--duration", "2.0", "--out", str(tmp_path / "out")]) == 0
    assert "xy.csv: 2.00 s, 2 speed minima" in capsys.readouterr().out


def test_a_recording_shorter_than_the_cut_off_s_period_is_refused_not_flattened(tmp_path, capsys):
    t = np.arange(0.0, 0.05, 0.001)
    path = _recording(tmp_path, "short.csv", pen=np.c_[0.3 * t / t[-1], np.full(len(t), 0.4)], t=t)
    assert "0.049 s is shorter than one period of the 10 Hz cut-off" in _analyze_error(path, capsys)


def test_a_semicolon_separated_file_is_told_what_separator_is_read(tmp_path, capsys):
    path = tmp_path / "semi.csv"
    path.write_text("t;x;y\n" + "".join(f"{i * 0.004};0,1;0,4\n" for i in range(50)))
    err = _analyze_error(path, capsys)
    assert "line 2, column 1 is not a number (cells are separated by commas, with a decimal point)" in err
    path.write_text("t;x;y\n" + "".join(f"{i * 0.004},0.1,0.4\n" for i in range(50)))  # the header alone
    assert "line 1 names 1 column, the data rows hold 3 (cells are separated by commas" in _analyze_error(path, capsys)
    path.write_text("".join(f"{i * 0.004};0,1;0,4\n" for i in range(50)))  # no header
    assert "is not a header either" in (err := _analyze_error(path, capsys)) and "separated by commas" in err


def test_a_recording_of_one_resting_point_is_refused_naming_the_file(tmp_path, capsys):
    path = _recording(tmp_path, "still.csv", pen=np.tile([0.0, 0.4], (200, 1)), t=np.arange(200) * 0.004)
    assert main(["learn", "--letter", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "still.csv: the shape has no extent: every sample is the same point" in capsys.readouterr().err


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,x,y\n0,0.1,0.4\n", "1 sample; a recording needs at least 2"),
        ("", "the file is empty"),
        ("\n  \n", "the file is empty"),
        ("t,x,y\n", "no data rows after the header"),
        ("t,x,y\n0,0.1,0.4\n0.004,0.1\n", "line 3 has 2 columns, the lines before it 3"),
        ("t,x,y,\n0,0.1,0.4\n", "line 1, column 4 is empty (a comma at the end of the line?); a header names"),
        ("0,0.1,0.4,\n0.004,0.1,0.4,\n", "line 1, column 4 is empty (a comma at the end of the line?); a data row"),
    ],
)
def test_too_short_and_empty_recordings_are_rejected_without_warnings(tmp_path, capsys, text, message):
    path = tmp_path / "short.csv"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert message in _analyze_error(path, capsys)


def test_npy_recordings_that_are_empty_or_objects_are_rejected(tmp_path, capsys):
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    np.save(tmp_path / "objects.npy", np.array([[0, "a", None]], dtype=object), allow_pickle=True)
    np.save(tmp_path / "text.npy", np.array([["0", "0.1", "0.4"]] * 3))
    assert "empty.npy: 0 samples; a recording needs at least 2" in _analyze_error(tmp_path / "empty.npy", capsys)
    assert "Object arrays cannot be loaded when allow_pickle=False" in _analyze_error(tmp_path / "objects.npy", capsys)
    assert "text.npy: holds <U3 values, not numbers" in _analyze_error(tmp_path / "text.npy", capsys)


def test_a_one_sample_trajectory_given_to_analyze_is_invalid_input():
    with pytest.raises(InvalidInput, match="one: 1 sample; a recording needs at least 2"):
        analyze(viapoint.Trajectory(t=np.zeros(1), pen=np.zeros((1, 2)), name="one"))


def test_shape_error_is_exact_and_its_memory_bounded():
    rng = np.random.default_rng(2)
    teach = np.cumsum(rng.normal(0, 0.003, (400, 2)), axis=0)
    teach[200:] += [0.2, 0.0]  # one segment 50x longer than the others
    pen = rng.normal(0, 0.05, (3000, 2))
    a, ab = teach[:-1], np.diff(teach, axis=0)
    s = np.clip(((pen[:, None] - a) * ab).sum(2) / (ab**2).sum(1), 0, 1)
    brute = np.linalg.norm(pen[:, None] - (a + s[..., None] * ab), axis=2).min(1)
    np.testing.assert_allclose(shape_error(pen, teach), brute, rtol=0, atol=1e-15)
    # 300 000 points against 3000 segments: the (n, K, 2) broadcast would take 14 GB.
    th = np.linspace(0, 2 * np.pi, 300_000)
    long_pen = np.c_[np.cos(th), np.sin(3 * th)] * 0.05
    tracemalloc.start()
    shape_error(long_pen, long_pen[::100])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 150 * 2**20, peak


# -- render ---------------------------------------------------------------------------
@pytest.fixture()
def no_work(monkeypatch):
    """Fail the test if rendering or planning starts."""

    def refuse(*a, **k):
        raise AssertionError("work started before the input was checked")

    monkeypatch.setattr("viapoint.physics.planner.Planner.plan", refuse)
    monkeypatch.setattr("viapoint.media.render.Writer.__init__", refuse)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fps", "1e9"], "fps must be a frame rate above 0 and at most 240 frames/s, got 1000000000.0"),
        (["--fps", "100", "--speed", "1e-6"], "frames at 100.0 fps and speed 1e-06 exceed the limit of 20000"),
        (["--size", "1x1"], "size '1x1' is too small; frames are at least 16x16"),
        (["--size", "15x480"], "size '15x480' is too small"),
        (["--strip-frames", "33", "--strip", "s.png"], "--strip-frames must be at most 32, got 33"),
    ],
)
def test_render_rejects_bad_settings_before_any_work(tmp_path, capsys, no_work, args, message):
    assert main(["render", "--plan", "--out", str(tmp_path / "v.mp4"), *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fps", "inf"], "argument --fps: expected a positive finite float, got 'inf'"),
        (["--fps", "nan"], "argument --fps: expected a positive finite float, got 'nan'"),
        (["--strip-frames", "0"], "argument --strip-frames: expected a positive finite int, got '0'"),
        (["--strip-frames", "-3"], "argument --strip-frames: expected a positive finite int, got '-3'"),
    ],
)
def test_render_arguments_out_of_range_are_argparse_errors(capsys, no_work, args, message):
    with pytest.raises(SystemExit):
        main(["render", "--plan", *args])
    assert message in capsys.readouterr().err


def test_learn_with_a_negative_seed_exits_with_the_error(tmp_path, capsys):
    assert main(["learn", "--seed", "-1", "--trials", "1", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "seed must be an integer >= 0, got -1" in capsys.readouterr().err


def test_a_negative_point_is_a_point_not_an_option(tmp_path, capsys, arm):
    x, y = arm.home_pen
    assert main(["check", "--points", f"{x - 0.05:.3f},{y:.3f}", "-0.0,0.0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "point 1 at [-0.0, 0.0] m" in err  # parsed as a point, then found unreachable


@pytest.mark.slow
def test_analyze_of_a_recording_of_the_most_rows_allowed_stays_under_1_gb(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench", Path(__file__).parents[1] / "scripts" / "bench.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    result = bench.analyze_peak_memory(bench.write_long_recording(tmp_path / "long.csv"), tmp_path / "out")
    from viapoint.limits import MAX_RECORDING_ROWS

    assert result["rows"] == MAX_RECORDING_ROWS == 1_000_000
    assert result["peak resident memory [MB]"] < 1024, result
