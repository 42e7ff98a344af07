"""Headless EGL rendering: frames, ink, video files, errors."""

from pathlib import Path

import numpy as np
import pytest
from helpers import project, read_video_frames

import viapoint
from viapoint.errors import InvalidInput, RenderError
from viapoint.media.render import Movement, Writer, keyframe_strip, write_png, write_video


@pytest.fixture(scope="module")
def movement(arm):
    points = arm.home_pen + np.array([[-0.05, -0.02], [0.0, 0.03], [0.05, -0.02]])
    plan = viapoint.plan(arm, points, duration=0.8)
    run = viapoint.execute(arm, plan, inverse=False)
    return Movement(run.t, run.q, run.pen, teaching=None, via=points, caption="test clip")


@pytest.fixture(scope="module")
def writer():
    w = Writer(size=(320, 240), camera="top")
    yield w
    w.close()


def test_clip_has_the_right_frame_count_and_size(writer, movement):
    frames = writer.frames(movement, fps=20, hold=0.0)
    assert len(frames) == int(np.floor(0.8 * 20 + 1e-9)) + 1
    assert all(f.shape == (240, 320, 3) and f.dtype == np.uint8 for f in frames)


def test_frames_are_not_blank(writer, movement):
    frame = writer.frame(movement, 0.4)
    assert frame.std() > 10
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50


def test_ink_is_visible_along_the_projected_pen_path(writer, movement):
    bare = Movement(movement.t, movement.q, np.full_like(movement.pen, 10.0))  # its ink lies off-screen
    final_t = movement.t[-1]
    with_ink = writer.frame(Movement(movement.t, movement.q, movement.pen), final_t).astype(int)
    without = writer.frame(bare, final_t).astype(int)
    every_50_ms = int(round(0.05 / (movement.t[1] - movement.t[0])))
    pix = project(writer, movement.pen[::every_50_ms]).round().astype(int)
    inside = (pix[:, 0] >= 0) & (pix[:, 0] < 320) & (pix[:, 1] >= 0) & (pix[:, 1] < 240)
    assert inside.all()
    changed = [
        np.abs(with_ink[r - 1 : r + 2, c - 1 : c + 2] - without[r - 1 : r + 2, c - 1 : c + 2]).sum() > 60
        for c, r in pix
    ]
    assert np.mean(changed) > 0.8
    # Far from the path nothing changes.
    assert np.abs(with_ink[:30, -30:] - without[:30, -30:]).max() == 0


def test_mp4_decodes_back_with_the_right_frame_count(writer, movement, tmp_path):
    frames = writer.frames(movement, fps=15, hold=0.0)
    path = write_video(frames, tmp_path / "clip.mp4", fps=15)
    back = read_video_frames(path)
    assert len(back) == len(frames)
    assert back[0].shape == (240, 320, 3)
    assert np.abs(back[-1].astype(int) - frames[-1].astype(int)).mean() < 8  # lossy h264, same picture


def test_veryfast_and_medium_presets_give_the_same_picture_and_an_unknown_preset_is_invalid_input(
    writer, movement, tmp_path
):
    from viapoint.errors import InvalidInput

    frames = writer.frames(movement, fps=15, hold=0.0)
    fast = read_video_frames(write_video(frames, tmp_path / "fast.mp4", fps=15))
    medium = read_video_frames(write_video(frames, tmp_path / "medium.mp4", fps=15, preset="medium"))
    assert len(fast) == len(medium) == len(frames)
    assert np.abs(fast[-1].astype(int) - medium[-1].astype(int)).mean() < 4
    with pytest.raises(InvalidInput, match="preset must be one of .* got 'quick'"):
        write_video(frames, tmp_path / "bad.mp4", preset="quick")
    assert not (tmp_path / "bad.mp4").exists()


