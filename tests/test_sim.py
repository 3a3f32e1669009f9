"""Tests of the MuJoCo bridge: state mapping, dynamics agreement, contact wrenches, props."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import ConfigError, SimulationError, UnknownNameError
from wbc.robot import load_robot
from wbc.sim import GROUND, Box, Ladder, Simulator, Wall, build_scene

ROBOTS = ("talos", "g1")


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module", params=ROBOTS)
def robot_sim(request):
    r = load_robot(request.param)
    return r, Simulator(build_scene(r))


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


@pytest.fixture(scope="module")
def talos_scene(talos):
    return build_scene(talos)


def random_state(r, seed: int, v_scale: float = 1.0):
    """A random q (joints within limits, normalised base quaternion) and v."""
    rng = np.random.default_rng(seed)
    q = r.q_nominal.copy()
    q[:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(r.q_min, r.q_max)
    v = v_scale * rng.normal(size=r.nv)
    return q, v


def lifted(r, height: float = 1.0) -> np.ndarray:
    q = r.q_nominal.copy()
    q[2] += height
    return q


class StandController:
    """Joint PD around the nominal posture plus the feed-forward torque of pinocchio's
    static double-support solution (least-norm foot wrenches balancing gravity)."""

    def __init__(self, r, dt: float) -> None:
        self.q0 = r.q_nominal.copy()
        r.update(self.q0, np.zeros(r.nv))
        Jc = np.vstack([r.jacobian(f) for f in r.profile.feet.values()])
        f = np.linalg.lstsq(Jc[:, :6].T, r.g[:6], rcond=None)[0]
        self.tau_ff = (r.g - Jc.T @ f)[6:]
        a = np.diag(r.A)[6:]
        leg = np.array(["leg" in j for j in r.joint_names])
        kp = 1600.0 * a
        kp[leg] = np.maximum(kp[leg], 2000.0)  # ankles must hold the whole-body pendulum
        self.kp = np.minimum(kp, 0.25 * a / dt**2)
        self.kd = np.minimum(2 * 0.7 * np.sqrt(self.kp * a), 0.5 * a / dt)

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.tau_ff + self.kp * (self.q0[7:] - q[7:]) - self.kd * v[6:]


def stand(sim: Simulator, r, seconds: float, q0: np.ndarray | None = None) -> StandController:
    ctl = StandController(r, sim.dt)
    if q0 is not None:
        ctl.q0 = q0
    sim.reset(ctl.q0)
    for _ in range(int(round(seconds / sim.dt))):
        _, q, v = sim.state()
        sim.step(ctl(q, v))
    return ctl


def yawed(q: np.ndarray, yaw: float) -> np.ndarray:
    """q rotated about the world z axis through the origin by ``yaw`` [rad]."""
    q = q.copy()
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    M = pin.SE3(Rz, np.zeros(3)) * pin.XYZQUATToSE3(q[:7])
    q[:7] = pin.SE3ToXYZQUAT(M)
    return q


# ---------------------------------------------------------------------- build
def test_scene_structure(robot_sim):
    r, sim = robot_sim
    m, sc = sim.model, sim.scene
    assert m.nu == r.na and m.nv == r.nv and m.nq == r.nq
    assert np.isclose(m.body_mass.sum(), r.mass, rtol=1e-12)
    # motors in pinocchio order, ranges = effort limits
    for i, jn in enumerate(r.joint_names):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) == jn
        assert m.jnt_qposadr[m.actuator_trnid[i, 0]] == sc.qpos_adr[i]
    assert np.allclose(m.actuator_ctrlrange[:, 1], r.tau_max) and np.allclose(m.actuator_ctrlrange[:, 0], -r.tau_max)
    assert np.allclose(m.actuator_forcerange, m.actuator_ctrlrange)
    # damping and friction zeroed, armature as pinocchio's
    assert np.all(m.dof_damping == 0) and np.all(m.dof_frictionloss == 0)
    arm = np.empty(r.nv)
    arm[:6] = m.dof_armature[:6]
    arm[6:] = m.dof_armature[sc.dof_adr]
    assert np.allclose(arm, r.model.armature)
    # one sole box per foot on the foot body, no other geom on it; sites at feet and hands
    for f, g in sc.sole_geoms.items():
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        assert np.allclose(2 * m.geom_size[g, :2], r.sole_size)
        on_foot = np.flatnonzero(m.geom_bodyid == sc.frame_body[f])
        assert list(on_foot) == [g]
    assert set(sc.sites) >= set(r.profile.feet.values()) | set(r.profile.hands.values())
    # self-collision off: no robot geom has conaffinity with another robot geom
    robot = m.geom_bodyid > 0
    ct, ca = m.geom_contype[robot], m.geom_conaffinity[robot]
    assert not np.any((ct[:, None] & ca[None, :]) | (ca[:, None] & ct[None, :]))
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, GROUND)
    assert np.isclose(m.geom_friction[g, 0], 0.7)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_ground_friction_is_settable(talos, talos_scene):
    sim = Simulator(talos, mu=0.3)  # a robot: build_scene(robot, **options)
    with pytest.raises(ConfigError):
        Simulator(talos_scene, mu=0.3)
    sim.step(np.zeros(talos.na))
    d = sim.data
    assert d.ncon > 0
    assert np.allclose(d.contact.friction[: d.ncon, 0], 0.3)


def test_bad_build_arguments(talos):
    with pytest.raises(ConfigError):
        build_scene(talos, mu=-1.0)
    with pytest.raises(ConfigError):
        build_scene(talos, timestep=0.0)
    with pytest.raises(ConfigError):
        build_scene(talos, props=[Box("a", (1, 0, 0.1), (0.2, 0.2, 0.2)), Box("a", (2, 0, 0.1), (0.2, 0.2, 0.2))])
    with pytest.raises(ConfigError):
        Box("b", (0, 0, 0), (0.1, -0.1, 0.1))


# ---------------------------------------------------------------------- state mapping
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frame_placements_match_pinocchio(robot_sim, seed):
    r, sim = robot_sim
    q, _ = random_state(r, seed)
    sim.reset(q)
    r.update(q, np.zeros(r.nv))
    for frame in sim.scene.sites:
        R, p = sim.frame_placement(frame)
        M = r.placement(frame)
        assert np.abs(p - M.translation).max() < 1e-9, frame
        assert np.abs(R - M.rotation).max() < 1e-9, frame


def test_nominal_soles_on_the_ground(robot_sim):
    r, sim = robot_sim
    sim.reset()
    for f in sim.foot_frames:
        R, p = sim.frame_placement(f)
        assert abs(p[2]) < 1e-9 and R[2, 2] > 0.999  # (Talos half-sitting: soles roll 1.7 mrad)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_state_round_trip(robot_sim, seed):
    r, sim = robot_sim
    q, v = random_state(r, seed)
    sc = sim.scene
    # functions both ways
    qpos = sim.q_pin_to_mj(q)
    assert np.array_equal(sim.q_mj_to_pin(qpos), q)
    assert np.array_equal(sim.q_pin_to_mj(sim.q_mj_to_pin(qpos)), qpos)
    qvel = sim.v_pin_to_mj(v, q)
    assert np.allclose(sim.v_mj_to_pin(qvel, qpos), v, atol=1e-13, rtol=0)
    assert np.allclose(qvel, sc.velocity_map(q) @ v, atol=1e-13, rtol=0)
    # base velocity frames: MuJoCo's linear velocity is the world one
    R = pin.Quaternion(q[3:7]).toRotationMatrix()
    assert np.allclose(qvel[0:3], R @ v[0:3], atol=1e-13) and np.array_equal(qvel[3:6], v[3:6])
    assert np.array_equal(qpos[3:7], [q[6], q[3], q[4], q[5]])
    # through the simulator
    sim.reset(q, v, t=1.25)
    t, q2, v2 = sim.state()
    assert t == 1.25
    assert np.array_equal(q2, q)
    assert np.allclose(v2, v, atol=1e-13, rtol=0)
    sim.set_state_mj(qpos, qvel)
    _, q3, v3 = sim.state()
    assert np.array_equal(q3, q) and np.allclose(v3, v, atol=1e-13, rtol=0)


def test_joints_mapped_by_name(robot_sim):
    r, sim = robot_sim
    m = sim.model
    for i, jn in enumerate(r.joint_names):
        q = r.q_nominal.copy()
        j = r.model.joints[r.model.getJointId(jn)]
        q[j.idx_q] = 0.123 + 0.001 * i
        v = np.zeros(r.nv)
        v[j.idx_v] = -0.5 - 0.01 * i
        qpos, qvel = sim.q_pin_to_mj(q), sim.v_pin_to_mj(v, q)
        mj = m.joint(jn).id
        assert qpos[m.jnt_qposadr[mj]] == q[j.idx_q]
        assert qvel[m.jnt_dofadr[mj]] == v[j.idx_v]
        assert np.count_nonzero(qvel) == 1


def test_talos_joint_orders_differ(talos_scene):
    na = talos_scene.robot.na
    assert not np.array_equal(talos_scene.qpos_adr, np.arange(7, 7 + na))
    assert sorted(talos_scene.qpos_adr) == list(range(7, 7 + na))


@pytest.mark.parametrize("seed", [0, 1])
def test_mass_matrix_and_bias_match_pinocchio(robot_sim, seed):
    r, sim = robot_sim
    q, v = random_state(r, seed)
    sim.reset(q, v)
    m, d = sim.model, sim.data
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    T = sim.scene.velocity_map(q)
    r.update(q, v)
    assert np.abs(T.T @ M @ T - r.A).max() < 1e-9
    # M_mj (T a + c) + bias_mj = tau_mj with c = [R (w x v_lin); 0; 0], tau_pin = T^T tau_mj
    R = T[0:3, 0:3]
    c = np.zeros(m.nv)
    c[0:3] = R @ np.cross(v[3:6], v[0:3])
    assert np.abs(T.T @ (d.qfrc_bias + M @ c) - r.nle).max() < 1e-9


def test_acceleration_matches_pinocchio_aba(robot_sim):
    """Out of contact (lifted), MuJoCo's q̈ is pinocchio's forward dynamics."""
    r, sim = robot_sim
    q = lifted(r, 2.0)
    _, v = random_state(r, 5, v_scale=0.3)
    sim.reset(q, v)
    tau = np.random.default_rng(3).uniform(-0.2, 0.2, r.na) * r.tau_max
    sim.step(tau)
    assert sim.data.ncon == 0
    a_pin = pin.aba(r.model, r.model.createData(), q, v, np.concatenate((np.zeros(6), tau)))
    assert np.abs(sim.acceleration() - a_pin).max() < 1e-8 * max(1.0, np.abs(a_pin).max())


# ---------------------------------------------------------------------- stepping
def test_torques_are_clipped(robot_sim):
    r, sim = robot_sim
    sim.reset(lifted(r))
    sim.step(10.0 * r.tau_max * np.where(np.arange(r.na) % 2, 1.0, -1.0))
    tau = sim.applied_torque
    assert np.allclose(np.abs(tau), r.tau_max)
    with pytest.raises(ConfigError):
        sim.step(np.zeros(r.na + 1))
    with pytest.raises(ConfigError):
        sim.step(np.full(r.na, np.nan))


def test_deterministic(talos_scene):
    r = talos_scene.robot
    rng = np.random.default_rng(7)
    taus = rng.uniform(-0.3, 0.3, (200, r.na)) * r.tau_max
    runs = []
    for _ in range(2):
        sim = Simulator(talos_scene)
        sim.schedule_push(0.05, "base_link", [30.0, 0.0, 0.0], 0.05)
        for tau in taus:
            sim.step(tau)
        runs.append((sim.state(), sim.contact_wrench("left_sole_link")))
    (t1, q1, v1), w1 = runs[0]
    (t2, q2, v2), w2 = runs[1]
    assert t1 == t2 and np.array_equal(q1, q2) and np.array_equal(v1, v2) and np.array_equal(w1, w2)


def test_divergence_raises(talos_scene, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to ./MUJOCO_LOG.TXT
    sim = Simulator(talos_scene)
    q, v = sim.state_mj()[1:]
    v[:] = 1e12
    sim.set_state_mj(q, v)
    with pytest.raises(SimulationError):
        for _ in range(3):
            sim.step(np.zeros(talos_scene.robot.na))


# ---------------------------------------------------------------------- standing, contact wrenches
@pytest.fixture(scope="module")
def talos_standing(talos):
    sim = Simulator(build_scene(talos))
    q0 = yawed(talos.q_nominal, 0.6)  # a yawed base exercises the frame changes
    ctl = stand(sim, talos, 1.0, q0)
    return sim, ctl


def test_talos_stands_one_second(talos, talos_standing):
    sim, ctl = talos_standing
    _, q, v = sim.state()
    weight = talos.mass * 9.81
    assert np.abs(q[:3] - ctl.q0[:3]).max() < 5e-3  # the base stayed put
    assert np.abs(v).max() < 0.05
    assert sorted(sim.ground_contacts()) == sorted(
        sim.scene.body_name(sim.scene.frame_body[f]) for f in sim.foot_frames
    )
    fz = 0.0
    lx, ly = talos.sole_size
    for f in sim.foot_frames:
        w = sim.contact_wrench(f)
        assert np.all(np.isfinite(w))
        assert w[2] > 0
        assert sim.in_contact(f, min_force=1.0)
        cop = np.array([-w[4] / w[2], w[3] / w[2]])
        assert abs(cop[0]) < lx / 2 and abs(cop[1]) < ly / 2, cop
        # the local wrench is the world wrench in the frame's axes
        R = sim.data.site_xmat[sim.scene.sites[f]].reshape(3, 3)
        ww = sim.contact_wrench_world(f)
        assert np.allclose(w, np.concatenate((R.T @ ww[:3], R.T @ ww[3:])))
        fz += w[2]
    assert abs(fz - weight) < 0.01 * weight
    # no creep of the soles once settled
    p0 = {f: sim.frame_placement(f)[1] for f in sim.foot_frames}
    for _ in range(300):
        _, q, v = sim.state()
        sim.step(ctl(q, v))
    for f in sim.foot_frames:
        assert np.linalg.norm(sim.frame_placement(f)[1][:2] - p0[f][:2]) < 1e-5


def test_static_contact_wrench_balance(talos, talos_standing):
    """Standing still, the feet's wrenches carry the weight: force and moment about the CoM."""
    sim, _ = talos_standing
    _, q, v = sim.state()
    talos.update(q, v)
    c = talos.com
    weight = talos.mass * 9.81
    total = np.zeros(6)
    for f in sim.foot_frames:
        ww = sim.contact_wrench_world(f)
        o = sim.data.site_xpos[sim.scene.sites[f]]
        total[:3] += ww[:3]
        total[3:] += ww[3:] + np.cross(o - c, ww[:3])
    assert np.allclose(total[:3], [0, 0, weight], atol=0.01 * weight)
    assert np.abs(total[3:]).max() < 0.01 * weight * 0.1  # < 1 % of the weight times 10 cm
    assert np.allclose(sim.total_contact_wrench_world(c), total, atol=1e-9)


