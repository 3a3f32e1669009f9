"""Static props of a scene: boxes, a wall with a window, a ladder.

A prop is a plain description (a frozen dataclass); :func:`wbc.sim.build_scene` turns it
into static MuJoCo geoms on the world body. Every geom gets a name derived from the
prop's name, so contacts, grasps and behaviours can find it:

- ``Box("step", ...)``: one geom ``"step"``.
- ``Wall(2.0, name="wall")``: ``"wall_left"``, ``"wall_right"``, ``"wall_top"``,
  ``"wall_bottom"`` around the window pane ``"wall_window"``.
- ``Ladder((1, 0, 0), 8, ..., name="ladder")``: rungs ``"ladder_rung0"`` (lowest) …
  ``"ladder_rung7"``, rails ``"ladder_rail_left"``, ``"ladder_rail_right"``.

Conventions: positions in the world frame [m]; quaternions (x, y, z, w) as everywhere in
wbc; sizes are FULL edge lengths (not MuJoCo's half sizes). ``friction`` is the sliding
friction coefficient μ of the prop's surface; ``None`` takes the scene's ground μ.
Props are static: they do not move and never collide with each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class GeomDesc:
    """One static geom of a prop, in MuJoCo's terms (internal to :mod:`wbc.sim`).

    Attributes:
        name: unique geom name.
        kind: ``"box"``, ``"capsule"`` or ``"cylinder"``.
        size: MuJoCo size: box half sizes (3); capsule/cylinder (radius, half length) [m].
        pos: centre in the world [m].
        quat_wxyz: orientation, MuJoCo order (w, x, y, z); capsule/cylinder axis is local z.
        friction: sliding μ, or None for the scene's μ.
        hand_collision: whether the robot's hand geoms collide with it.
        graspable: whether :meth:`Simulator.grasp` may attach a hand to it.
        rgba: colour for viewers.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    pos: Vec3
    quat_wxyz: Quat = (1.0, 0.0, 0.0, 0.0)
    friction: float | None = None
    hand_collision: bool = True
    graspable: bool = False
    rgba: Quat = (0.6, 0.6, 0.6, 1.0)


