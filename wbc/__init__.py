"""wbc: whole-body control of floating-base robots.

The reference path is the contact-consistent controller of Park & Khatib (2006); beside
it stands a QP controller with the contact conditions as explicit constraints.

Importing ``wbc`` changes no process-wide state. :func:`set_thread_limits` (called by
the ``wbc`` command and by the benchmark's workers) limits BLAS and OpenMP to one thread.
"""

import os as _os

from .contacts import Contact, LineContact, PlaneContact, PointContact
from .dynamics import ContactDynamics, TaskDynamics, constrained_dynamics, contact_dynamics, task_dynamics
from .errors import ConfigError, ModelError, SolverNotFound, UnknownNameError, WbcError
from .robot import RobotModel, available_robots, from_urdf, load_robot
from .tasks import ComTask, ContactForceTask, FrameTask, PostureTask, Reference, Task, TaskTerms

__version__ = "0.1.0"

__all__ = [
    "ComTask", "ConfigError", "Contact", "ContactDynamics", "ContactForceTask", "FrameTask", "LineContact",
    "ModelError", "PlaneContact", "PointContact", "PostureTask", "Reference", "RobotModel", "SolverNotFound", "Task",
    "TaskDynamics", "TaskTerms", "UnknownNameError", "WbcError", "__version__", "available_robots",
    "constrained_dynamics", "contact_dynamics", "from_urdf", "load_robot", "set_thread_limits", "task_dynamics",
]

def set_thread_limits(blas: int | None = None, openmp: int | None = None) -> None:
    """Limit BLAS and OpenMP thread pools of this process (opt-in; ``import wbc`` does not).

    Control-loop matrices are small (n ≈ 40): a multi-threaded BLAS spends far more time
    synchronising threads than computing (eigh of 38 × 38 took 11 ms with two OpenBLAS
    threads under load, 0.1 ms with one), and one OpenMP thread keeps a parallel
    reduction's order, so a long closed-loop run is repeatable bit for bit.

    Args:
        blas: BLAS threads (default: ``WBC_BLAS_THREADS`` or 1).
        openmp: OpenMP threads (default: ``WBC_OMP_THREADS`` or 1).
    """
    import numpy  # noqa: F401  (load BLAS before limiting it: a limit set before it loads does nothing)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    nb = int(blas if blas is not None else _os.environ.get("WBC_BLAS_THREADS", "1"))
    no = int(openmp if openmp is not None else _os.environ.get("WBC_OMP_THREADS", "1"))
    threadpool_limits(nb, user_api="blas")
    threadpool_limits(no, user_api="openmp")
