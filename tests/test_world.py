"""The World protocol and the model-as-world.

The model world's step is checked against an independent solve of the same rigid-contact
problem (the KKT system of A q̈ + b + g = Sᵀτ + Jcᵀ f, Jc q̈ + J̇c v = 0, built from pinocchio's
terms), its integrator against momentum conservation in flight (free fall, a push's impulse),
and the closed loop on it against the issue's check: a 2 s stand holds the CoM within 1 mm.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from wbc.behaviour import Behaviour
from wbc.contacts import PlaneContact, PointContact
from wbc.errors import ConfigError, UnknownNameError
from wbc.humanoid import HumanoidBehaviour
from wbc.metrics import FALL_HEIGHT_FRACTION, fall_time, fallen, fallen_states
from wbc.robot import load_robot
from wbc.runner import Log, RunConfig, judge, run
from wbc.sim.model_world import ModelWorld
from wbc.sim.world import World

G = 9.81


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def soles(r, kp=0.0, kd=0.0):
    lx, ly = r.sole_size
    return [PlaneContact(r.foot(s), lx, ly, kp=kp, kd=kd) for s in ("left", "right")]


def kkt(r, q, v, tau, frames_rows):
    """q̈ and stacked f of the rigid-contact problem by one dense KKT solve (independent of
    wbc.dynamics): [A  -Jcᵀ; Jc  0] [q̈; f] = [Sᵀτ − b − g; −J̇c v]."""
    m, d = r.model, r.model.createData()
    pin.computeAllTerms(m, d, q, v)
    pin.updateFramePlacements(m, d)
    A = d.M.copy()
    A = np.triu(A) + np.triu(A, 1).T
    nle = d.nle.copy()
    Js, dJs = [], []
    for frame, rows in frames_rows:
        fid = m.getFrameId(frame)
        Js.append(pin.getFrameJacobian(m, d, fid, pin.LOCAL)[rows])
        dJs.append(pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL).vector[rows])
    Jc, dJc = np.vstack(Js), np.concatenate(dJs)
    nv, k = r.nv, Jc.shape[0]
    K = np.zeros((nv + k, nv + k))
    K[:nv, :nv], K[:nv, nv:], K[nv:, :nv] = A, -Jc.T, Jc
    S_T = np.zeros((nv, r.na))
    S_T[r.n_base :, :] = np.eye(r.na)
    sol = np.linalg.solve(K, np.concatenate([S_T @ tau - nle, -dJc]))
    return sol[:nv], sol[nv:]


# ---------------------------------------------------------------------- the protocol
def test_world_is_abstract_and_both_worlds_implement_it(talos):
    with pytest.raises(TypeError):
        World()
    from wbc.sim import Simulator

    assert issubclass(Simulator, World) and isinstance(ModelWorld(talos), World)


def test_runs_without_mujoco():
    """A model-world run imports neither MuJoCo nor the MuJoCo side of wbc.sim."""
    code = (
        "import sys\n"
        "from wbc.runner import RunConfig, run\n"
        "r = run(RunConfig(task='stand', controller='analytic', duration=0.02, world='model'))\n"
        "assert r.outcome.success and r.log.n == 20, r.outcome\n"
        "bad = [m for m in ('mujoco', 'wbc.sim.simulator', 'wbc.sim.scene') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]


# ---------------------------------------------------------------------- one step
@pytest.mark.parametrize("seed", [0, 1])
def test_step_matches_an_independent_kkt_solve(talos, seed):
    r = talos
    rng = np.random.default_rng(seed)
    q = r.q_nominal.copy()
    q[r.nq - r.na :] += rng.uniform(-0.05, 0.05, r.na)
    q = pin.normalize(r.model, q)
    v = rng.normal(0.0, 0.3, r.nv)
    tau = rng.normal(0.0, 20.0, r.na)
    world = ModelWorld(load_robot("talos"), dt=1e-3, kp=0.0, kd=0.0)
    world.reset(q, v)
    contacts = [*soles(r), PointContact(r.hand("left"))]
    world.set_contacts(contacts)
    world.step(tau)
    rows = [(r.foot("left"), slice(0, 6)), (r.foot("right"), slice(0, 6)), (r.hand("left"), slice(0, 3))]
    tau_applied = world.applied_torque  # clipped to the limits (the wrists' are a few N·m)
    np.testing.assert_array_equal(tau_applied, np.clip(tau, -r.tau_max, r.tau_max))
    qdd, f = kkt(r, q, v, tau_applied, rows)
    np.testing.assert_allclose(world.acceleration(), qdd, rtol=0, atol=1e-7 * max(1.0, np.abs(qdd).max()))
    np.testing.assert_allclose(world.contact_wrench(r.foot("left")), f[0:6], rtol=0, atol=1e-6)
    np.testing.assert_allclose(world.contact_wrench(r.foot("right")), f[6:12], rtol=0, atol=1e-6)
    np.testing.assert_allclose(world.contact_wrench(r.hand("left"))[:3], f[12:15], rtol=0, atol=1e-6)
    assert np.all(world.contact_wrench(r.hand("left"))[3:] == 0.0)
    assert world.in_contact(r.foot("left")) and not world.in_contact(r.hand("right"))
    # semi-implicit Euler on the manifold: the new velocity moves q
    t, q1, v1 = world.state()
    assert t == pytest.approx(1e-3)
    np.testing.assert_allclose(v1, v + 1e-3 * qdd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q1, pin.integrate(r.model, q, 1e-3 * v1), rtol=0, atol=1e-12)
    # the frame placement is the new state's
    fid = r.model.getFrameId(r.foot("left"))
    d = r.model.createData()
    pin.framesForwardKinematics(r.model, d, q1)
    R, p = world.frame_placement(r.foot("left"))
    np.testing.assert_allclose(p, d.oMf[fid].translation, atol=1e-12)
    np.testing.assert_allclose(R, d.oMf[fid].rotation, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-frames", "pinocchio-frames"])
def test_frame_placement_of_any_frame_is_current_on_both_frame_paths(compiled):
    """Frames no contact uses (on the compiled path: composed from their first request on)."""
    r = load_robot("talos", compiled_frames=compiled)
    assert r.compiled_frames == compiled
    world = ModelWorld(r)
    world.set_contacts(soles(r))
    frames = (r.hand("right"), r.profile.torso, "arm_left_7_link", r.base_frame)
    d = r.model.createData()
    for k in range(3):
        world.step(np.zeros(r.na))  # the robot sags: every step moves the frames
        _, q, _ = world.state()
        pin.framesForwardKinematics(r.model, d, q)
        for f in frames[k:]:  # a frame read at one step is read again at the next ones
            R, p = world.frame_placement(f)
            M = d.oMf[r.model.getFrameId(f)]
            np.testing.assert_allclose(p, M.translation, rtol=0, atol=1e-12)
            np.testing.assert_allclose(R, M.rotation, rtol=0, atol=1e-12)


def test_torques_are_clipped_to_the_limits(talos):
    world = ModelWorld(load_robot("talos"))
    big = 10.0 * talos.tau_max
    world.set_contacts(soles(talos))
    world.step(big)
    np.testing.assert_array_equal(world.applied_torque, talos.tau_max)


def test_free_fall_and_a_push_impulse(talos):
    """No contact, zero torque: the CoM falls with g and a push of F for T adds F T / m to its
    velocity, up to the integrator's first-order error (a quarter of the step, a quarter of it)."""
    r = talos
    F, T = np.array([50.0, -30.0, 0.0]), 0.05
    d = r.model.createData()
    err = []
    for dt in (1e-3, 2.5e-4):
        world = ModelWorld(load_robot("talos"), dt=dt)
        world.reset(r.q_nominal)
        world.schedule_push(0.02, r.profile.torso, F, T)
        for _ in range(int(round(0.2 / dt))):
            world.step(np.zeros(r.na))
        t, q, v = world.state()
        assert t == pytest.approx(0.2)
        pin.centerOfMass(r.model, d, q, v)
        err.append(np.abs(d.vcom[0] - (F * T / r.mass + np.array([0.0, 0.0, -G * t]))).max())
        assert world.ground_contacts() == [] and not world.in_contact(r.foot("left"))
    assert err[0] < 1e-3  # of a 0.028 m/s impulse and 1.96 m/s of fall
    assert 0.2 < err[1] / err[0] < 0.3  # first order in dt


