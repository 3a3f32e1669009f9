"""A user-defined task (the Task protocol: jacobian, drift, error) driving the analytic controller.

Two custom tasks, written as a user would: the midpoint of the two hands (3-D, the worked
example of docs/custom_tasks.md, examples/hands_midpoint.py) and the base height (1-D, here).
Checked against independent computations: J and J̇v against finite differences of frame
placements on the configuration manifold; ẍ = f* against pinocchio's own contact dynamics and
forward kinematics; and an open-loop integration of the constrained dynamics in which the task
error decreases. The docs' example is executed as written.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.controllers.analytic import AnalyticController

LOCAL = pin.ReferenceFrame.LOCAL
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = ("talos", "g1")
SEEDS = (0, 1, 2)
DOCS = Path(__file__).resolve().parents[1] / "docs" / "custom_tasks.md"
sys.path.insert(0, str(DOCS.parents[1] / "examples"))
from hands_midpoint import HandsMidpointTask  # noqa: E402  (the docs' worked example, as the docs show it)


# --------------------------------------------------------------------------- the user's tasks
class BaseHeightTask(wbc.Task):
    """Height of the floating base's origin above the ground [m]."""

    def __init__(self, robot, height: float, **kw):
        kw.setdefault("name", "base_height")
        super().__init__(1, **kw)
        self.frame = robot.model.names[1]  # the free-flyer joint's frame: the base origin
        self.height = float(height)

    def position(self, robot):
        return robot.placement(self.frame).translation[2:3]

    def jacobian(self, robot):
        return robot.jacobian(self.frame, LWA)[2:3]

    def drift(self, robot):
        return robot.drift(self.frame, LWA)[2:3]

    def error(self, robot):
        return np.array([self.height]) - self.position(robot), -self.jacobian(robot) @ robot.v


def _make(name: str, robot):
    if name == "hands_midpoint":
        return HandsMidpointTask(robot)
    return BaseHeightTask(robot, robot.placement(robot.model.names[1]).translation[2] - 0.03)


# --------------------------------------------------------------------------- fixtures, helpers
@pytest.fixture(scope="module", params=ROBOTS)
def robots(request) -> SimpleNamespace:
    """The robot with its real torque limits, and a copy with them lifted (×1e6): the dynamic checks
    at perturbed random states test the algebra, not the clipping (see tests/test_analytic.py)."""
    limited = wbc.load_robot(request.param)
    unlimited = wbc.load_robot(request.param)
    unlimited.tau_max = unlimited.tau_max * 1e6
    return SimpleNamespace(limited=limited, unlimited=unlimited)


def _state(robot, seed: int):
    """Nominal posture + U(±0.1) rad joint offsets, v ~ 0.1 N(0, 1); seeded."""
    rng = np.random.default_rng(3000 + seed)
    q = robot.q_nominal.copy()
    q[robot.nq - robot.na :] += rng.uniform(-0.1, 0.1, robot.na)
    return q, 0.1 * rng.standard_normal(robot.nv)


def _feet(robot):
    lx, ly = robot.sole_size
    return [wbc.PlaneContact(robot.foot(s), lx, ly) for s in ("left", "right")]


def _position_at(robot, task, q) -> np.ndarray:
    """The task's x at configuration q, from frame placements only (a model copy: robot untouched)."""
    m = robot.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, q)
    if isinstance(task, HandsMidpointTask):
        return 0.5 * sum(d.oMf[m.getFrameId(f)].translation for f in task.frames)
    return d.oMf[m.getFrameId(task.frame)].translation[2:3].copy()


def _pin_dynamics(robot, contacts, q, v, tau) -> np.ndarray:
    """q̈ by pinocchio's KKT contact solver (independent of wbc.dynamics)."""
    m = robot.model
    d = m.createData()
    pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    Jc = np.vstack([pin.getFrameJacobian(m, d, m.getFrameId(c.frame), LOCAL)[c.rows] for c in contacts])
    drift = np.concatenate(
        [pin.getFrameClassicalAcceleration(m, d, m.getFrameId(c.frame), LOCAL).vector[c.rows] for c in contacts]
    )
    Gamma = np.zeros(robot.nv)
    Gamma[robot.n_base :] = tau
    return pin.forwardDynamics(m, d, q, v, Gamma, Jc, drift).copy()


def _achieved(robot, task, q, v, qdd) -> np.ndarray:
    """ẍ from pinocchio's forward kinematics at (q, v, q̈): classical accelerations of the frames."""
    m = robot.model
    d = m.createData()
    pin.forwardKinematics(m, d, q, v, qdd)
    pin.updateFramePlacements(m, d)
    frames = task.frames if isinstance(task, HandsMidpointTask) else (task.frame,)
    acc = [pin.getFrameClassicalAcceleration(m, d, m.getFrameId(f), LWA).linear for f in frames]
    a = sum(acc) / len(acc)
    return a if isinstance(task, HandsMidpointTask) else a[2:3]


