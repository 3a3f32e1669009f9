"""Climbing a ladder: where the limbs go on the rungs, and the one-limb-at-a-time climbing cycle.

The climbing cycle is designed from the foot and hand positions at the ladder contacts and
repeats per rung level, one limb moving at a time (:class:`ClimbPlan`):

1. CoM over the left sole; the right foot's contact is broken (a ramp of ``transition``), the
   foot swings up and back, over the rung and onto it, and its rung contact is made (a ramp);
2. CoM over the right foot and partly up; the left foot likewise, while the CoM rises the rest
   of the rung's height;
3. CoM back to the middle; then each hand in turn (right, left) is released, moved one rung up
   (off the ladder plane and back) and grasped again.

Positions are world [m], times [s]. A level is a rung index, −1 the ground. The geometry
(:class:`LadderGeometry`) reads the ladder prop's rung positions (``rung_position(i)``, the
rung axis centre) and the robot-side sizes (the ball of the foot, the feet's and hands' lateral
spacing), so that another robot supplies its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from ..trajectories import PiecewiseMinJerk

SIDES = ("left", "right")
SIGN = {"left": 1.0, "right": -1.0}


class LadderProp(Protocol):
    """What the geometry reads of a ladder prop (``wbc.sim.Ladder`` is one): ``n_rungs``, the
    rails' ``incline`` and each rung's position."""

    n_rungs: int

    @property
    def incline(self) -> float:
        """Angle of the rails from the vertical [rad]."""
        ...

    def rung_position(self, i: int) -> np.ndarray:
        """Centre (3,) of rung i's axis in the world [m]."""
        ...


@dataclass
class LadderGeometry:
    """Limb places on a ladder.

    Attributes:
        ladder: the prop (``rung_position(i)`` (3,) [m], ``incline`` [rad] from the vertical).
        rung_radius: [m]. ball: the rung under the ball of the foot, this far ahead of the sole
        centre [m]. foot_y, hand_y: lateral distance of each sole / hand from the ladder's
        centre line [m]. com_dx: the CoM's sagittal support this far from the rung line the feet
        stand on [m] (negative: behind it).
    """

    ladder: LadderProp
    rung_radius: float
    ball: float
    foot_y: float
    hand_y: float
    com_dx: float

    def rung_top(self, i: int) -> np.ndarray:
        """Top line centre (3,) of rung i (the sole frame's height on it) [m]."""
        return self.ladder.rung_position(i) + np.array([0.0, 0.0, self.rung_radius])

    def sole_target(self, side: str, level: int) -> np.ndarray:
        """Sole-centre position (3,) of ``side`` at ``level`` (-1: the ground, at x = 0)."""
        y = SIGN[side] * self.foot_y
        if level < 0:
            return np.array([0.0, y, 0.0])
        p = self.rung_top(level)
        return np.array([p[0] - self.ball, y, p[2]])

    def support_x(self, level: int) -> float:
        """x of the feet's sagittal support at ``level``: the rung line (+ com_dx), or the soles' 0."""
        return 0.0 if level < 0 else float(self.ladder.rung_position(level)[0]) + self.com_dx

    def level_z(self, level: int) -> float:
        """Height of the feet's level [m]: the rung top, or the ground's 0."""
        return 0.0 if level < 0 else float(self.rung_top(level)[2])

    def nearest_rung(self, z: float) -> int:
        """Index of the rung whose axis centre is nearest the height ``z`` [m]."""
        heights = [float(self.ladder.rung_position(i)[2]) for i in range(self.ladder.n_rungs)]
        return int(np.argmin(np.abs(np.array(heights) - z)))

    def hand_target(self, side: str, rung: int) -> np.ndarray:
        """Hand position (3,) grasping ``rung`` [m]."""
        return self.ladder.rung_position(rung) + np.array([0.0, SIGN[side] * self.hand_y, 0.0])


@dataclass
class Hold:
    """A limb's contact window [make, brk) at a ladder place: ``index`` = rung (-1: the ground)."""

    index: int
    make: float
    brk: float


class LimbSwing(NamedTuple):
    """A limb's move over [t0, t1): ``traj(t) -> (p, v, a)``; from ``t_approach`` on, the last
    (approach) segment, where the limb's position gains are lowered (section IV)."""

    t0: float
    t1: float
    t_approach: float
    traj: PiecewiseMinJerk


