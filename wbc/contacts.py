"""Contacts: point, line and plane (the paper, section II.A and Fig. 2).

A contact is attached to a robot frame. Its wrench ``f`` is the wrench the environment
exerts ON the robot, at the frame origin, in the frame's axes (z: the surface normal,
pointing into the robot). Components:

========  ====  ==================================
contact   dim   f
========  ====  ==================================
point     3     [fx, fy, fz]
line      5     [fx, fy, fz, mx, mz]  (line along y; rotation about y is free)
plane     6     [fx, fy, fz, mx, my, mz]
========  ====  ==================================

The contact conditions (Fig. 2, in this sign): f_min <= fz <= f_max; ‖(fx, fy)‖ <= μ fz;
line: |mx| <= fz l_y/2, |mz| <= μ' fz; plane: also |my| <= fz l_x/2. As linear rows
``C f <= d`` the friction cone becomes a pyramid of ``n_facets`` facets inscribed in the
cone (inner approximation) by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .errors import ConfigError

LOCAL = pin.ReferenceFrame.LOCAL

_ROWS = {"point": np.array([0, 1, 2]), "line": np.array([0, 1, 2, 3, 5]), "plane": np.arange(6)}
#: the same rows as index expressions that give views where they are contiguous
_SELECT: dict[str, slice | np.ndarray] = {"point": slice(0, 3), "line": _ROWS["line"], "plane": slice(0, 6)}
_NAMES = {
    "point": ("fx", "fy", "fz"),
    "line": ("fx", "fy", "fz", "mx", "mz"),
    "plane": ("fx", "fy", "fz", "mx", "my", "mz"),
}


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (value > 0 and math.isfinite(value)):
        raise ConfigError(f"{name} must be positive and finite, got {value}")
    return value


@dataclass
class ContactTerms:
    """What a controller needs of one contact at one step (all in the contact frame)."""

    J: np.ndarray  # (dim, nv) Jacobian rows of the constrained DOF
    drift: np.ndarray  # (dim,) J̇ v minus the stabilisation's desired acceleration


#: kinds of :class:`CompiledTerms` (the records of ``wbc.controllers.qp.terms``)
TERM_COM, TERM_FRAME, TERM_POSTURE, TERM_CONTACT, TERM_FORCE = 1, 2, 3, 4, 5


class CompiledTerms(NamedTuple):
    """What compiled code reads to make a built-in task's or contact's terms at each step
    (``compiled_terms(robot)``; ``wbc.controllers.qp.terms`` evaluates them).

    Attributes:
        kind: ``TERM_COM``, ``TERM_FRAME``, ``TERM_POSTURE``, ``TERM_CONTACT`` or ``TERM_FORCE``.
        frame: the frame id whose Jacobian and drift the terms read (-1: none).
        ref: their reference frame (``int(pin.ReferenceFrame)``; -1: none).
        mode: the kind's variant (a frame task: 0 pose, 1 position, 2 orientation).
        ints: index arrays (int64), in the kind's order (rows of the terms, joints, ...).
        arrays: what the terms read, in the kind's order: float arrays, placements
            (``pin.SE3``) or None; read in place, so the declaration must name the objects
            the task itself holds (a new object is re-pointed at the next step).
        scalars: floats (a contact's gains).
    """

    kind: int
    frame: int
    ref: int
    mode: int
    ints: tuple
    arrays: tuple
    scalars: tuple = ()


class Contact:
    """Base of the three contact types; see the module docstring for the wrench layout.

    Args:
        frame: robot frame at the contact centre (z axis: normal into the robot).
        mu: static friction coefficient μ of forces (> 0).
        f_min: least normal force [N] (>= 0).
        f_max: largest normal force [N] (None: unbounded).
        n_facets: facets of the friction pyramid (>= 3).
        inner: pyramid inscribed in the cone (True) or circumscribed (False).
        kp, kd: stabilisation gains of the contact position/orientation error [1/s², 1/s]:
            the constraint becomes Jc q̈ + J̇c v = -kp e - kd ė instead of 0. Default 0.
        bilateral: a grasp: no unilateral or friction conditions, only |f_i| <= f_max.
        name: label (defaults to the frame name).
    """

    kind = "point"
    #: counts the assignments to the contact's attributes: compiled code re-reads its
    #: declaration (:meth:`compiled_terms`) when it changes, not at every step
    revision = 0
    #: attributes read afresh at every step and not in :meth:`compiled_terms`' declaration (the
    #: ramp, which a schedule assigns at every step): assigning them leaves :attr:`revision` alone
    PER_STEP_ATTRIBUTES = frozenset({"ramp"})

    def __setattr__(self, name: str, value) -> None:
        object.__setattr__(self, name, value)
        if name not in self.PER_STEP_ATTRIBUTES:
            object.__setattr__(self, "revision", self.revision + 1)

    #: whether the contact takes part in the section V.A internal-force choice
    #: (:func:`wbc.internal_forces.internal_force_rows`); off for a contact whose whole
    #: wrench a ContactForceTask sets (a hand in hybrid force control)
    internal_force_choice = True

    def __init__(
        self,
        frame: str,
        mu: float = 0.7,
        *,
        f_min: float = 0.0,
        f_max: float | None = None,
        n_facets: int = 4,
        inner: bool = True,
        kp: float = 0.0,
        kd: float = 0.0,
        bilateral: bool = False,
        name: str | None = None,
    ) -> None:
        if not isinstance(frame, str) or not frame:
            raise ConfigError(f"frame must be a frame name, got {frame!r}")
        self.frame = frame
        self.name = name or frame
        self.mu = _positive("mu", mu)
        self.f_min = float(f_min)
        if not (self.f_min >= 0 and math.isfinite(self.f_min)):
            raise ConfigError(f"f_min must be >= 0 and finite, got {f_min}")
        self.f_max = math.inf if f_max is None else _positive("f_max", f_max)
        if self.f_max < self.f_min:
            raise ConfigError(f"f_max ({self.f_max}) must be >= f_min ({self.f_min})")
        if int(n_facets) != n_facets or n_facets < 3:
            raise ConfigError(f"n_facets must be an integer >= 3, got {n_facets}")
        self.n_facets = int(n_facets)
        self.inner = bool(inner)
        if kp < 0 or kd < 0:
            raise ConfigError(f"contact gains must be >= 0, got kp={kp}, kd={kd}")
        self.kp, self.kd = float(kp), float(kd)
        self.bilateral = bool(bilateral)
        self.rows = _ROWS[self.kind]
        self.dim = len(self.rows)
        self.component_names = _NAMES[self.kind]
        #: scale in [0, 1] of the normal-force upper bound, ramped at make/break (section IV)
        self.ramp = 1.0
        #: bound used while ramping when f_max is infinite [N]; set by the behaviour
        self.ramp_force = 1000.0
        #: the contact's anchored placement oMc (set by :meth:`anchor`) for stabilisation
        self.oMc_ref: pin.SE3 | None = None
        #: a moving reference (:meth:`set_reference`): twist and acceleration (6,) [linear;
        #: angular] in world-aligned axes, or None for a fixed contact
        self.ref_velocity: np.ndarray | None = None
        self.ref_acceleration: np.ndarray | None = None
        self._fid: int | None = None
        #: (key, C, d) of the latest :meth:`inequalities`
        self._ineq_cache: tuple | None = None

    # ------------------------------------------------------------------ geometry
    def _pyramid(self) -> np.ndarray:
        """(n, 2) unit normals of the pyramid's facets in the tangent plane."""
        n = self.n_facets
        ang = 2 * np.pi * np.arange(n) / n
        return np.column_stack([np.cos(ang), np.sin(ang)])

    @property
    def mu_pyramid(self) -> float:
        """Friction coefficient of the pyramid's facets: μ cos(π/n) inside the cone."""
        return self.mu * math.cos(math.pi / self.n_facets) if self.inner else self.mu

    def fid(self, robot) -> int:
        if self._fid is None:
            self._fid = robot.frame_id(self.frame)
        return self._fid

    def anchor(self, robot) -> None:
        """Record the frame's current placement as the contact's fixed placement."""
        self.oMc_ref = robot.placement(self.fid(robot))
        self.ref_velocity = self.ref_acceleration = None

    def set_reference(self, placement: pin.SE3, velocity=None, acceleration=None) -> None:
        """A moving contact reference, e.g. a hand sliding on a surface (hybrid control).

        ``placement`` replaces the anchor; ``velocity`` and ``acceleration`` (6,) [linear;
        angular] in world-aligned axes (the classical acceleration of the frame origin) are
        the reference's; the stabilisation then drives the constrained DOF toward it:
        Jc q̈ + J̇c v = a_ref - kp e - kd (ė - v_ref), in the contact frame's axes. Call it
        every step; :meth:`anchor` (a contact being made) returns to a fixed reference.
        """
        # into the placement and rates this method made (never an object of the caller's) where the
        # contact still holds them, so that compiled code reads them where they are and the revision
        # stays: a reference moved at every step is not a new declaration
        own = self.__dict__.get("_owned", (None, None, None))  # (placement, velocity, acceleration)
        held = self.oMc_ref
        if held is not None and held is own[0]:
            held.rotation, held.translation = placement.rotation, placement.translation
        else:
            self.oMc_ref = pin.SE3(placement)
        self._set_rate("ref_velocity", velocity, own[1])
        self._set_rate("ref_acceleration", acceleration, own[2])
        mine = (self.oMc_ref, self.ref_velocity, self.ref_acceleration)
        if any(x is not y for x, y in zip(mine, own, strict=True)):
            self._owned = mine

    def _set_rate(self, name: str, value, own: np.ndarray | None) -> None:
        """The reference rate ``name``: ``value`` (6,) written into ``own``, the array
        :meth:`set_reference` made, where the contact still holds it, else a copy stored; None
        stored as None."""
        held = self.__dict__.get(name)
        if value is None:
            if held is not None:
                setattr(self, name, None)
            return
        a = np.asarray(value, dtype=float).reshape(6)
        if held is own and own is not None:
            own[...] = a
        else:
            setattr(self, name, a.copy())

    def validate(self, robot) -> None:
        """Check the contact against ``robot`` once: its frame exists (else
        :class:`~wbc.errors.UnknownNameError` with the closest frame names) and its rows have
        the shapes J (dim, nv), J̇v (dim,) (else :class:`~wbc.errors.ConfigError`)."""
        fid = robot.frame_id(self.frame)  # raises UnknownNameError for a frame the robot lacks
        if fid != self._fid:  # an assignment moves the revision: only where the id is another (a new robot)
            self._fid = fid
        t = self.terms(robot)
        for what, value, shape in (("Jacobian", t.J, (self.dim, robot.nv)), ("drift", t.drift, (self.dim,))):
            if np.shape(value) != shape:
                raise ConfigError(f"contact {self.name!r} ({type(self).__name__}): its {what} has shape "
                                  f"{np.shape(value)}, expected {shape}")

    # ------------------------------------------------------------------ per step
    def jacobian(self, robot) -> np.ndarray:
        """Jacobian rows (dim, nv) of the constrained DOF, contact frame axes (the J of
        :meth:`terms`, without the drift and its stabilisation)."""
        fid = self._fid if self._fid is not None else self.fid(robot)
        return robot.jacobian(fid, LOCAL)[_SELECT[self.kind]]  # a slice where the rows are contiguous: a view

    def terms(self, robot) -> ContactTerms:
        """Jacobian rows (dim, nv) and drift (dim,) of the constrained DOF, contact frame axes."""
        fid = self._fid if self._fid is not None else self.fid(robot)
        sel = _SELECT[self.kind]
        J = self.jacobian(robot)
        drift = robot.drift(fid, LOCAL)[sel]
        if self.kp > 0 or self.kd > 0 or self.ref_acceleration is not None:
            drift = drift + self.stabilisation(robot, J)
        return ContactTerms(J, drift)

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """The declaration of :meth:`terms` for compiled code (the constrained rows of the
        frame's LOCAL Jacobian and drift, and :meth:`stabilisation`'s inputs); None for a
        contact whose class overrides :meth:`terms` or :meth:`stabilisation` (its own
        :meth:`terms` is then used)."""
        cls = type(self)
        if (cls.terms is not Contact.terms or cls.stabilisation is not Contact.stabilisation
                or cls.jacobian is not Contact.jacobian):
            return None
        fid = self._fid if self._fid is not None else self.fid(robot)
        return CompiledTerms(TERM_CONTACT, fid, int(LOCAL), 0, (self.rows,),
                             (self.oMc_ref, self.ref_velocity, self.ref_acceleration), (self.kp, self.kd))

    def stabilisation(self, robot, J: np.ndarray) -> np.ndarray:
        """kp e + kd ė of the contact's drift from its anchor (so Jc q̈ + drift' = -kp e - kd ė)."""
        de = J @ robot.v
        sel = _SELECT[self.kind]
        if self.oMc_ref is not None and self.kp > 0:
            oMc = robot.world_placement(self.fid(robot))
            out = pin.log6(self.oMc_ref.actInv(oMc)).vector[sel] * self.kp
        else:
            out = np.zeros(self.dim)
        if self.ref_velocity is not None or self.ref_acceleration is not None:
            R = robot.world_placement(self.fid(robot)).rotation
            if self.ref_velocity is not None:
                de -= _local(R, self.ref_velocity)[sel]
            if self.ref_acceleration is not None:
                out -= _local(R, self.ref_acceleration)[sel]
        de *= self.kd
        out += de
        return out

    # ------------------------------------------------------------------ conditions
    def fz_upper(self) -> float:
        """The normal-force upper bound in force now: f_max scaled by the ramp."""
        top = self.f_max if math.isfinite(self.f_max) else self.ramp_force
        if self.ramp >= 1.0:
            return self.f_max
        return self.ramp * top

    def fz_lower(self) -> float:
        return min(self.f_min, self.fz_upper())

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """The contact conditions as rows ``C f <= d``: C (m, dim), d (m,).

        Rebuilt only when a parameter changes (an attribute assigned: :attr:`revision`) or the
        ramp does (it changes only the bounds on fz, :meth:`fz_upper`, :meth:`fz_lower`, which
        read the attributes and the ramp only). Where only the ramp moved and the rows are this
        class's own (:meth:`_build_inequalities` not overridden), C is kept and only the fz bounds
        of d are written anew (:meth:`_ramped`): a transition's step rebuilds no row. The cache is
        not an attribute change: keeping it leaves :attr:`revision` alone.
        """
        key = (self.revision, self.ramp)
        cached = self._ineq_cache
        if cached is not None:
            if cached[0] == key:
                return cached[1], cached[2]
            if cached[0][0] == key[0] and type(self)._build_inequalities is Contact._build_inequalities:
                d = self._ramped(cached[2], cached[3])
                if d is not None:
                    object.__setattr__(self, "_ineq_cache", (key, cached[1], d, cached[3]))
                    return cached[1], d
        C, d = self._build_inequalities()
        C.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "_ineq_cache", (key, C, d, math.isfinite(self.fz_upper())))
        return C, d

    def _fz_rhs(self) -> list[float]:
        """The right-hand sides of a unilateral contact's first rows in :meth:`_build_inequalities`:
        −f_z <= −fz_lower, then f_z <= fz_upper where that bound is finite (the ramp's rows)."""
        up = self.fz_upper()
        return [-self.fz_lower(), up] if math.isfinite(up) else [-self.fz_lower()]

    def _ramped(self, d: np.ndarray, has_up: bool) -> np.ndarray | None:
        """The right-hand side of :meth:`_build_inequalities`' rows (the same parameters) at this
        ramp, from d at another, whose rows had an upper bound on f_z where ``has_up``: a
        bilateral contact's rows do not read the ramp (d itself); a unilateral one's first rows
        take :meth:`_fz_rhs`. None where the upper bound's row appears or goes (f_max infinite
        and the ramp reaching or leaving 1: other rows)."""
        if self.bilateral:
            return d
        fz = self._fz_rhs()
        if has_up != (len(fz) == 2):
            return None
        out = d.copy()
        out[: len(fz)] = fz
        out.setflags(write=False)
        return out

    def geometry(self) -> tuple[float, ...]:
        """The type's own parameters of its conditions, in a fixed order: () for a point,
        (μ', l_y) for a line, (μ', l_x, l_y) for a plane [-, m, m]. Controllers key their
        problem structure on it."""
        return ()

    def _build_inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        rows: list[np.ndarray] = []
        rhs: list[float] = []
        dim = self.dim
        if self.bilateral:
            if math.isfinite(self.f_max):
                for i in range(dim if self.kind == "point" else 3):
                    for s in (1.0, -1.0):
                        r = np.zeros(dim)
                        r[i] = s
                        rows.append(r)
                        rhs.append(self.f_max)
            if not rows:
                return np.zeros((0, dim)), np.zeros(0)
            return np.array(rows), np.array(rhs)
        # unilateral with lower and upper bound on fz: the first rows (_fz_rhs)
        fz = self._fz_rhs()
        rhs.extend(fz)
        for sign in (-1.0, 1.0)[: len(fz)]:
            r = np.zeros(dim)
            r[2] = sign
            rows.append(r)
        # friction pyramid: n_i · f_t <= μ_p fz
        mp = self.mu_pyramid
        for nx, ny in self._pyramid():
            r = np.zeros(dim)
            r[0], r[1], r[2] = nx, ny, -mp
            rows.append(r)
            rhs.append(0.0)
        rows.extend(self._moment_rows())
        rhs.extend([0.0] * (len(rows) - len(rhs)))
        return np.array(rows), np.array(rhs)

    def _moment_rows(self) -> list[np.ndarray]:
        return []

    def margins(self, f: np.ndarray) -> dict[str, float]:
        """Exact margin of each condition for wrench ``f`` (>= 0: satisfied), in N or N·m."""
        f = np.asarray(f, dtype=float)
        if f.shape != (self.dim,):
            raise ConfigError(f"{self.kind} contact wrench must have shape ({self.dim},), got {f.shape}")
        if self.bilateral:
            lim = self.f_max if math.isfinite(self.f_max) else math.inf
            return {"force": lim - float(np.max(np.abs(f[:3])))}
        fz = f[2]
        m = {
            "unilateral": fz - self.fz_lower(),
            "friction": self.mu * fz - math.hypot(f[0], f[1]),
        }
        up = self.fz_upper()
        if math.isfinite(up):
            m["f_max"] = up - fz
        return m

    def satisfied(self, f: np.ndarray, tol: float = 1e-9) -> bool:
        return all(v >= -tol for v in self.margins(f).values())

    def friction_ratio(self, f: np.ndarray) -> float:
        """|f_t| / (μ f_n); inf when the normal force is not positive."""
        return math.hypot(f[0], f[1]) / (self.mu * f[2]) if f[2] > 0 else math.inf

    def wrench6(self, f: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The full (6,) wrench [fx fy fz mx my mz] of a reduced wrench (zeros elsewhere): a new
        array, or written into ``out`` (6,) and returned."""
        if out is None:
            out = np.zeros(6)
        elif self.dim < 6:
            out.fill(0.0)
        out[_SELECT[self.kind]] = f
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.frame!r}, mu={self.mu})"


class PointContact(Contact):
    """A point contact: 3 constrained DOF (the frame origin's position)."""

    kind = "point"


class LineContact(Contact):
    """A line contact along the frame's y axis: 5 constrained DOF (rotation about y free).

    Args:
        length: l_y [m], length of the contact line.
        mu_torsion: μ' [m], torsional friction: |mz| <= μ' fz.
    """

    kind = "line"

    def __init__(self, frame: str, length: float, mu: float = 0.7, *, mu_torsion: float = 0.01, **kw) -> None:
        self.ly = _positive("length", length)
        self.mu_torsion = _positive("mu_torsion", mu_torsion)
        super().__init__(frame, mu, **kw)

    def geometry(self) -> tuple[float, ...]:
        return (self.mu_torsion, self.ly)

    def _moment_rows(self) -> list[np.ndarray]:
        rows = []
        imx, imz = 3, self.dim - 1
        for s in (1.0, -1.0):
            r = np.zeros(self.dim)
            r[imx], r[2] = s, -self.ly / 2
            rows.append(r)
        for s in (1.0, -1.0):
            r = np.zeros(self.dim)
            r[imz], r[2] = s, -self.mu_torsion
            rows.append(r)
        return rows

    def margins(self, f: np.ndarray) -> dict[str, float]:
        m = super().margins(f)
        if not self.bilateral:
            f = np.asarray(f, float)
            m["cop_y"] = f[2] * self.ly / 2 - abs(f[3])
            m["torsion"] = self.mu_torsion * f[2] - abs(f[self.dim - 1])
        return m

    def cop(self, f: np.ndarray) -> np.ndarray:
        """Centre of pressure (x, y) [m] in the contact frame."""
        return np.array([0.0, f[3] / f[2]]) if f[2] > 0 else np.full(2, np.inf)

    def cop_margin(self, f: np.ndarray) -> float:
        """Distance [m] of the CoP to the nearest end of the line (negative outside)."""
        return self.ly / 2 - abs(self.cop(f)[1])


class PlaneContact(LineContact):
    """A rectangular plane contact l_x × l_y centred on the frame: 6 constrained DOF."""

    kind = "plane"

    def __init__(self, frame: str, lx: float, ly: float, mu: float = 0.7, *, mu_torsion: float = 0.01, **kw) -> None:
        self.lx = _positive("lx", lx)
        super().__init__(frame, ly, mu, mu_torsion=mu_torsion, **kw)

    def geometry(self) -> tuple[float, ...]:
        return (self.mu_torsion, self.lx, self.ly)

    def _moment_rows(self) -> list[np.ndarray]:
        rows = super()._moment_rows()
        for s in (1.0, -1.0):
            r = np.zeros(6)
            r[4], r[2] = s, -self.lx / 2
            rows.append(r)
        return rows

    def margins(self, f: np.ndarray) -> dict[str, float]:
        m = super().margins(f)
        if not self.bilateral:
            m["cop_x"] = f[2] * self.lx / 2 - abs(f[4])
        return m

    def cop(self, f: np.ndarray) -> np.ndarray:
        return np.array([-f[4] / f[2], f[3] / f[2]]) if f[2] > 0 else np.full(2, np.inf)

    def cop_margin(self, f: np.ndarray) -> float:
        c = self.cop(f)
        return float(min(self.lx / 2 - abs(c[0]), self.ly / 2 - abs(c[1])))

    def wrench_cone(self, mu: float | None = None) -> np.ndarray:
        """(16, 6) rows U of the rectangle's contact wrench cone, U w <= 0.

        Closed form of Caron, Pham and Nakamura (ICRA 2015) for a rectangle of half-sizes
        X = l_x/2, Y = l_y/2 with a four-sided friction pyramid |f_t,i| <= μ f_z,i at each
        corner. ``mu`` defaults to the inner pyramid's μ cos(π/4). The rows also couple the
        yaw moment with the tangential forces, which the paper's independent bounds do not.
        """
        mu = self.mu * math.cos(math.pi / 4) if mu is None else mu
        X, Y = self.lx / 2, self.ly / 2
        rows = [
            [1, 0, -mu, 0, 0, 0],
            [-1, 0, -mu, 0, 0, 0],
            [0, 1, -mu, 0, 0, 0],
            [0, -1, -mu, 0, 0, 0],
            [0, 0, -Y, 1, 0, 0],
            [0, 0, -Y, -1, 0, 0],
            [0, 0, -X, 0, 1, 0],
            [0, 0, -X, 0, -1, 0],
        ]
        k = -mu * (X + Y)
        for s1 in (1, -1):
            for s2 in (1, -1):
                # tau_z + |Y fx + mu tx| + |X fy + mu ty| <= mu (X + Y) fz
                rows.append([s1 * Y, s2 * X, k, s1 * mu, s2 * mu, 1])
                # -tau_z + |Y fx - mu tx| + |X fy - mu ty| <= mu (X + Y) fz
                rows.append([s1 * Y, s2 * X, k, -s1 * mu, -s2 * mu, -1])
        return np.array(rows, dtype=float)

    def corners(self) -> np.ndarray:
        """(4, 3) corner positions of the sole in the contact frame [m]."""
        X, Y = self.lx / 2, self.ly / 2
        return np.array([[X, Y, 0], [X, -Y, 0], [-X, -Y, 0], [-X, Y, 0]], dtype=float)


def _local(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A world-aligned (6,) [linear; angular] vector in the axes of a frame of rotation R."""
    return np.concatenate([R.T @ x[:3], R.T @ x[3:]])


def stack_terms(robot, contacts) -> tuple[np.ndarray, np.ndarray]:
    """Stacked Jacobian (m, nv) and drift (m,) of several contacts."""
    if not contacts:
        return np.zeros((0, robot.nv)), np.zeros(0)
    terms = [c.terms(robot) for c in contacts]
    return np.vstack([t.J for t in terms]), np.concatenate([t.drift for t in terms])


def split(contacts, f: np.ndarray, copy: bool = True) -> list[np.ndarray]:
    """Split a stacked wrench vector into one array per contact: views of one copy of ``f`` (the
    caller's array is not aliased), or of ``f`` itself (``copy=False``: a caller's fresh array)."""
    if copy:
        f = np.array(f, dtype=float)
    out, i = [], 0
    for c in contacts:
        out.append(f[i : i + c.dim])
        i += c.dim
    return out