def test_keyframe_strip_and_gif(writer, movement, tmp_path):
    strip = keyframe_strip(writer, movement, count=4)
    assert strip.shape == (240, 4 * 320, 3)
    assert write_png(strip, tmp_path / "strip.png").stat().st_size > 1000
    gif = write_video(writer.frames(movement, fps=10, hold=0.0), tmp_path / "clip.gif", fps=10)
    assert gif.stat().st_size > 1000


def test_a_caption_is_an_opaque_box_of_dark_text_that_leaves_the_rest_of_the_frame_alone():
    from viapoint.media.render import caption

    rng = np.random.default_rng(0)
    first, second = rng.integers(0, 256, (2, 480, 640, 3), dtype=np.uint8)
    a, b = caption(first, "trial 12\nstage 2"), caption(second, "trial 12\nstage 2")
    changed = np.any(a != first, axis=2) | np.any(b != second, axis=2)
    rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    assert rows[0] < 10 and cols[0] < 10 and rows[-1] < 80 and 20 < cols[-1] < 200  # top left
    np.testing.assert_array_equal(a[box], b[box])  # opaque: the same pixels over any frame
    assert (a[box] == 255).all(axis=2).mean() > 0.5 and (a[box] < 60).all(axis=2).any()  # white box, dark text
    outside = np.ones(changed.shape, dtype=bool)
    outside[box] = False
    np.testing.assert_array_equal(a[outside], first[outside])
    assert caption(first, "trial 13").tobytes() != a.tobytes()  # another text, another box
    with pytest.raises(InvalidInput, match=r"\(h, w, 3\) RGB frame, got shape \(480, 640, 4\)"):
        caption(np.zeros((480, 640, 4), dtype=np.uint8), "rgba")


@pytest.mark.parametrize("shape", [(480, 640, 3), (40, 50, 3)])
def test_a_pasted_caption_equals_drawing_it_on_the_frame(shape):
    from PIL import Image, ImageDraw, ImageFont

    from viapoint.media.render import caption

    text = "trial 338 of 338: stage 3\n1 movement, 10 via-points"
    frame = np.random.default_rng(1).integers(0, 256, shape, dtype=np.uint8)
    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=max(12, shape[0] // 28))
    box = draw.multiline_textbbox((8, 6), text, font=font)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(255, 255, 255))
    draw.multiline_text((8, 6), text, fill=(20, 20, 20), font=font)
    np.testing.assert_array_equal(caption(frame, text), np.asarray(img))


def test_unknown_camera_is_rejected():
    with pytest.raises(InvalidInput, match="unknown camera 'side'"):
        Writer(camera="side")


def test_size_over_the_offscreen_buffer_is_rejected():
    with pytest.raises(InvalidInput, match="1920x1080 is larger than the offscreen buffer 1280x720"):
        Writer(size=(1920, 1080))


def test_unwritable_output_path_is_rejected(writer, movement, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InvalidInput, match="cannot write"):
        write_video([writer.frame(movement, 0.0)], blocker / "clip.mp4")


def test_render_cli_errors_on_a_run_directory_without_results(tmp_path, capsys):
    from viapoint.cli import main

    assert main(["render", str(tmp_path), "--out", str(tmp_path / "x.mp4")]) == 2
    assert "not a learn run folder" in capsys.readouterr().err
    (tmp_path / "runs").mkdir()  # a sweep's folder
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "x.mp4")]) == 2
    assert f"not a learn run folder; its runs are in {tmp_path / 'runs'}" in capsys.readouterr().err


def test_render_cli_refuses_an_odd_size_and_points_without_a_plan_before_any_work(tmp_path, capsys):
    from viapoint.cli import main

    assert main(["render", "--plan", "--size", "641x481", "--out", str(tmp_path / "x.mp4")]) == 2
    assert "size '641x481' has an odd side; H.264 video needs even ones, as 642x482" in capsys.readouterr().err
    assert main(["render", str(tmp_path), "--points", "0,0.35", "0.05,0.4"]) == 2
    assert "--points are the via-points of a --plan movement" in capsys.readouterr().err
    assert not (tmp_path / "x.mp4").exists()


