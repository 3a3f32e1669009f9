"""A robot's size, read from its model at the nominal standing posture, and the scaling of the
behaviours' constants to it.

:func:`body_size` measures a :class:`~wbc.robot.RobotModel` by role only: its soles
(``robot.foot(side)``), hands (``robot.hand(side)``), the torso frame of its profile, and the
limbs' joint chains (:func:`wbc.motion.ik.chain_joints`, :func:`wbc.motion.ik.arm_joints`).

The behaviours were tuned on Talos. A constant written for Talos is scaled to another robot by
the ratio of one size quantity to Talos's (:data:`TALOS`, the size of example-robot-data's
``talos`` at its ``half_sitting`` posture): ``value × size.q / TALOS.q``
(:meth:`BodySize.scale`). The coefficient of each constant is thus its Talos value divided by
Talos's quantity, and on Talos the factor is exactly 1, so every scaled constant is the Talos
number it was. The kinds of scaling (:data:`SCALES`):

* ``"length"``: lengths of the body's motion (steps, squats, CoM offsets), by the CoM height;
* ``"leg"``: lengths a leg must climb (rung spacing), by the leg length;
* ``"reach"``: distances a hand must reach, by the arm reach;
* ``"shoulder"``: heights a hand works at, by the shoulder height;
* ``"time"``: durations, by the pendulum time √(h/g);
* ``"speed"``: velocities, by √(g h) (a length over a time);
* ``"force"``: forces and force bounds, by the body weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ConfigError, ModelError, UnknownNameError
from .motion.ik import SIDES, arm_joints, chain_joints


@dataclass(frozen=True)
class BodySize:
    """The size of a robot at its nominal standing posture (``robot.q_nominal``).

    Attributes:
        mass: total mass [kg]; weight: m g [N]; g: gravity magnitude of the model [m/s²].
        com_height: CoM height above the soles' mean height [m].
        leg_length: distance from the hip joint (the first joint of the leg's chain) to the
            sole frame's origin, mean of both legs [m].
        shoulder_height: height of the shoulder joint (the first joint of the arm's chain,
            after the torso) above the soles, mean of both arms [m]; None without hands.
        arm_reach: the arm chain's link lengths from the shoulder joint to the hand frame
            (the sum of the distances between successive joint origins, then to the hand
            frame's origin: the reach at full extension), mean of both arms [m]; None without hands.
        foot_length, foot_width: the sole rectangle (l_x, l_y) [m].
        pendulum_time: √(com_height / g) [s], the time scale of balance and gait.
    """

    mass: float
    weight: float
    g: float
    com_height: float
    leg_length: float
    shoulder_height: float | None
    arm_reach: float | None
    foot_length: float
    foot_width: float
    pendulum_time: float

    @property
    def has_arms(self) -> bool:
        return self.arm_reach is not None and self.shoulder_height is not None

    def factor(self, kind: str) -> float:
        """The ratio of this robot's quantity of scaling ``kind`` (see :data:`SCALES`) to Talos's [-].

        Raises:
            UnknownNameError: an unknown kind (the message lists them).
            ConfigError: ``"reach"`` or ``"shoulder"`` of a robot without hands.
        """
        ref = TALOS
        if kind == "length":
            return self.com_height / ref.com_height
        if kind == "leg":
            return self.leg_length / ref.leg_length
        if kind in ("reach", "shoulder"):
            if self.arm_reach is None or self.shoulder_height is None:
                raise ConfigError(f"a {kind!r} scaling needs arms: this robot has no hands")
            assert ref.arm_reach is not None and ref.shoulder_height is not None
            return (self.arm_reach / ref.arm_reach if kind == "reach"
                    else self.shoulder_height / ref.shoulder_height)
        if kind == "time":
            return self.pendulum_time / ref.pendulum_time
        if kind == "speed":
            return (self.com_height / self.pendulum_time) / (ref.com_height / ref.pendulum_time)
        if kind == "force":
            return self.weight / ref.weight
        raise UnknownNameError("size scaling", kind, SCALES)

    def scale(self, talos_value, kind: str):
        """``talos_value`` (a number or a tuple of numbers, tuned on Talos) scaled to this robot
        by :meth:`factor` of ``kind``; the same type back."""
        f = self.factor(kind)
        if isinstance(talos_value, tuple):
            return tuple(float(x) * f for x in talos_value)
        return float(talos_value) * f


#: the kinds of scaling of :meth:`BodySize.scale`, and the quantity each divides by
SCALES = {
    "length": "com_height", "leg": "leg_length", "reach": "arm_reach", "shoulder": "shoulder_height",
    "time": "pendulum_time", "speed": "com_height / pendulum_time", "force": "weight",
}


def _hand(robot, side: str) -> str | None:
    try:
        return robot.hand(side)
    except UnknownNameError:
        return None


def body_size(robot) -> BodySize:
    """The :class:`BodySize` of ``robot`` (a :class:`~wbc.robot.RobotModel` with feet) at ``q_nominal``."""
    m = robot.model
    d = m.createData()
    q = robot.q_nominal
    pin.framesForwardKinematics(m, d, q)
    com = pin.centerOfMass(m, d, q)
    first = m.njoints - len(robot.joint_names)  # model joint index of joint_names[0]
    soles = {s: d.oMf[robot.frame_id(robot.foot(s))].translation for s in SIDES}
    ground = 0.5 * (soles["left"][2] + soles["right"][2])
    g = float(np.linalg.norm(m.gravity.linear))
    com_height = float(com[2] - ground)
    legs = []
    for s in SIDES:
        hip = chain_joints(robot, robot.foot(s))[0] + first
        legs.append(float(np.linalg.norm(d.oMi[hip].translation - soles[s])))
    shoulders, reaches = [], []
    for s in SIDES:
        hand = _hand(robot, s)
        if hand is None:
            continue
        arm = [j + first for j in arm_joints(robot, s)]
        fid = robot.frame_id(hand)
        serial = all(m.parents[b] == a for a, b in zip(arm[:-1], arm[1:], strict=True))
        if m.frames[fid].parentJoint != arm[-1] or not serial:
            raise ModelError(f"the {s} arm of {robot.name!r} is not a serial chain from the shoulder to {hand!r}")
        shoulders.append(float(d.oMi[arm[0]].translation[2] - ground))
        # link lengths: each joint's placement in its parent joint's frame (the chain is serial
        # from the shoulder), then the hand frame's in the last joint's
        links = sum(float(np.linalg.norm(m.jointPlacements[j].translation)) for j in arm[1:])
        links += float(np.linalg.norm(m.frames[fid].placement.translation))
        reaches.append(links)
    lx, ly = robot.sole_size
    mass = float(robot.mass)
    return BodySize(
        mass=mass, weight=mass * g, g=g, com_height=com_height, leg_length=float(np.mean(legs)),
        shoulder_height=float(np.mean(shoulders)) if len(shoulders) == 2 else None,
        arm_reach=float(np.mean(reaches)) if len(reaches) == 2 else None,
        foot_length=float(lx), foot_width=float(ly), pendulum_time=math.sqrt(com_height / g),
    )


#: example-robot-data's ``talos`` at ``half_sitting`` (pinocchio 3, measured by :func:`body_size`;
#: tests/test_body_size.py checks it): the reference every behaviour constant was tuned on
TALOS = BodySize(
    mass=90.272192, weight=885.5702035200001, g=9.81, com_height=0.876683412849665, leg_length=0.748305164686808,
    shoulder_height=1.3234667204868653, arm_reach=0.7756237737822204, foot_length=0.205, foot_width=0.122,
    pendulum_time=0.29894196929177297,
)
