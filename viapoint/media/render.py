"""Headless video of the arm writing: EGL offscreen frames, ink, video files.

The ink (the path drawn so far), the faint teaching trajectory and the
via-point markers are added to MuJoCo's scene each frame as line and sphere
geoms (no bodies), then the frame is rendered offscreen. ``MUJOCO_GL=egl`` is
set by ``viapoint/__init__`` before MuJoCo is first imported unless the user
chose a backend.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import shutil
from pathlib import Path

import mujoco
import numpy as np

from viapoint.errors import InvalidInput, RenderError
from viapoint.interp import interp_columns
from viapoint.io import check_destination
from viapoint.limits import check_at_most
from viapoint.physics.arm import MODELS_DIR, Arm, load_arm

SCENE = MODELS_DIR / "scene.xml"
CAMERAS = ("top", "oblique", "paper")
#: Share of the frame the teaching trajectory's box fills with the "paper" camera (the rest is margin).
PAPER_FILL = 0.85
#: Opacity of the arm's geoms with the "paper" camera: faint, so it never hides the ink.
PAPER_ARM_ALPHA = 0.15
INK_RGBA = np.array([0.05, 0.1, 0.6, 1.0], dtype=np.float32)
TEACH_RGBA = np.array([0.6, 0.6, 0.6, 0.5], dtype=np.float32)
VIA_RGBA = np.array([0.85, 0.1, 0.1, 1.0], dtype=np.float32)
#: Height [m] of the ink above the pen site's plane (on the arm's plane).
INK_Z = 0.0
#: Opacity of the arm's geoms, so the ink under the forearm stays visible.
ARM_ALPHA = 0.45
#: Most line geoms of the ink (thinned evenly): 200 segments of a 0.4 m letter are 2 mm each, about
#: 6 pixels at 640x480, and cost a third of the 400 used before (each geom is two Python calls).
MAX_INK_SEGMENTS = 200
#: A longer path gets more segments, one per this length [m], up to ``MAX_LONG_SEGMENTS``: a 2 m word keeps
#: 2 mm segments too.
SEGMENT_LENGTH = 0.002
MAX_LONG_SEGMENTS = 1200
#: Most via-point markers drawn.
MAX_VIA_MARKERS = 200
#: Multisamples of the antialiased frames (MuJoCo's default); without, llvmpipe renders a
#: 640x480 frame in 28 ms instead of 46 ms (measured by scripts/bench.py).
ANTIALIAS_SAMPLES = 4
_EYE = np.eye(3).ravel()
_ZERO = np.zeros(3)
#: Smallest frame side [pixels] worth rendering.
MIN_SIZE = 16
#: Most frames one video may hold (about 11 minutes at 30 frames/s, 9 GB of 640x480 frames).
MAX_FRAMES = 20_000
#: Highest video frame rate [frames/s]: what displays and h264 players show.
MAX_FPS = 240.0
#: Most keyframes in one strip (a 32 x 640 px wide PNG at the default size).
MAX_STRIP_FRAMES = 32


@dataclasses.dataclass(frozen=True, eq=False)
class Movement:
    """What a clip shows.

    Attributes:
        t: (n,) time [s]; q: (n, 2) joint angles [rad]; pen: (n, 2) pen [m].
        teaching: (K, 2) teaching trajectory [m] or None.
        via: (v, 2) via-points [m] (empty allowed).
        caption: text drawn on every frame.
        pen_down: (n,) False where the pen is lifted (no ink); None: always down.
        teaching_down: (K,) the same for the teaching trajectory.
    """

    t: np.ndarray
    q: np.ndarray
    pen: np.ndarray
    teaching: np.ndarray | None = None
    via: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))
    caption: str = ""
    pen_down: np.ndarray | None = None
    teaching_down: np.ndarray | None = None


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480); raises InvalidInput."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InvalidInput(f"size must look like 640x480, got {text!r}") from None
    if w < MIN_SIZE or h < MIN_SIZE:
        raise InvalidInput(f"size {text!r} is too small; frames are at least {MIN_SIZE}x{MIN_SIZE}")
    if w % 2 or h % 2:  # an odd side makes the encoder fall back to 4:4:4 chroma, which most players refuse
        raise InvalidInput(f"size {text!r} has an odd side; H.264 video needs even ones, as {w + w % 2}x{h + h % 2}")
    return w, h


def check_fps(fps: float) -> float:
    """``fps`` if it is a finite frame rate in (0, MAX_FPS]; raises InvalidInput."""
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise InvalidInput(f"fps must be a frame rate above 0 and at most {MAX_FPS:g} frames/s, got {fps!r}")
    return fps


def scene_arm() -> Arm:
    """The arm inside ``models/scene.xml`` (surface, lights, cameras)."""
    return load_arm(SCENE)


class Writer:
    """Renders frames of :class:`Movement`s with one offscreen renderer.

    The writer draws on its own copy of the arm's model (it makes the arm
    translucent), so the arm it was given is left as it was. ``antialias``
    renders with ``ANTIALIAS_SAMPLES`` multisamples (smoother lines, 1.6x
    slower in software rendering).
    Raises InvalidInput for an unknown camera or a size over the offscreen buffer.
    """

    def __init__(
        self, arm: Arm | None = None, size: tuple[int, int] = (640, 480), camera: str = "top", antialias: bool = False
    ):
        import copy

        arm = arm if arm is not None else scene_arm()
        self.model = copy.deepcopy(arm.model)
        self.arm = arm
        model = self.model
        if camera not in CAMERAS or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            raise InvalidInput(f"unknown camera {camera!r}; choose one of {', '.join(CAMERAS)}")
        w, h = size
        bw, bh = model.vis.global_.offwidth, model.vis.global_.offheight
        if w < MIN_SIZE or h < MIN_SIZE:
            raise InvalidInput(f"size {w}x{h} is too small; frames are at least {MIN_SIZE}x{MIN_SIZE}")
        if w > bw or h > bh:
            raise InvalidInput(f"size {w}x{h} is larger than the offscreen buffer {bw}x{bh} of {self.arm.path.name}")
        self.size, self.camera = (w, h), camera
        self.data = mujoco.MjData(model)
        arm_geoms = [i for i in range(model.ngeom) if model.geom_bodyid[i] != 0]
        model.geom_rgba[arm_geoms, 3] = PAPER_ARM_ALPHA if camera == "paper" else ARM_ALPHA
        model.vis.quality.offsamples = ANTIALIAS_SAMPLES if antialias else 0
        budget = model.ngeom + 2 * MAX_LONG_SEGMENTS + MAX_VIA_MARKERS + 50  # 50: the parts' rounding
        try:
            self.renderer = mujoco.Renderer(model, height=h, width=w, max_geom=budget)
        except Exception as exc:  # the GL backend's own errors (PyOpenGL, MuJoCo, a missing library) vary
            raise RenderError(
                f"no offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
                f"({type(exc).__name__}: {exc}); headless rendering needs Mesa's EGL and MUJOCO_GL=egl "
                f"(Debian and Ubuntu: apt-get install libegl1 libgl1 libgles2 libegl-mesa0)"
            ) from exc
        self._z: float | None = None
        self._framed: Movement | None = None  # the movement the "paper" camera was last placed over
        self._measured: Movement | None = None  # the movement ``_segment_count`` was computed for
        self._segment_count = MAX_INK_SEGMENTS

    def close(self) -> None:
        self.renderer.close()

    def _add_lines(self, pts: np.ndarray, rgba: np.ndarray, width: float) -> None:
        scene = self.renderer.scene
        p3 = np.hstack([pts, np.full((len(pts), 1), self._z)])
        first = scene.ngeom
        count = max(0, min(len(p3) - 1, scene.maxgeom - first))
        line, geoms = mujoco.mjtGeom.mjGEOM_LINE, scene.geoms
        for i in range(count):  # a few hundred segments a frame: keep the loop body to the two calls
            g = geoms[first + i]
            mujoco.mjv_initGeom(g, line, _ZERO, _ZERO, _EYE, rgba)
            mujoco.mjv_connector(g, line, width, p3[i], p3[i + 1])
        scene.ngeom = first + count

    def _add_spheres(self, pts: np.ndarray, rgba: np.ndarray, radius: float) -> None:
        scene = self.renderer.scene
        for p in pts:
            if scene.ngeom >= scene.maxgeom:
                return
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(
                g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), np.array([p[0], p[1], self._z]), _EYE, rgba
            )
            scene.ngeom += 1

    def _frame_paper(self, movement: Movement) -> None:
        """Place the "paper" camera straight above ``movement``'s writing so that it fills the frame."""
        pts = movement.teaching if movement.teaching is not None else movement.pen
        down = movement.teaching_down if movement.teaching is not None else movement.pen_down
        pts = pts[down] if down is not None and np.any(down) else pts
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "paper")
        w, h = self.size
        half_fov = math.radians(float(self.model.cam_fovy[cid])) / 2
        # fovy spans the frame's height; the box's larger side, in those terms, sets the distance.
        span = max(float(hi[1] - lo[1]), float(hi[0] - lo[0]) * h / w, 0.01) / PAPER_FILL
        pen_z = float(self.data.site("pen").xpos[2]) if self._z is None else self._z - INK_Z
        height = pen_z + span / (2 * math.tan(half_fov))
        self.model.cam_pos[cid] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), height]
        self._framed = movement

    def frame(self, movement: Movement, t: float) -> np.ndarray:
        """One (h, w, 3) uint8 frame of ``movement`` at time ``t`` [s]."""
        model, data = self.model, self.data
        data.qpos[:] = interp_columns(t, movement.t, movement.q)
        if self.camera == "paper" and self._framed is not movement:
            self._frame_paper(movement)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        if self._z is None:
            self._z = float(data.site("pen").xpos[2]) + INK_Z
        self.renderer.update_scene(data, camera=self.camera)
        if self._measured is not movement:  # once per movement, not per frame
            self._measured, self._segment_count = movement, _segments(movement)
        segments = self._segment_count
        if movement.teaching is not None:
            for part in _thinned(_down_parts(movement.teaching, movement.teaching_down), segments):
                self._add_lines(part, TEACH_RGBA, 2.0)
        shown = movement.t <= t
        down = movement.pen_down[shown] if movement.pen_down is not None else None
        for part in _thinned(_down_parts(movement.pen[shown], down), segments):
            self._add_lines(part, INK_RGBA, 4.0)
        if len(movement.via):
            self._add_spheres(movement.via[:MAX_VIA_MARKERS], VIA_RGBA, 0.003)
        image = self.renderer.render()
        if movement.caption:
            image = caption(image, movement.caption)
        return image

    def frames(self, movement: Movement, fps: float = 30.0, speed: float = 1.0, hold: float = 0.5) -> list[np.ndarray]:
        """Frames at ``fps`` of video time; ``speed`` simulated seconds per video second.

        ``hold`` seconds of video show the finished movement at the end.
        """
        return list(self.iter_frames(movement, fps, speed, hold))

    def iter_frames(self, movement: Movement, fps: float = 30.0, speed: float = 1.0, hold: float = 0.5):
        """The frames of :meth:`frames`, one at a time (to encode while rendering)."""
        if not (hold >= 0):
            raise InvalidInput(f"hold must be non-negative, got {hold}")
        duration = float(movement.t[-1] - movement.t[0])
        check_frame_count([duration], fps, speed, hold)
        n = int(np.floor(duration / speed * fps + 1e-9)) + 1
        times = movement.t[0] + np.arange(n) * speed / fps
        return self._iter(movement, times, int(round(hold * fps)))

    def _iter(self, movement: Movement, times: np.ndarray, held: int):
        image = None
        for t in times:
            image = self.frame(movement, t)
            yield image
        for _ in range(held):
            yield image