def newton_euler_residual(r, sim: Simulator, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """Σ environment wrench about the CoM minus the centroidal momentum rate plus gravity,
    at the start state (q, v) of the last step; and a scale to compare it with."""
    a = sim.acceleration()
    data = r.model.createData()
    pin.computeCentroidalMomentumTimeVariation(r.model, data, q, v, a)
    c = data.com[0].copy()
    dh = np.concatenate((data.dhg.linear, data.dhg.angular))
    gravity = np.array([0, 0, -r.mass * 9.81, 0, 0, 0])
    w = sim.total_contact_wrench_world(c)
    return w + gravity - dh, r.mass * 9.81 + np.abs(dh).max()


def test_contact_wrench_newton_euler(robot_sim):
    """At any state, the sum of the true contact wrenches equals the rate of the centroidal
    momentum minus gravity: an exact check of their sign, points and frames."""
    r, sim = robot_sim
    q0 = yawed(r.q_nominal, -0.4)
    q0[2] += 0.01
    sim.reset(q0)
    checked = 0
    for k in range(120):  # falls, lands, collapses
        _, q, v = sim.state()
        sim.step(np.zeros(r.na))
        if sim.data.ncon and k % 10 == 0:
            res, scale = newton_euler_residual(r, sim, q, v)
            assert np.abs(res).max() < 1e-5 * scale, res  # to the solver tolerance
            checked += 1
    assert checked >= 5


def test_ground_contacts_of_a_fallen_robot(robot_sim):
    r, sim = robot_sim
    q = r.q_nominal.copy()
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, -np.pi / 2, 0.0)).coeffs()  # lying on its back
    q[2] = 0.4
    sim.reset(q)
    for _ in range(600):
        sim.step(np.zeros(r.na))
    touching = set(sim.ground_contacts())
    feet = {sim.scene.body_name(sim.scene.frame_body[f]) for f in sim.foot_frames}
    assert touching - feet, touching
    assert all(g == GROUND for _, g in sim.contact_pairs())


