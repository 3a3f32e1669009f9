"""PlaCo (https://github.com/Rhoban/placo) as a wbc controller: ``placo``.

PlaCo's ``DynamicsSolver``, an inverse-dynamics QP over (q̈, f, τ) solved by eiquadprog, on its
own model of the robot's URDF (without visuals and collisions, with every frame wbc added to
the model as a massless fixed link, so that the behaviours' frames exist there too):

* contacts, each held by a hard frame (or position) task with our stabilisation gains: a plane
  contact is PlaCo's unilateral planar contact (``Contact6D``: l_x × l_y CoP bounds, friction
  |f_x|, |f_y| <= μ_p (1 − margin) f_z, μ_p our pyramid's μ cos(π/4)); a point contact a
  unilateral point contact, its surface along the contact frame at first sight; a line contact
  PlaCo's line contact on a twin frame turned by 90° about z (PlaCo's lines run along x, ours
  along y); bilateral contacts PlaCo's fixed and bilateral point contacts.
* PlaCo has no normal-force bound: the ramps of section IV become a force-regularisation weight
  (``weight_forces``) that grows as the ramp falls (0 at full load; :data:`RAMP_WEIGHT` ×
  (1/ramp² − 1)), and a contact at ramp 0 carries no force (its weight at the cap).
* tasks soft, with our gains and weights (``hard_priority`` makes the highest hard): ``ComTask``
  → CoM task, ``FrameTask`` → frame, position or orientation task (axes by PlaCo's world mask),
  ``PostureTask`` → joints task; ``ContactForceTask`` has no equivalent (PlaCo regularises
  contact forces toward zero only) and is left out.
* the torque cost (PlaCo's regulariser) at our acceleration energy's weight (1e-7); torque
  limits at our ``tau_max``.

Installed apart: PlaCo 0.10.2 pins pinocchio 3.8.0 (:data:`HINT`).
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ...errors import ConfigError
from .common import TASK_KINDS, Formulation, PeerController, dist_version, one_value, scalar_weight_note

HINT = ('PlaCo is not installed. It requires pinocchio 3.8.0, so give it an environment of its own: '
        'python3 -m venv .venv-reference && . .venv-reference/bin/activate && pip install -e ".[reference]"')
#: [1/N²] the force-regularisation weight of a contact at half ramp is 3 × this (see the docstring)
RAMP_WEIGHT = 1e-4
#: the largest ramp weight (a contact at ramp 0) [1/N²]
RAMP_WEIGHT_MAX = 1e2
#: the suffix of the twin frame of a line contact (x along the line)
LINE_TWIN = "__wbc_line"


def usable() -> bool:
    """Whether PlaCo is installed here (without importing it)."""
    import importlib.util

    return importlib.util.find_spec("placo") is not None


def library_version() -> str | None:
    return dist_version("placo")


def import_placo():
    """The ``placo`` module, or a :class:`~wbc.errors.ConfigError` naming how to install it."""
    try:
        import placo
    except ImportError as exc:
        raise ConfigError(HINT) from exc
    return placo


def placo_urdf(robot) -> Any:
    """The robot's URDF for PlaCo: no visual or collision elements (PlaCo loads meshes without
    package directories, and the dynamics need none), and each frame of ``robot``'s model that
    the URDF lacks (the profile's and the behaviours' own frames) as a massless link on a fixed
    joint, plus a twin of every such frame and of the profile's feet and hands turned by 90°
    about z, named ``<frame>__wbc_line`` (for line contacts)."""
    tree = ET.parse(robot.urdf_path)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    links = {e.get("name") for e in root.iter("link")}
    model = robot.model
    frames = model.frames
    turn = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, math.pi / 2), np.zeros(3))

    def add(name: str, parent: str, M: pin.SE3) -> None:
        ET.SubElement(root, "link", name=name)
        j = ET.SubElement(root, "joint", name=f"{name}__joint", type="fixed")
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=name)
        rpy = pin.rpy.matrixToRpy(M.rotation)
        ET.SubElement(j, "origin", xyz=" ".join(f"{x:.17g}" for x in M.translation),
                      rpy=" ".join(f"{x:.17g}" for x in rpy))

    twins = set()
    for f in list(frames):
        if f.name in links or f.type != pin.FrameType.OP_FRAME:
            continue
        body = _body_of(model, f)
        add(f.name, frames[body].name, frames[body].placement.actInv(f.placement))
        links.add(f.name)
        twins.add(f.name)
    prof = robot.profile
    if prof is not None:
        twins |= {n for n in (*prof.feet.values(), *prof.hands.values()) if n in links}
    for name in sorted(twins):
        add(name + LINE_TWIN, name, turn)
    return tree


def _body_of(model, f) -> int:
    """The body (link) frame that a frame hangs from, through its parent frames."""
    i = f.parentFrame
    while model.frames[i].type not in (pin.FrameType.BODY,) and i != model.frames[i].parentFrame:
        i = model.frames[i].parentFrame
    return i


def placo_robot(placo, robot):
    """PlaCo's RobotWrapper of :func:`placo_urdf` (the file lives only while PlaCo reads it)."""
    tree = placo_urdf(robot)
    with tempfile.TemporaryDirectory(prefix="wbc-placo-") as d:
        path = os.path.join(d, "robot.urdf")
        tree.write(path)
        pr = placo.RobotWrapper(path, placo.Flags.ignore_collisions)
    if [n for n in pr.model.names] != list(robot.model.names):
        raise ConfigError("PlaCo's model orders the joints differently from wbc's")
    return pr