def check_frame_count(durations: list[float], fps: float, speed: float, hold: float) -> int:
    """The frames of clips of ``durations`` [s]; raises InvalidInput before any work if they exceed ``MAX_FRAMES``."""
    check_fps(fps)
    if not (np.isfinite(speed) and speed > 0):
        raise InvalidInput(f"speed must be positive and finite, got {speed}")
    for d in durations:  # a clip's length is checked before any frame count is made of it
        check_at_most(float(d), "MAX_DURATION_S", "a clip of duration [s]")
    total = sum(d / speed * fps + 1 + hold * fps for d in durations)  # as a float: inf must not reach floor()
    if not total <= MAX_FRAMES + len(durations):
        raise InvalidInput(
            f"{total:.3g} frames at {fps} fps and speed {speed} exceed the limit of {MAX_FRAMES}; "
            "lower --fps or raise --speed"
        )
    total = sum(math.floor(d / speed * fps + 1e-9) + 1 + round(hold * fps) for d in durations)
    if total > MAX_FRAMES:
        raise InvalidInput(
            f"{total} frames at {fps} fps and speed {speed} exceed the limit of {MAX_FRAMES}; "
            "lower --fps or raise --speed"
        )
    return int(total)


def _segments(movement: Movement) -> int:
    """Line segments for ``movement``'s ink (and its teaching trajectory): about one per ``SEGMENT_LENGTH``."""
    pen = np.asarray(movement.pen[:: max(1, len(movement.pen) // 2000)], dtype=float)
    length = float(np.linalg.norm(np.diff(pen, axis=0), axis=1).sum())
    return int(np.clip(length / SEGMENT_LENGTH, MAX_INK_SEGMENTS, MAX_LONG_SEGMENTS))


def _thinned(parts: list[np.ndarray], segments: int) -> list[np.ndarray]:
    """The polylines of ``parts`` thinned evenly to about ``segments`` segments in all (each keeps its ends)."""
    total = sum(len(p) for p in parts)
    out = []
    for part in parts:
        if total > segments:
            keep = max(2, int(round(len(part) * segments / total)))
            part = part[np.linspace(0, len(part) - 1, keep).round().astype(int)]
        if len(part) > 1:
            out.append(part)
    return out


def _down_parts(pen: np.ndarray, down: np.ndarray | None) -> list[np.ndarray]:
    """The pen-down runs of a path (all of it when ``down`` is None)."""
    if down is None:
        return [pen]
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(down, dtype=int), 0]))
    return [pen[a:b] for a, b in zip(edges[::2], edges[1::2])]


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` (h, w, 3) with ``text`` in a light box at its top left."""
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInput(f"a caption is drawn on an (h, w, 3) RGB frame, got shape {image.shape}")
    (x0, y0), patch = _caption_patch(text, image.shape)
    out = image.copy()
    out[y0 : y0 + patch.shape[0], x0 : x0 + patch.shape[1]] = patch[: out.shape[0] - y0, : out.shape[1] - x0]
    return out


@functools.lru_cache(maxsize=16)
def _caption_patch(text: str, shape: tuple[int, ...]) -> tuple[tuple[int, int], np.ndarray]:
    """The opaque box of a caption, drawn once per text and frame size (drawing it costs 2 ms a frame)."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.new("RGB", (shape[1], shape[0]))
    draw = ImageDraw.Draw(img)
    size = max(12, shape[0] // 28)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:
        font = ImageFont.load_default()
    box = draw.multiline_textbbox((8, 6), text, font=font)  # whole pixels, though Pillow's stub says float
    x0, y0, x1, y1 = int(max(box[0] - 4, 0)), int(max(box[1] - 3, 0)), int(box[2] + 4), int(box[3] + 3)
    draw.rectangle((x0, y0, x1, y1), fill=(255, 255, 255))
    draw.multiline_text((8, 6), text, fill=(20, 20, 20), font=font)
    patch = np.asarray(img)[y0 : y1 + 1, x0 : x1 + 1].copy()
    patch.flags.writeable = False
    return (x0, y0), patch


def check_writable(path: Path) -> Path:
    """Raise InvalidInput unless a file can really be created at ``path`` (not through a link)."""
    import tempfile

    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise InvalidInput(f"cannot write {path}: it is a directory")
    check_destination(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InvalidInput(f"cannot write {path}: {exc.strerror}") from None
    return path


VIDEO_CODECS = {".mp4": "h264", ".gif": "gif"}
#: x264's speed preset for .mp4 (ffmpeg's default is "medium"). Measured at 640x480 on 2 cores,
#: encoding while rendering: 53.5 against 49.7 frames/s end to end, and a smaller file.
H264_PRESET = "veryfast"
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")


def check_video_path(path: Path) -> Path:
    """Raise InvalidInput unless ``path`` is a writable .mp4 or .gif location."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_CODECS:
        raise InvalidInput(f"video path must end in .mp4 or .gif, got {path.name!r}")
    return check_writable(path)


def write_video(frames, path: Path, fps: float = 30.0, preset: str = H264_PRESET) -> Path:
    """Encode ``frames`` (any iterable of equal (h, w, 3) uint8 images) as h264 mp4, or GIF by suffix, atomically.

    Frames are piped to ffmpeg as they come, so a generator of frames is
    rendered while the previous ones are encoded (ffmpeg runs in its own
    process). ``preset``: x264's speed preset for mp4.
    """
    import mediapy

    path = check_video_path(path)
    codec = VIDEO_CODECS[path.suffix.lower()]
    if codec == "h264" and preset not in X264_PRESETS:
        raise InvalidInput(f"preset must be one of {X264_PRESETS}, got {preset!r}")
    if shutil.which("ffmpeg") is None:
        import imageio_ffmpeg

        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise InvalidInput(f"no frames to write to {path}")
    import tempfile

    # A fresh name, created here: ffmpeg follows links, so it must never be handed a name planted beforehand.
    fd, partial_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.partial.", suffix=path.suffix)
    os.close(fd)
    partial = Path(partial_name)
    try:
        args = ["-preset", preset] if codec == "h264" else []
        with mediapy.VideoWriter(partial, shape=first.shape[:2], fps=fps, codec=codec, ffmpeg_args=args) as video:
            video.add_image(first)
            for image in frames:
                video.add_image(image)
        os.chmod(partial, 0o644)
        check_destination(path)
        os.replace(partial, path)
    except (RuntimeError, OSError, BrokenPipeError) as exc:
        raise RenderError(f"encoding {path} failed: {exc}") from None
    finally:
        partial.unlink(missing_ok=True)
    return path


def keyframe_strip(writer: Writer, movement: Movement, count: int = 6) -> np.ndarray:
    """``count`` frames of ``movement`` side by side, (h, count * w, 3)."""
    times = np.linspace(movement.t[0], movement.t[-1], count)
    return np.hstack([writer.frame(movement, t) for t in times])


def write_png(image: np.ndarray, path: Path) -> Path:
    import io

    from PIL import Image

    from viapoint.io import atomic_write_bytes

    path = check_writable(path)
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    atomic_write_bytes(path, buf.getvalue())
    return path


def stage_text(record, stages=None) -> str:
    """A record's stage as a caption says it: its via-points per primitive, or that it polishes
    (``stages``: the run's stages; without them every stage reads as its slots)."""
    if stages is not None and stages[record.stage - 1].polish:
        return stages[record.stage - 1].polish_name
    return f"{record.slots} via/primitive"


def motion_movement(motion, teaching, caption_text: str = "") -> Movement:
    """The :class:`Movement` of an executed motion (``t``, ``q``, ``pen``, ``pen_down``, ``via``: a learn
    trial's replay) over its teaching trajectory."""
    T = teaching
    return Movement(
        t=motion.t,
        q=motion.q,
        pen=motion.pen,
        teaching=T.pen,
        via=T.pen[motion.via],
        caption=caption_text,
        pen_down=motion.pen_down,
        teaching_down=T.pen_down,
    )


def trial_caption(record, stages=None) -> str:
    """A learn trial's caption: its number, stage, via-points per primitive and error."""
    return (
        f"trial {record.trial}  stage {record.stage} ({stage_text(record, stages)})\n"
        f"{record.counts}, error {record.mean_error_mm:.2f} mm"
    )
