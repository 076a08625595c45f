"""Offscreen video of a recorded rollout (``tecvp simulate --video FILE.gif|FILE.mp4``).

The rollout's trajectory records the generalised coordinates every ``record_every`` steps
(``rollout.StepRecord.qpos``); each frame sets them on a C-MuJoCo model with the scenario's terrain
(``backend_mujoco.terrain_model``), runs the kinematics (``mj_forward``) and renders the MJCF's ``side``
camera, which tracks the torso. Rendering is offscreen through MuJoCo's ``Renderer``: it needs an OpenGL
back end without a display, chosen by the ``MUJOCO_GL`` environment variable before MuJoCo is imported
(``egl`` works on this project's machines; ``osmesa`` is the software fallback). ``tecvp simulate --video``
sets ``MUJOCO_GL=egl`` when it is unset.

GIFs are written with Pillow (a dependency of matplotlib); MP4 needs the optional ``imageio-ffmpeg``
(``pip install -e ".[video]"``).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from PIL import Image

from tecvp_jax._errors import TecvpError
from tecvp_jax.model import robot
from tecvp_jax.sim import backend_mujoco
from tecvp_jax.store.atomic import atomic_file

FORMATS = (".gif", ".mp4")


class VideoError(TecvpError, RuntimeError):
    """Rendering or writing failed; the message is one line."""


def check_path(path: str) -> None:
    """Refuse a video path before anything runs: its suffix and its folder.

    Raises:
      VideoError: ``path`` does not end in one of ``FORMATS``, its folder does not exist, or it ends in ``.mp4``
        and ``imageio-ffmpeg`` is not installed.
    """
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in FORMATS:
        raise VideoError(f"--video: {path} must end in {' or '.join(FORMATS)}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise VideoError(f"--video: folder {folder} does not exist")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401  # lazy: optional dependency imageio_ffmpeg (extra [video])
        except ImportError:
            raise VideoError('--video: .mp4 needs imageio-ffmpeg (pip install -e ".[video]"); .gif needs nothing')


def frame_indices(times: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the recorded samples for a frame every 1/fps seconds (real time).

    Args:
      times: (T,) the samples' times [s], increasing.
      fps: frames per second [1/s].

    Returns:
      Increasing, distinct indices into ``times``: for each frame time, the first sample at or after it (the
      last sample past the end).
    """
    times = np.asarray(times, np.float64)
    wanted = np.arange(times[0], times[-1] + 1e-9, 1.0 / fps)
    return np.unique(np.clip(np.searchsorted(times, wanted), 0, len(times) - 1))


def render_frames(scenario, trajectory, fps: float = 25.0, width: int = 480, height: int = 270,
                  mj_model=None) -> list:
    """Render a recorded rollout with the MJCF's ``side`` camera, offscreen.

    Args:
      scenario: the rollout's ``scenarios.Scenario`` (its robot, terrain and ramp geoms).
      trajectory: the rollout's ``rollout.StepRecord`` (``time`` (T,) [s], ``qpos`` (T, nq)).
      fps: frames per second (``frame_indices``).
      width: frame width [pixels].
      height: frame height [pixels].
      mj_model: the model to draw (default: the scenario's robot's, ``robot.load_mj_model``).

    Returns:
      RGB frames, each (height, width, 3) uint8; they stop at the first sample whose state is not finite.

    Raises:
      VideoError: no OpenGL back end could render offscreen (names ``MUJOCO_GL``).
    """
    base = robot.load_mj_model(scenario.setup.robot) if mj_model is None else mj_model  # every ramp drawn
    model = backend_mujoco.terrain_model(base, scenario.terrain, scenario.setup.index.ramp_geoms)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    data = mujoco.MjData(model)
    qpos = np.asarray(trajectory.qpos, np.float64)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as error:  # no usable OpenGL back end
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        raise VideoError(f"--video: offscreen rendering failed with MUJOCO_GL={gl} ({type(error).__name__}: "
                         f"{str(error).splitlines()[0] if str(error) else ''}); try MUJOCO_GL=egl or osmesa") from None
    frames = []
    try:
        for i in frame_indices(trajectory.time, fps):
            if not np.all(np.isfinite(qpos[i])):
                break  # a diverged rollout: the video ends where the state did
            data.qpos[:] = qpos[i]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="side")
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


def write_video(frames: list, path: str, fps: float) -> None:
    """Write ``frames`` to ``path`` (.gif with Pillow, .mp4 with imageio-ffmpeg, by the suffix), atomically.

    Args:
      frames: RGB frames, each (height, width, 3) uint8.
      path: the video file (``check_path``).
      fps: frames per second.

    Raises:
      VideoError: ``frames`` is empty.
    """
    if not frames:
        raise VideoError("--video: no frame to write (the rollout's state was not finite)")
    suffix = os.path.splitext(path)[1].lower()
    with atomic_file(path, suffix=suffix) as tmp:  # the writers pick the format by the extension
        if suffix == ".gif":
            images = [Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for f in frames]
            images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0,
                           optimize=True)
        else:
            import imageio_ffmpeg  # lazy: optional dependency imageio_ffmpeg (extra [video])

            height, width = frames[0].shape[:2]
            writer = imageio_ffmpeg.write_frames(tmp, (width, height), fps=fps, codec="libx264",
                                                 pix_fmt_out="yuv420p", macro_block_size=2)
            writer.send(None)
            for frame in frames:
                writer.send(np.ascontiguousarray(frame))
            writer.close()


def record_video(scenario, trajectory, path: str, fps: float, mj_model=None) -> dict:
    """Render ``trajectory`` (``render_frames``) and write it to ``path`` (``write_video``).

    Returns:
      What metrics.json records of it: ``{"file": absolute path, "frames": count, "fps"}``.

    Raises:
      VideoError: rendering failed or no frame could be drawn.
    """
    frames = render_frames(scenario, trajectory, fps=fps, mj_model=mj_model)
    write_video(frames, path, fps)
    return {"file": os.path.abspath(path), "frames": len(frames), "fps": fps}
