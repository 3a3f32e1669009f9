"""The custom task of docs/custom_tasks.md: the midpoint of the two hands (that page's first code
block is this file below this docstring)."""

import numpy as np
import pinocchio as pin

import wbc

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class HandsMidpointTask(wbc.Task):
    """The midpoint of the two hands in the world [m]."""

    def __init__(self, robot, **kw):
        kw.setdefault("name", "hands_midpoint")
        super().__init__(3, **kw)
        self.frames = (robot.hand("left"), robot.hand("right"))
        self.ref_pos = self.position(robot)  # hold where they are
        self.ref_vel = np.zeros(3)

    def position(self, robot):
        return 0.5 * sum(robot.placement(f).translation for f in self.frames)

    def jacobian(self, robot):
        return 0.5 * sum(robot.jacobian(f, LWA)[:3] for f in self.frames)

    def drift(self, robot):
        return 0.5 * sum(robot.drift(f, LWA)[:3] for f in self.frames)

    def error(self, robot):
        return self.ref_pos - self.position(robot), self.ref_vel - self.jacobian(robot) @ robot.v
