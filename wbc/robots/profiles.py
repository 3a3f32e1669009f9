"""Robot profiles: what a controller needs to know about a robot beyond its URDF.

A profile names the foot (sole) and hand frames, the torso frame, gives the sole size, the
nominal posture and the rotor inertias. Profiles are optional: a robot without one is described
from its model (:mod:`wbc.robots.derive`); a profile, built in here or given as a TOML file
(:func:`read_profile_file`), overrides what would be derived, field by field.

The built-in profiles (talos, g1) are written by hand; loader variants of example-robot-data
(talos_full, talos_legs, g1_with_hands) share their family's profile (:data:`FAMILY`), each
field kept where the variant's model has its frames.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..errors import ConfigError, UnknownNameError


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
        hands: side -> hand frame name (empty for a robot without arms).
        sole_size: (l_x, l_y) [m], length along the sole frame's x and width along y.
        torso: frame used for torso orientation tasks.
        nominal: joint name -> angle [rad] of the nominal standing posture; joints not
            named are at 0 (or at the SRDF's reference posture when ``srdf_posture`` names one).
        srdf_posture: name of an SRDF group state to use as the nominal posture.
        extra_frames: frames added to the model (soles of robots whose URDF has none).
        armature: joint name -> rotor inertia reflected at the joint [kg·m²] (gear ratio²
            × rotor inertia), replacing what the SRDF gives for that joint.
    """

    name: str
    feet: dict[str, str]
    hands: dict[str, str]
    sole_size: tuple[float, float]
    torso: str
    nominal: dict[str, float] = field(default_factory=dict)
    srdf_posture: str | None = None
    extra_frames: tuple[ExtraFrame, ...] = ()
    armature: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        lx, ly = self.sole_size
        if not (lx > 0 and ly > 0 and np.isfinite(lx) and np.isfinite(ly)):
            raise ConfigError(f"sole_size must be two positive lengths [m], got {self.sole_size}")
        for side in (*self.feet, *self.hands):
            if side not in ("left", "right"):
                raise UnknownNameError("side", side, ("left", "right"))
        for j, a in self.armature.items():
            if not (a >= 0 and np.isfinite(a)):
                raise ConfigError(f"armature of {j!r} must be >= 0 [kg·m²], got {a}")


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

#: loader variant -> the family whose profile it shares
FAMILY: dict[str, str] = {"talos_full": "talos", "talos_legs": "talos", "g1_with_hands": "g1"}


def profile_for(name: str) -> RobotProfile | None:
    """The built-in profile of robot ``name`` (or of its family), or None when there is none."""
    return PROFILES.get(FAMILY.get(name, name))


# ---------------------------------------------------------------------- profile files
_FIELDS = {f.name for f in fields(RobotProfile)}


def read_profile_file(path: str) -> dict[str, Any]:
    """The profile fields a TOML file gives, checked (a partial profile: the rest is derived).

    The keys are :class:`RobotProfile`'s fields: ``name``, ``torso``, ``sole_size = [l_x, l_y]``,
    ``srdf_posture``, tables ``[feet]``, ``[hands]``, ``[nominal]``, ``[armature]`` and an array
    of tables ``[[extra_frames]]`` (``name``, ``parent``, ``xyz``, optional ``rpy``).

    Raises:
        ConfigError: a file that cannot be read or parsed, a value of the wrong kind.
        UnknownNameError: an unknown key (with the valid ones).
    """
    if not os.path.isfile(path):
        raise ConfigError(f"profile file not found: {path}")
    if not path.endswith(".toml"):
        raise ConfigError(f"profile file {path}: a profile is a TOML file (.toml)")
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"profile file {path}: {exc}") from None
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in _FIELDS:
            raise UnknownNameError("profile key", key, _FIELDS, hint=f"(in {path})")
        try:
            out[key] = _convert(key, value)
        except (TypeError, ValueError, KeyError) as exc:
            raise ConfigError(f"profile file {path}: bad {key!r}: {exc}") from None
    return out


def _convert(key: str, value: Any) -> Any:
    if key in ("feet", "hands"):
        return {str(k): str(v) for k, v in dict(value).items()}
    if key in ("nominal", "armature"):
        return {str(k): float(v) for k, v in dict(value).items()}
    if key == "sole_size":
        lx, ly = value
        return float(lx), float(ly)
    if key == "extra_frames":
        return tuple(ExtraFrame(str(f["name"]), str(f["parent"]), tuple(map(float, f["xyz"])),  # type: ignore[arg-type]
                                tuple(map(float, f.get("rpy", (0.0, 0.0, 0.0)))))  # type: ignore[arg-type]
                     for f in value)
    if not isinstance(value, str):
        raise TypeError(f"expected a string, got {value!r}")
    return value


#: the fields without which a profile is incomplete (the others have defaults)
REQUIRED = ("feet", "hands", "sole_size", "torso")


def complete(overrides: dict[str, Any]) -> bool:
    """Whether ``overrides`` give every field a profile needs (nothing to derive)."""
    return all(k in overrides for k in REQUIRED)
