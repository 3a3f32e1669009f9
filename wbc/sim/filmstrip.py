"""Filmstrips: key frames of runs, side by side in one PNG.

:class:`KeyFrames` is an ``on_step`` hook of :func:`wbc.runner.run` that renders the scene
at given simulated times (and, when the run ends before the last of them, its final state,
so a fall is shown as it ended). :func:`compose` lays out strips of frames as one image:
one row per strip (e.g. one per controller), one column per key time, each frame stamped
with its time, each row headed by its label, the whole under a title.

The choices of a behaviour's filmstrip live here once, for ``wbc bench`` (which records
the key frames of every run as it runs, :class:`RunFrames`, and whose report composes
them) and for ``benchmarks/make_filmstrips.py``: the key times (:func:`frame_times`:
around the push of stand, through the flight of jump, else evenly spaced), the camera
(:func:`camera`: from the front left, or from the side where a prop stands in front of
the robot), the condition shown (:data:`SHOWN_CONDITION`), the row labels and the title.
A picture is a by-product: :class:`RunFrames` never fails the run it films; a rendering
that cannot be done (no OpenGL) is recorded as its reason instead of frames.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .video import OffscreenRenderer

END_TOLERANCE = 0.02  # [s] a run that ends closer than this to the last key time ran to its end
N_FRAMES = 6  # key frames per run
FRAME_SIZE = (320, 240)  # width, height of a key frame [px]
#: the condition a behaviour's filmstrip shows when it ran (stand: a push, so that something happens)
SHOWN_CONDITION = {"stand": "push=150"}
#: tracking-camera overrides per behaviour: a side view where a prop stands in front of the robot
CAMERA = {"climb_ladder": {"azimuth": 60.0, "distance": 3.8}, "wipe_window": {"azimuth": 40.0, "distance": 3.0}}


def key_times(duration: float, n: int = 6) -> tuple[float, ...]:
    """``n`` evenly spaced times over ``[0, duration]`` [s], both ends included."""
    if not (duration > 0 and np.isfinite(duration)):
        raise ConfigError(f"duration must be positive [s], got {duration!r}")
    if int(n) < 2:
        raise ConfigError(f"a filmstrip needs at least 2 key frames, got {n!r}")
    return tuple(float(t) for t in np.linspace(0.0, duration, int(n)))


def frame_times(task: str, bcls, n: int = N_FRAMES, duration: float | None = None) -> tuple[float, ...]:
    """Key times [s] of a run of ``task`` (behaviour class ``bcls``) lasting ``duration`` [s].

    Evenly spaced over the run, but with 6 frames of a full-length run around its events:
    stand around its push (``bcls.push_time``), jump at squat, take-off, apex, touch-down,
    landing and end. ``duration`` defaults to the behaviour's own.
    """
    full = float(bcls.duration)
    duration = full if duration is None else float(duration)
    if n == 6 and duration >= full - 1e-9 and task == "stand":
        t0 = bcls.push_time
        return (0.0, t0, t0 + 0.15, t0 + 0.35, t0 + 0.8, full)
    if n == 6 and duration >= full - 1e-9 and task == "jump":
        takeoff = bcls.t_start + bcls.t_squat + bcls.t_push
        flight = 2.0 * bcls.takeoff_velocity / 9.81  # ballistic flight time [s] of the take-off velocity
        return (bcls.t_start + bcls.t_squat, takeoff, takeoff + flight / 2, takeoff + flight,
                takeoff + flight + bcls.t_land_absorb, full)
    return key_times(duration, n)


def camera(task: str) -> dict[str, float]:
    """The tracking camera of ``task``'s filmstrip: ``azimuth`` [deg] and ``distance`` [m]."""
    return {"azimuth": 135.0, "distance": 3.2, **CAMERA.get(task, {})}


#: a filmstrip label's verdict is wrapped at this many characters, on at most LABEL_LINES lines
LABEL_WIDTH, LABEL_LINES = 24, 4


def strip_label(controller: str, success: bool, failure: str | None) -> str:
    """A filmstrip row's label: the controller, then its verdict, wrapped (a longer failure
    reason ends in an ellipsis on the last line; the report's table has it whole)."""
    if success:
        return f"{controller}\nsuccess"
    lines = textwrap.wrap("failed: " + (failure or "criteria not met"), LABEL_WIDTH,
                          max_lines=LABEL_LINES, placeholder=" …")
    return "\n".join([controller, *lines])


def strip_title(task: str, robot: str, condition: str) -> str:
    """A filmstrip's title: the behaviour, its robot and condition."""
    return f"{task} ({robot}, {condition}): key frames with each controller"


@dataclass
class Frame:
    """One key frame: the image (h, w, 3) uint8 and its simulated time t [s]; ``last`` marks a run's end."""

    image: np.ndarray
    t: float
    last: bool = False


