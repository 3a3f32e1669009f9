"""The internal-force choice of the paper's section V.A, shared by both controllers.

In double support the 12-dimensional contact-wrench space holds 6 internal directions
that produce no motion. The paper sets the foot moments to zero except the moment about
the axis joining the feet: a 4-dimensional condition resembling natural bipedal standing.
Generalised to any contact set: each contact's moment components perpendicular to the
axis from its centre to the centroid of the other contacts are asked to be zero.

The choice itself, which axis each contact's condition is about, is one compiled function,
:func:`va_axes` (numba; the rows about it: :func:`va_rows`), called from plain Python here and
from the QP controller's compiled terms (``wbc.controllers.qp.kernel.internal_forces``).
``internal_force_rows`` returns the conditions as rows ``C_int f = 0`` on the stacked wrench.
The analytic controller meets them exactly in the null space of W; the QP adds ``w ‖C_int f‖²``
to its objective (as the projector on the same moments), so both pick the same internal forces
when no inequality is active. A contact whose ``internal_force_choice`` is off takes no part:
neither its moments nor its centre.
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


@njit(cache=True, error_model="numpy")
def va_rows(axes, rotations, rowflag, offsets, mom, out):  # pragma: no cover - compiled
    """The V.A rows into ``out`` (2n, m) (zeroed here); returns how many. For each contact i with
    ``rowflag[i]`` and a V.A axis longer than :data:`COINCIDENT` (``axes`` (n, 3), world [m]): two rows,
    the moments about two unit vectors e1, e2 perpendicular to the axis u in its frame
    (``rotations[i]`` (3, 3), frame to world), e1 = u × (the unit axis of u's smallest component)
    normalised, e2 = u × e1; the contact's wrench starts at column ``offsets[i]`` of the stack and
    ``mom[i, a]`` is the column within it of its moment about axis a (−1: not constrained). A row
    of norm <= 1e-9 (its moments not constrained) is dropped."""
    out[:] = 0.0
    n = axes.shape[0]
    r = 0
    for i in range(n):
        if not rowflag[i]:
            continue
        axis = axes[i]
        norm = np.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
        if not norm > COINCIDENT:
            continue
        u = rotations[i].T @ (axis / norm)  # the axis in the contact frame
        j = 0
        for c in range(1, 3):
            if abs(u[c]) < abs(u[j]):
                j = c
        a = np.zeros(3)
        a[j] = 1.0
        e1 = np.array([u[1] * a[2] - u[2] * a[1], u[2] * a[0] - u[0] * a[2], u[0] * a[1] - u[1] * a[0]])
        e1 /= np.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
        e2 = np.array([u[1] * e1[2] - u[2] * e1[1], u[2] * e1[0] - u[0] * e1[2], u[0] * e1[1] - u[1] * e1[0]])
        for e in (e1, e2):
            s2 = 0.0
            for c in range(3):
                if mom[i, c] >= 0:
                    out[r, offsets[i] + mom[i, c]] = e[c]
                    s2 += e[c] * e[c]
            if np.sqrt(s2) > 1e-9:
                r += 1
            else:
                out[r] = 0.0
    return r


def va_layout(contacts) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """What :func:`va_axes` and :func:`va_rows` read of a contact set, besides the placements:
    (part (n,), offsets (n,), mom (n, 3), rowflag (n,), m = Σ dim), as they document them."""
    n = len(contacts)
    flags = np.array([c.internal_force_choice for c in contacts], dtype=np.int64)
    offsets = np.zeros(n, dtype=np.int64)
    m = 0
    for i, c in enumerate(contacts):
        offsets[i] = m
        m += c.dim
    mom = np.full((n, 3), -1, dtype=np.int64)
    rowflag = np.zeros(n, dtype=np.int64)
    for i, c in enumerate(contacts):
        if flags[i] and c.dim > 3 and not c.bilateral:
            rowflag[i] = 1
            for j, row in enumerate(c.rows):
                if row >= 3:  # a moment row: its column among the contact's, about axis row − 3
                    mom[i, row - 3] = j
    return flags, offsets, mom, rowflag, m


class InternalRows:
    """The V.A layout of one contact set (:func:`va_layout`) and the buffers a compiled caller
    makes its rows into, made once and again only when a contact's ``revision`` changes
    (:meth:`follow`): ``on`` (at least two contacts take part), ``layout``, ``axes`` (n, 3) and
    ``out`` (2n, m) are what :func:`va_axes` and :func:`va_rows` take."""

    def __init__(self, contacts) -> None:
        self.contacts = list(contacts)
        self._key: tuple | None = None
        self.follow()

    def follow(self) -> None:
        """The layout again if a contact's declaration changed (a revision bumped)."""
        key = tuple(c.revision for c in self.contacts)
        if key == self._key:
            return
        self._key = key
        self.layout = va_layout(self.contacts)
        n, m = len(self.contacts), self.layout[4]
        self.on = int(np.count_nonzero(self.layout[0])) >= 2  # at least two contacts take part
        self.axes = np.zeros((n, 3))
        self.out = np.zeros((2 * n, m))


def internal_force_rows(robot, contacts, layout=None) -> np.ndarray:
    """(r, m) rows on the stacked contact wrench (m = Σ dim), at the contacts' placements
    (``robot.world_placement``). Empty with fewer than two contacts taking part. Per contact with
    moments (not bilateral): two rows, the moments about two unit vectors perpendicular to its
    V.A axis (:func:`va_axes`), in its frame (:func:`va_rows`). ``layout``: :func:`va_layout`'s
    output where the caller keeps it (a caller that keeps the contact set: :class:`InternalRows`)."""
    flags, offsets, mom, rowflag, m = va_layout(contacts) if layout is None else layout
    n = len(contacts)
    if np.count_nonzero(flags) < 2:
        return np.zeros((0, m))
    oMf = [robot.world_placement(c.fid(robot)) for c in contacts]
    centres = np.array([p.translation for p in oMf])
    rotations = np.array([p.rotation for p in oMf])
    axes = np.zeros((n, 3))
    va_axes(centres, flags, axes)
    out = np.zeros((2 * n, m))
    return out[: va_rows(axes, rotations, rowflag, offsets, mom, out)]


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`va_axes` for the types callers pass."""
    va_axes(np.zeros((2, 3)), np.ones(2, dtype=np.int64), np.zeros((2, 3)))
    i2 = np.ones(2, dtype=np.int64)
    va_rows(np.ones((2, 3)), np.array([np.eye(3)] * 2), i2, i2, np.zeros((2, 3), dtype=np.int64), np.zeros((4, 12)))


warm_up()  # at import, never inside a control loop