def test_render_cli_names_a_run_folder_that_does_not_exist(tmp_path, capsys):
    from viapoint.cli import main

    assert main(["render", str(tmp_path / "nothere")]) == 2
    assert f"no run folder {tmp_path / 'nothere'}: it does not exist" in capsys.readouterr().err


def test_a_machine_without_an_offscreen_gl_context_gets_a_render_error_naming_the_backend(monkeypatch):
    import viapoint.media.render as render

    def no_context(*args, **kwargs):
        raise RuntimeError("EGL is not available")

    monkeypatch.setattr(render.mujoco, "Renderer", no_context)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(RenderError, match=r"MUJOCO_GL='osmesa' \(RuntimeError: EGL is not available\).*Mesa's EGL"):
        Writer()


def test_render_cli_writes_a_learn_trial_video(tmp_path, capsys):
    from viapoint.cli import main

    run = tmp_path / "run"
    assert main(["learn", "--trials", "2", "--out", str(run), "--quiet"]) == 0
    assert "figures fig7, fig8, fig10, fig11, fig12 and final_ink.png" in capsys.readouterr().out  # no Fig. 9 yet
    out = tmp_path / "trial.mp4"
    assert main(["render", str(run), "--trial", "first", "--size", "320x240", "--fps", "10", "--out", str(out)]) == 0
    frames = read_video_frames(out)
    assert len(frames) == int(np.floor(2.58 * 10 + 1e-9)) + 1 + 5


def test_render_cli_writes_beside_the_run_so_same_named_runs_of_two_sweeps_do_not_collide(
    tmp_path, monkeypatch, capsys
):
    from viapoint.cli import main

    monkeypatch.chdir(tmp_path)
    for sweep in ("one", "two"):
        run = Path(sweep) / "runs" / "source-a_seed-0"
        assert main(["learn", "--trials", "2", "--out", str(run), "--quiet"]) == 0
        assert main(["render", str(run), "--trial", "first", "--size", "32x24", "--fps", "2"]) == 0
        assert f"wrote {sweep}/runs/source-a_seed-0-trial1.mp4:" in capsys.readouterr().out
    assert all((tmp_path / s / "runs" / "source-a_seed-0-trial1.mp4").stat().st_size > 0 for s in ("one", "two"))
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("given", ["absolute", "dot"])
def test_render_cli_s_default_video_is_beside_a_run_folder_given_absolute_or_as_dot(
    given, tmp_path, monkeypatch, capsys
):
    from viapoint.cli import main

    run = tmp_path / "runs" / "mine"
    assert main(["learn", "--trials", "2", "--out", str(run), "--quiet"]) == 0
    if given == "dot":
        monkeypatch.chdir(run)
    capsys.readouterr()
    assert main(["render", str(run) if given == "absolute" else ".", "--size", "32x24", "--fps", "2"]) == 0
    shown = str(run.parent / "mine-trial2.mp4") if given == "absolute" else "../mine-trial2.mp4"
    assert f"wrote {shown}:" in capsys.readouterr().out
    assert (run.parent / "mine-trial2.mp4").stat().st_size > 0


def test_render_cli_rejects_a_bad_video_path_before_rendering(tmp_path, capsys):
    from viapoint.cli import main

    assert main(["render", "--plan", "--out", str(tmp_path / "clip.avi")]) == 2
    assert "must end in .mp4 or .gif" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_caption_names_the_polish_stage_instead_of_its_unused_slots():
    from types import SimpleNamespace

    from viapoint.experiments.config import RunConfig
    from viapoint.experiments.runs import montage_records
    from viapoint.media.render import stage_text

    stages = RunConfig().stages
    polish = SimpleNamespace(stage=len(stages) - 1, slots=9, trial=3)
    again = SimpleNamespace(stage=len(stages), slots=9, trial=4)
    learned = SimpleNamespace(stage=2, slots=5, trial=2)
    assert stage_text(polish, stages) == "polish" and stage_text(learned, stages) == "5 via/primitive"
    assert stage_text(again, stages) == "prune again"
    first = SimpleNamespace(stage=1, slots=1, trial=1)
    labels = [label for label, _ in montage_records([first, learned, polish, polish], stages)]
    assert labels == [
        "first trial",
        "end of stage 1 (point-to-point)",
        "end of stage 2 (5 via/primitive)",
        "final movement",
    ]


