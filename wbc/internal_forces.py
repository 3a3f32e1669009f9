"""The internal-force choice of the paper's section V.A, shared by both controllers.

In double support the 12-dimensional contact-wrench space holds 6 internal directions
that produce no motion. The paper sets the foot moments to zero except the moment about
the axis joining the feet: a 4-dimensional condition resembling natural bipedal standing.
Generalised to any contact set: each contact's moment components perpendicular to the
axis from its centre to the centroid of the other contacts are asked to be zero.

The choice itself, which axis each contact's condition is about, is one compiled function,
:func:`va_axes` (numba), called from plain Python here and from the QP controller's compiled
terms (``wbc.controllers.qp.kernel.internal_forces``). ``internal_force_rows`` returns the
conditions as rows ``C_int f = 0`` on the stacked wrench. The analytic controller meets them
exactly in the null space of W; the QP adds ``w ‖C_int f‖²`` to its objective (as the
projector on the same moments), so both pick the same internal forces when no inequality is
active. A contact whose ``internal_force_choice`` is off takes no part: neither its moments
nor its centre.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: [m] distance below which a contact's centre coincides with its axis' far end (no condition)
COINCIDENT = 1e-6


@njit(cache=True)
def va_axes(centres, part, axes):  # pragma: no cover - compiled
    """The V.A axes: for each contact i with ``part[i]`` set, ``axes[i]`` = the centroid of the
    other contacts taking part minus its centre, (Σ_part c − c_i)/(k − 1) − c_i (world axes,
    not normalised) [m]; the others' rows are left as they are. ``centres`` (n, 3) [m],
    ``part`` (n,) 0/1, ``axes`` (n, 3) out; at least two contacts must take part."""
    n = centres.shape[0]
    k = 0
    total = np.zeros(3)
    for i in range(n):
        if part[i]:
            k += 1
            total += centres[i]
    for i in range(n):
        if part[i]:
            axes[i] = (total - centres[i]) / (k - 1) - centres[i]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~10 µs of argument handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def internal_force_rows(robot, contacts) -> np.ndarray:
    """(r, m) rows on the stacked contact wrench (m = Σ dim). Empty with fewer than two contacts
    taking part. Per contact with moments (not bilateral): two rows, the moments about two unit
    vectors perpendicular to its V.A axis (:func:`va_axes`), in its frame."""
    m = sum(c.dim for c in contacts)
    flags = np.array([c.internal_force_choice for c in contacts], dtype=np.int64)
    part = np.flatnonzero(flags)
    if len(part) < 2:
        return np.zeros((0, m))
    centres = np.array([robot.world_placement(c.fid(robot)).translation for c in contacts])
    axes = np.zeros_like(centres)
    va_axes(centres, flags, axes)
    rows: list[np.ndarray] = []
    offsets = np.cumsum([0] + [c.dim for c in contacts])
    for i in part:
        c = contacts[i]
        offset = int(offsets[i])
        if c.dim > 3 and not c.bilateral:
            axis = axes[i]
            norm = np.linalg.norm(axis)
            if norm > COINCIDENT:
                R = robot.world_placement(c.fid(robot)).rotation
                u = R.T @ (axis / norm)  # axis in the contact frame
                # two unit vectors perpendicular to u
                a = np.eye(3)[np.argmin(np.abs(u))]
                e1 = _cross(u, a)
                e1 /= np.linalg.norm(e1)
                e2 = _cross(u, e1)
                moment_cols = [j for j, r in enumerate(c.rows) if r >= 3]  # reduced indices of moments
                moment_axes = [c.rows[j] - 3 for j in moment_cols]
                for e in (e1, e2):
                    row = np.zeros(m)
                    row[offset + np.array(moment_cols)] = e[moment_axes]
                    if np.linalg.norm(row) > 1e-9:
                        rows.append(row)
    return np.array(rows) if rows else np.zeros((0, m))


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`va_axes` for the types callers pass."""
    va_axes(np.zeros((2, 3)), np.ones(2, dtype=np.int64), np.zeros((2, 3)))


warm_up()  # at import, never inside a control loop
