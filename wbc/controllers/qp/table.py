"""The tables of the compiled terms (:mod:`.terms`): :class:`TermsTable` keeps, for one step's
problem (a layout, its contacts, the motion and force tasks), the integer table of addresses and
the float table that :func:`.terms.step` reads, and re-points them where a declaration changes.

The table follows the declarations by their objects' ``revision`` (a count of attribute
assignments, kept by ``Task`` and ``Contact``): it asks for a declaration again, and re-points
its record, only when the object has had an attribute replaced (a task given a new reference
array, a contact a new placement); values changed in place are read as they are. An array that
is not a contiguous float64 (or int64) one is copied into a buffer of the table at every step
instead. The frame kernel's buffers move when a frame is registered: the table follows its
``generation`` (and a replaced ``robot.data``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...contacts import TERM_COM, TERM_CONTACT, TERM_FORCE, TERM_FRAME, TERM_POSTURE
from ...errors import ConfigError, ModelError
from .terms import (
    _AEQ,
    _B0,
    _BL,
    _BU,
    _C,
    _CZ,
    _DRIFT,
    _FIDX,
    _FREF,
    _FW,
    _G,
    _GEO,
    _GZ,
    _H_A,
    _H_COM,
    _H_FV,
    _H_JCOM,
    _H_NCONT,
    _H_NFORCE,
    _H_NFR,
    _H_NLE,
    _H_NRED,
    _H_NSLOT,
    _H_NTASK,
    _H_NV,
    _H_OMF,
    _H_OUT,
    _HH,
    _HZ,
    _INT_ARRAYS,
    _IPRM,
    _JC,
    _JT,
    _K,
    _LO,
    _LZ,
    _MBLK,
    _MST,
    _N2,
    _PERM,
    _PRM,
    _R0,
    _REC,
    _RT,
    _TAUMAX,
    _UP,
    _UZ,
    _WORK,
    _WT,
    _X0,
    _Z,
    complete,
    step,
)


@njit(["int64(float64[::1])", "int64(int64[::1])", "int64(float64[::1, :])", "int64(float64[:, ::1])"],
      cache=True)
def _data_at(a):  # pragma: no cover - compiled
    """The address of ``a``'s data (compiled for these types only: no other is ever compiled)."""
    return a.ctypes.data


def _address(a: np.ndarray) -> int:
    """The address of an array's data (~0.3 µs by :func:`_data_at`; numpy's interface, ~3 µs,
    for the other types)."""
    try:
        return _data_at(a)
    except TypeError:
        return int(a.__array_interface__["data"][0])


def _se3_address(M) -> int | None:
    """The address of a ``pin.SE3``'s 12 doubles (rotation column-major, then translation),
    or None where they are not laid out so (then it is copied at every step)."""
    R, p = M.rotation, M.translation
    a = _address(R)
    if R.strides == (8, 24) and _address(p) == a + 72:
        return a
    return None


def _se3_copy(M, dst: np.ndarray) -> None:
    dst[:9] = M.rotation.ravel(order="F")
    dst[9:] = M.translation


#: per kind: the sizes its arrays must have, as functions of (dim, contact dim); "se3" a placement
_SIZES = {
    TERM_COM: lambda d, c: (3, 3, d, d, d, d),
    TERM_POSTURE: lambda d, c: (d, d, d, d, d, d),
    TERM_FRAME: lambda d, c: ("se3", 6, d, d, d, d),
    TERM_CONTACT: lambda d, c: ("se3", 6, 6),
    TERM_FORCE: lambda d, c: (d, c),
}


def _point_build(t: np.ndarray, build: dict) -> None:
    """The build arrays' records of table ``t`` (address, rows, columns) from ``build``
    (index -> array; A_rb and nle are the step's arguments)."""
    for k, a in build.items():
        dtype = np.int64 if k in _INT_ARRAYS else np.float64
        if a.dtype != dtype or not a.flags.c_contiguous:
            raise TypeError(f"build array {k} must be a C-contiguous {dtype.__name__} array")
        b = _B0 + 3 * k
        t[b], t[b + 1], t[b + 2] = _address(a), a.shape[0], (a.shape[1] if a.ndim > 1 else 1)


