"""Robot descriptions: profiles (optional overrides), descriptions derived from the model, the
model clean-up that makes a robot simulable, and the loaders.

- :mod:`wbc.robots.profiles`: :class:`RobotProfile`, the built-in profiles, profile files (TOML);
- :mod:`wbc.robots.derive`: feet, hands, torso and soles from the tree, the geometry and the SRDF;
- :mod:`wbc.robots.posture`: a standing posture by inverse kinematics;
- :mod:`wbc.robots.cleanup`: inertias bounded, motorless joints locked, rotor inertia, joints dropped;
- :mod:`wbc.robots.description`: :class:`Description` (how a robot was described, what changed);
- :mod:`wbc.robots.loading`: :func:`load_robot`, :func:`from_urdf`, the supported humanoids.
"""

from __future__ import annotations

from .description import Description, ModelChange, ModelEdits
from .profiles import FAMILY, PROFILES, ExtraFrame, RobotProfile, profile_for, read_profile_file

__all__ = ["FAMILY", "PROFILES", "Description", "ExtraFrame", "ModelChange", "ModelEdits", "RobotProfile",
           "profile_for", "read_profile_file"]
