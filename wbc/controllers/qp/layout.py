"""The QP's variables and preallocated arrays for one problem structure.

A structure is a contact set (each contact's kind and constant condition rows), the
configuration's form and limits, and the counts of hard-task and hierarchy rows. Its
:class:`Layout` is made on the first step with that structure and reused: the constant
blocks (contact condition rows, the τ columns of the full form, joint-limit rows) are
written once, a step rewrites the rest in place.

The variables, x = (q̈ [nv], f [m]) or, in the full form, (q̈, f, τ [na]):
:class:`VariableMap` names their slices for a caller of :func:`wbc.controllers.qp.build`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...contacts import Contact, PlaneContact
from ...solvers import EqualityElimination
from . import kernel

if TYPE_CHECKING:
    from .table import TermsTable
from .config import PIVOT_TOL, QpConfig


@dataclass
class ContactRows:
    """One contact's constant condition rows: ``C`` (r, dim); ``fz_row`` index of the
    two-sided f_z bound row (or -1); ``d`` (r,) the constant right-hand sides."""

    C: np.ndarray
    d: np.ndarray
    fz_row: int


def contact_key(c: Contact, cone: str, margin: float) -> tuple:
    """What a contact's constant rows depend on (the layout cache's key). The geometry
    attributes exist on some contact types only (``lx``/``ly`` of soles and lines,
    ``mu_torsion``): a declared ``Contact`` key method would replace these probes."""
    return (type(c), c.kind, c.mu, c.n_facets, c.inner, c.bilateral, c.geometry(), c.f_max, cone, margin,
            c.internal_force_choice)


def contact_rows(c: Contact, cone: str, margin: float = 0.0) -> ContactRows:
    """The condition rows of a contact, with the f_z bounds as one two-sided row first.

    ``margin`` shrinks the friction rows (tangential force and torsion against f_z) by that
    fraction; the CoP rows are kept. ``cone="cwc"``: a plane contact's friction and CoP rows
    are its rectangle's contact wrench cone at μ cos(π/4) (1 − margin).
    """
    C, d = c.inequalities()
    if c.bilateral:
        return ContactRows(C, d, -1)
    pure_fz = (np.count_nonzero(C, axis=1) == 1) & (C[:, 2] != 0)
    rest_C, rest_d = C[~pure_fz].copy(), d[~pure_fz]
    if cone == "cwc" and c.kind == "plane":
        assert isinstance(c, PlaneContact)  # the plane kind's class
        rest_C = c.wrench_cone(c.mu * math.cos(math.pi / 4) * (1.0 - margin))
        rest_d = np.zeros(rest_C.shape[0])
    elif margin > 0:
        dim = c.dim
        friction = np.any(rest_C[:, :2] != 0, axis=1)
        if dim > 3:
            friction |= rest_C[:, dim - 1] != 0  # torsion rows: |m_z| <= μ' f_z
        rest_C[friction, 2] *= 1.0 - margin
    fz = np.zeros((1, c.dim))
    fz[0, 2] = 1.0
    return ContactRows(np.vstack([fz, rest_C]), np.concatenate([[0.0], rest_d]), 0)


@dataclass(frozen=True)
class VariableMap:
    """Where each variable lives in the QP's x, and how the eliminated form's z expands.

    Attributes:
        n: size of x.
        qdd: slice of q̈ (nv).
        forces: one slice per contact of its wrench (contact frame, environment on robot).
        tau: slice of τ (the full form), or None where τ = K x + k0 is eliminated.
        Z, x0: for the eliminated form, x = x0 + Z z (the problem's variables are z); None
            where the problem's variables are x itself.
        K, k0: the torque map τ = K x + k0 (na, n) and (na,) [N·m].
    """

    n: int
    qdd: slice
    forces: tuple[slice, ...]
    tau: slice | None = None
    Z: np.ndarray | None = None
    x0: np.ndarray | None = None
    K: np.ndarray | None = None
    k0: np.ndarray | None = None

    def expand(self, y: np.ndarray) -> np.ndarray:
        """x from a solution y of the problem (z of the eliminated form, else x itself)."""
        if self.Z is None:
            return np.asarray(y, float)
        return self.x0 + self.Z @ y

    def torque(self, x: np.ndarray) -> np.ndarray:
        """τ (na,) [N·m] of x = (q̈, f[, τ])."""
        return self.K @ x + self.k0


class Layout:
    """Preallocated problem arrays for one structure (contact set, configuration, task rows).

    Args:
        config: the controller's configuration.
        robot: the robot (sizes, S, τ_max).
        contacts: the active contacts.
        n_hard: rows of hard tasks (equalities).
        n_hier: rows by which a hierarchy keeps its solved levels (inequalities).
    """

    def __init__(self, config: QpConfig, robot, contacts: list[Contact], n_hard: int, n_hier: int) -> None:
        lim = config.limits
        form = config.form
        nv, na, nb = robot.nv, robot.na, robot.n_base
        self.nv, self.na, self.nb = nv, na, nb
        self.dims = [c.dim for c in contacts]
        self.m = m = int(sum(self.dims))
        self.offsets = np.concatenate([[0], np.cumsum(self.dims)]).astype(int)
        #: per contact, its wrench's slice of x (a command's wrenches are views of its x)
        self.wrench_slices = [slice(nv + int(a), nv + int(b)) for a, b in zip(self.offsets[:-1], self.offsets[1:],
                                                                             strict=True)]
        self.full = form == "full"
        self.n = n = nv + m + (na if self.full else 0)
        self.rows = [contact_rows(c, lim.cone, lim.friction_margin) for c in contacts]
        n_c = int(sum(r.C.shape[0] for r in self.rows))
        self.n_tau = na if lim.torque_limits else 0
        self.n_jl = na if lim.joint_limits else 0
        # equality rows: dynamics (base rows, or all rows when τ is kept), contacts, hard tasks
        self.n_dyn = nv if self.full else nb
        self.n_eq = self.n_dyn + m + n_hard
        self.n_in0 = n_c + self.n_tau + self.n_jl
        self.n_in = self.n_in0 + n_hier
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((self.n_eq, n))
        self.b = np.zeros(self.n_eq)
        self.C = np.zeros((self.n_in, n))
        self.l = np.full(self.n_in, -np.inf)
        self.u = np.full(self.n_in, np.inf)
        # contact rows: constant blocks
        r0 = 0
        self.fz_rows: list[int] = []
        #: the contacts, and their (ramp, revision), of the f_z bounds last written (rows.fz_bounds)
        self.fz_written: tuple[list, list] | None = None
        for k, (rows, off) in enumerate(zip(self.rows, self.offsets[:-1], strict=True)):
            nr = rows.C.shape[0]
            self.C[r0 : r0 + nr, nv + off : nv + off + self.dims[k]] = rows.C
            self.u[r0 : r0 + nr] = rows.d
            self.fz_rows.append(r0 + rows.fz_row if rows.fz_row >= 0 else -1)
            r0 += nr
        self.r_tau = r0
        self.r_jl = r0 + self.n_tau
        if self.full:
            # torque limits on τ itself; the torque as a function of x is x[nv+m:]
            if self.n_tau:
                self.C[self.r_tau : self.r_tau + na, nv + m :] = np.eye(na)
            self.A[:nv, nv + m :] = -robot.S.T
        if self.n_jl:
            self.C[self.r_jl : self.r_jl + na, nb:nv] = np.eye(na)
        # the torque map τ = K x + k0 (reduced: K = [A_u, −Jc,uᵀ]; full: K = [0 0 I])
        self.K = np.zeros((na, n))
        if self.full:
            self.K[:, nv + m :] = np.eye(na)
        self.K_in_C = lim.torque_limits and not self.full
        if self.K_in_C:
            self.K = self.C[self.r_tau : self.r_tau + na]  # a view: the torque rows are K
        self.k0_zero = np.zeros(na)  # k0 of the full form
        self.tau_max = np.array(robot.tau_max, dtype=float)  # [N·m] (a writable contiguous copy)
        # this step's stacked contact Jacobians (m, nv) and drifts
        self.Jc = np.zeros((m, nv))
        self.drift = np.zeros(m)
        self._internal_blocks(config, contacts)
        self.f_diag = np.arange(nv, nv + m)  # indices of the force variables
        self.tau_diag = np.arange(nv + m, n)  # of τ (full formulation)
        self.Hp = np.zeros((n, n))
        self.gp = np.zeros(n)
        # the null-space form over z, x = x0 + Z z (``formulation="eliminated"``, one level)
        self.elim = EqualityElimination(n, self.n_eq, pivot_tol=PIVOT_TOL) if form == "eliminated" else None
        self.Nc: np.ndarray | None = None  # null-space basis of Jc (hierarchy only)
        self.kept_f: list = []  # the force tasks a hierarchy keeps
        # the compiled build (``kernel``) serves the single-level eliminated problem
        self.kernel_fits = self.elim is not None and n_hard == 0 and n_hier == 0
        self.kernel: KernelBuffers | None = None
        #: which path built the layout's latest step (``cmd.info["path"]``), whether its
        #: problem is over z (the equalities eliminated), and its τ(0) = k0
        self.path = ""
        self.terms = "python"  # which code made the tasks' and contacts' terms ("compiled", "python")
        self.eliminated = False
        self.k0: np.ndarray = self.k0_zero

    def _internal_blocks(self, config: QpConfig, contacts: list[Contact]) -> None:
        """The V.A internal-force choice's inputs for :func:`kernel.two_soles` and
        :func:`kernel.internal_forces`: per contact, the slice of its moments in x and their
        axes (plane: mx my mz, axes 0:3; line: mx mz, axes 0 and 2, a slice with step 2),
        for the contacts that take part (``internal_force_choice``)."""
        nv, nb, m = self.nv, self.nb, self.m
        wts = config.weights
        self.part = [k for k, c in enumerate(contacts) if c.internal_force_choice]
        self.moment_blocks: list[tuple[int, slice, slice] | None] = []
        for k, c in enumerate(contacts):
            if c.bilateral or c.kind == "point" or k not in self.part:
                self.moment_blocks.append(None)
                continue
            s0 = nv + int(self.offsets[k]) + 3
            nm = c.dim - 3
            self.moment_blocks.append((k, slice(s0, s0 + nm), slice(0, 3, 1 if nm == 3 else 2)))
        n_mom = sum((b[1].stop - b[1].start) for b in self.moment_blocks if b is not None)
        self.M_stack = np.zeros((nb + n_mom, m))  # [Jc,bᵀ; C_int]: its null space is the tie-break's
        # two plane contacts (double support on soles): the free internal forces in closed form
        self.two_planes = len(contacts) == 2 and len(self.part) == 2 and all(
            c.kind == "plane" and not c.bilateral for c in contacts)
        self.N2 = np.zeros((m, 2))
        n_c = len(contacts)
        self.geo = np.zeros((n_c, 4, 3))  # each contact's centre and rotation, this step's
        self.mblk = np.zeros((n_c, 4), dtype=np.int64)  # its moments' block (kernel.internal_forces)
        for i, blk in enumerate(self.moment_blocks):
            self.mblk[i, 3] = i in self.part  # a point contact takes part with no moments
            if blk is not None:
                sl, ax = blk[1], blk[2]
                self.mblk[i, :3] = (sl.start, sl.stop - sl.start, ax.step)
        self.choice = wts.internal_forces and m > 0 and len(self.part) >= 2
        s0 = s1 = o1 = 0
        if not self.choice:
            self.mode = kernel.NO_CHOICE
        elif self.two_planes:
            self.mode = kernel.TWO_SOLES
            b0, b1 = self.moment_blocks[0], self.moment_blocks[1]
            assert b0 is not None and b1 is not None  # both soles take part (two_planes)
            s0, s1 = b0[1].start, b1[1].start
            o1 = int(self.offsets[1])
        else:
            self.mode = kernel.GENERIC
        self.prm = np.array([wts.acceleration_energy, float(wts.energy == "paper"), wts.internal_weight,
                             wts.tie_break_weight, PIVOT_TOL])
        self.iprm = np.array([nb, self.r_tau, int(self.n_tau > 0), self.mode, s0, s1, o1], dtype=np.int64)

    def force_columns(self, ft, index: dict) -> np.ndarray:
        """The indices in x of a contact-force task's components (``index``: contact id ->
        its position in this layout's contact set)."""
        return self.nv + self.offsets[index[id(ft.contact)]] + ft.components

    def contact_terms(self, robot, contacts) -> None:
        """This step's stacked contact Jacobians and drifts (``Jc``, ``drift``) and, where
        the internal-force choice needs them, each contact's centre and rotation (``geo``)."""
        Jc, drift, geo = self.Jc, self.drift, self.geo
        placed = robot.world_placement if self.choice else None
        o = 0
        for i, c in enumerate(contacts):
            ct = c.terms(robot)
            d = ct.J.shape[0]
            Jc[o : o + d] = ct.J
            drift[o : o + d] = ct.drift
            o += d
            if placed is not None:
                M = placed(c.fid(robot))
                geo[i, 0] = M.translation
                geo[i, 1:] = M.rotation

    def variables(self) -> VariableMap:
        """The map of this layout's variables (the eliminated form's current Z, x₀)."""
        nv, m = self.nv, self.m
        forces = tuple(slice(nv + int(a), nv + int(b)) for a, b in zip(self.offsets[:-1], self.offsets[1:],
                                                                        strict=True))
        tau = slice(nv + m, self.n) if self.full else None
        elim = self.elim if self.eliminated else None  # the problem is over z
        if self.path == "compiled":
            assert self.kernel is not None  # the compiled path builds into it
            K = self.kernel.K
        else:
            K = self.K
        return VariableMap(self.n, slice(0, nv), forces, tau, elim.Z.copy() if elim is not None else None,
                           elim.x0.copy() if elim is not None else None, K.copy(), np.array(self.k0, dtype=float))


class KernelBuffers:
    """Per-layout inputs and outputs of :func:`kernel.build_eliminated` (Z and x₀ are the
    layout's ``elim`` arrays, so that readers of ``layout.elim`` see this step's)."""

    def __init__(self, lay: Layout, robot) -> None:
        nv, n = lay.nv, lay.n
        k = n - lay.n_eq
        self.Jt = np.zeros((0, nv))
        self.rt = np.zeros(0)
        self.wt = np.zeros(0)
        self.K = np.zeros((lay.na, n))
        self.Aeq = np.zeros((lay.n_eq, n))  # the equality rows, factorised in place
        self.perm = np.zeros(n, dtype=np.int64)
        self.Hz, self.gz = np.zeros((k, k)), np.zeros(k)
        self.Cz, self.lz, self.uz = np.zeros((lay.n_in, k)), np.zeros(lay.n_in), np.zeros(lay.n_in)
        self.A0, self.b0 = np.zeros((0, k)), np.zeros(0)
        self.no_force = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))  # no contact-force task
        self.mode = lay.mode
        self.tau_max = lay.tau_max
        # the raw DAQP solve of the compiled terms' path: finite bounds, warm starts (all rows;
        # without the torque rows), the solution's x and τ
        self.bl, self.bu = np.zeros(lay.n_in), np.zeros(lay.n_in)
        self.sense = np.zeros(lay.n_in, dtype=np.intc)
        self.sense_screened = np.zeros(lay.r_tau, dtype=np.intc)
        self.x, self.tau = np.zeros(n), np.zeros(lay.na)
        #: what the raw solve passes DAQP: (C z rows, upper, lower bounds, warm start), every row
        #: ([False]) or those before the torque rows ([True]) (views, made once), and the solve
        #: bound to each on first use (``DaqpSolver.raw_call``)
        r = lay.r_tau
        self.rows = ((self.Cz, self.bu, self.bl, self.sense),
                     (self.Cz[:r], self.bu[:r], self.bl[:r], self.sense_screened))
        self.raw_calls: list = [None, None]
        self.solved: list = [None, None]  # per raw call: (its buffers' address table, its address)
        #: whether the next step leaves the torque rows out (the latest torques far from the limits)
        self.screen = False
        #: whether this step's build left them out (their rows of Cz, lz, uz not reduced)
        self.screened = False
        # the compiled terms' tables (``table.TermsTable``): the latest task set's, and those of
        # the sets seen (a behaviour switches between a few)
        self.table: TermsTable | None = None
        self.tables: list[TermsTable] = []

    def find_table(self, motion: list, force: list, contacts: list) -> TermsTable | None:
        """The kept table of these tasks and contacts (by identity), if any."""
        for tab in self.tables:
            if tab.matches(motion, force, contacts):
                return tab
        return None

    def add_table(self, tab: TermsTable) -> TermsTable:
        """Keep ``tab`` (at most 8 task sets: the oldest is dropped)."""
        if len(self.tables) >= 8:
            self.tables.pop(0)
        self.tables.append(tab)
        return tab

    def task_rows(self, rows: int) -> None:
        """Room for ``rows`` stacked task rows."""
        if rows > self.Jt.shape[0]:
            self.Jt = np.zeros((rows, self.Jt.shape[1]))
            self.rt, self.wt = np.zeros(rows), np.zeros(rows)


__all__ = ["ContactRows", "KernelBuffers", "Layout", "VariableMap", "contact_key", "contact_rows"]