class TermsTable:
    """The integer and float tables of one step's problem (a layout, its contacts, the motion
    and force tasks), kept between steps and re-pointed where a declaration changes.

    Args:
        lay: the layout (its buffers receive the contact rows and the built problem).
        kb: its :class:`~.layout.KernelBuffers`.
        robot: on the compiled frame path (``robot.frame_kernel``).
        motion, force, contacts: the step's motion tasks, force tasks and contacts.
        index: contact id -> its position in ``contacts``.
    """

    def __init__(self, lay, kb, robot, motion: list, force: list, contacts: list, index: dict) -> None:
        nv = lay.nv
        self.lay, self.kb = lay, kb
        self.motion, self.force, self.contacts = list(motion), list(force), list(contacts)
        self.objs = [*self.motion, *self.contacts, *self.force]
        self.rows: list[int] = []  # per record: its first row (tasks, contacts, force components)
        r = 0
        for t in self.motion:
            self.rows.append(r)
            r += t.dim
        self.Jt, self.rt, self.wt = np.zeros((r, nv)), np.zeros(r), np.zeros(r)
        self.rows += [int(o) for o in lay.offsets[:-1]]
        nf = 0
        for ft in self.force:
            self.rows.append(nf)
            nf += len(ft.components)
        self.fidx, self.fw, self.fref = np.zeros(nf, dtype=np.int64), np.zeros(nf), np.zeros(nf)
        self.columns = [nv + int(lay.offsets[index[id(ft.contact)]]) for ft in self.force]
        n = len(self.objs)
        self.t = np.zeros(_R0 + _REC * n, dtype=np.int64)
        self.fv = np.zeros(4 * n + _WORK)
        self.at = _address(self.t)
        self._held: list = [None] * n  # per record: its declaration (the objects it points into)
        self._revs: list = [-1] * n  # per record: its object's revision when it was packed
        self._copies: list[list] = [[] for _ in range(n)]  # per record: (source, buffer, se3) copied each step
        self._copying: list = []  # every record's copies, in order
        #: whether a record's terms are computed by Python (a user's task or contact)
        self.has_python = False
        self._python = [False] * n  # records whose terms Python computes
        self._copy_at: list[dict] = [{} for _ in range(n)]  # per record: array position -> (source, buffer, se3)
        self._keep_ints: list = [None] * n  # per record: the index arrays its addresses point into
        self._sizes: list = [None] * n  # per record: the sizes of its arrays (``_SIZES``)
        self._gen = -1
        self._data = None
        self._rows = -1  # the header's _H_NRED
        t = self.t
        t[_H_NTASK], t[_H_NCONT], t[_H_NFORCE], t[_H_NV] = len(self.motion), len(self.contacts), len(self.force), nv
        t[_H_NRED] = -1
        t[_H_FV] = _address(self.fv)
        elim = lay.elim
        build = {_JC: lay.Jc, _DRIFT: lay.drift, _JT: self.Jt, _RT: self.rt, _WT: self.wt, _FIDX: self.fidx,
                 _FW: self.fw, _FREF: self.fref, _GEO: lay.geo.reshape(len(contacts), 12), _MBLK: lay.mblk,
                 _TAUMAX: kb.tau_max, _PRM: lay.prm, _IPRM: lay.iprm, _N2: lay.N2, _MST: lay.M_stack, _C: lay.C,
                 _LO: lay.l, _UP: lay.u, _HH: lay.H, _G: lay.g, _K: kb.K, _AEQ: kb.Aeq, _PERM: kb.perm,
                 _Z: elim.Z, _X0: elim.x0, _HZ: kb.Hz, _GZ: kb.gz, _CZ: kb.Cz, _LZ: kb.lz, _UZ: kb.uz,
                 _BL: kb.bl, _BU: kb.bu}
        _point_build(t, build)
        self._keep = build  # the arrays the addresses point into

    def matches(self, motion: list, force: list, contacts: list) -> bool:
        """Whether this table was made for these objects (compared by identity)."""
        return self.motion == motion and self.force == force and self.contacts == contacts

    def complete(self, r0: int, r1: int) -> None:
        """Rows r0:r1 of the reduced inequalities, left out by :meth:`build`."""
        complete(self.at, r0, r1)

    # ------------------------------------------------------------------ per step
    def refresh(self, robot) -> None:
        """Follow the declarations (re-point what changed), compute the Python records' rows."""
        revs = self._revs
        now = [obj.revision for obj in self.objs]
        if now != revs:
            for k, obj in enumerate(self.objs):
                rev = now[k]
                if rev != revs[k]:  # an attribute was replaced (or the first step): the declaration again
                    d = obj.compiled_terms(robot)
                    if d is None:
                        self._python[k] = True
                        self.t[_R0 + _REC * k] = 0
                    else:
                        self._pack(k, d, robot)
                        self._held[k] = d
                    revs[k] = rev
            self._copying = [c for cs in self._copies for c in cs]
            self.has_python = any(self._python)
        self.follow(robot)
        if self.has_python:
            self._python_rows(robot)

    def follow(self, robot) -> bool:
        """The per-step part of :meth:`refresh`: the arrays copied at every step, and the frame
        kernel's buffers (and ``robot.data``) followed where they moved; whether they had."""
        for src, buf, se3 in self._copying:
            if se3:
                _se3_copy(src, buf)
            else:
                np.copyto(buf, src)
        fk = robot.frame_kernel
        data = robot.data
        if fk.generation == self._gen and data is self._data:
            return False
        t = self.t
        t[_H_NSLOT], t[_H_OUT] = len(fk.slots), _address(fk.out)
        t[_H_OMF], t[_H_NFR] = _address(data.oMf[0].rotation), robot.model.nframes
        Jcom = data.Jcom
        if Jcom.strides != (8, 24):
            raise ModelError("pinocchio's data.Jcom is not column-major (3, nv): the compiled terms "
                             "cannot read it (compiled_terms=False)")
        t[_H_JCOM], t[_H_COM] = _address(Jcom), _address(data.com[0])
        # the step's A and nle: the frame kernel's buffer (robot.A, robot.nle on the compiled path)
        t[_H_A], t[_H_NLE] = _address(fk.A), _address(fk.nle)
        self._gen, self._data = fk.generation, data
        self._keep_data = (Jcom, data.com[0])
        return True

    def _pack(self, k: int, d, robot) -> None:
        """Record ``k`` from its declaration ``d``: the whole record, or, where ``d`` differs
        from the held declaration only by some arrays and scalars (a reference replaced), just
        those addresses and values."""
        held = self._held[k]
        t, r = self.t, _R0 + _REC * k
        n_int = len(d.ints)
        sizes = self._sizes[k] if held is not None else None
        if (held is None or held.kind != d.kind or held.frame != d.frame or held.ref != d.ref or d.kind == TERM_FORCE
                or held.mode != d.mode or any(a is not b for a, b in zip(d.ints, held.ints, strict=True))):
            self._pack_all(k, d, robot)
            return
        assert sizes is not None  # held: packed before
        for j, (a, b) in enumerate(zip(d.arrays, held.arrays, strict=True)):
            if a is not b:
                t[r + 8 + n_int + j] = self._point(k, j, a, sizes[j])
        if d.kind == TERM_CONTACT:
            self._contact_flags(k, d)
        self._copies[k] = [c for c in self._copy_at[k].values() if c[0] is not c[1]]

    def _point(self, k: int, j: int, a, size) -> int:
        """The address of array ``j`` of record ``k`` (0 for None): the array's own memory, or
        a buffer that a copy fills at every step (``_copy_at``)."""
        obj = self.objs[k]
        self._copy_at[k].pop(j, None)
        if a is None:
            return 0
        if size == "se3":
            at = _se3_address(a)
            if at is None:
                buf = np.zeros(12)
                _se3_copy(a, buf)
                self._copy_at[k][j] = (a, buf, True)
                at = _address(buf)
            return at
        if a.size != size:
            raise ConfigError(f"{obj!r}: its compiled terms name an array of {a.size} values, expected {size}")
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            buf = np.empty(size)
            np.copyto(buf, a.reshape(size))
            self._copy_at[k][j] = (a.reshape(size), buf, False)
            a = buf
        return _address(a)

    def _contact_flags(self, k: int, d) -> None:
        """A contact record's flags (stabilised; an anchor, a reference velocity, acceleration)
        and its gains."""
        kp, kd = d.scalars
        ref_pos, ref_vel, ref_acc = d.arrays
        flags = ((kp > 0 or kd > 0 or ref_acc is not None) * 1 + (ref_pos is not None) * 2
                 + (ref_vel is not None) * 4 + (ref_acc is not None) * 8)
        self.t[_R0 + _REC * k + 7] = flags
        self.fv[4 * k], self.fv[4 * k + 1] = kp, kd

    def _pack_all(self, k: int, d, robot) -> None:
        obj = self.objs[k]
        t, r = self.t, _R0 + _REC * k
        dim = len(d.ints[0])
        n_motion, n_cont = len(self.motion), len(self.contacts)
        cdim = obj.contact.dim if d.kind == TERM_FORCE else 0
        sizes = self._sizes[k] = _SIZES[d.kind](dim, cdim)
        self._copy_at[k] = {}
        ints = []
        addr = []
        for a in d.ints:
            a = np.asarray(a)
            if a.dtype != np.int64 or not a.flags.c_contiguous or a.shape != (dim,):
                a = np.ascontiguousarray(a, dtype=np.int64).reshape(dim)  # held below
            ints.append(a)
            addr.append(_address(a))
        self._keep_ints[k] = ints  # (a task's indices do not change in place)
        addr += [self._point(k, j, a, size) for j, (a, size) in enumerate(zip(d.arrays, sizes, strict=True))]
        slot = robot.frame_slot(d.frame, d.ref) if d.frame >= 0 else -1
        mode, fid, nsel = d.mode, d.frame, 0
        if d.kind == TERM_CONTACT:
            mode = k - n_motion  # its index in the contact set (its row of geo)
        elif d.kind == TERM_FORCE:  # its contact's columns of x (the task's contact may have been replaced)
            i = k - n_motion - n_cont
            self.columns[i] = self.lay.nv + int(self.lay.offsets[self._position(obj.contact)])
            fid, nsel = self.columns[i], cdim
        t[r: r + 8] = (d.kind, self.rows[k], dim, slot, fid, mode, nsel, 0)
        t[r + 8: r + 16] = 0
        t[r + 8: r + 8 + len(addr)] = addr
        if d.kind == TERM_CONTACT:
            self._contact_flags(k, d)
        self._copies[k] = [c for c in self._copy_at[k].values() if c[0] is not c[1]]
        self._python[k] = False

    def _position(self, contact) -> int:
        """The position of ``contact`` in the table's contact set (a force task's contact is one
        of them: the base template drops the force tasks of other contacts)."""
        for i, c in enumerate(self.contacts):
            if c is contact:
                return i
        raise ConfigError(f"{contact!r} is not one of this step's contacts")

    def _python_rows(self, robot) -> None:
        """The rows of the records without a declaration, by their own Python methods."""
        n_motion, n_cont = len(self.motion), len(self.contacts)
        lay = self.lay
        for k, obj in enumerate(self.objs):
            if not self._python[k]:
                continue
            r = self.rows[k]
            if k < n_motion:
                tt = obj.terms(robot)
                d = tt.J.shape[0]
                self.Jt[r: r + d] = tt.J
                np.subtract(tt.f_star, tt.drift, out=self.rt[r: r + d])
                self.wt[r: r + d] = tt.weight
            elif k < n_motion + n_cont:
                ct = obj.terms(robot)
                d = ct.J.shape[0]
                lay.Jc[r: r + d] = ct.J
                lay.drift[r: r + d] = ct.drift
                M = robot.world_placement(obj.fid(robot))
                i = k - n_motion
                lay.geo[i, 0] = M.translation
                lay.geo[i, 1:] = M.rotation
            else:
                d = len(obj.components)
                i = k - n_motion - n_cont
                self.columns[i] = self.lay.nv + int(self.lay.offsets[self._position(obj.contact)])
                self.fidx[r: r + d] = self.columns[i] + obj.components
                self.fw[r: r + d] = obj.weight
                self.fref[r: r + d] = obj.target

    def build(self, robot, rows: int = -1) -> int:
        """This step's compiled terms and problem (:func:`step`), of the first ``rows``
        inequality rows (-1: all; the others by :meth:`complete`); its status."""
        if rows != self._rows:
            self.t[_H_NRED] = self._rows = rows
        # (robot.q and robot.v are C-contiguous float64 arrays: one specialisation only; A and nle
        # are read at the frame kernel's buffer, whose address follow() keeps)
        return step(self.at, robot.q, robot.v)


__all__ = ["TermsTable"]
