"""The internal-force choice of the paper's section V.A, shared by both controllers.

In double support the 12-dimensional contact-wrench space holds 6 internal directions
that produce no motion. The paper sets the foot moments to zero except the moment about
the axis joining the feet: a 4-dimensional condition resembling natural bipedal standing.
Generalised to any contact set: each contact's moment components perpendicular to the
axis from its centre to the centroid of the other contacts are asked to be zero.

``internal_force_rows`` returns these conditions as rows ``C_int f = 0`` on the stacked
wrench. The analytic controller meets them exactly in the null space of W; the QP adds
``w ‖C_int f‖²`` to its objective, so both pick the same internal forces when no
inequality is active.
"""

from __future__ import annotations

import numpy as np


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~10 µs of argument handling per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def internal_force_rows(robot, contacts) -> np.ndarray:
    """(r, m) rows on the stacked contact wrench (m = Σ dim). Empty with fewer than two contacts."""
    m = sum(c.dim for c in contacts)
    # a contact with ``internal_force_choice = False`` (e.g. a hand whose whole wrench a
    # ContactForceTask sets) takes no part: neither its moments nor its centre
    part = [i for i, c in enumerate(contacts) if getattr(c, "internal_force_choice", True)]
    if len(part) < 2:
        return np.zeros((0, m))
    centres = np.array([robot.data.oMf[c.fid(robot)].translation for c in contacts])
    rows: list[np.ndarray] = []
    offsets = np.cumsum([0] + [c.dim for c in contacts])
    for i in part:
        c = contacts[i]
        offset = int(offsets[i])
        if c.dim > 3 and not c.bilateral:
            others = centres[[j for j in part if j != i]].mean(axis=0)
            axis = others - centres[i]
            norm = np.linalg.norm(axis)
            if norm > 1e-6:
                R = robot.data.oMf[c.fid(robot)].rotation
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