# --------------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["hands_midpoint", "base_height"])
def test_jacobian_and_drift_against_finite_differences(robots, kind, seed):
    r = robots.limited
    q, v = _state(r, seed)
    r.update(q, v)
    task = _make(kind, r)
    J, drift = task.jacobian(r), task.drift(r)
    assert J.shape == (task.dim, r.nv) and drift.shape == (task.dim,)
    h = 1e-6
    J_fd = np.column_stack(
        [
            (
                _position_at(r, task, pin.integrate(r.model, q, h * e))
                - _position_at(r, task, pin.integrate(r.model, q, -h * e))
            )
            / (2 * h)
            for e in np.eye(r.nv)
        ]
    )
    np.testing.assert_allclose(J, J_fd, atol=1e-7)
    # J̇v = d²x/dt² along q(t) = q ⊕ v t (constant v: q̈ = 0), 5-point stencil

    def x(t):
        return _position_at(r, task, pin.integrate(r.model, q, v * t))

    h = 1e-3
    d2 = (-x(2 * h) + 16 * x(h) - 30 * x(0.0) + 16 * x(-h) - x(-2 * h)) / (12 * h * h)
    np.testing.assert_allclose(drift, d2, atol=1e-6)
    # the error is reference minus current, and ė = ẋ_ref - J v
    e, de = task.error(r)
    assert e.shape == de.shape == (task.dim,)
    np.testing.assert_allclose(de, -(J @ v) + (task.ref_vel if kind == "hands_midpoint" else 0.0), atol=1e-12)
    np.testing.assert_allclose(task.desired_acceleration(r), task.ref_acc + task.kd * de + task.kp * e)


# --------------------------------------------------------------------------- dynamics: ẍ = f*
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["hands_midpoint", "base_height"])
@pytest.mark.parametrize("stacking", ["stacked", "priority"])
def test_custom_task_acceleration_equals_f_star(robots, kind, seed, stacking, record_property):
    """Stacked with the CoM (one level) or below it (priority 1): the constrained dynamics at cmd.tau
    give the custom task ẍ = f*, as for the built-in tasks."""
    r = robots.unlimited
    q, v = _state(r, seed)
    r.update(q, v)
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com + np.array([0.01, -0.01, 0.0]))
    task = _make(kind, r)
    task.ref_acc = 0.2 * np.random.default_rng(seed).standard_normal(task.dim)
    if kind == "hands_midpoint":
        task.ref_pos = task.ref_pos + np.array([0.03, 0.0, 0.02])
    if stacking == "priority":
        task.priority = 1
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, [com, task, wbc.PostureTask(r)])
    assert cmd.status == "ok" and cmd.info["saturated"] == 0
    qdd = _pin_dynamics(r, contacts, q, v, cmd.tau)
    r.update(q, v)
    err = float(np.max(np.abs(_achieved(r, task, q, v, qdd) - task.desired_acceleration(r))))
    record_property(f"custom_task_acc_error[{r.name},{kind},{stacking},{seed}]", err)
    print(f"custom task {kind} ({r.name}, {stacking}, seed {seed}): |ẍ - f*| = {err:.2e}")
    assert err < 1e-8
    # the task's own J, J̇v give the same ẍ (its protocol is consistent with pinocchio)
    np.testing.assert_allclose(task.jacobian(r) @ qdd + task.drift(r), _achieved(r, task, q, v, qdd), atol=1e-9)


# --------------------------------------------------------------------------- open loop on the model
def _integrate(robot, contacts, tasks, task, q, v, T=0.5, dt=0.002):
    """Semi-implicit Euler on the constrained dynamics (the model as the world). Returns the task's
    position-error norms at each step, the statuses, and the largest sole drift [m]."""
    ctl = AnalyticController()
    robot.update(q, v)
    soles0 = [robot.placement(c.frame).translation.copy() for c in contacts]
    errs, statuses, saturated = [float(np.linalg.norm(task.error(robot)[0]))], [], 0
    for _ in range(round(T / dt)):
        robot.update(q, v)
        cmd = ctl.compute(robot, contacts, tasks)
        statuses.append(cmd.status)
        saturated += cmd.info.get("saturated", 0)
        qdd, _ = wbc.constrained_dynamics(robot, contacts, q, v, cmd.tau)
        v = v + dt * qdd
        q = pin.integrate(robot.model, q, v * dt)
        robot.update(q, v)
        errs.append(float(np.linalg.norm(task.error(robot)[0])))
    drift = max(
        float(np.linalg.norm(robot.placement(c.frame).translation - p0)) for c, p0 in zip(contacts, soles0, strict=True)
    )
    return np.array(errs), statuses, drift, saturated


