"""The vertical CoM profile of a vertical jump: :class:`JumpProfile` (quintic segments)."""

from __future__ import annotations

import bisect
import math

import numpy as np

from ..errors import ConfigError
from ._common import JUMP_PHASES, FloatArray, _positive


def _quintic(T: float, p0: float, v0: float, a0: float, p1: float, v1: float, a1: float) -> FloatArray:
    """Coefficients (ascending powers of tau) of the quintic meeting the boundary states."""
    mat = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.array([p1 - p0 - v0 * T - 0.5 * a0 * T * T, v1 - v0 - a0 * T, a1 - a0])
    return np.concatenate(([p0, v0, 0.5 * a0], np.linalg.solve(mat, rhs)))


class JumpProfile:
    """Vertical CoM height profile for a vertical jump.

    Phases (``phase(t)`` names): ``stand`` -> ``squat`` (min-jerk down by ``squat_depth`` in ``t_squat``) ->
    ``push`` (quintic in ``t_push`` from rest at the squat bottom to ``z_takeoff`` with velocity
    ``takeoff_velocity`` and acceleration ``-g``, i.e. zero contact force at lift-off) -> ``flight``
    (ballistic, acc = -g, until the CoM is back at ``z_touchdown``) -> ``landing`` (quintic in
    ``t_land_absorb`` from the touch-down state, acc ``-g``, to rest at ``z_stand - landing_depth``) ->
    ``recover`` (min-jerk back to ``z_stand`` in ``t_recover``) -> ``stand``.  Position, velocity and
    acceleration are continuous.  The quintics are not checked for overshoot: keep ``t_land_absorb`` short
    enough for the touch-down speed, about ``2 landing_depth / |v_touchdown|``.

    Heights in m, times in s, velocities in m/s, ``g`` in m/s^2; ``z_takeoff`` and ``z_touchdown`` default to
    ``z_stand``.  ``profile(t)`` returns floats ``(z [m], vz [m/s], az [m/s^2])``.
    """

    def __init__(self, z_stand: float, squat_depth: float, t_squat: float, t_push: float, takeoff_velocity: float,
                 t0: float = 0.0, g: float = 9.81, landing_depth: float = 0.1, t_land_absorb: float = 0.3,
                 t_recover: float = 0.6, z_takeoff: float | None = None, z_touchdown: float | None = None) -> None:
        self.z_stand = _positive("z_stand", z_stand)
        self.squat_depth = _positive("squat_depth", squat_depth)
        self.landing_depth = _positive("landing_depth", landing_depth)
        t_squat, t_push = _positive("t_squat", t_squat), _positive("t_push", t_push)
        t_land, t_rec = _positive("t_land_absorb", t_land_absorb), _positive("t_recover", t_recover)
        v = self.takeoff_velocity = _positive("takeoff_velocity", takeoff_velocity)
        g = self.g = _positive("g", g)
        self.t0 = float(t0)
        z_b, z_low = self.z_stand - self.squat_depth, self.z_stand - self.landing_depth
        z_to = self.z_takeoff = self.z_stand if z_takeoff is None else float(z_takeoff)
        z_td = self.z_touchdown = self.z_stand if z_touchdown is None else float(z_touchdown)
        if z_to <= z_b:
            raise ConfigError("z_takeoff must be above the squat bottom z_stand - squat_depth")
        if z_td <= z_low:
            raise ConfigError("z_touchdown must be above the landing bottom z_stand - landing_depth")
        self.apex_z = z_to + v * v / (2.0 * g)
        if z_td >= self.apex_z:
            raise ConfigError(f"z_touchdown ({z_td}) must be below the flight apex ({self.apex_z})")
        disc = math.sqrt(v * v - 2.0 * g * (z_td - z_to))
        self.flight_time = (v + disc) / g
        self.touchdown_velocity = -disc
        self.t_takeoff = self.t0 + t_squat + t_push
        self.t_touchdown = self.t_takeoff + self.flight_time
        self.t_end = self.t_touchdown + t_land + t_rec
        const = np.array([self.z_stand, 0, 0, 0, 0, 0], dtype=np.float64)
        coeffs = [const, _quintic(t_squat, self.z_stand, 0.0, 0.0, z_b, 0.0, 0.0),
                  _quintic(t_push, z_b, 0.0, 0.0, z_to, v, -g), np.array([z_to, v, -0.5 * g, 0.0, 0.0, 0.0]),
                  _quintic(t_land, z_td, -disc, -g, z_low, 0.0, 0.0),
                  _quintic(t_rec, z_low, 0.0, 0.0, self.z_stand, 0.0, 0.0), const]
        self.boundaries = (self.t0, self.t0 + t_squat, self.t_takeoff, self.t_touchdown, self.t_touchdown + t_land,
                           self.t_end)
        self._starts = [self.t0, *self.boundaries]   # segment 0 is 'stand' before t0
        # per segment the coefficients of z, ż, z̈, descending, each led by zeros to six (for __call__)
        self._coef = [(tuple(cf[::-1].tolist()), (0.0, *(cf[1:] * np.arange(1, 6))[::-1].tolist()),
                       (0.0, 0.0, *(cf[2:] * np.array([2.0, 6.0, 12.0, 20.0]))[::-1].tolist())) for cf in coeffs]
        self._names = (*JUMP_PHASES, "stand")

    def _segment(self, t: float) -> int:
        return bisect.bisect_right(self.boundaries, t)

    def phase(self, t: float) -> str:
        """Phase name at time ``t`` [s], one of ``JUMP_PHASES``."""
        return self._names[self._segment(t)]

    def __call__(self, t: float) -> tuple[float, float, float]:
        k = self._segment(t)
        x = 0.0 if k in (0, 6) else t - self._starts[k]
        z, vz, az = [(((((0.0 * x + c5) * x + c4) * x + c3) * x + c2) * x + c1) * x + c0  # Horner's rule from 0
                     for c5, c4, c3, c2, c1, c0 in self._coef[k]]
        return z, vz, az