def test_the_paper_camera_frames_the_writing_so_its_ink_fills_the_frame(movement):
    """The same small stroke: the top camera shows it small; the paper camera fills the frame with it."""
    spans = {}
    for camera in ("top", "paper"):
        w = Writer(size=(320, 240), camera=camera)
        try:
            # Both frames show the stroke as their teaching trajectory (what the paper camera frames).
            bare = Movement(movement.t, movement.q, np.full_like(movement.pen, 10.0), teaching=movement.pen)
            inked = Movement(movement.t, movement.q, movement.pen, teaching=movement.pen)
            with_ink = w.frame(inked, movement.t[-1]).astype(int)
            without = w.frame(bare, movement.t[-1]).astype(int)
        finally:
            w.close()
        rows, cols = np.nonzero(np.abs(with_ink - without).sum(axis=2) > 60)
        spans[camera] = (np.ptp(cols) / 320, np.ptp(rows) / 240)
    # The stroke is 100 x 50 mm: the width binds, and fills PAPER_FILL of the frame (less the line's ends).
    assert 0.75 < spans["paper"][0] < 0.95, spans
    assert spans["paper"][0] > 2.5 * spans["top"][0], spans


def test_figure_labels_name_a_grown_stage_by_both_counts_a_pruning_by_its_via_points_and_a_spent_budget():
    from types import SimpleNamespace

    from viapoint.learning.stages import DEFAULT_STAGES
    from viapoint.media.figures import _stage_label, outcome_line

    grown, polish = DEFAULT_STAGES[2], DEFAULT_STAGES[3]
    first, last = SimpleNamespace(slots=10, n_via=11), SimpleNamespace(slots=15, n_via=16)
    assert _stage_label(grown, first, last) == "10-15 via/prim"
    assert _stage_label(grown, first, first) == "10 via/prim" and _stage_label(polish, first, first) == "polish"
    assert _stage_label(polish, last, first) == "polish (16 to 11 via)"  # it pruned
    done = {"converged": True, "trials": 1000, "budget": 1000}
    assert outcome_line(done) == "converged at trial 1000 (its budget: the polish stages use the trials it leaves)"
    assert outcome_line({**done, "trials": 600}) == "converged at trial 600"


def test_a_pen_that_touches_down_and_stands_is_drawn_as_a_dot_and_a_stroke_as_a_line():
    from viapoint.media.figures import _pen_down_lines, pyplot

    plt = pyplot()
    fig, ax = plt.subplots()
    pen = np.r_[np.full((10, 2), [0.03, 0.02]), np.linspace([0.0, 0.0], [0.02, 0.01], 20)]  # a dot, then a stroke
    down = np.r_[np.ones(9), np.zeros(1), np.ones(20)].astype(bool)
    _pen_down_lines(ax, pen, down, "C0-", lw=1.4, label="executed ink")
    dot, stroke = ax.lines
    plt.close(fig)
    assert stroke.get_marker() in ("None", None, "") and stroke.get_linestyle() == "-"
    assert dot.get_marker() == "o" and dot.get_markersize() == 2.8
    assert np.allclose(dot.get_xydata(), [30.0, 20.0])  # mm
    assert stroke.get_label() == "executed ink" and dot.get_label().startswith("_")  # the legend shows the line