@dataclass
class _Contact:
    name: str
    kind: str
    contact: Any  # PlaCo's contact
    frame_task: Any  # the hard frame (or position) task that holds it
    R: np.ndarray  # rotation from PlaCo's wrench axes to the contact frame's
    last: dict = field(default_factory=dict)


@dataclass
class _Task:
    name: str
    kind: str
    task: Any  # PlaCo's task (a frame task for a pose)
    hard: str  # "hard" or "soft"
    config: tuple | None = None  # the (priority, weight) last configured
    last: np.ndarray | None = None  # the posture reference last set


def _configure(task, name: str, pair: bool, priority: str, weight: float) -> None:
    """``configure`` a PlaCo task; a frame task (``pair``) takes a weight for each of its parts."""
    if pair:
        task.configure(name, priority, weight, weight)
    else:
        task.configure(name, priority, weight)


class PlacoFormulation(Formulation):
    """PlaCo's formulation of wbc's tasks and contacts (see the module docstring)."""

    library = "placo"

    def __init__(self, robot, options) -> None:
        super().__init__(robot, options)
        placo = import_placo()
        self.n_base = robot.n_base
        self.joint_names = list(robot.joint_names)
        self.pr = pr = placo_robot(placo, robot)
        pr.state.q = robot.q.copy()
        pr.state.qd = robot.v.copy()
        pr.update_kinematics()
        self.solver = s = placo.DynamicsSolver(pr)
        s.dt = 1e-3
        s.mask_fbase(False)
        s.enable_torque_limits(True)
        for name, lim in zip(robot.joint_names, robot.tau_max, strict=True):
            s.set_torque_limit(name, float(lim))
        s.torque_cost = options.regularisation
        self.res = None

    # ------------------------------------------------------------------ what PlaCo approximates
    @classmethod
    def contact_notes(cls, c) -> list[str]:
        notes = []
        if not c.bilateral:
            if c.kind != "point":
                notes.append(f"contact {c.name!r}: no torsion bound (PlaCo bounds the CoP and the friction only)")
            if c.n_facets != 4:
                notes.append(f"contact {c.name!r}: a four-sided friction pyramid (ours has {c.n_facets} facets)")
            notes.append(f"contact {c.name!r}: no normal-force bounds in PlaCo: f_min and f_max dropped, "
                         "the ramp a force-regularisation weight")
        if c.kind == "line" and not c.bilateral:
            notes.append(f"contact {c.name!r}: friction and CoP bounds in the world's axes (PlaCo 0.10.2 cannot "
                         "set a line contact's surface)")
        if c.ref_velocity is not None or c.ref_acceleration is not None:
            notes.append(f"contact {c.name!r}: a moving reference without its acceleration")
        return notes

    @classmethod
    def task_notes(cls, t) -> list[str]:
        if t.role == "force":
            return [f"force task {t.name!r}: no contact-force targets in PlaCo; left out"]
        kind = TASK_KINDS.get(type(t))
        if kind is None:
            return [f"task {t.name!r} ({type(t).__name__}): no PlaCo equivalent; left out"]
        notes = scalar_weight_note(t)
        gains = (t.kp[:3], t.kp[3:]) if kind == "frame" and t.mode == "pose" else (t.kp,)
        if any(np.ptp(g) > 0 for g in gains):
            notes.append(f"task {t.name!r}: one gain per task (the largest)")
        return notes

    # ------------------------------------------------------------------ building
    def _build_contact(self, robot, c) -> _Contact:
        s = self.solver
        name = f"contact:{c.name}"
        M = c.oMc_ref if c.oMc_ref is not None else robot.placement(c.frame)
        R = np.eye(3)
        if c.kind == "point":
            ft = s.add_position_task(c.frame, M.translation.copy())
            pc = s.add_point_contact(ft) if c.bilateral else s.add_unilateral_point_contact(ft)
            if not c.bilateral:
                pc.R_world_surface = M.rotation.copy()
            parts, R = [ft], M.rotation.T  # PlaCo's point force is world-aligned
        else:
            frame = c.frame + LINE_TWIN if c.kind == "line" else c.frame
            T = M.homogeneous if c.kind == "plane" else self._twin(M).homogeneous
            ft = s.add_frame_task(frame, T)
            if c.kind == "plane":
                pc = s.add_fixed_contact(ft) if c.bilateral else s.add_planar_contact(ft)
                if not c.bilateral:
                    pc.length, pc.width = c.lx, c.ly
            else:
                ft.orientation().mask.set_axises("yz", "local")  # the rotation about the line is free
                pc = s.add_line_contact(ft) if c.bilateral else s.add_unilateral_line_contact(ft)
                pc.length = c.ly
                # PlaCo 0.10.2's binding of LineContact.R_world_surface takes a PointContact only:
                # its surface stays the world's axes (stated)
                R = M.rotation.T  # its force is world-aligned; its two moments in the twin's axes
            parts = [ft.position(), ft.orientation()]
        _configure(ft, name, c.kind != "point", "hard", 1.0)
        for part in parts:
            part.kp, part.kd = c.kp, c.kd
        return _Contact(name, c.kind, pc, ft, R)

    @staticmethod
    def _twin(M: pin.SE3) -> pin.SE3:
        return M * pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, math.pi / 2), np.zeros(3))

    def _build_task(self, robot, t) -> _Task | None:
        s = self.solver
        kind = TASK_KINDS.get(type(t))
        hard = "hard" if self.options.is_hard(t) else "soft"
        name = f"task:{t.name}"
        if kind == "com":
            pt = s.add_com_task(np.asarray(t.ref_pos, dtype=float).copy())
            if len(t.idx) < 3:
                pt.mask.set_axises("".join("xyz"[i] for i in t.idx), "world")
            return _Task(name, "com", pt, hard)
        if kind == "frame":
            if t.mode == "pose":
                return _Task(name, "pose", s.add_frame_task(t.frame, t.ref.homogeneous), hard)
            if t.mode == "position":
                pt = s.add_position_task(t.frame, t.ref.translation.copy())
            else:
                pt = s.add_orientation_task(t.frame, t.ref.rotation.copy())
            if len(t.rows) < 3:
                pt.mask.set_axises("".join("xyz"[i % 3] for i in t.rows), "world")
            return _Task(name, t.mode, pt, hard)
        if kind == "posture":
            return _Task(name, "posture", s.add_joints_task(), hard)
        return None

    # PlaCo hangs in its next solve when a task removed from its problem is added back
    # (remove_task, then add_task; PlaCo 0.10.2), so nothing is ever removed: a contact or task
    # that becomes inactive stays in the problem as a soft task of weight 0 (and an inactive
    # contact), and is configured back when it returns.
    def _add_contact(self, h: _Contact) -> None:
        _configure(h.frame_task, h.name, h.kind != "point", "hard", 1.0)
        h.contact.active = True

    def _remove_contact(self, h: _Contact) -> None:
        h.contact.active = False
        _configure(h.frame_task, h.name, h.kind != "point", "soft", 0.0)

    def _add_task(self, h: _Task) -> None:
        h.config = None  # configured by the next update

    def _remove_task(self, h: _Task) -> None:
        _configure(h.task, h.name, h.kind == "pose", "soft", 0.0)
        h.config = ("soft", 0.0)

    # ------------------------------------------------------------------ every step
    def _update_contact(self, h: _Contact, c, force_tasks: list) -> None:
        pc, last = h.contact, h.last
        mu = c.mu_pyramid * (1.0 - self.options.friction_margin)
        if last.get("mu") != mu:
            pc.mu = mu
            last["mu"] = mu
        if c.oMc_ref is not None:
            M = c.oMc_ref
            if h.kind == "point":
                h.frame_task.target_world = M.translation.copy()
            else:
                h.frame_task.T_world_frame = (M if h.kind == "plane" else self._twin(M)).homogeneous
        ramp = min(max(c.ramp, 0.0), 1.0)
        w = 0.0 if ramp >= 1.0 or c.bilateral else \
            min(RAMP_WEIGHT_MAX, RAMP_WEIGHT * (1.0 / max(ramp, 1e-6) ** 2 - 1.0))
        if last.get("w") != w:
            pc.weight_forces = w
            last["w"] = w

    def _update_task(self, h: _Task, t) -> None:
        pt = h.task
        config = (h.hard, one_value(t.weight))
        if config != h.config:
            _configure(pt, h.name, h.kind == "pose", *config)
            h.config = config
        if h.kind == "com":
            pt.target_world = np.asarray(t.ref_pos, dtype=float)
            pt.dtarget_world = np.asarray(t.ref_vel, dtype=float)
            acc = np.zeros(3)
            acc[t.idx] = t.ref_acc
            pt.ddtarget_world = acc
            pt.kp, pt.kd = one_value(t.kp), one_value(t.kd)
        elif h.kind == "pose":
            pt.T_world_frame = t.ref.homogeneous
            pos, ori = pt.position(), pt.orientation()
            pos.dtarget_world, ori.omega_world = t.ref_twist[:3].copy(), t.ref_twist[3:].copy()
            pos.ddtarget_world, ori.domega_world = t.ref_acc[:3].copy(), t.ref_acc[3:].copy()
            pos.kp, pos.kd = one_value(t.kp[:3]), one_value(t.kd[:3])
            ori.kp, ori.kd = one_value(t.kp[3:]), one_value(t.kd[3:])
        elif h.kind in ("position", "orientation"):
            lin = h.kind == "position"
            acc = np.zeros(6)
            acc[t.rows] = t.ref_acc
            if lin:
                pt.target_world = t.ref.translation.copy()
                pt.dtarget_world, pt.ddtarget_world = t.ref_twist[:3].copy(), acc[:3]
            else:
                pt.R_world_frame = t.ref.rotation.copy()
                pt.omega_world, pt.domega_world = t.ref_twist[3:].copy(), acc[3:]
            pt.kp, pt.kd = one_value(t.kp), one_value(t.kd)
        else:
            ref = np.concatenate([t.ref_pos, t.ref_vel, t.ref_acc])
            if h.last is None or not np.array_equal(ref, h.last):  # one call per joint: only when it changed
                for i, j in enumerate(t.joint_idx):
                    pt.set_joint(self.joint_names[j], float(t.ref_pos[i]), float(t.ref_vel[i]), float(t.ref_acc[i]))
                h.last = ref
            pt.kp, pt.kd = one_value(t.kp), one_value(t.kd)

    def solve(self, q: np.ndarray, v: np.ndarray) -> bool:
        st = self.pr.state
        st.q = q
        st.qd = v
        self.pr.update_kinematics()
        self.res = res = self.solver.solve(False)
        self.ok = bool(res.success)
        if self.ok:
            self.tau = np.asarray(res.tau)[self.n_base :]
            self.qdd = np.asarray(res.qdd)
        return self.ok

    def wrenches(self) -> list[np.ndarray]:
        out = []
        for h in self.contact_handles:
            w = np.asarray(h.contact.wrench, dtype=float).copy()
            if h.kind == "point":
                w = h.R @ w[:3]
            elif h.kind == "line":  # [f (world-aligned); m about the twin's y, z] -> [f; mx, mz] ours
                w = np.concatenate([h.R @ w[:3], [-w[3], w[4]]])
            out.append(w)
        return out


class PlacoController(PeerController):
    """PlaCo's dynamics solver as a wbc controller (see the module docstring)."""

    formulation = PlacoFormulation

    def __init__(self, **options) -> None:
        import_placo()  # a missing PlaCo is the install hint, at construction
        super().__init__(**options)
