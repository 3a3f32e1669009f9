"""Reference trajectories for humanoid whole-body control (a package: ``minjerk``, ``footsteps``, ``jump``;
every name is importable from here).

Everything is precomputed at construction so that evaluation in a 1 kHz control loop is O(1) or O(log n)
(binary search over segment starts).  SI units (m, s, rad), float64, world frame x forward, y left, z up.
Every time-parametrised trajectory is a callable ``traj(t) -> (pos, vel, acc)`` clamped outside its span
(:class:`Trajectory`; ``traj.sample_into(t, p, v, a)`` writes the same into the caller's arrays).

* :func:`min_jerk`, :class:`MinJerk`, :class:`PiecewiseMinJerk`: quintic minimum-jerk interpolation
  (Flash & Hogan 1985), zero velocity and acceleration at the ends.
* :class:`Footstep`, :class:`ContactPhase`, :class:`FootstepPlan`: timed footsteps, contact schedule, ZMP reference.
* :func:`swing_trajectory` / :class:`SwingTrajectory`: swing-foot path.
* :class:`ZmpPreviewCoM`: ZMP preview control of the cart-table model (Kajita et al. 2003) with integral
  action (incremental form of Katayama et al. 1985).
* :class:`JumpProfile`: vertical CoM profile of a vertical jump.
"""

from __future__ import annotations

from ._common import JUMP_PHASES, SIDES, SUPPORTS, ZMP_BLENDS, FloatArray, Triple
from .footsteps import ContactPhase, Footstep, FootstepPlan, ZmpPreviewCoM
from .jump import JumpProfile
from .minjerk import MinJerk, PiecewiseMinJerk, SwingTrajectory, Trajectory, min_jerk, swing_trajectory

__all__ = ["JUMP_PHASES", "SIDES", "SUPPORTS", "ZMP_BLENDS", "ContactPhase", "FloatArray", "Footstep", "FootstepPlan",
           "JumpProfile", "MinJerk", "PiecewiseMinJerk", "SwingTrajectory", "Trajectory", "Triple", "ZmpPreviewCoM",
           "min_jerk", "swing_trajectory"]
