"""The analytic controller's task and contact terms by the QP path's compiled terms.

The built-in tasks and contacts declare their terms once (``compiled_terms(robot)`` in
``wbc.tasks`` and ``wbc.contacts``); :class:`~.qp.table.TermsTable` turns the declarations into
the tables that :func:`~.qp.terms.fill_terms` reads, and that one compiled call writes every
task's J and f* − J̇v, every contact's Jc and J̇c v (+ stabilisation), its centre and rotation,
and the contact-force tasks' columns and targets. A user's task or contact (no declaration)
joins the same buffers by its Python ``terms``. Nothing here restates a task's formula: the
analytic step reads the buffers only.

The tables are the QP's; their build records (which the QP's elimination reads, and
``fill_terms`` does not) point at :class:`_Buffers`' placeholders. The motion tasks are ordered
level by level, so each level's rows are one block of the buffers.

:func:`fast_terms` runs the step's compiled call (``analytic_pass.first_step``, which fills the
buffers itself) on an address table of its arrays (:class:`_Plan`), kept on the rows while the
task set, the contacts' declarations and the controller's settings hold; a step that keeps the last
one's objects, with the contacts' revisions and ramps unchanged, only follows the table
(``TermsTable.follow``).
"""

from __future__ import annotations

import functools

import numpy as np

from ..contacts import stack_terms
from ..internal_forces import InternalRows
from .analytic_kernel import STATUS, unpack_terms
from .analytic_limits import StepTerms, condition_rows, solve_info
from .analytic_pass import first_step, point, step_ints, step_table
from .qp.table import TermsTable
from .qp.terms import fill_terms

#: the tables kept per controller (task sets seen); the oldest is dropped beyond this
MAX_TABLES = 8


class _Buffers:
    """The arrays a :class:`TermsTable` points at: the contact rows (Jc (m, nv), drift (m,),
    geo (n_c, 4, 3) each contact's centre and rotation rows [m, -]) that ``fill_terms`` writes,
    and 1-element placeholders for the QP build's arrays (never read here). Serves as the
    table's layout, kernel buffers and elimination at once."""

    def __init__(self, nv: int, dims: list[int]) -> None:
        m = int(sum(dims))
        self.nv = nv
        self.offsets = np.concatenate([[0], np.cumsum(dims)]).astype(int)
        self.Jc, self.drift = np.zeros((m, nv)), np.zeros(m)
        self.geo = np.zeros((len(dims), 4, 3))
        self.elim = self
        for name in ("x0", "prm", "l", "u", "g", "tau_max", "gz", "lz", "uz", "bl", "bu"):
            setattr(self, name, np.zeros(1))
        for name in ("Z", "N2", "M_stack", "C", "H", "K", "Aeq", "Hz", "Cz"):
            setattr(self, name, np.zeros((1, 1)))
        self.mblk, self.iprm, self.perm = (np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=np.int64),
                                           np.zeros(1, dtype=np.int64))


