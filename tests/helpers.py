"""Helpers the tests share: synthetic recordings, camera projection, video decoding."""

from __future__ import annotations

import mujoco
import numpy as np

from viapoint.data.trajectory import Trajectory
from viapoint.errors import InvalidInput


def min_jerk_strokes(
    displacements: np.ndarray,
    duration: float,
    onset_step: float,
    fs: float = 250.0,
    noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
    rest: float = 0.3,
) -> Trajectory:
    """A synthetic recording: a sum of minimum-jerk strokes (Flash & Henis superposition).

    Stroke i moves the pen by ``displacements[i]`` (s, 2) [m] over ``duration`` s,
    starting at ``rest + i * onset_step`` s, with the pen at rest for ``rest`` s
    before and after; ``noise_m`` adds white position noise drawn from ``rng``.
    """
    displacements = np.asarray(displacements, dtype=float)
    total = (len(displacements) - 1) * onset_step + duration + 2 * rest
    t = np.arange(0.0, total + 0.5 / fs, 1.0 / fs)
    pen = np.zeros((len(t), 2))
    for i, d in enumerate(displacements):
        s = np.clip((t - rest - i * onset_step) / duration, 0.0, 1.0)
        pen += np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, d)
    if noise_m:
        if rng is None:
            raise InvalidInput("noise needs a numpy.random.Generator for reproducibility")
        pen = pen + rng.normal(0.0, noise_m, pen.shape)
    return Trajectory(t=t, pen=pen, name="synthetic")


def project(writer, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (n, 2) (column, row) of plane points (n, 2) [m] in ``writer``'s camera."""
    model, data = writer.model, writer.data
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, writer.camera)
    pos, rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    w, h = writer.size
    f = 0.5 * h / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    z = writer._z if writer._z is not None else 0.0
    rel = (np.hstack([points, np.full((len(points), 1), z)]) - pos) @ rot  # camera frame, looking along -z
    return np.stack([w / 2 + f * rel[:, 0] / -rel[:, 2], h / 2 - f * rel[:, 1] / -rel[:, 2]], axis=-1)


def read_video_frames(path) -> list[np.ndarray]:
    """Decode a video with imageio-ffmpeg (mediapy.read_video fails with its binary)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def plant_library(lib, marker) -> None:
    """Compile at ``lib`` a shared library whose constructor creates the file ``marker`` when it is loaded."""
    import shutil
    import subprocess
    from pathlib import Path

    src = Path(marker).with_suffix(".c")
    src.write_text(
        "#include <stdio.h>\n__attribute__((constructor)) static void run(void) "
        f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n'
    )
    subprocess.run(
        [shutil.which("gcc") or shutil.which("cc"), "-shared", "-fPIC", str(src), "-o", str(lib)], check=True
    )