def test_contacts_hold_their_anchor(talos):
    """Standing on gravity compensation for 0.5 s, the soles stay where they were made."""
    from wbc.controllers.base import gravity_command

    r = load_robot("talos")
    world = ModelWorld(load_robot("talos"))
    contacts = soles(r)
    p0 = world.frame_placement(r.foot("left"))[1]
    for _ in range(500):
        _, q, v = world.state()
        r.update(q, v)
        tau, _ = gravity_command(r, contacts)
        world.set_contacts(contacts)
        world.step(tau)
    np.testing.assert_allclose(world.frame_placement(r.foot("left"))[1], p0, atol=1e-9)
    fz = world.contact_wrench(r.foot("left"))[2] + world.contact_wrench(r.foot("right"))[2]
    assert fz == pytest.approx(r.mass * G, rel=1e-3)
    assert world.ground_contacts() == sorted({world.body_of(r.foot(s)) for s in ("left", "right")})


def test_bad_input_fails_clearly(talos):
    world = ModelWorld(load_robot("talos"))
    with pytest.raises(ConfigError, match="tau must have shape"):
        world.step(np.zeros(3))
    with pytest.raises(ConfigError, match="not finite"):
        world.step(np.full(talos.na, np.nan))
    with pytest.raises(UnknownNameError, match="frame"):
        world.schedule_push(0.0, "torsoo", (1.0, 0.0, 0.0), 0.1)
    with pytest.raises(ConfigError):
        ModelWorld(talos, dt=0.0)
    with pytest.raises(ConfigError):
        ModelWorld("talos")