# ---------------------------------------------------------------------- pushes
def test_push_impulse_in_flight(robot_sim):
    """In flight, a push of F for T seconds changes the CoM velocity by F T / m (to the
    integrator's O(dt) error: the linear momentum is conserved only in continuous time)."""
    r, sim = robot_sim
    sim.reset(lifted(r, 2.0))
    F = np.array([40.0, -25.0, 10.0])
    sim.schedule_push(0.010, sim.scene.body_name(sim.scene.root_body), F, 0.050)
    for _ in range(100):
        sim.step(np.zeros(r.na))
    _, q, v = sim.state()
    r.update(q, v)
    dv = r.com_velocity() - np.array([0, 0, -9.81 * sim.time])
    assert not any(sim.in_contact(f) for f in sim.foot_frames) and not sim.ground_contacts()
    expected = F * 0.050 / r.mass
    assert np.abs(dv - expected).max() < 3e-3 * np.linalg.norm(expected)
    assert not sim.data.xfrc_applied.any()  # switched off afterwards


def test_push_moves_standing_robot(talos):
    sim = Simulator(build_scene(talos))
    ctl = stand(sim, talos, 0.3)
    sim.push("torso_2_link", [0.0, 150.0, 0.0], 0.1)
    for _ in range(100):
        _, q, v = sim.state()
        sim.step(ctl(q, v))
    _, q, v = sim.state()
    v_world = pin.Quaternion(q[3:7]).toRotationMatrix() @ v[:3]
    assert v_world[1] > 0.02 and abs(v_world[1]) > 3 * abs(v_world[0])


