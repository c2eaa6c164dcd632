"""A video of a run, rendered by MuJoCo's offscreen renderer (``cdpr-follow run --video``).

The true platform poses of the run's log are replayed on the MuJoCo model of the true robot
and surface (:func:`cdprfollow.sim.plants.mujoco.build_mjcf`, whatever plant ran) and seen from
the scenario's camera. Without a screen MuJoCo needs EGL or OSMesa: :func:`select_gl` probes
them (``MUJOCO_GL=egl``, then ``osmesa``) in a subprocess, before anything runs, and raises a
one-line :class:`~cdprfollow.errors.CdprFollowError` saying why when neither works.

GIF is written with Pillow (a dependency of matplotlib); MP4 needs ``imageio`` with its
``imageio-ffmpeg`` plugin.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cdprfollow.errors import CdprFollowError

_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"0.1\"/></worldbody>"
    "</mujoco>')\n"
    "r = mujoco.Renderer(m, 16, 16)\n"
    "d = mujoco.MjData(m)\n"
    "mujoco.mj_forward(m, d)\n"
    "r.update_scene(d)\n"
    "r.render()\n"
)


class VideoError(CdprFollowError):
    """The video cannot be made (no OpenGL, no encoder, no mujoco)."""


def select_gl() -> str:
    """Choose an OpenGL backend for MuJoCo's offscreen renderer and set ``MUJOCO_GL``.

    Must run before ``mujoco`` is imported in this process. A ``MUJOCO_GL`` already set is the
    only one tried.

    Returns:
        The backend that works (``egl``, ``osmesa`` or the user's).

    Raises:
        VideoError: mujoco is missing or no backend can render (the message says why).
    """
    try:
        import importlib.util

        if importlib.util.find_spec("mujoco") is None:
            raise VideoError("--video needs the MuJoCo renderer: pip install 'cdpr-follow[mujoco]'")
    except ValueError:  # pragma: no cover - a broken install
        pass
    preset = os.environ.get("MUJOCO_GL")
    candidates = [preset] if preset else ["egl", "osmesa"]
    reasons = []
    for backend in candidates:
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend
                   if backend in ("egl", "osmesa") else os.environ.get("PYOPENGL_PLATFORM", ""))
        try:
            proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                                  text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired) as exc:
            reasons.append(f"MUJOCO_GL={backend}: {exc}")
            continue
        if proc.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            if backend in ("egl", "osmesa"):
                os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        reasons.append(f"MUJOCO_GL={backend}: {last}")
    raise VideoError("--video: no OpenGL for MuJoCo's offscreen renderer ("
                     + "; ".join(reasons) + "); install EGL (libegl1) or OSMesa (libosmesa6), "
                     "or run without --video")


def check_path(path: Path) -> Path:
    """Refuse, before the run, a video file name that is neither ``.gif`` nor ``.mp4``."""
    path = Path(path)
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise VideoError(f"--video {path}: expected a .gif or .mp4 file name")
    return path


def _free_camera(mujoco: Any, position: np.ndarray, look_at: np.ndarray) -> Any:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    d = np.asarray(look_at, dtype=float) - np.asarray(position, dtype=float)
    cam.lookat[:] = look_at
    cam.distance = float(np.linalg.norm(d))
    cam.azimuth = math.degrees(math.atan2(d[1], d[0]))
    cam.elevation = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
    return cam


def render_run(result: Any, path: Path, fps: float = 10.0, width: int = 480,
               height: int = 360) -> Path:
    """Render a finished run (:class:`~cdprfollow.study.experiment.RunResult`) to ``path``.

    Args:
        result: the run (its log and its world's true robot and surface).
        path: output file, ``.gif`` or ``.mp4``.
        fps: frames per simulated second.
        width, height: frame size (px).

    Returns:
        ``path``.
    """
    import mujoco

    from cdprfollow.sim.plants.mujoco import build_mjcf

    path = check_path(path)
    suffix = path.suffix.lower()
    writer = None
    if suffix == ".mp4":
        try:
            import imageio.v2 as imageio

            writer = imageio.get_writer(path, fps=fps, macro_block_size=8)
        except Exception as exc:  # noqa: BLE001 - any missing plugin or codec
            raise VideoError(f"--video {path}: MP4 needs imageio with ffmpeg "
                             f"(pip install imageio imageio-ffmpeg): {exc}; "
                             "or ask for a .gif") from None
    exp = result.experiment
    plant, surface, s = exp.world.plant, exp.world.surface, exp.scenario
    robot = plant.robot
    log = result.log
    poses = np.column_stack([log[c] for c in ("true_x", "true_y", "true_z", "true_qw",
                                              "true_qx", "true_qy", "true_qz")])
    t = log["t"]
    xml = build_mjcf(robot, plant.pose, physics_dt=1e-3, damping_time=0.0,
                     tension_limit=1.0, surface=surface)
    xml = xml.replace('offwidth="640" offheight="480"',
                      f'offwidth="{max(640, width)}" offheight="{max(480, height)}"')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    cam = _free_camera(mujoco, np.asarray(s.camera.position), np.asarray(s.camera.look_at))
    frames = []
    try:
        with mujoco.Renderer(model, height, width) as renderer:
            next_t = 0.0
            for k in range(len(t)):
                if t[k] + 1e-9 < next_t:
                    continue
                next_t += 1.0 / fps
                data.qpos[:7] = poses[k]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=cam)
                img = renderer.render()
                if writer is not None:
                    writer.append_data(img)
                else:
                    frames.append(img.copy())
    except mujoco.FatalError as exc:
        raise VideoError(f"--video: MuJoCo's renderer failed ({exc}); select_gl() must run "
                         "before mujoco is first imported") from None
    if writer is not None:
        writer.close()
        return path
    from PIL import Image

    images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.FASTOCTREE)
              for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=int(round(1000.0 / fps)), loop=0, optimize=False)
    return path
