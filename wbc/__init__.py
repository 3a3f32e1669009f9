"""wbc: whole-body control of floating-base robots.

The reference path is the contact-consistent controller of Park & Khatib (2006); beside
it stands a QP controller with the contact conditions as explicit constraints.
"""

from .contacts import Contact, LineContact, PlaneContact, PointContact
from .dynamics import ContactDynamics, TaskDynamics, constrained_dynamics, contact_dynamics, task_dynamics
from .errors import ConfigError, ModelError, SolverNotFound, UnknownNameError, WbcError
from .robot import RobotModel, available_robots, from_urdf, load_robot
from .tasks import ComTask, ContactForceTask, FrameTask, PostureTask, Task, TaskTerms

__version__ = "0.1.0"

__all__ = [
    "ComTask", "ConfigError", "Contact", "ContactDynamics", "ContactForceTask", "FrameTask", "LineContact",
    "ModelError", "PlaneContact", "PointContact", "PostureTask", "RobotModel", "SolverNotFound", "Task",
    "TaskDynamics", "TaskTerms", "UnknownNameError", "WbcError", "available_robots", "constrained_dynamics",
    "contact_dynamics", "from_urdf", "load_robot", "task_dynamics",
]