def test_unknown_names(talos_scene):
    sim = Simulator(talos_scene)
    with pytest.raises(UnknownNameError, match="left_sole_link"):
        sim.frame_placement("left_sole")
    with pytest.raises(UnknownNameError):
        sim.contact_wrench("nope")
    with pytest.raises(UnknownNameError, match="base_link"):
        sim.push("base_lnk", [1, 0, 0], 0.1)
    with pytest.raises(UnknownNameError):
        sim.grasp("nope", "rung")
    with pytest.raises(UnknownNameError):
        sim.grasp("gripper_left_base_link", "no_rung")


# ---------------------------------------------------------------------- props and grasps
def test_props_geoms(talos):
    ladder = Ladder((1.0, 0.0, 0.0), 5, rung_spacing=0.3, rung_radius=0.02, width=0.5, incline=0.2)
    wall = Wall(2.0, window_center=(0.3, 1.3), window_size=(0.6, 0.5))
    sc = build_scene(talos, props=[ladder, wall, Box("step", (0.5, 1.0, 0.05), (0.4, 0.4, 0.1), friction=0.5)])
    m = sc.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)}
    assert set(ladder.rung_names) <= names and {"ladder_rail_left", "ladder_rail_right"} <= names
    assert {"wall_window", "wall_left", "wall_right", "wall_top", "wall_bottom", "step"} <= names
    assert set(sc.graspable) == set(ladder.rung_names)
    for i, rn in enumerate(ladder.rung_names):
        g = m.geom(rn).id
        assert np.allclose(d.geom_xpos[g], ladder.rung_position(i))
        assert np.allclose(d.geom_xmat[g].reshape(3, 3)[:, 2], [0, 1, 0])  # rungs along y
        assert not m.geom_conaffinity[g] & 2  # hands pass through rungs by default
    g = m.geom("wall_window").id
    y0, y1, z0, z1 = wall.window_bounds()
    assert np.allclose(d.geom_xpos[g], [2.0 + wall.thickness / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    assert np.isclose(d.geom_xpos[g][0] - m.geom_size[g][0], 2.0)  # flush with the face
    assert np.isclose(m.geom_friction[m.geom("step").id, 0], 0.5)


def test_standing_on_a_box(talos):
    h = 0.1
    sim = Simulator(build_scene(talos, props=[Box("platform", (0.0, 0.0, h / 2), (1.0, 1.0, h))]))
    q = talos.q_nominal.copy()
    q[2] += h
    stand(sim, talos, 0.3, q)
    assert {g for _, g in sim.contact_pairs()} == {"platform"}
    fz = sum(sim.contact_wrench(f)[2] for f in sim.foot_frames)
    assert abs(fz - talos.mass * 9.81) < 0.02 * talos.mass * 9.81


def hanging_scene(r, kind: str = "weld"):
    """The robot lifted off the ground with a one-rung ladder through both hand frames."""
    q = lifted(r, 1.0)
    r.update(q, np.zeros(r.nv))
    hands = list(r.profile.hands.values())
    ph = np.array([r.placement(h).translation for h in hands])
    x, z = ph[:, 0].mean(), ph[:, 2].mean()
    width = 2 * np.abs(ph[:, 1]).max() + 0.3
    bar = Ladder((x, 0.0, z - 0.3), 1, rung_spacing=0.3, rung_radius=0.015, width=width, name="bar")
    sim = Simulator(build_scene(r, props=[bar]))
    sim.reset(q)
    return sim, q, hands, bar.rung_name(0)


@pytest.mark.parametrize("kind", ["weld", "connect"])
def test_grasp_holds_and_wrench_balances(robot_sim, kind):
    r = robot_sim[0]
    sim, q, hands, rung = hanging_scene(r)
    for h in hands:
        sim.grasp(h, rung, kind=kind, max_distance=None)
        assert sim.data.eq_active[sim.scene.grasp_eq[(h, kind)]] == 1
    assert set(sim.grasps) == set(hands)
    p0 = {h: sim.frame_placement(h)[1] for h in hands}
    checked = 0
    for k in range(300):
        _, qk, vk = sim.state()
        sim.step(np.zeros(r.na))
        if k % 50 == 49:
            res, scale = newton_euler_residual(r, sim, qk, vk)
            assert np.abs(res).max() < 1e-5 * scale, res
            checked += 1
    assert checked == 6 and sim.data.ncon == 0  # hanging: only the grasps hold it
    for h in hands:
        assert np.linalg.norm(sim.frame_placement(h)[1] - p0[h]) < 0.02
        assert np.linalg.norm(sim.contact_wrench(h)[:3]) > 1.0
    # release: it falls
    for h in hands:
        sim.release(h)
        assert sim.data.eq_active[sim.scene.grasp_eq[(h, kind)]] == 0
    _, qa, _ = sim.state()
    for _ in range(100):
        sim.step(np.zeros(r.na))
    assert sim.state()[1][2] < qa[2] - 0.03


def test_grasp_too_far(talos):
    sim = Simulator(build_scene(talos, props=[Ladder((2.0, 0.0, 0.0), 3)]))
    with pytest.raises(SimulationError, match="cannot grasp"):
        sim.grasp("gripper_left_base_link", "ladder_rung1")
    assert not sim.grasps


def test_grasp_by_body_name(talos):
    sim, q, hands, rung = hanging_scene(talos)
    body = sim.scene.body_name(sim.scene.frame_body[hands[0]])
    sim.grasp(body, rung)
    assert list(sim.grasps) == [hands[0]]
    sim.reset(q)
    assert not sim.grasps and not sim.data.eq_active.any()


# ---------------------------------------------------------------------- the World protocol
def test_simulator_is_a_world(talos):
    """The MuJoCo simulator implements wbc.sim.World; ``body_of`` names the bodies that
    ``ground_contacts`` reports: standing, the soles' bodies and nothing else."""
    from wbc.sim import World

    sim = Simulator(talos)
    assert isinstance(sim, World)
    ctl = stand(sim, talos, 0.2)
    _, q, v = sim.state()
    sim.set_contacts([])  # the protocol's default: MuJoCo has its own contact physics
    sim.step(ctl(q, v))
    feet = sorted({sim.body_of(f) for f in sim.foot_frames})
    assert feet == sorted(sim.scene.body_name(sim.scene.frame_body[f]) for f in sim.foot_frames)
    assert sim.ground_contacts() == feet
    with pytest.raises(UnknownNameError, match="left_sole_link"):
        sim.body_of("left_sole")