class ActiveWindow:
    """The first of a limb's time windows active at t: ``windows`` (t0, t1, item) in the plan's
    order, item active on [t0, t1) [s]; None when none is. Looked up again only when t leaves
    the span around the last lookup where no window opens or closes (a behaviour asks every
    step). The windows are read once: build it from the finished plan."""

    def __init__(self, windows: list[tuple[float, float, object]]) -> None:
        self._windows = list(windows)
        self._lo, self._hi = math.inf, -math.inf
        self._now: object = None

    def __call__(self, t: float):
        if not (self._lo <= t < self._hi):
            lo, hi, now = -math.inf, math.inf, None
            for t0, t1, item in self._windows:
                for b in (t0, t1):
                    if b <= t:
                        lo = max(lo, b)
                    else:
                        hi = min(hi, b)
                if now is None and t0 <= t < t1:
                    now = item
            self._lo, self._hi, self._now = lo, hi, now
        return self._now

    @property
    def span(self) -> tuple[float, float]:
        """[t_lo, t_hi) [s] around the last lookup where no window opens or closes (empty before one)."""
        return self._lo, self._hi


class ActiveWindows:
    """The items of several :class:`ActiveWindow` s at t as one tuple (each one's, None where none
    is active), the same tuple object while no window of any of them opens or closes, so that a
    behaviour switches its tasks when the tuple changes (by identity), not at every step. Looked
    up again only when t leaves the span of the last lookup that all of them share."""

    def __init__(self, windows: list[ActiveWindow]) -> None:
        self._windows = list(windows)
        self._lo, self._hi = math.inf, -math.inf
        self._now: tuple = ()

    def __call__(self, t: float) -> tuple:
        if not (self._lo <= t < self._hi):
            now = tuple(w(t) for w in self._windows)
            spans = [w.span for w in self._windows]
            self._lo, self._hi = max(lo for lo, _ in spans), min(hi for _, hi in spans)
            if len(now) != len(self._now) or any(a is not b for a, b in zip(now, self._now, strict=True)):
                self._now = now
        return self._now


