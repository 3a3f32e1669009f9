"""RobotModel: loading, profiles, selection and limits, per-step terms, Jacobians and drifts.

Jacobians and drifts are checked against finite differences taken on the configuration
manifold (``pin.integrate``) of frame placements and CoM positions only, so the check does
not reuse pinocchio's Jacobian or acceleration code.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

import wbc
from wbc.errors import ConfigError, ModelError, UnknownNameError, WbcError
from wbc.robots import PROFILES, RobotProfile, profile_for

LOCAL = pin.ReferenceFrame.LOCAL
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
SEEDS = range(3)


def _frames(robot) -> list[str]:
    p = robot.profile
    return [*p.feet.values(), *p.hands.values(), p.torso]


def _close(a, b, rtol, atol=0.0) -> float:
    """Assert ‖a − b‖∞ <= atol + rtol ‖b‖∞ and return the error ‖a − b‖∞."""
    err = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
    scale = float(np.max(np.abs(b)))
    assert err <= atol + rtol * scale, f"error {err:.3e} vs scale {scale:.3e}"
    return err


# --------------------------------------------------------------------------- loading and profiles
def test_available_robots_lists_the_profiled_robots():
    names = wbc.available_robots()
    assert "talos" in names and "g1" in names
    assert names == sorted(names)
    assert set(PROFILES) <= set(names)


def test_talos_sole_size_equals_srdf(talos):
    """The SRDF's ``specificities/feet/{left,right}/size``: width along x, height along y."""
    root = ET.parse(talos.srdf_path).getroot()
    for side in ("left", "right"):
        size = root.find(f"./specificities/feet/{side}/size")
        assert size is not None
        assert (float(size.get("width")), float(size.get("height"))) == talos.sole_size
    assert talos.sole_size == pytest.approx((0.205, 0.122), abs=0)
    # the profile's fallback numbers agree with the SRDF
    assert profile_for("talos").sole_size == talos.sole_size


def test_talos_sole_frame_is_107mm_below_the_ankle(talos):
    """left_sole_link is 0.107 m below the ankle (the SRDF's anklePosition z) at q = 0."""
    m = talos.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, pin.neutral(m))
    for side in ("left", "right"):
        sole = d.oMf[talos.frame_id(talos.foot(side))]
        ankle = d.oMi[m.getJointId(f"leg_{side}_6_joint")]
        np.testing.assert_allclose(ankle.actInv(sole).translation, [0, 0, -0.107], atol=1e-9)


