"""Pose trajectories: a frame's position and rotation moved together by minimum jerk.

Used for a hand's reach (raise, approach); positions world [m], rotations (3, 3) world,
twists and accelerations (6,) [linear; angular] in the world, like a pose task's references.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..trajectories import MinJerk

_ZERO3 = np.zeros(3)


def linear6(v: np.ndarray) -> np.ndarray:
    """(6,) [v; 0 0 0]: a linear rate (3,) as a twist or acceleration with no angular part."""
    return np.concatenate((v, _ZERO3))


class PoseMinJerk:
    """Min-jerk position p0 -> p1 and min-jerk slerp of the rotation R0 -> R1 about a fixed axis,
    over [t0, t0 + T] and clamped outside.

    ``traj(t)`` returns (p (3,), R (3, 3), twist (6,), acceleration (6,)), [linear; angular] in the
    world; the angular part is the fixed axis ``R0 log3(R0ᵀ R1)`` times ṡ (s̈) of the min-jerk
    phase s in [0, 1].
    """

    def __init__(self, p0, R0, p1, R1, t0: float, T: float) -> None:
        self.pos = MinJerk(p0, p1, t0, T)
        self.s = MinJerk(0.0, 1.0, t0, T)
        self.R0 = np.array(R0)
        self.w = pin.log3(self.R0.T @ np.asarray(R1))  # body axis × angle
        self.axis = self.R0 @ self.w  # the same axis in the world

    def __call__(self, t: float):
        p, v, a = self.pos(t)
        s, ds, dds = self.s(t)
        R = self.R0 @ pin.exp3(self.w * float(s))
        return p, R, np.concatenate((v, self.axis * float(ds))), np.concatenate((a, self.axis * float(dds)))