class StepRows:
    """One step's rows: every motion task's J (r, nv) and f* − J̇v (r,) stacked level by level
    (``Jt``, ``rt``; the strict levels' boundaries ``lev`` (n_s + 1,), the posture levels' rows
    and whether each is every actuated joint ``post`` (n_p, 3)), the same per level as
    ``AnalyticController`` holds them (``levels``: (J, 0, f* − J̇v); ``posture``: the same plus
    the flag), the contacts' Jc (m, nv) and J̇c v (m,), the contact-force tasks' rows Cf (nf, m)
    and targets tf (nf,) [N, N·m] and each contact's rows of the stacked wrench ``parts`` (slices,
    from the contacts' ``dims``); on the compiled terms, ``geo`` (n_c, 4, 3) the contacts' centres
    [m] then rotation rows and ``internal`` the contact set's kept
    :class:`~wbc.internal_forces.InternalRows` (both None off them: the V.A rows are then made at
    the robot's placements), ``table`` the compiled terms' table (None off them) and ``plan`` the
    compiled step's arguments (:func:`fast_terms`). The compiled terms' are views of the table's
    buffers, which :func:`fast_terms`' compiled call fills (where ``table.has_python``, the table
    has filled them), valid until the next :meth:`AnalyticTerms.rows`."""

    __slots__ = ("Jt", "rt", "lev", "post", "levels", "posture", "Jc", "dJc", "Cf", "tf", "blocks", "internal",
                 "geo", "zero", "table", "plan", "parts", "_S", "_flags")

    def __init__(self, Jt, rt, lev, post, S, Jc, dJc, Cf, tf, dims: list[int]) -> None:
        self.Jt, self.rt, self.lev, self.post = Jt, rt, lev, post
        ends = np.cumsum([0, *dims]).tolist()
        self.parts = [slice(a, b) for a, b in zip(ends[:-1], ends[1:], strict=True)]  # each contact's wrench rows
        self.zero = zero = np.zeros(Jt.shape[0])  # the levels' J̇v (folded into rt)
        self.blocks = [slice(a, b) for a, b in zip(lev[:-1], lev[1:], strict=True)]  # the strict levels' rows
        self.levels = [(Jt[s], zero[s], rt[s]) for s in self.blocks]
        self.posture: list = []
        self.Jc, self.dJc, self.Cf, self.tf = Jc, dJc, Cf, tf
        self._S: tuple = (None, b"")  # (S, its bytes)
        self._flags: tuple | None = None  # post[:, 2] of ``posture``
        self.internal: InternalRows | None = None
        self.geo: np.ndarray | None = None
        self.table: TermsTable | None = None  # the compiled terms' table (None: the Python terms)
        self.plan: _Plan | None = None  # first_step's arguments (``fast_terms``), kept while they hold
        self.every(S)

    def every(self, S: np.ndarray) -> None:
        """Mark the posture levels whose J is S (every actuated joint, in order): ``post[:, 2]``.
        ``posture``'s views are made again only when a flag changes (the buffers are the same)."""
        post, Jt = self.post, self.Jt
        if self._S[0] is not S:
            self._S = (S, S.tobytes())
        s_bytes, n = self._S[1], S.shape[0]
        # equal bytes are equal arrays (S has no NaN); else array_equal decides (−0.0 == 0.0)
        flags = tuple((b - a) == n and (Jt[a:b].tobytes() == s_bytes or bool(np.array_equal(Jt[a:b], S)))
                      for a, b, _ in post)
        if flags != self._flags:
            self._flags = flags
            self.plan = None  # first_step's integers hold post
            post[:, 2] = flags
            zero, rt = self.zero, self.rt
            self.posture = [(Jt[a:b], zero[a:b], rt[a:b], bool(e)) for a, b, e in post]


def _blocks(sizes_strict: list[int], sizes_posture: list[int], na: int) -> tuple[np.ndarray, np.ndarray]:
    """(lev, post) of :class:`StepRows` for levels of these row counts (post[:, 2]: the candidates
    for every actuated joint, na rows)."""
    lev = np.concatenate([[0], np.cumsum(sizes_strict)]).astype(np.int64)
    post = np.zeros((len(sizes_posture), 3), dtype=np.int64)
    r0 = int(lev[-1])
    for i, n in enumerate(sizes_posture):
        post[i] = (r0, r0 + n, int(n == na))
        r0 += n
    return lev, post