# ---------------------------------------------------------------------- the runner on it
def test_model_world_stand_holds_the_com_within_1_mm():
    res = run(RunConfig(task="stand", controller="analytic", duration=2.0, world="model"))
    log = res.log
    assert res.outcome.success, res.outcome.failure
    assert log.n == 2000 and not log.fell
    err = np.linalg.norm(log.com - log.com_ref, axis=1)
    assert err.max() < 1e-3
    # the world carried the robot's weight on the soles
    fz = log.wrench["foot_left"][:, 2] + log.wrench["foot_right"][:, 2]
    mass = load_robot("talos").mass
    np.testing.assert_allclose(fz[100:], mass * G, rtol=2e-2)
    assert log.touch["foot_left"].all() and not log.other_ground_contact.any()


def test_world_names_are_checked_and_props_refused():
    with pytest.raises(UnknownNameError, match="mujoco"):
        run(RunConfig(task="stand", world="mujco"))
    with pytest.raises(ConfigError, match="model world has no props.*Ladder"):
        run(RunConfig(task="climb_ladder", duration=0.01, world="model"))


class _HandOnTable(HumanoidBehaviour):
    """Both soles and the left hand as contacts; only the feet declared as contact frames."""

    name = "hand_on_table"
    duration = 0.02
    allowed: tuple[str, ...] = ()

    def build(self) -> None:
        for c in self.feet.values():
            self.schedule.add(c, 0.0, ramp_in=False)
        self.schedule.add(PointContact(self.robot.hand("left"), kp=100.0, kd=20.0), 0.0, ramp_in=False)

    def allowed_contact_bodies(self) -> tuple[str, ...]:
        return self.allowed


def test_allowed_contact_bodies_is_the_declared_hook(talos):
    res = run(RunConfig(task="x", duration=0.02, world="model"), behaviour_cls=_HandOnTable)
    assert res.log.other_ground_contact.all()
    assert not res.outcome.success and "other than the feet" in res.outcome.failure
    hand_body = ModelWorld(talos).body_of(talos.hand("left"))
    allowed = type("Allowed", (_HandOnTable,), {"allowed": (hand_body,)})
    res = run(RunConfig(task="x", duration=0.02, world="model"), behaviour_cls=allowed)
    assert not res.log.other_ground_contact.any() and res.outcome.success


def test_behaviour_hooks_have_defaults(talos):
    b = Behaviour(talos)
    assert b.com_reference() is None and b.frame_references() == {}
    assert b.allowed_contact_bodies() == () and b.default_push == 0.0
    assert b.logged_frames() == {"foot_left": talos.foot("left"), "foot_right": talos.foot("right"),
                                 "hand_left": talos.hand("left"), "hand_right": talos.hand("right")}
    h = _HandOnTable(talos)
    np.testing.assert_array_equal(h.com_reference(), h.com_task.ref_pos)
    assert set(h.frame_references()) == {"foot_left", "foot_right"}


def test_frame_references_follow_the_tasks(talos):
    """frame_references' kept views read each task's reference as it is now: a reference written
    in place, a placement the task replaced, a task swapped in frame_refs, a key added."""
    import pinocchio as pin

    from wbc.tasks import FrameTask

    h = _HandOnTable(talos)
    task = h.frame_refs["foot_left"]

    def want():
        return {k: t.ref.translation.copy() for k, t in h.frame_refs.items()}

    def same():
        got = h.frame_references()
        return set(got) == set(want()) and all(np.array_equal(got[k], v) for k, v in want().items())

    assert same()
    task.set_reference(np.array([0.1, 0.2, 0.3]))  # in place: the kept view sees it
    assert same() and h.frame_references()["foot_left"][0] == 0.1
    task.ref = pin.SE3(np.eye(3), np.array([0.4, 0.5, 0.6]))  # a new placement object
    assert same() and h.frame_references()["foot_left"][0] == 0.4
    other = FrameTask(talos.foot("left"), "pose")
    other.set_reference((np.eye(3), np.array([0.7, 0.8, 0.9])))
    h.frame_refs["foot_left"] = other  # another task under the same key
    assert same() and h.frame_references()["foot_left"][0] == 0.7
    h.frame_refs["hand_left"] = other  # a key added
    assert same() and set(h.frame_references()) == {"foot_left", "foot_right", "hand_left"}


# ---------------------------------------------------------------------- the fall rule
def test_one_fall_rule(talos):
    h0 = 1.0
    q = np.zeros((4, talos.nq))
    q[:, 2] = [1.0, FALL_HEIGHT_FRACTION + 1e-9, FALL_HEIGHT_FRACTION - 1e-9, 1.0]
    q[3, 10] = np.nan
    np.testing.assert_array_equal(fallen_states(q, h0), [False, False, True, True])
    assert fallen(q[2], h0) and not fallen(q[1], h0)
    log = Log(4, talos, {})
    log.q[:], log.t[:], log.n, log.nominal_height = q, [0.0, 0.1, 0.2, 0.3], 4, h0
    assert fall_time(log) == pytest.approx(0.2)
    out = judge(log, Behaviour(talos))
    assert log.fell and log.t_fall == pytest.approx(0.2) and not out.success
