"""wbc: whole-body control of floating-base robots.

The reference path is the contact-consistent controller of Park & Khatib (2006); beside
it stands a QP controller with the contact conditions as explicit constraints.
"""

import os as _os

import numpy as _np  # noqa: F401  (load BLAS before limiting it: a limit set before it loads does nothing)
import scipy.linalg as _sl  # noqa: F401
from threadpoolctl import threadpool_limits as _threadpool_limits

from .contacts import Contact, LineContact, PlaneContact, PointContact
from .dynamics import ContactDynamics, TaskDynamics, constrained_dynamics, contact_dynamics, task_dynamics
from .errors import ConfigError, ModelError, SolverNotFound, UnknownNameError, WbcError
from .robot import RobotModel, available_robots, from_urdf, load_robot
from .tasks import ComTask, ContactForceTask, FrameTask, PostureTask, Reference, Task, TaskTerms

__version__ = "0.1.0"

__all__ = [
    "ComTask", "ConfigError", "Contact", "ContactDynamics", "ContactForceTask", "FrameTask", "LineContact",
    "ModelError", "PlaneContact", "PointContact", "PostureTask", "Reference", "RobotModel", "SolverNotFound", "Task",
    "TaskDynamics", "TaskTerms", "UnknownNameError", "WbcError", "available_robots", "constrained_dynamics",
    "contact_dynamics", "from_urdf", "load_robot", "task_dynamics",
]

# Control-loop matrices are small (n ≈ 40): a multi-threaded BLAS spends far more time
# synchronising threads than computing (measured here: eigh of 38 × 38 takes 11 ms with
# two OpenBLAS threads under load, 0.1 ms with one). WBC_BLAS_THREADS overrides.
_threadpool_limits(int(_os.environ.get("WBC_BLAS_THREADS", "1")), user_api="blas")
# OpenMP too (a parallel reduction's order can differ between runs): one thread keeps a
# long closed-loop run bit-for-bit repeatable.
_threadpool_limits(int(_os.environ.get("WBC_OMP_THREADS", "1")), user_api="openmp")