@pytest.mark.parametrize("kind", ["hands_midpoint", "base_height"])
def test_open_loop_integration_reduces_the_custom_task_error(robots, kind, record_property):
    """0.5 s from the nominal standing state (real torque limits, the default controller with
    reaction-force control): the custom task's error decreases, the CoM holds, the feet stay."""
    r = robots.limited
    q, v = r.q_nominal.copy(), np.zeros(r.nv)
    r.update(q, v)
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    torso = wbc.FrameTask(r.profile.torso, "orientation", kp=50.0)
    torso.set_reference(r.placement(r.profile.torso))
    task = _make(kind, r)
    if kind == "hands_midpoint":
        task.ref_pos = task.ref_pos + np.array([0.05, 0.0, 0.05])
    errs, statuses, drift, saturated = _integrate(r, contacts, [com, torso, task, wbc.PostureTask(r)], task, q, v)
    record_property(f"open_loop_error_mm[{r.name},{kind}]", (1e3 * errs[0], 1e3 * errs[len(errs) // 2], 1e3 * errs[-1]))
    print(
        f"{r.name} {kind}: error {1e3 * errs[0]:.1f} -> {1e3 * errs[len(errs) // 2]:.1f} (0.25 s) -> "
        f"{1e3 * errs[-1]:.2f} mm (0.5 s); sole drift {1e3 * drift:.3f} mm; statuses {sorted(set(statuses))}"
    )
    assert "failed" not in statuses
    assert errs[-1] < 0.1 * errs[0]
    assert errs[len(errs) // 2] < 0.5 * errs[0]
    assert np.all(np.diff(errs[25:]) < 1e-6)  # decreasing after the first 50 ms
    assert drift < 1e-3
    assert np.linalg.norm(com.error(r)[0]) < 5e-3


def test_custom_task_with_zero_error_asks_for_no_acceleration():
    r = wbc.load_robot("talos")
    r.update(r.q_nominal, np.zeros(r.nv))
    task = HandsMidpointTask(r)
    np.testing.assert_allclose(task.desired_acceleration(r), 0.0, atol=1e-12)


def test_docs_example_runs_as_written(capsys):
    """Every ```python block of docs/custom_tasks.md, in order, in one namespace (it asserts ẍ = f*
    and that the error falls below a tenth)."""
    text = DOCS.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2
    exec(compile("\n".join(blocks), str(DOCS), "exec"), {"__name__": "docs_custom_tasks"})
    out = capsys.readouterr().out
    assert "hands-midpoint error" in out


def test_docs_example_needs_no_mujoco_and_drives_the_qp_too():
    """The docs' loop, run in a fresh interpreter with the QP controller in place of the analytic
    one: it imports no MuJoCo (the model is the world) and the QP brings the error below a tenth
    too. The one-step ẍ = f* check is the analytic controller's (strict levels): dropped here."""
    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(encoding="utf-8"), flags=re.S)
    code = "\n".join(blocks)
    assert "controller = AnalyticController()" in code and "assert np.allclose(hands" in code
    code = code.replace("controller = AnalyticController()", 'controller = wbc.controllers.make_controller("qp")')
    code = re.sub(r"^assert np\.allclose\(hands.*$", "", code, flags=re.M)
    code += "\nimport sys\nprint('mujoco imported:', 'mujoco' in sys.modules)\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "mujoco imported: False" in out.stdout
    e0, e1 = (float(x) for x in re.search(r"error: ([\d.]+) mm -> ([\d.]+) mm", out.stdout).groups())
    assert e1 < 0.1 * e0


@pytest.mark.parametrize(("mode", "axes"), [("pose", None), ("position", None), ("position", "xz"),
                                            ("orientation", None), ("orientation", "y")])
def test_frame_task_terms_equal_the_protocol_path(talos, mode, axes):
    """FrameTask.terms (its own lean path) gives what the generic Task.terms builds from
    jacobian, drift and error; and the error is independent of both: the position error is
    the offset, and exp of the world-aligned rotation error carries R onto R_ref."""
    robot = talos
    rng = np.random.default_rng(5)
    q = pin.integrate(robot.model, robot.q_nominal, 0.1 * rng.standard_normal(robot.nv))
    robot.update(q, 0.3 * rng.standard_normal(robot.nv))
    frame = robot.hand("left")
    task = wbc.FrameTask(frame, mode, axes=axes, kp=40.0, kd=9.0)
    M = robot.placement(frame)
    ref = pin.SE3(M.rotation @ pin.exp3(0.4 * rng.standard_normal(3)), M.translation + 0.1 * rng.standard_normal(3))
    task.set_reference(ref, velocity=rng.standard_normal(6), acceleration=rng.standard_normal(6))
    lean, general = task.terms(robot), wbc.Task.terms(task, robot)
    for a, b in ((lean.J, general.J), (lean.drift, general.drift), (lean.f_star, general.f_star)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    e, de = task.error(robot)
    e6 = np.zeros(6)
    e6[:3] = ref.translation - M.translation
    e6[3:] = pin.log3(ref.rotation @ M.rotation.T)  # world-aligned: exp(e) R = R_ref
    np.testing.assert_allclose(pin.exp3(e6[3:]) @ M.rotation, ref.rotation, atol=1e-12)
    np.testing.assert_allclose(e, e6[task.rows], atol=1e-12)
    v6 = robot.frame_velocity(frame, LWA)
    np.testing.assert_allclose(de, (task.ref_twist - v6)[task.rows], atol=1e-12)
