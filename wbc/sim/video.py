"""Offscreen pictures and video of a run.

:class:`OffscreenRenderer` draws a scene into an RGB array with an OpenGL context of its
own choosing, so it works without a display: ``MUJOCO_GL`` if set (``egl``, ``osmesa``,
``glfw``), else GLFW when ``DISPLAY`` / ``WAYLAND_DISPLAY`` is set and EGL when not. MuJoCo
picks its own default once, when it is first imported, which is too early for a command
line to decide; the renderer therefore makes its context itself and calls ``mjr_render``.

:class:`VideoRecorder` is an ``on_step`` hook of :func:`wbc.runner.run`: it renders frames
at ``fps`` of simulated time and writes them when closed, ``.mp4`` (H.264, through imageio
and the ffmpeg binary that imageio-ffmpeg ships, both dependencies of wbc) or ``.gif``
(Pillow). Everything that can fail before the run (format, writer, output directory,
OpenGL) fails in its constructor, so a bad path costs no simulation.

The camera follows the robot's root body from the front-left, slightly above it.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import ConfigError, SimulationError

FORMATS = (".gif", ".mp4")
WIDTH, HEIGHT = 640, 480  # default image size [px]


def gl_backend() -> str:
    """The OpenGL back-end to render with: ``MUJOCO_GL`` if set, else glfw with a display, egl without."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    return "glfw" if (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) else "egl"


def _gl_context(width: int, height: int):
    backend = gl_backend()
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend in ("glfw", "glx", "1", "on", "true", "enable", "enabled"):
            from mujoco.glfw import GLContext
        else:
            raise ConfigError(f"MUJOCO_GL={backend!r} cannot render offscreen; valid choices: egl, osmesa, glfw")
        ctx = GLContext(width, height)
        ctx.make_current()
    except ConfigError:
        raise
    except Exception as exc:
        hint = "" if backend == "egl" else " (without a display, set MUJOCO_GL=egl)"
        raise SimulationError(f"cannot open an OpenGL context with {backend!r}{hint}: {exc}") from exc
    return ctx


class OffscreenRenderer:
    """Renders a scene's ``MjData`` into (height, width, 3) uint8 images.

    Args:
        width, height: image size [px]; at most the model's offscreen buffer
            (``model.vis.global_.offwidth`` × ``offheight``; wbc scenes: 1920 × 1080).
        distance, azimuth, elevation: the tracking camera [m, deg, deg] (attributes of the
            same names, read at each frame); azimuth 135: from the robot's front left
            (MuJoCo's azimuth is the direction the camera looks in, from +x towards +y).
    """

    def __init__(self, width: int = WIDTH, height: int = HEIGHT, *, distance: float = 3.2,
                 azimuth: float = 135.0, elevation: float = -12.0) -> None:
        if int(width) < 16 or int(height) < 16:
            raise ConfigError(f"image size must be at least 16 × 16 px, got {width} × {height}")
        self.width, self.height = int(width), int(height)
        self.distance, self.azimuth, self.elevation = float(distance), float(azimuth), float(elevation)
        self._ctx = _gl_context(self.width, self.height)
        self._model = None

    def _setup(self, model) -> None:
        import mujoco

        off = (model.vis.global_.offwidth, model.vis.global_.offheight)
        if self.width > off[0] or self.height > off[1]:
            raise ConfigError(f"image {self.width} × {self.height} px is larger than the scene's offscreen buffer "
                              f"{off[0]} × {off[1]} px")
        self._ctx.make_current()
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = 1  # the robot's root body (the world is body 0)
        self.camera = cam
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._model = model

    def render(self, model, data) -> np.ndarray:
        """The image of ``data`` (of ``model``) seen by the tracking camera: (height, width, 3) uint8."""
        import mujoco

        if self._model is not model:
            self._setup(model)
        self._ctx.make_current()
        cam = self.camera  # the view may be changed between frames through the attributes
        cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
        mujoco.mjv_updateScene(model, data, self._opt, self._pert, self.camera, mujoco.mjtCatBit.mjCAT_ALL,
                               self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._mjr)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._mjr)
        return rgb[::-1].copy()  # OpenGL's rows run bottom-up

    def close(self) -> None:
        if self._ctx is not None:
            self._mjr = None
            self._ctx.free()
            self._ctx = None


def check_output_path(path: str, formats: tuple[str, ...]) -> str:
    """The lower-case extension of ``path`` after checking it is one of ``formats`` and its folder is writable."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in formats:
        raise ConfigError(f"output file must end in one of {', '.join(formats)}, got {path!r}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ConfigError(f"the folder of {path!r} does not exist: {folder}")
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"the folder of {path!r} is not writable: {folder}")
    if os.path.isdir(path):
        raise ConfigError(f"{path!r} is a folder, not a file name")
    return ext


def mp4_writer():
    """imageio, checked able to write H.264 (imageio-ffmpeg and its ffmpeg binary present)."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg
    except ImportError as exc:
        raise ConfigError('an .mp4 video needs imageio and imageio-ffmpeg: pip install "imageio[ffmpeg]" '
                          "(or write a .gif)") from exc
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise ConfigError(f"imageio-ffmpeg found no ffmpeg binary: {exc}") from exc
    return imageio


class VideoRecorder:
    """An ``on_step`` hook for :func:`wbc.runner.run` that renders frames and writes them on close.

    Args:
        path: output file (``.gif`` or ``.mp4``); its folder must exist.
        fps: frames per second of simulated time.
        width, height: image size [px] (default 640 × 480; even numbers for ``.mp4``).
        camera: keyword arguments of :class:`OffscreenRenderer` (``distance``, ``azimuth``,
            ``elevation``).
    """

    def __init__(self, path: str, fps: float = 30.0, width: int = WIDTH, height: int = HEIGHT, **camera) -> None:
        self.ext = check_output_path(path, FORMATS)
        if not (fps > 0 and np.isfinite(fps)):
            raise ConfigError(f"fps must be positive, got {fps!r}")
        if self.ext == ".mp4":
            if int(width) % 2 or int(height) % 2:
                raise ConfigError(f"an .mp4 video needs an even width and height, got {width} × {height}")
            self._imageio = mp4_writer()
        self.path, self.fps = path, float(fps)
        self.renderer = OffscreenRenderer(width, height, **camera)
        self.frames: list[np.ndarray] = []
        self._next_t = 0.0

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        if t + 1e-9 < self._next_t:
            return
        self.frames.append(self.renderer.render(sim.model, sim.data))
        self._next_t = t + 1.0 / self.fps

    def close(self) -> None:
        """Write the frames (nothing when none was rendered) and free the OpenGL context."""
        self.renderer.close()
        if not self.frames:
            return
        if self.ext == ".gif":
            from PIL import Image

            imgs = [Image.fromarray(f) for f in self.frames]
            imgs[0].save(self.path, save_all=True, append_images=imgs[1:], duration=int(1000 / self.fps), loop=0)
        else:
            self._imageio.mimsave(self.path, self.frames, fps=self.fps, codec="libx264", quality=7,
                                  macro_block_size=2)
