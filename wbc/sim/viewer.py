"""MuJoCo's passive viewer as an ``on_step`` hook (needs a display)."""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING

from ..errors import SimulationError

if TYPE_CHECKING:
    import mujoco.viewer


class PassiveViewer:
    """Shows the simulation in MuJoCo's passive viewer, paced to real time."""

    def __init__(self, realtime: bool = True) -> None:
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise SimulationError("--viewer needs a display (DISPLAY is not set); use --video FILE to render offscreen")
        self.realtime = realtime
        self._viewer: mujoco.viewer.Handle | None = None
        self._wall0 = 0.0  # wall-clock time of simulated t = 0 [s], set with the viewer

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        import mujoco.viewer

        if self._viewer is None:
            self._viewer = mujoco.viewer.launch_passive(sim.model, sim.data)
            self._wall0 = time.perf_counter() - t
        if i % 16 == 0:
            self._viewer.sync()
            if self.realtime:
                lag = t - (time.perf_counter() - self._wall0)
                if lag > 0:
                    time.sleep(lag)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