def force_rows(contacts: list, force_tasks: list, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The contact-force tasks' rows C (nf, m) on the stacked wrench and their targets (nf,) [N, N·m]
    (by the tasks' Python ``target``)."""
    offsets = np.cumsum([0] + [c.dim for c in contacts])
    index = {id(c): i for i, c in enumerate(contacts)}
    rows, targets = [], []
    for ft in force_tasks:
        if id(ft.contact) not in index:
            continue
        o = offsets[index[id(ft.contact)]]
        for comp, val in zip(ft.components, ft.target, strict=True):
            r = np.zeros(m)
            r[o + comp] = 1.0
            rows.append(r)
            targets.append(val)
    return (np.array(rows), np.array(targets, dtype=float)) if rows else (np.zeros((0, m)), np.zeros(0))


def python_rows(robot, contacts: list, strict: list[list], posture: list[list], force_tasks: list) -> StepRows:
    """:class:`StepRows` by the tasks' and contacts' Python ``terms`` (a robot off the compiled
    frame path)."""
    levels = [[t.terms(robot) for t in level] for level in (*strict, *posture)]
    flat = [tt for level in levels for tt in level]
    nv = robot.nv
    Jt = np.vstack([tt.J for tt in flat]) if flat else np.zeros((0, nv))
    rt = np.concatenate([tt.f_star - tt.drift for tt in flat]) if flat else np.zeros(0)
    sizes = [sum(tt.J.shape[0] for tt in level) for level in levels]
    lev, post = _blocks(sizes[:len(strict)], sizes[len(strict):], robot.na)
    Jc, dJc = stack_terms(robot, contacts)
    Cf, tf = force_rows(contacts, force_tasks, Jc.shape[0])
    return StepRows(np.ascontiguousarray(Jt, dtype=float), rt, lev, post, robot.S, np.ascontiguousarray(Jc),
                    np.ascontiguousarray(dJc, dtype=float), Cf, tf, [c.dim for c in contacts])


class _Entry:
    """A table and what the step reads from it, for one (contacts, ordered motion, force) set."""

    def __init__(self, robot, contacts: list, ordered: list, lev: np.ndarray, post: np.ndarray, force: list) -> None:
        self.buf = _Buffers(robot.nv, [c.dim for c in contacts])
        index = {id(c): i for i, c in enumerate(contacts)}
        self.table = TermsTable(self.buf, self.buf, robot, ordered, force, contacts, index)
        m = self.buf.Jc.shape[0]
        self.contacts = contacts
        self.objs = [*ordered, *contacts, *force]
        self.revs: list = []
        self.contact_revs: list | None = None  # the contacts' revisions at the last step
        self.ramps: list | None = None  # and their ramps
        self.sizes: tuple = ()  # the (strict, posture) levels' row counts it was built for
        tab = self.table
        self.out = StepRows(tab.Jt, tab.rt, lev, post, robot.S, self.buf.Jc, self.buf.drift,
                            np.zeros((tab.fidx.shape[0], m)), tab.fref, [c.dim for c in contacts])
        self.out.internal = InternalRows(contacts)
        self.out.geo = self.buf.geo  # the contacts' placements, which fill_terms writes
        self.out.table = tab

    def rows(self, robot, kept: bool = False) -> StepRows:
        """The rows at the robot's state, the table followed (their terms are filled by
        :func:`fast_terms`' compiled call). ``kept``: the same objects and revisions as the last
        step's (it was this entry's); with the contacts' revisions the same too and every record
        compiled, only the table's per-step part runs (``TermsTable.follow``) and the last step's
        compiled arguments hold, their contact conditions written anew where a transition ramp
        moved (the one thing a ramp changes: the bounds on f_z)."""
        tab, out = self.table, self.out
        revs_c, ramps = [c.revision for c in self.contacts], [c.ramp for c in self.contacts]
        if kept and revs_c == self.contact_revs and not tab.has_python:
            tab.follow(robot)
            if ramps != self.ramps:
                self.ramps = ramps
                self._conditions()
            return out
        self.contact_revs, self.ramps = revs_c, ramps
        tab.refresh(robot)
        revs = [o.revision for o in self.objs]
        if revs != self.revs:  # a declaration changed (or the first step): the force columns and V.A layout again
            self.revs = revs
            out.plan = None
            self._fill(robot)  # the force tasks' columns (fidx) and the posture rows that ``every`` reads
            Cf = out.Cf
            Cf[:] = 0.0
            Cf[np.arange(Cf.shape[0]), tab.fidx - robot.nv] = 1.0
            out.internal.follow()  # type: ignore[union-attr]
            out.every(robot.S)
        elif tab.has_python:  # a user's posture task's J may change at every step (a compiled one's does not)
            self._fill(robot)
            out.every(robot.S)
        self._conditions()
        return out

    def _conditions(self) -> None:
        """The kept plan's contact conditions at this step's ramps (:meth:`_Plan.conditions`), or
        no plan where their shapes changed."""
        plan = self.out.plan
        if plan is not None and plan.clamp_on and not plan.conditions(condition_rows(self.contacts)):
            self.out.plan = None  # the reaction-force control's conditions at this step's ramps: other shapes

    def _fill(self, robot) -> None:
        """The compiled records' terms at the robot's state (before ``StepRows.every`` reads them)."""
        fill_terms(self.table.t, self.table.fv, robot.q, robot.v)


class AnalyticTerms:
    """The compiled terms of the analytic steps of one controller: a table per task set seen."""

    def __init__(self) -> None:
        self._entries: list[tuple[list, list, list, _Entry]] = []
        self._last: _Entry | None = None  # the last step's table (None: the Python terms)

    def rows(self, robot, contacts: list, strict: list[list], posture: list[list], force: list,
             kept: bool = False) -> StepRows:
        """This step's rows (:class:`StepRows`) at the robot's state (off the compiled frame
        path, ``robot.frame_kernel`` None, by the Python terms: :func:`python_rows`). ``strict``,
        ``posture``: the levels of ``AnalyticController.levels``; ``force``: the contact-force tasks;
        ``kept``: the same robot, objects and revisions as the last call's (``Controller._split_kept``):
        its table again."""
        if kept and self._last is not None and robot.frame_kernel is not None:
            return self._last.rows(robot, True)
        self._last = None
        index = {id(c) for c in contacts}
        force = [ft for ft in force if id(ft.contact) in index]  # as force_rows: on this step's contacts
        if robot.frame_kernel is None:
            return python_rows(robot, contacts, strict, posture, force)
        ordered = [t for level in (*strict, *posture) for t in level]
        # the levels' row counts: the same tasks in the same order may be levelled otherwise (a priority changed)
        sizes = ([sum(t.dim for t in level) for level in strict], [sum(t.dim for t in level) for level in posture])
        for c, o, f, e in self._entries:
            if c == contacts and o == ordered and f == force and e.sizes == sizes:
                self._last = e
                return e.rows(robot)
        lev, post = _blocks(*sizes, robot.na)
        entry = _Entry(robot, list(contacts), ordered, lev, post, list(force))
        entry.sizes = sizes
        if len(self._entries) >= MAX_TABLES:
            self._entries.pop(0)
        self._entries.append((list(contacts), ordered, list(force), entry))
        self._last = entry
        return entry.rows(robot)


@functools.lru_cache(maxsize=16)
def _empty(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """No rows on m stacked wrench components: (0, m), (0,) and (0,) int arrays (shared: nothing
    can write a zero-size array)."""
    return np.zeros((0, m)), np.zeros(0), np.zeros(0, dtype=np.int64)


class _Plan:
    """first_step's address table (``analytic_pass.step_table``) and the arrays it points into, for
    one :class:`StepRows` and the controller's ``settings`` (:func:`_settings`): ``abg`` the robot's
    A, b, g it points at, ``cond`` its own copies of the contact conditions (C, d, fz), ``clamp_on``,
    ``ci`` the V.A rows' buffer (or rows) and ``m`` the stacked wrench's size."""

    __slots__ = ("settings", "pt", "keep", "abg", "cond", "clamp_on", "ci", "m", "_copied")

    def __init__(self, ctrl, robot, contacts: list, rows: StepRows) -> None:
        m = rows.Jc.shape[0]
        use = ctrl.internal_forces or rows.Cf.shape[0]
        none = _empty(m)
        ia = rows.internal
        layout: tuple = _NO_VA[:4]
        va_on, axes, ci = False, _NO_VA[4], none[0]
        if ctrl.internal_forces and m:
            if ia is None:  # off the compiled terms: the rows at the robot's placements
                ci = ctrl._internal_rows(robot, contacts)
            elif ia.on:  # made in the compiled call, into the contact set's kept buffer
                va_on, layout, axes, ci = True, ia.layout, ia.axes, ia.out
        clamp_on = ctrl.reaction_force_control and bool(contacts)
        # its own copies: refreshed in place where a ramp changes them (the table's addresses hold)
        made = condition_rows(contacts) if clamp_on else none
        cond = [np.array(x) for x in made] if clamp_on else list(none)
        Cf, tf = (rows.Cf, rows.tf) if use else none[:2]
        geo = rows.geo if rows.geo is not None else _NO_GEO
        tab = rows.table
        fill = tab is not None and not tab.has_python  # else the table (or the Python terms) filled the rows
        t, fv = (tab.t, tab.fv) if tab is not None else (_NO_T, _NO_FV)
        ip = step_ints(fill, robot.n_base, va_on, clamp_on, ctrl.clamp_iterations, rows.lev, rows.post, layout)
        fp = np.concatenate([[ctrl.rank_tol], ctrl._rcond])
        self.keep = [t, fv, robot.A, robot.b, robot.g, rows.Jc, rows.dJc, rows.Jt, rows.rt, Cf, tf, geo, axes, ci,
                     *cond, ip, fp, robot.dof_tree]
        self.pt = step_table(self.keep)
        self.settings, self.abg, self.cond = _settings(ctrl), (robot.A, robot.b, robot.g), cond
        self.clamp_on, self.ci, self.m = clamp_on, ci, m
        #: the condition rows' C and columns last copied into ``cond`` (``conditions``: a ramp's
        #: step brings the same two arrays and a new d)
        self._copied: tuple = (made[0], made[2]) if clamp_on else ()

    def follow(self, robot) -> None:
        """Point at the robot's A, b, g where they are other arrays than the last step's (the frame
        kernel's buffers moved, or the robot is off the compiled frame path)."""
        A, b, g = robot.A, robot.b, robot.g
        a0, b0, g0 = self.abg
        if A is a0 and b is b0 and g is g0:
            return
        for i, x in ((2, A), (3, b), (4, g)):
            point(self.pt, i, x)
            self.keep[i] = x
        self.abg = (A, b, g)

    def conditions(self, rows: tuple) -> bool:
        """This step's contact conditions (``condition_rows``) into the kept copies; False where
        their shapes changed (then the plan is made again). Where C and the columns are the arrays
        last copied (``condition_rows`` keeps them while only the right-hand sides move), d only."""
        C, d, fz = rows
        if self._copied and C is self._copied[0] and fz is self._copied[1]:
            if d.shape != self.cond[1].shape:
                return False
            np.copyto(self.cond[1], d)
            return True
        if any(a.shape != b.shape for a, b in zip(self.cond, rows, strict=True)):
            return False
        for a, b in zip(self.cond, rows, strict=True):
            np.copyto(a, b)
        self._copied = (C, fz)
        return True


def _settings(ctrl) -> tuple:
    """The controller's settings that :class:`_Plan` reads."""
    return ctrl.internal_forces, ctrl.reaction_force_control, ctrl.clamp_iterations, ctrl.rank_tol


def fast_terms(ctrl, robot, contacts: list, rows: StepRows):
    """Steps 1-5 of ``ctrl``'s step (an ``AnalyticController``) by the compiled
    :func:`~.analytic_pass.first_step` on this step's ``rows`` (its arguments kept in
    ``rows.plan`` while the rows and settings hold): (StepTerms, (None, Z (k, z)), (τ (k,), info,
    status), the joints with |τ_j| > τ_max,j (−1: τ is not finite), the expected stacked wrenches
    f (m,)), the terms and Z None where no joint is over its limit (step 6 does not run), or the
    reason (str, ``analytic_kernel.STATUS``) why the reference path must build the step. Sets
    ``ctrl._ci_made`` (the buffer of the step's V.A rows, their count) and ``ctrl._at_first`` (τ,
    q̈, the largest strict level's error, max |f* − J̇v|) on the way."""
    plan = rows.plan
    if plan is None or plan.settings != _settings(ctrl):
        plan = rows.plan = _Plan(ctrl, robot, contacts, rows)
    plan.follow(robot)
    # the robot's q, v and tau_max are C-contiguous float arrays (``RobotModel.update``)
    st, tau, n_active, err, qdd, scale, n_over, nz, out, n_ci, e = first_step(plan.pt, robot.q, robot.v,
                                                                               robot.tau_max)
    if st:
        return STATUS[st]
    ctrl._ci_made = (plan.ci, n_ci)
    ctrl._at_first = (tau, qdd, e, scale)
    n, m = out.shape[0], plan.m
    first = (tau, *solve_info(tau.shape[0] - nz, (n_active, err) if plan.clamp_on else None))
    if n_over == 0:  # step 6 does not run: nothing reads the terms
        return None, None, first, 0, out[n - m:]
    W, PhiS, X, F, qdd0, Z, G, f0, _, f = unpack_terms(out, robot.nv, tau.shape[0], m, int(rows.lev[-1]), nz)
    return StepTerms(W, PhiS, G, f0, qdd0, X, F, rows.lev, rows.posture), (None, Z), first, n_over, f


_i0 = np.zeros(0, dtype=np.int64)
#: first_step's V.A layout and axes when it makes no V.A rows
_NO_VA = (_i0, _i0, np.zeros((0, 3), dtype=np.int64), _i0, np.zeros((0, 3)))
#: first_step's contact placements where the rows have none
_NO_GEO = np.zeros((1, 4, 3))
#: first_step's table and its floats where the rows are not the compiled terms'
_NO_T, _NO_FV = np.zeros(1, dtype=np.int64), np.zeros(1)