def _vec(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{what} must be {n} finite numbers, got {x!r}")
    return a


def _positive(x: float, what: str) -> float:
    x = float(x)
    if not (x > 0 and math.isfinite(x)):
        raise ConfigError(f"{what} must be a positive length, got {x!r}")
    return x


def _check_friction(mu: float | None, what: str) -> None:
    if mu is not None and not (float(mu) >= 0 and math.isfinite(float(mu))):
        raise ConfigError(f"{what} must be a non-negative number, got {mu!r}")


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a prop needs a non-empty name, got {name!r}")


def _quat_xyzw_to_wxyz(q) -> Quat:
    a = _vec(q, 4, "quat (x, y, z, w)")
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise ConfigError(f"quat must be a non-zero quaternion (x, y, z, w), got {q!r}")
    a = a / n
    return (float(a[3]), float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class Box:
    """A static box.

    Args:
        name: geom name.
        pos: centre in the world [m].
        size: full edge lengths (l_x, l_y, l_z) [m] in the box's own axes.
        quat: orientation (x, y, z, w) in the world.
        friction: sliding μ of its surface (None: the scene's μ).
        graspable: a hand may be attached to it by :meth:`Simulator.grasp`.
    """

    name: str
    pos: Vec3
    size: Vec3
    quat: Quat = (0.0, 0.0, 0.0, 1.0)
    friction: float | None = None
    graspable: bool = False
    rgba: Quat = (0.55, 0.5, 0.45, 1.0)

    def __post_init__(self) -> None:
        _check_name(self.name)
        _vec(self.pos, 3, f"Box {self.name!r} pos")
        s = _vec(self.size, 3, f"Box {self.name!r} size")
        if np.any(s <= 0):
            raise ConfigError(f"Box {self.name!r} size must be three positive lengths [m], got {self.size!r}")
        _quat_xyzw_to_wxyz(self.quat)
        _check_friction(self.friction, f"Box {self.name!r} friction")

    @property
    def top(self) -> float:
        """Height of the top face [m] (for an axis-aligned box)."""
        return float(self.pos[2]) + 0.5 * float(self.size[2])

    def geoms(self) -> list[GeomDesc]:
        half = tuple(0.5 * float(x) for x in self.size)
        return [
            GeomDesc(
                self.name,
                "box",
                half,
                (float(self.pos[0]), float(self.pos[1]), float(self.pos[2])),  # validated: 3 entries
                _quat_xyzw_to_wxyz(self.quat),
                self.friction,
                graspable=self.graspable,
                rgba=self.rgba,
            )
        ]


@dataclass(frozen=True)
class Wall:
    """A vertical wall across the x axis, with a rectangular window pane in it.

    The wall's front face is the plane ``x = x`` and faces the robot standing at smaller x
    (its outward normal is −x); the wall extends from there to ``x + thickness``. It is
    built of four blocks around the window and the pane filling the window, flush with the
    front face, so the pane is a separate geom (``f"{name}_window"``) that contacts can be
    attributed to.

    Args:
        x: position of the front face [m].
        name: prefix of the geom names.
        y: centre of the wall along y [m].
        width: extent along y [m]; height: extent along z from the ground [m].
        thickness: extent along x [m].
        window_center: (y, z) centre of the window [m].
        window_size: (width along y, height along z) of the window [m].
        friction: sliding μ of the wall; window_friction: of the pane (None: the wall's).
    """

    x: float
    name: str = "wall"
    y: float = 0.0
    width: float = 3.0
    height: float = 2.5
    thickness: float = 0.1
    window_center: tuple[float, float] = (0.0, 1.2)
    window_size: tuple[float, float] = (0.8, 0.6)
    friction: float | None = None
    window_friction: float | None = None
    rgba: Quat = (0.8, 0.78, 0.72, 1.0)
    window_rgba: Quat = (0.6, 0.8, 0.95, 0.6)

    def __post_init__(self) -> None:
        _check_name(self.name)
        for what in ("width", "height", "thickness"):
            _positive(getattr(self, what), f"Wall {what}")
        c = _vec(self.window_center, 2, "Wall window_center")
        s = _vec(self.window_size, 2, "Wall window_size")
        if np.any(s <= 0):
            raise ConfigError(f"Wall window_size must be two positive lengths [m], got {self.window_size!r}")
        y0, y1 = self.y - self.width / 2, self.y + self.width / 2
        if not (
            y0 < c[0] - s[0] / 2 and c[0] + s[0] / 2 < y1 and 0 < c[1] - s[1] / 2 and c[1] + s[1] / 2 < self.height
        ):
            raise ConfigError("the Wall's window must lie strictly inside the wall")
        _check_friction(self.friction, "Wall friction")
        _check_friction(self.window_friction, "Wall window_friction")

    @property
    def normal(self) -> Vec3:
        """Outward normal of the front face (toward the robot)."""
        return (-1.0, 0.0, 0.0)

    def window_bounds(self) -> tuple[float, float, float, float]:
        """(y_min, y_max, z_min, z_max) of the window on the face ``x = self.x`` [m]."""
        (cy, cz), (w, h) = self.window_center, self.window_size
        return (cy - w / 2, cy + w / 2, cz - h / 2, cz + h / 2)

    def geoms(self) -> list[GeomDesc]:
        y0, y1 = self.y - self.width / 2, self.y + self.width / 2
        wy0, wy1, wz0, wz1 = self.window_bounds()
        xc, ht = self.x + self.thickness / 2, self.thickness / 2

        def block(suffix: str, ya: float, yb: float, za: float, zb: float, mu, rgba) -> GeomDesc:
            return GeomDesc(
                f"{self.name}_{suffix}",
                "box",
                (ht, (yb - ya) / 2, (zb - za) / 2),
                (xc, (ya + yb) / 2, (za + zb) / 2),
                friction=mu,
                rgba=rgba,
            )

        mu_w = self.window_friction if self.window_friction is not None else self.friction
        return [
            block("left", wy1, y1, 0.0, self.height, self.friction, self.rgba),  # +y side
            block("right", y0, wy0, 0.0, self.height, self.friction, self.rgba),  # -y side
            block("bottom", wy0, wy1, 0.0, wz0, self.friction, self.rgba),
            block("top", wy0, wy1, wz1, self.height, self.friction, self.rgba),
            block("window", wy0, wy1, wz0, wz1, mu_w, self.window_rgba),
        ]


@dataclass(frozen=True)
class Ladder:
    """A ladder of horizontal rungs (along y) between two rails, optionally inclined.

    The rails start at ``position`` (the middle of the ladder's foot, on the ground) and
    run along ``u = (sin(incline), 0, cos(incline))`` — the top leans toward +x, away from a
    robot that climbs it from smaller x. Rung ``i`` (0 = lowest) is centred at
    ``position + (first_rung + i * rung_spacing) u`` and named ``f"{name}_rung{i}"``.

    Args:
        position: foot of the ladder, centre between the rails [m].
        n_rungs: number of rungs.
        rung_spacing: distance between rungs along the rails [m].
        rung_radius: rung radius [m].
        width: rung length = clear distance between the rails [m].
        name: prefix of the geom names.
        first_rung: distance of rung 0 from the foot along the rails [m] (default: spacing).
        incline: angle of the rails from the vertical [rad].
        rail_size: square cross-section side of the rails [m].
        friction: sliding μ (None: the scene's μ).
        hand_collision: whether the hands collide with the rungs. Off by default: a grasp
            (:meth:`Simulator.grasp`) holds the hand frame at the rung, and hand geometry
            penetrating the rung would fight the grasp constraint.
    """

    position: Vec3
    n_rungs: int
    rung_spacing: float = 0.3
    rung_radius: float = 0.02
    width: float = 0.5
    name: str = "ladder"
    first_rung: float | None = None
    incline: float = 0.0
    rail_size: float = 0.04
    friction: float | None = None
    hand_collision: bool = False
    rgba: Quat = (0.45, 0.35, 0.25, 1.0)

    def __post_init__(self) -> None:
        _check_name(self.name)
        _vec(self.position, 3, "Ladder position")
        if not isinstance(self.n_rungs, (int, np.integer)) or self.n_rungs < 1:
            raise ConfigError(f"Ladder n_rungs must be a positive integer, got {self.n_rungs!r}")
        for what in ("rung_spacing", "rung_radius", "width", "rail_size"):
            _positive(getattr(self, what), f"Ladder {what}")
        if self.first_rung is not None:
            _positive(self.first_rung, "Ladder first_rung")
        if not (abs(float(self.incline)) < math.pi / 2):
            raise ConfigError(f"Ladder incline must be in (-pi/2, pi/2) rad, got {self.incline!r}")
        if 2 * self.rung_radius >= self.rung_spacing:
            raise ConfigError("Ladder rungs overlap: rung_spacing must exceed the rung diameter")
        _check_friction(self.friction, "Ladder friction")

    @property
    def axis(self) -> np.ndarray:
        """Unit vector along the rails, upward [-]."""
        a = float(self.incline)
        return np.array([math.sin(a), 0.0, math.cos(a)])

    def rung_name(self, i: int) -> str:
        if not 0 <= i < self.n_rungs:
            raise ConfigError(f"ladder {self.name!r} has rungs 0..{self.n_rungs - 1}, not {i}")
        return f"{self.name}_rung{i}"

    @property
    def rung_names(self) -> list[str]:
        return [self.rung_name(i) for i in range(self.n_rungs)]

    def rung_distance(self, i: int) -> float:
        """Distance of rung ``i`` from the foot, along the rails [m]."""
        first = self.rung_spacing if self.first_rung is None else float(self.first_rung)
        return first + i * float(self.rung_spacing)

    def rung_position(self, i: int) -> np.ndarray:
        """Centre of rung ``i`` in the world [m]."""
        self.rung_name(i)
        return np.asarray(self.position, dtype=float) + self.rung_distance(i) * self.axis

    def geoms(self) -> list[GeomDesc]:
        a = float(self.incline)
        # capsule axis (local z) along world y: rotate by -90 deg about x
        s = math.sqrt(0.5)
        rung_q = (s, -s, 0.0, 0.0)
        # rails: box whose local z is the ladder axis: rotate by `incline` about y
        rail_q = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
        top = self.rung_distance(self.n_rungs - 1) + 0.5 * float(self.rung_spacing)
        base = np.asarray(self.position, dtype=float)
        out: list[GeomDesc] = []
        for i in range(self.n_rungs):
            c = self.rung_position(i)
            out.append(
                GeomDesc(
                    self.rung_name(i),
                    "capsule",
                    (float(self.rung_radius), 0.5 * float(self.width)),
                    (float(c[0]), float(c[1]), float(c[2])),
                    rung_q,
                    self.friction,
                    hand_collision=self.hand_collision,
                    graspable=True,
                    rgba=self.rgba,
                )
            )
        for side, sign in (("left", 1.0), ("right", -1.0)):
            c = base + 0.5 * top * self.axis + np.array([0.0, sign * (self.width + self.rail_size) / 2, 0.0])
            out.append(
                GeomDesc(
                    f"{self.name}_rail_{side}",
                    "box",
                    (self.rail_size / 2, self.rail_size / 2, top / 2),
                    (float(c[0]), float(c[1]), float(c[2])),
                    rail_q,
                    self.friction,
                    rgba=self.rgba,
                )
            )
        return out


Prop = Box | Wall | Ladder
