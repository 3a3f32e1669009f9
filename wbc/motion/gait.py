"""Footstep plans beyond :meth:`wbc.trajectories.FootstepPlan.straight`.

* :func:`side_step_plan`: side steps along the world y axis, the leading foot first in each pair.

Positions world [m], times [s]; the plan's CoM is then composed by ZMP preview as for any plan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..trajectories import Footstep, FootstepPlan


def side_step_plan(n_pairs: int, step: float, t_ss: float, t_ds: float, start_left: ArrayLike,
                   start_right: ArrayLike, t0: float, t_ds_initial: float, t_ds_final: float,
                   lead: str = "left") -> FootstepPlan:
    """``n_pairs`` side steps of ``step`` [m] along +y (negative: along −y): in each pair the
    ``lead`` foot moves first, then the other, each by ``step`` from where it stands.

    Timing [s]: double support ``t_ds_initial`` from ``t0``, swings of ``t_ss`` separated by
    ``t_ds``, final double support ``t_ds_final``. The plan has ``2 n_pairs`` footsteps.
    """
    if lead not in ("left", "right"):
        raise ConfigError(f"lead must be one of ('left', 'right'), got {lead!r}")
    if isinstance(n_pairs, bool) or not isinstance(n_pairs, (int, np.integer)) or n_pairs < 1:
        raise ConfigError(f"n_pairs must be an integer >= 1, got {n_pairs!r}")
    fl, fr = np.array(start_left, dtype=float), np.array(start_right, dtype=float)
    order = (lead, "right" if lead == "left" else "left")
    steps, t = [], t0 + t_ds_initial
    pos = {"left": fl.copy(), "right": fr.copy()}
    for _ in range(n_pairs):
        for side in order:
            pos[side] = pos[side] + np.array([0.0, step, 0.0])
            steps.append(Footstep(side, pos[side].copy(), 0.0, t, t + t_ss))
            t += t_ss + t_ds
    return FootstepPlan(steps, fl, fr, t_begin=t0, t_final=steps[-1].t_end + t_ds_final)