class KeyFrames:
    """An ``on_step`` hook that renders the scene at ``times`` [s] (sorted, ascending).

    A final frame taken because the run stopped more than :data:`END_TOLERANCE` before the
    last key time is marked ``last`` (stamped "(end)" by :func:`compose`).

    Args:
        times: simulated times of the key frames [s]; a frame is taken at the first step
            at or after each time.
        width, height: frame size [px].
        renderer: an :class:`~wbc.sim.video.OffscreenRenderer` to share (one per process
            is enough); by default one of its own, freed by :meth:`close`.
    """

    def __init__(self, times: Sequence[float], width: int = 320, height: int = 240,
                 renderer: OffscreenRenderer | None = None) -> None:
        self.times = sorted(float(t) for t in times)
        if not self.times:
            raise ConfigError("KeyFrames needs at least one time")
        self._own = renderer is None
        self.renderer = renderer or OffscreenRenderer(width, height)
        self.frames: list[Frame] = []
        self._k = 0
        self._sim = None
        self._t = 0.0

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        self._sim, self._t = sim, t
        if self._k < len(self.times) and t + 1e-9 >= self.times[self._k]:
            self.frames.append(Frame(self.renderer.render(sim.model, sim.data), t))
            while self._k < len(self.times) and t + 1e-9 >= self.times[self._k]:
                self._k += 1

    def close(self) -> list[Frame]:
        """Render the final state if the run stopped before the last key time; free the renderer."""
        if self._k < len(self.times) and self._sim is not None:
            sim = self._sim
            early = self.times[-1] - self._t > END_TOLERANCE  # not just the last step short of the end
            self.frames.append(Frame(self.renderer.render(sim.model, sim.data), self._t, last=early))
        if self._own:
            self.renderer.close()
        return self.frames


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one bitmap size
        return ImageFont.load_default()


def compose(strips: Sequence[tuple[str, Sequence[Frame]]], path: str, title: str = "") -> str:
    """Write strips of frames as one PNG: a row per (label, frames), a column per key frame.

    Rows shorter than the longest (a run that ended early) leave their last cells empty. The
    label column is as wide as the widest label line (at least 150 px). Returns ``path``.
    """
    from PIL import Image, ImageDraw

    strips = [(label, list(frames)) for label, frames in strips if frames]
    if not strips:
        raise ConfigError("compose needs at least one strip with frames")
    if not path.lower().endswith(".png"):
        raise ConfigError(f"a filmstrip is a .png file, got {path!r}")
    h, w = strips[0][1][0].image.shape[:2]
    ncol = max(len(f) for _, f in strips)
    big, small = _font(20), _font(15)
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    widths = [measure.textbbox((0, 0), line, font=small if k else big)[2]
              for label, _ in strips for k, line in enumerate(label.split("\n"))]
    label_w, title_h, gap = max(150, max(widths) + 16), 34 if title else 0, 4
    W = label_w + ncol * (w + gap)
    H = title_h + len(strips) * (h + gap)
    sheet = Image.new("RGB", (W, H), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((8, 6), title, fill=(20, 20, 20), font=big)
    for r, (label, frames) in enumerate(strips):
        y = title_h + r * (h + gap)
        for k, line in enumerate(label.split("\n")):
            draw.text((8, y + h // 2 - 12 + 20 * k), line, fill=(20, 20, 20), font=small if k else big)
        for c, fr in enumerate(frames):
            if fr.image.shape[:2] != (h, w):
                raise ConfigError(f"frames differ in size: {fr.image.shape[:2]} and {(h, w)}")
            x = label_w + c * (w + gap)
            sheet.paste(Image.fromarray(fr.image), (x, y))
            stamp = f"t = {fr.t:.1f} s" + (" (end)" if fr.last else "")
            box = draw.textbbox((x + 6, y + 4), stamp, font=small)
            draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(255, 255, 255))
            draw.text((x + 6, y + 4), stamp, fill=(20, 20, 20), font=small)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    sheet.save(path, optimize=True)
    return path


_RENDERERS: dict[tuple[int, int], OffscreenRenderer] = {}


def shared_renderer(width: int, height: int) -> OffscreenRenderer:
    """One offscreen renderer per image size and process, kept open for the process's next runs."""
    if (width, height) not in _RENDERERS:
        _RENDERERS[(width, height)] = OffscreenRenderer(width, height)
    return _RENDERERS[(width, height)]


class RunFrames:
    """An ``on_step`` hook recording a run's key frames (:class:`KeyFrames`) that never fails the run.

    A renderer that cannot be made (no OpenGL context) or a frame that cannot be rendered
    stops the recording; :attr:`error` then says why, and :meth:`save` writes no frames.

    Args:
        task, bcls: the behaviour's name and class (for :func:`frame_times` and :func:`camera`).
        duration: the run's simulated time [s].
        n, size: key frames per run and their (width, height) [px].
    """

    def __init__(self, task: str, bcls, duration: float, n: int = N_FRAMES,
                 size: tuple[int, int] = FRAME_SIZE) -> None:
        self.error: str | None = None
        self.hook: KeyFrames | None = None
        try:
            renderer = shared_renderer(*size)
            view = camera(task)
            renderer.azimuth, renderer.distance = view["azimuth"], view["distance"]
            self.hook = KeyFrames(frame_times(task, bcls, n, duration), renderer=renderer)
        except Exception as exc:  # no OpenGL here: the run goes on without pictures
            self._stop(exc)

    def _stop(self, exc: Exception) -> None:
        self.error = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        self.hook = None

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        if self.hook is not None:
            try:
                self.hook(i, t, sim, cmd)
            except Exception as exc:
                self._stop(exc)

    def frames(self) -> list[Frame]:
        """The key frames, the final state's included ([] after an error)."""
        if self.hook is None:
            return []
        try:
            return self.hook.close()
        except Exception as exc:
            self._stop(exc)
            return []


def save_frames(path: str, frames: Sequence[Frame]) -> None:
    """Write ``frames`` to ``path`` (``.npz``) atomically: a reader sees all of them or no file."""
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, images=np.stack([f.image for f in frames]),
                            t=np.array([f.t for f in frames]), last=np.array([f.last for f in frames]))
    os.replace(tmp, path)


def load_frames(path: str) -> list[Frame]:
    """The frames :func:`save_frames` wrote to ``path``."""
    with np.load(path) as d:
        return [Frame(img, float(t), bool(last)) for img, t, last in zip(d["images"], d["t"], d["last"], strict=True)]