def test_g1_sole_spans_the_urdf_contact_spheres():
    """G1 has no sole frame in its URDF: the profile adds one at the bottom of the four contact
    spheres of each ankle roll link, centred on them, with the rectangle spanning them."""
    g1 = wbc.load_robot("g1")
    root = ET.parse(g1.urdf_path).getroot()
    lx, ly = g1.sole_size
    for side in ("left", "right"):
        link = root.find(f"./link[@name='{side}_ankle_roll_link']")
        spheres = []
        for col in link.findall("collision"):
            s = col.find("geometry/sphere")
            if s is not None:
                xyz = np.array([float(x) for x in col.find("origin").get("xyz").split()])
                spheres.append((xyz, float(s.get("radius"))))
        assert len(spheres) == 4
        frame = g1.model.frames[g1.frame_id(g1.foot(side))]
        placement = frame.placement  # sole in the ankle roll link (joint) frame
        pts = np.array([placement.actInv(c) for c, _ in spheres])
        r = spheres[0][1]
        # sole frame origin at the bottom of the spheres, axes aligned with the link
        np.testing.assert_allclose(placement.rotation, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(pts[:, 2], r, atol=1e-12)
        # the rectangle l_x × l_y (centred) spans the spheres' footprints exactly
        assert pts[:, 0].min() - r == pytest.approx(-lx / 2, abs=1e-12)
        assert pts[:, 0].max() + r == pytest.approx(lx / 2, abs=1e-12)
        assert np.abs(pts[:, 1]).max() + r == pytest.approx(ly / 2, abs=1e-12)


def test_nominal_posture_soles_on_ground_com_over_support(robot):
    robot.update(robot.q_nominal, np.zeros(robot.nv))
    lx, ly = robot.sole_size
    corners = []
    for side in ("left", "right"):
        oMs = robot.placement(robot.foot(side))
        assert abs(oMs.translation[2]) < 1e-9
        # the soles lie flat to within 0.15° (Talos' SRDF half_sitting tilts them by 1.7 mrad)
        assert oMs.rotation[2, 2] > np.cos(2.5e-3)
        for sx in (-1, 1):
            for sy in (-1, 1):
                corners.append(oMs.act(np.array([sx * lx / 2, sy * ly / 2, 0.0]))[:2])
    hull = ConvexHull(np.array(corners))
    com_xy = robot.com[:2]
    # inside the support polygon with at least 1 cm to spare
    assert np.all(hull.equations[:, :2] @ com_xy + hull.equations[:, 2] < -0.01)
    # and between the feet along y
    yl = robot.placement(robot.foot("left")).translation[1]
    yr = robot.placement(robot.foot("right")).translation[1]
    assert min(yl, yr) < com_xy[1] < max(yl, yr)
    assert robot.com[2] > 0.3


def test_talos_nominal_is_the_srdf_half_sitting(talos):
    """Independent loader: example_robot_data's q0 for Talos is the SRDF's half_sitting."""
    import example_robot_data as erd

    ref = erd.load("talos")
    np.testing.assert_array_equal(talos.q_nominal[7:], ref.q0[7:])
    np.testing.assert_allclose(talos.q_nominal[3:7], [0, 0, 0, 1])


def test_selection_matrix_structure(robot):
    """(19)-(20): Γ = Sᵀ τ with S = [0_{k×6} I_k]."""
    k, n = robot.na, robot.nv
    assert robot.floating and robot.n_base == 6 and n == k + 6
    assert robot.S.shape == (k, n)
    np.testing.assert_array_equal(robot.S[:, :6], np.zeros((k, 6)))
    np.testing.assert_array_equal(robot.S[:, 6:], np.eye(k))
    tau = np.random.default_rng(0).standard_normal(k)
    Gamma = robot.S.T @ tau
    np.testing.assert_array_equal(Gamma[:6], 0.0)
    np.testing.assert_array_equal(Gamma[6:], tau)
    assert len(robot.joint_names) == k
    # joint names in the order of the velocity vector
    for i, name in enumerate(robot.joint_names):
        assert robot.model.joints[robot.model.getJointId(name)].idx_v == 6 + i


def test_limits_match_pinocchio_model(robot):
    m = robot.model
    k = robot.na
    for arr in (robot.tau_max, robot.q_min, robot.q_max, robot.v_max):
        assert arr.shape == (k,) and arr.dtype == np.float64 and np.all(np.isfinite(arr))
    for i, name in enumerate(robot.joint_names):
        j = m.joints[m.getJointId(name)]
        assert j.nq == 1 and j.nv == 1
        assert robot.q_min[i] == m.lowerPositionLimit[j.idx_q]
        assert robot.q_max[i] == m.upperPositionLimit[j.idx_q]
        assert robot.tau_max[i] == m.effortLimit[j.idx_v]
        assert robot.v_max[i] == m.velocityLimit[j.idx_v]
    assert np.all(robot.q_min < robot.q_max)
    assert np.all(robot.tau_max > 0) and np.all(robot.v_max > 0)
    nominal = robot.q_nominal[7:]
    assert np.all((robot.q_min <= nominal) & (nominal <= robot.q_max))
    assert robot.mass == pytest.approx(sum(inertia.mass for inertia in m.inertias))


def test_talos_numbers(talos):
    """The facts DESIGN.md lists: nq 39, nv 38, 32 actuated joints, 90.27 kg, armature 0.1
    on every joint but the grippers."""
    assert (talos.nq, talos.nv, talos.na) == (39, 38, 32)
    assert talos.mass == pytest.approx(90.27, abs=0.005)
    arm = talos.model.armature[6:]
    grippers = [i for i, n in enumerate(talos.joint_names) if n.startswith("gripper")]
    assert len(grippers) == 2
    np.testing.assert_allclose(np.delete(arm, grippers), 0.1, rtol=1e-12)
    np.testing.assert_array_equal(arm[grippers], 0.0)


def test_from_urdf_with_srdf_matches_example_robot_data(talos, random_q):
    """from_urdf on Talos' URDF + SRDF gives the model example_robot_data builds: same
    dimensions and the same mass matrix (armature included) at random configurations."""
    import example_robot_data as erd

    r = wbc.from_urdf(talos.urdf_path, talos.srdf_path, profile_for("talos"))
    ref = erd.load("talos").model
    assert (r.nq, r.nv, r.na) == (ref.nq, ref.nv, ref.nv - 6)
    assert r.sole_size == (0.205, 0.122)
    d = ref.createData()
    for seed in SEEDS:
        q = random_q(r, seed)
        r.update(q, np.zeros(r.nv))
        M = pin.crba(ref, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(r.A, M, rtol=0, atol=1e-12 * np.abs(M).max())


def test_from_urdf_without_srdf(talos):
    """Without an SRDF: no armature, the profile's fallback sole size, the neutral joint
    posture put on the ground."""
    r = wbc.from_urdf(talos.urdf_path, None, profile_for("talos"))
    assert r.srdf_path is None
    assert (r.nq, r.nv) == (talos.nq, talos.nv)
    np.testing.assert_array_equal(r.model.armature, 0.0)
    assert r.sole_size == profile_for("talos").sole_size
    np.testing.assert_array_equal(r.q_nominal[7:], pin.neutral(r.model)[7:])
    r.update(r.q_nominal, np.zeros(r.nv))
    for side in ("left", "right"):
        assert abs(r.placement(r.foot(side)).translation[2]) < 1e-9
    # no profile at all: still a usable model, but no sole size and no feet
    bare = wbc.from_urdf(talos.urdf_path, profile="none")
    assert bare.profile is None and bare.nv == talos.nv
    with pytest.raises(ModelError):
        _ = bare.sole_size
    with pytest.raises(UnknownNameError):
        bare.foot("left")
    # fixed base: every joint actuated
    fixed = wbc.from_urdf(talos.urdf_path, floating=False)
    assert not fixed.floating and fixed.n_base == 0 and fixed.na == fixed.nv == talos.na
    np.testing.assert_array_equal(fixed.S, np.eye(fixed.nv))


def test_from_urdf_bad_paths(talos, tmp_path):
    with pytest.raises(ModelError, match="not found"):
        wbc.from_urdf(str(tmp_path / "nope.urdf"))
    with pytest.raises(ModelError, match="SRDF"):
        wbc.from_urdf(talos.urdf_path, str(tmp_path / "nope.srdf"))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint/></robot>")
    with pytest.raises(ModelError):
        wbc.from_urdf(str(bad))
    assert os.path.exists(talos.urdf_path)


# --------------------------------------------------------------------------- per-step terms
def test_update_terms_match_pinocchio(robot, random_state):
    """A, b, g, com, Jcom, placements after update() equal fresh pinocchio calls."""
    m = robot.model
    d = m.createData()
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_array_equal(robot.A, robot.A.T)
        assert robot.A.flags.c_contiguous and not np.shares_memory(robot.A, robot.data.M)  # a copy of data.M
        np.testing.assert_allclose(robot.A, M, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(robot.A).min() > 0
        g = pin.rnea(m, d, q, np.zeros(robot.nv), np.zeros(robot.nv))
        nle = pin.rnea(m, d, q, v, np.zeros(robot.nv))
        np.testing.assert_allclose(robot.g, g, atol=1e-9)
        np.testing.assert_allclose(robot.b, nle - g, atol=1e-9)
        np.testing.assert_allclose(robot.nle, nle, atol=1e-9)
        np.testing.assert_allclose(robot.com, pin.centerOfMass(m, d, q), atol=1e-12)
        np.testing.assert_allclose(robot.Jcom, pin.jacobianCenterOfMass(m, d, q), atol=1e-12)
        pin.framesForwardKinematics(m, d, q)
        for f in _frames(robot):
            fid = robot.frame_id(f)
            np.testing.assert_allclose(robot.placement(f).homogeneous, d.oMf[fid].homogeneous, atol=1e-12)


@pytest.mark.parametrize("ref", [LOCAL, LWA], ids=["LOCAL", "LOCAL_WORLD_ALIGNED"])
def test_frame_jacobians_match_finite_differences(robot, random_state, fd, ref):
    worst = 0.0
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        for f in _frames(robot):
            J = robot.jacobian(f, ref)
            assert J.shape == (6, robot.nv)
            worst = max(worst, _close(J, fd.jacobian(robot, q, robot.frame_id(f), ref), rtol=1e-7, atol=1e-7))
            # the frame's velocity is J v
            np.testing.assert_allclose(robot.frame_velocity(f, ref), J @ v, atol=1e-10)
    assert worst < 1e-7


def test_frame_drifts_are_classical_accelerations(robot, random_state, fd):
    """drift(frame, ref) = [p̈; ω̇] at q̈ = 0 (along q ⊕ v t), classical: LOCAL_WORLD_ALIGNED is
    [p̈; ω̇_world], LOCAL is [R0ᵀ p̈; R0ᵀ ω̇_world], from second differences of the placements."""
    worst = 0.0
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        for f in _frames(robot):
            world, local = fd.classical_acceleration(robot, q, v, robot.frame_id(f))
            worst = max(worst, _close(robot.drift(f, LWA), world, rtol=1e-7, atol=1e-7))
            worst = max(worst, _close(robot.drift(f, LOCAL), local, rtol=1e-7, atol=1e-7))
    assert worst < 1e-6


def test_drift_is_time_derivative_of_jacobian_times_v(robot, random_state, fd):
    """d/dt (J(q(t)) v) along q(t) = q ⊕ v t: equals drift(LOCAL_WORLD_ALIGNED) exactly; in LOCAL
    it is pinocchio's spatial acceleration, which differs from the classical drift by
    [ω × v_lin; 0] (body axes). The two agree whenever the frame's linear velocity is zero,
    as at a rigid contact."""
    m = robot.model
    d = m.createData()
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        for f in _frames(robot):
            fid = robot.frame_id(f)

            def Jv(t, ref, fid=fid, q=q, v=v):
                pin.computeJointJacobians(m, d, pin.integrate(m, q, v * t))
                pin.updateFramePlacements(m, d)
                return pin.getFrameJacobian(m, d, fid, ref) @ v

            np.testing.assert_allclose(fd.d1(lambda t: Jv(t, LWA), 1e-3), robot.drift(f, LWA), rtol=1e-7, atol=1e-7)
            vb = robot.frame_velocity(f, LOCAL)
            spatial = robot.drift(f, LOCAL) - np.concatenate([np.cross(vb[3:], vb[:3]), np.zeros(3)])
            np.testing.assert_allclose(fd.d1(lambda t: Jv(t, LOCAL), 1e-3), spatial, rtol=1e-7, atol=1e-7)


def test_com_jacobian_and_drift_match_finite_differences(robot, random_state, fd):
    m = robot.model
    d = m.createData()

    def com(qq):
        return pin.centerOfMass(m, d, qq).copy()

    worst_J = worst_a = 0.0
    h = 1e-6
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        J = np.column_stack(
            [(com(pin.integrate(m, q, h * e)) - com(pin.integrate(m, q, -h * e))) / (2 * h) for e in np.eye(robot.nv)]
        )
        worst_J = max(worst_J, _close(robot.Jcom, J, rtol=1e-7, atol=1e-8))
        acc = fd.d2(lambda t, q=q, v=v: com(pin.integrate(m, q, v * t)), 1e-3)
        worst_a = max(worst_a, _close(robot.com_drift, acc, rtol=1e-7, atol=1e-7))
        np.testing.assert_allclose(robot.com_velocity(), J @ v, atol=1e-7)
    assert worst_J < 1e-7 and worst_a < 1e-6


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-frames", "pinocchio-frames"])
def test_update_caches_are_per_step(robot, random_state, compiled):
    """Jacobians and drifts are cached for one step and recomputed after the next update."""
    robot = wbc.load_robot(robot.name, compiled_frames=compiled)
    f = robot.foot("left")
    q0, v0, _ = random_state(robot, 0)
    q1, v1, _ = random_state(robot, 1)
    robot.update(q0, v0)
    J0, a0 = robot.jacobian(f).copy(), robot.drift(f).copy()
    robot.update(q1, v1)
    J1, a1 = robot.jacobian(f).copy(), robot.drift(f).copy()
    assert not np.allclose(J0, J1) and not np.allclose(a0, a1)
    robot.update(q0, v0)
    np.testing.assert_array_equal(robot.jacobian(f), J0)
    np.testing.assert_array_equal(robot.drift(f), a0)
    # a step's terms, held uncopied, through later steps (and the churn of pinocchio
    # temporaries): on pinocchio's path the step's own arrays, which keep their values; on the
    # compiled path views of the kernel's buffer, overwritten in place with the new step's
    # values (never views of memory that pinocchio reuses or frees)
    names = ("A", "nle", "g", "b", "com", "Jcom", "com_drift")
    held = {"drift": robot.drift(f), **{k: getattr(robot, k) for k in names}}
    values = {k: x.copy() for k, x in held.items()}
    robot.update(q1, v1)
    now = {"drift": robot.drift(f).copy(), **{k: getattr(robot, k).copy() for k in names}}
    _ = [pin.Motion.Random() for _ in range(1000)]
    for k, x in held.items():
        assert not np.array_equal(values[k], now[k]), k
        np.testing.assert_array_equal(x, now[k] if compiled else values[k], err_msg=k)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-frames", "pinocchio-frames"])
def test_world_position_and_rotation_are_pinocchios_placements(robot, random_state, compiled):
    """world_position / world_rotation equal pinocchio's own updateFramePlacements (a separate
    data) on seeded states, a frame first asked after several updates included; they are
    read-only views of the current step; a copied robot and a robot whose data was renewed by a
    frame added (wbc.motion.ik.add_frame) read their own data."""
    import copy

    from wbc.motion.ik import add_frame

    robot = wbc.load_robot(robot.name, compiled_frames=compiled)
    data = robot.model.createData()
    frames = _frames(robot)
    for seed in SEEDS:
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        pin.framesForwardKinematics(robot.model, data, q)
        for f in frames[: 1 + seed * 2]:  # later seeds ask for frames the robot has not composed yet
            M = data.oMf[robot.frame_id(f)]
            np.testing.assert_array_equal(robot.world_position(f), M.translation)
            np.testing.assert_array_equal(robot.world_rotation(f), M.rotation)
    p = robot.world_position(frames[0])
    R = robot.world_rotation(frames[0])
    for a in (p, R):
        with pytest.raises(ValueError):
            a[0] = 1.0
    q0, v0, _ = random_state(robot, 0)
    robot.update(q0, v0)
    now = robot.world_position(frames[0]).copy()
    np.testing.assert_array_equal(p, now)  # the held view follows the step
    twin = copy.deepcopy(robot)
    q1, v1, _ = random_state(robot, 1)
    twin.update(q1, v1)
    np.testing.assert_array_equal(robot.world_position(frames[0]), now)
    np.testing.assert_array_equal(twin.world_position(frames[0]), twin.world_placement(frames[0]).translation)
    assert not np.array_equal(twin.world_position(frames[0]), now)
    name = add_frame(robot, "test_tip", frames[0], np.array([0.0, 0.0, 0.05]))
    robot.update(q1, v1)
    for f in (name, frames[0]):
        np.testing.assert_array_equal(robot.world_position(f), robot.world_placement(f).translation)
        np.testing.assert_array_equal(robot.world_rotation(f), robot.world_placement(f).rotation)


# --------------------------------------------------------------------------- errors
def test_unknown_robot_lists_choices():
    with pytest.raises(UnknownNameError) as exc:
        wbc.load_robot("tlaos")
    msg = str(exc.value)
    assert "'talos'" in msg and "did you mean" in msg
    assert isinstance(exc.value, WbcError)
    assert "talos" in exc.value.choices


def test_unknown_frame_suggests_close_matches(talos):
    with pytest.raises(UnknownNameError) as exc:
        talos.frame_id("left_sole")
    assert "did you mean 'left_sole_link'" in str(exc.value)
    assert isinstance(exc.value, WbcError) and isinstance(exc.value, KeyError)
    with pytest.raises(UnknownNameError, match="left"):
        talos.foot("middle")
    with pytest.raises(UnknownNameError, match="right"):
        talos.hand("centre")


@pytest.mark.parametrize("which", ["q", "v"])
def test_update_rejects_bad_state(robot, which):
    q, v = robot.q_nominal.copy(), np.zeros(robot.nv)
    n = robot.nq if which == "q" else robot.nv
    for bad in (np.zeros(n - 1), np.zeros(n + 1), np.zeros((n, 1)), np.zeros(robot.nv if which == "q" else robot.nq)):
        args = (bad, v) if which == "q" else (q, bad)
        with pytest.raises(ConfigError, match=rf"{which} must have shape \({n},\)"):
            robot.update(*args)
    for value in (np.nan, np.inf, -np.inf):
        arr = (q if which == "q" else v).copy()
        arr[-1] = value
        args = (arr, v) if which == "q" else (q, arr)
        with pytest.raises(ConfigError, match="not finite"):
            robot.update(*args)
    # ConfigError is a ValueError too: callers catching ValueError still work
    assert issubclass(ConfigError, ValueError) and issubclass(ConfigError, WbcError)


@pytest.mark.parametrize("compiled", [True, False])
def test_update_keeps_contiguous_float_states(compiled, random_state):
    """Strided views and integer arrays are taken as C-contiguous float64 copies (compiled
    readers of robot.q, robot.v rely on it), with the same terms as contiguous input."""
    robot = wbc.load_robot("g1", compiled_frames=compiled)
    q, v, _ = random_state(robot, 5)
    robot.update(q, v)
    A, nle = robot.A.copy(), robot.nle.copy()
    qs, vs = np.repeat(q, 2)[::2], np.repeat(v, 2)[::2]  # strided views of the same values
    assert not qs.flags.c_contiguous and not vs.flags.c_contiguous
    robot.update(qs, vs)
    assert robot.q.flags.c_contiguous and robot.v.flags.c_contiguous
    assert robot.q.dtype == np.float64 and np.array_equal(robot.q, q) and np.array_equal(robot.v, v)
    assert np.array_equal(robot.A, A) and np.array_equal(robot.nle, nle)
    robot.update(q, np.zeros(robot.nv, dtype=int))
    assert robot.v.dtype == np.float64 and robot.v.flags.c_contiguous


def test_rejected_state_leaves_the_robot_as_it_was(talos, random_state):
    """A NaN or an infinity anywhere in q or v (seeded positions) raises, and the robot's terms,
    frame terms and pinocchio's data are those of the last accepted state again, bit for bit
    (the compiled path reads the finiteness after computeAllTerms, then puts the model back)."""
    robot = talos
    assert robot.compiled_frames
    foot = robot.foot("left")
    q, v, _ = random_state(robot, 3)
    robot.update(q, v)
    robot.jacobian(foot, LWA)  # registered: composed at every update
    robot.update(q, v)
    kept = {"A": robot.A.copy(), "nle": robot.nle.copy(), "g": robot.g.copy(), "com": robot.com.copy(),
            "com_drift": robot.com_drift.copy(), "J": robot.jacobian(foot, LWA).copy(),
            "drift": robot.drift(foot, LWA).copy(), "oMf": robot.world_placement(foot).homogeneous.copy(),
            "M": robot.data.M.copy(), "oMi": robot.data.oMi[5].homogeneous.copy()}
    rng = np.random.default_rng(0)
    for which, n in (("q", robot.nq), ("v", robot.nv)):
        for i in (0, 3, 6, n - 1, *rng.integers(0, n, 4)):
            for bad in (np.nan, np.inf, -np.inf):
                arr = (q if which == "q" else v).copy()
                arr[i] = bad
                with pytest.raises(ConfigError, match=f"{which} is not finite"):
                    robot.update(*((arr, v) if which == "q" else (q, arr)))
                now = {"A": robot.A, "nle": robot.nle, "g": robot.g, "com": robot.com, "com_drift": robot.com_drift,
                       "J": robot.jacobian(foot, LWA), "drift": robot.drift(foot, LWA),
                       "oMf": robot.world_placement(foot).homogeneous, "M": robot.data.M,
                       "oMi": robot.data.oMi[5].homogeneous}
                for k, a in kept.items():
                    assert np.array_equal(now[k], a), f"{which}[{i}] = {bad}: {k} changed"
                assert robot.q is not arr and robot.v is not arr
                assert np.array_equal(robot.q, q) and np.array_equal(robot.v, v)


@pytest.mark.parametrize("size", [(0.0, 0.1), (0.2, -0.1), (np.inf, 0.1), (np.nan, 0.1)])
def test_profile_rejects_bad_sole_size(size):
    with pytest.raises(ConfigError, match="sole_size"):
        RobotProfile(name="x", feet={}, hands={}, sole_size=size, torso="t")


def test_profile_that_does_not_fit_the_model_fails_early(talos):
    from dataclasses import replace

    bad = replace(profile_for("talos"), feet={"left": "left_sole", "right": "right_sole_link"})
    with pytest.raises(UnknownNameError, match="left_sole_link"):
        wbc.from_urdf(talos.urdf_path, talos.srdf_path, bad)
    bad = replace(profile_for("talos"), nominal={"knee_joint": 0.3})
    with pytest.raises(ModelError, match="knee_joint"):
        wbc.from_urdf(talos.urdf_path, talos.srdf_path, bad)


def test_fixed_base_terms_match_finite_differences(talos, random_state, fd):
    """A fixed-base model takes the other branch of update (its CoM drift by its own pass):
    the CoM and frame drifts still match finite differences, and M and nle pinocchio's."""
    fixed = wbc.from_urdf(talos.urdf_path, floating=False)
    m = fixed.model
    d = m.createData()
    frame = fixed.frame_id(talos.foot("left"))
    for seed in SEEDS:
        q, v, _ = random_state(fixed, seed)
        fixed.update(q, v)

        def com(t, q=q, v=v):
            return pin.centerOfMass(m, d, pin.integrate(m, q, v * t)).copy()

        def Jv(t, q=q, v=v):
            pin.computeJointJacobians(m, d, pin.integrate(m, q, v * t))
            pin.updateFramePlacements(m, d)
            return pin.getFrameJacobian(m, d, frame, LWA) @ v

        _close(fixed.com_drift, fd.d2(com, 1e-3), rtol=1e-7, atol=1e-6)
        _close(fixed.drift(frame, LWA), fd.d1(Jv, 1e-3), rtol=1e-7, atol=1e-7)
        M = np.triu(pin.crba(m, d, q))
        np.testing.assert_allclose(fixed.A, M + np.triu(M, 1).T, atol=1e-12)
        np.testing.assert_allclose(fixed.nle, pin.nonLinearEffects(m, d, q, v), atol=1e-9)
