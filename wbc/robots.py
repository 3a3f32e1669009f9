"""Robot profiles: what a controller needs to know about a robot beyond its URDF.

A profile names the foot and hand frames, gives the sole size, and the nominal
posture. Where the SRDF has the sole size (Talos' ``feet/size``), it is read from
there; the numbers written here are the fallback and are checked against it in the
tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class ExtraFrame:
    """A frame to add to the model: ``name`` fixed to ``parent`` frame at ``xyz`` [m], ``rpy`` [rad]."""

    name: str
    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotProfile:
    """Frames, sole geometry and nominal posture of one robot.

    Attributes:
        feet: side -> sole frame name (``"left"``/``"right"``); the sole frame's origin is
            the centre of the sole, its z axis the sole normal pointing up into the leg.
        hands: side -> hand frame name.
        sole_size: (l_x, l_y) [m], length along the sole frame's x and width along y.
        torso: frame used for torso orientation tasks.
        nominal: joint name -> angle [rad] of the nominal standing posture; joints not
            named are at 0 (or at the SRDF's reference posture when ``srdf_posture`` names one).
        srdf_posture: name of an SRDF group state to use as the nominal posture.
        extra_frames: frames added to the model (soles of robots whose URDF has none).
        sole_geom_links: body names whose URDF collision geometry is replaced by the
            sole box in the simulator.
    """

    name: str
    feet: dict[str, str]
    hands: dict[str, str]
    sole_size: tuple[float, float]
    torso: str
    nominal: dict[str, float] = field(default_factory=dict)
    srdf_posture: str | None = None
    extra_frames: tuple[ExtraFrame, ...] = ()

    def __post_init__(self) -> None:
        lx, ly = self.sole_size
        if not (lx > 0 and ly > 0 and np.isfinite(lx) and np.isfinite(ly)):
            raise ConfigError(f"sole_size must be two positive lengths [m], got {self.sole_size}")


_TALOS = RobotProfile(
    name="talos",
    feet={"left": "left_sole_link", "right": "right_sole_link"},
    hands={"left": "gripper_left_base_link", "right": "gripper_right_base_link"},
    sole_size=(0.205, 0.122),  # talos.srdf feet/size: width (x) 0.205, height (y) 0.122
    torso="torso_2_link",
    srdf_posture="half_sitting",
    # hand contact frames at the gripper's fingertips: origin on the plane of the three
    # fingertip pads' ends, centred between them; axes those of the gripper base link, whose
    # z axis points from the tips back into the hand (the contact normal into the robot
    # when the tips press on a surface). Used by the wipe_window behaviour.
    extra_frames=(
        ExtraFrame("gripper_left_fingertips", "gripper_left_base_link", (0.0, 0.0, -0.1516)),
        ExtraFrame("gripper_right_fingertips", "gripper_right_base_link", (0.0, 0.0, -0.1516)),
    ),
)

# ankle_pitch = -(hip_pitch + knee) keeps the soles flat on the ground (the pitch axes are
# parallel and the soles are flat at q = 0); -0.363 left them pitched by 6 mrad.
_G1_LEG = {"hip_pitch": -0.312, "knee": 0.669, "ankle_pitch": -0.357}
_G1 = RobotProfile(
    name="g1",
    feet={"left": "left_sole", "right": "right_sole"},
    hands={"left": "left_rubber_hand", "right": "right_rubber_hand"},
    # The URDF's contact spheres span x in [-0.055, 0.125], y in [-0.035, 0.035].
    sole_size=(0.18, 0.07),
    torso="torso_link",
    nominal={
        **{f"{side}_{j}_joint": a for side in ("left", "right") for j, a in _G1_LEG.items()},
        "left_shoulder_roll_joint": 0.2,
        "right_shoulder_roll_joint": -0.2,
        "left_elbow_joint": 0.6,
        "right_elbow_joint": 0.6,
    },
    extra_frames=(
        ExtraFrame("left_sole", "left_ankle_roll_link", (0.035, 0.0, -0.035)),
        ExtraFrame("right_sole", "right_ankle_roll_link", (0.035, 0.0, -0.035)),
    ),
)

PROFILES: dict[str, RobotProfile] = {p.name: p for p in (_TALOS, _G1)}


def profile_for(name: str) -> RobotProfile | None:
    """The built-in profile of robot ``name``, or None when there is none."""
    return PROFILES.get(name)
