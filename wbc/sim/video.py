"""Offscreen video of a run, rendered with MuJoCo's Renderer (``MUJOCO_GL=egl`` headless).

``.gif`` is written with Pillow (installed with matplotlib); ``.mp4`` needs imageio with
ffmpeg (``pip install "imageio[ffmpeg]"``).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import ConfigError

FORMATS = (".gif", ".mp4")


class VideoRecorder:
    """An ``on_step`` hook for :func:`wbc.runner.run` that renders frames and writes them on close.

    Args:
        path: output file (``.gif`` or ``.mp4``).
        fps: frames per second of simulated time.
        width, height: image size [px].
    """

    def __init__(self, path: str, fps: float = 30.0, width: int = 480, height: int = 360) -> None:
        ext = os.path.splitext(path)[1].lower()
        if ext not in FORMATS:
            raise ConfigError(f"video file must end in one of {', '.join(FORMATS)}, got {path!r}")
        if ext == ".mp4":
            try:
                import imageio  # noqa: F401
            except ImportError as exc:
                raise ConfigError('an .mp4 video needs imageio: pip install "imageio[ffmpeg]" (or use .gif)') from exc
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.path, self.ext, self.fps = path, ext, float(fps)
        self.width, self.height = int(width), int(height)
        self.frames: list[np.ndarray] = []
        self._renderer = None
        self._camera = None
        self._next_t = 0.0

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        if t + 1e-9 < self._next_t:
            return
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(sim.model, self.height, self.width)
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = 1
            cam.distance, cam.azimuth, cam.elevation = 3.0, 135.0, -15.0
            self._camera = cam
        self._renderer.update_scene(sim.data, camera=self._camera)
        self.frames.append(self._renderer.render().copy())
        self._next_t = t + 1.0 / self.fps

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        if not self.frames:
            return
        if self.ext == ".gif":
            from PIL import Image

            imgs = [Image.fromarray(f) for f in self.frames]
            imgs[0].save(self.path, save_all=True, append_images=imgs[1:], duration=int(1000 / self.fps), loop=0)
        else:
            import imageio

            imageio.mimsave(self.path, self.frames, fps=self.fps)