class ClimbPlan:
    """The climb from the ground to ``target_rung``, hands from ``hand_rung0`` up one rung per level.

    Args:
        geometry: the limbs' places.
        com0: (3,) the CoM at t = 0 [m].
        com_height: CoM above the feet's level [m]. com_side: lateral CoM shift toward the
        support foot [m]. com_rise_ds: part of the ascent done over the first raised foot [m].
        hand_rung0: rung grasped at t = 0. target_rung: both feet end on it.
        t_settle: initial hold [s]. transition: contact make/break ramps [s].
        t_com_shift, t_com_centre: CoM moves over a foot / back to the middle [s].
        t_swing: (lift, over, above, press) foot segment durations [s].
        t_hand: (away, to the rung, press) hand segment durations [s].
        foot_clearance: foot lift and height over the rung [m]; foot_back: backward lift off a
        rung [m]; hover, press: the foot's last waypoints above / below the rung top [m];
        hand_clearance: distance of the hand's path off the ladder plane [m]; hand_lead: part of
        the way up done while leaving the rung.

    Attributes: ``foot_holds``/``hand_holds`` side -> [Hold], ``foot_swings``/``hand_swings``
    side -> [LimbSwing], ``com_traj`` (PiecewiseMinJerk of the CoM), ``t_end`` [s],
    ``final_hand_rung``.
    """

    def __init__(self, geometry: LadderGeometry, com0: np.ndarray, *, com_height: float, com_side: float,
                 com_rise_ds: float, hand_rung0: int, target_rung: int, t_settle: float, transition: float,
                 t_com_shift: float, t_com_centre: float, t_swing: tuple[float, ...], t_hand: tuple[float, ...],
                 foot_clearance: float = 0.06, foot_back: float = 0.05, hover: float = 0.012, press: float = 0.004,
                 hand_clearance: float = 0.08, hand_lead: float = 0.3) -> None:
        self.geometry = g = geometry
        self.transition = transition
        self.t_swing, self.t_hand = tuple(t_swing), tuple(t_hand)
        self._foot_wp = (foot_clearance, foot_back, hover, press)
        self._hand_wp = (hand_clearance, hand_lead)
        self.foot_holds = {s: [Hold(-1, 0.0, math.inf)] for s in SIDES}
        self.hand_holds = {s: [Hold(hand_rung0, 0.0, math.inf)] for s in SIDES}
        self.foot_swings: dict[str, list[LimbSwing]] = {s: [] for s in SIDES}
        self.hand_swings: dict[str, list[LimbSwing]] = {s: [] for s in SIDES}
        self._com_t = [0.0, t_settle]
        self._com_p = [np.array(com0, dtype=float).copy(), np.array([g.support_x(-1), 0.0, com_height])]
        t = t_settle
        level = -1
        hand_rung = hand_rung0
        while level < target_rung:
            new = level + 1
            # 1. CoM over the left foot, right foot up
            t = self._com_to(t, t_com_shift, g.support_x(level), +com_side, g.level_z(level) + com_height)
            t = self._foot_move(t, "right", level, new)
            # 2. CoM over the right foot and partly up; left foot up while the CoM keeps rising
            xm = 0.5 * (g.support_x(level) + g.support_x(new))
            t = self._com_to(t, t_com_shift, xm, -com_side, g.level_z(level) + com_height + com_rise_ds)
            t_end = self._foot_move(t, "left", level, new)
            self._com_t.append(t_end - transition)
            self._com_p.append(np.array([g.support_x(new), -com_side, g.level_z(new) + com_height]))
            t = t_end
            # 3. CoM to the middle, then the hands one rung up, one at a time
            t = self._com_to(t, t_com_centre, g.support_x(new), 0.0, g.level_z(new) + com_height)
            for s in ("right", "left"):
                t = self._hand_move(t, s, hand_rung, hand_rung + 1)
            hand_rung += 1
            level = new
        self._com_t.append(t + 0.01)
        self._com_p.append(self._com_p[-1].copy())
        self.t_end = t
        self.final_hand_rung = hand_rung
        self.com_traj = PiecewiseMinJerk(self._com_t, self._com_p)

    def _com_to(self, t: float, T: float, x: float, y: float, z: float) -> float:
        if t > self._com_t[-1] + 1e-9:  # hold the last point until t
            self._com_t.append(t)
            self._com_p.append(self._com_p[-1].copy())
        self._com_t.append(t + T)
        self._com_p.append(np.array([x, y, z]))
        return t + T

    def _foot_move(self, t: float, side: str, level: int, new: int) -> float:
        """Break ``side``'s contact at ``level`` (ramp), swing to rung ``new``, make it (ramp). Returns the end."""
        up, back_rung, hover, press = self._foot_wp
        T = self.transition
        t_brk = t + T
        self.foot_holds[side][-1].brk = t_brk
        p0, p1 = self.geometry.sole_target(side, level), self.geometry.sole_target(side, new)
        back = back_rung if level >= 0 else 0.0
        w = [
            p0,
            p0 + np.array([-back, 0.0, up]),
            np.array([p1[0] - up, p1[1], p1[2] + up]),
            p1 + np.array([0.0, 0.0, hover]),
            p1 + np.array([0.0, 0.0, -press]),
        ]
        ts = np.cumsum([t_brk, *self.t_swing])
        self.foot_swings[side].append(LimbSwing(t_brk, ts[-1], ts[-2], PiecewiseMinJerk(ts, w)))
        t_make = ts[-1]
        self.foot_holds[side].append(Hold(new, t_make, math.inf))
        return t_make + T

    def _hand_move(self, t: float, side: str, rung: int, new: int) -> float:
        """Release ``side``'s hand from ``rung`` (ramp), move it to ``new``, grasp (ramp). Returns the end."""
        clearance, lead = self._hand_wp
        T = self.transition
        t_brk = t + T
        self.hand_holds[side][-1].brk = t_brk
        p0, p1 = self.geometry.hand_target(side, rung), self.geometry.hand_target(side, new)
        inc = self.geometry.ladder.incline
        away = -clearance * np.array([math.cos(inc), 0.0, -math.sin(inc)])  # off the ladder plane
        w = [p0, p0 + away + lead * (p1 - p0), p1 + away, p1]
        ts = np.cumsum([t_brk, *self.t_hand])
        self.hand_swings[side].append(LimbSwing(t_brk, ts[-1], ts[-2], PiecewiseMinJerk(ts, w)))
        self.hand_holds[side].append(Hold(new, ts[-1], math.inf))
        return ts[-1] + T

    @staticmethod
    def holding(holds: list[Hold], t: float) -> Hold | None:
        """The hold of a limb active at t, or None (the limb moves)."""
        for h in holds:
            if h.make <= t < h.brk:
                return h
        return None

    @staticmethod
    def moving(swings: list[LimbSwing], t: float) -> LimbSwing | None:
        """The swing of a limb under way at t, or None."""
        return next((x for x in swings if x.t0 <= t < x.t1), None)
