"""Robot descriptions derived from the model, the model clean-up, and robots given by path.

The references are independent of the derivation: Talos's hand-written profile and SRDF, the
example-robot-data loaders' own models (talos_legs, the armature), the raw COLLADA vertex arrays,
pinocchio's mass matrix against MuJoCo's, and a URDF written here whose feet are boxes of known size.
"""

from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.behaviour import load_behaviour
from wbc.cli import main
from wbc.errors import BehaviourRefused, ConfigError, UnknownNameError
from wbc.robots import RobotProfile, profile_for
from wbc.robots import description as desc_mod
from wbc.robots.derive import checked_srdf_size
from wbc.robots.loading import HUMANOIDS, Variant, from_urdf, load_robot, robot_files
from wbc.sim import Simulator, build_scene
from wbc.sim.scene_edits import mesh_cache_dir

#: the humanoids of example-robot-data (issue 16's list)
EXAMPLE_HUMANOIDS = ("talos", "talos_full", "talos_legs", "g1", "g1_with_hands", "icub", "icub_reduced", "romeo",
                     "simple_humanoid")


@pytest.fixture(scope="module")
def robots():
    """name (or (name, "derived")) -> RobotModel, loaded once per module."""
    cache: dict = {}

    def get(name: str, derived: bool = False):
        key = (name, derived)
        if key not in cache:
            cache[key] = load_robot(name, profile="derived" if derived else None)
        return cache[key]

    return get


def mass_matrix_gap(robot, sim: Simulator, seed: int = 0) -> float:
    """max |Tᵀ M_mujoco T − A_pinocchio| at a random state (joints within limits)."""
    rng = np.random.default_rng(seed)
    q = robot.q_nominal.copy()
    q[7:] = rng.uniform(robot.q_min, robot.q_max)
    v = rng.normal(size=robot.nv)
    sim.reset(q, v)
    M = np.zeros((sim.model.nv, sim.model.nv))
    mujoco.mj_fullM(sim.model, sim.data, M)
    T = sim.scene.velocity_map(q)
    robot.update(q, v)
    return float(np.abs(T.T @ M @ T - robot.A).max())


# ---------------------------------------------------------------------- derived vs hand-written
def test_derived_talos_matches_its_profile(robots):
    """Talos described from its model alone: soles within 5 mm of the profile's, size within 10 %."""
    prof, der = robots("talos"), robots("talos", derived=True)
    assert der.description.source == "derived" and prof.description.source == "profile"
    for side in ("left", "right"):
        X_p = prof.placement(prof.foot(side))
        X_d = der.placement(der.foot(side))
        # the same nominal posture is not assumed: compare in the ankle's frame
        jp = prof.model.frames[prof.frame_id(prof.foot(side))].parentJoint
        jd = der.model.frames[der.frame_id(der.foot(side))].parentJoint
        assert prof.model.names[jp] == der.model.names[jd]
        Mp = prof.model.frames[prof.frame_id(prof.foot(side))].placement
        Md = der.model.frames[der.frame_id(der.foot(side))].placement
        assert np.linalg.norm(Mp.translation - Md.translation) < 5e-3
        assert np.linalg.norm(pin.log3(Mp.rotation.T @ Md.rotation)) < 1e-3
        assert X_p.translation[2] == pytest.approx(0.0, abs=1e-9) and X_d.translation[2] == pytest.approx(0.0, abs=1e-9)
    for a, b in zip(der.sole_size, prof.sole_size, strict=True):
        assert abs(a - b) <= 0.1 * b
    assert der.profile.torso == prof.profile.torso == "torso_2_link"
    # the hands are on the arm's last joint, like the profile's grippers
    for side in ("left", "right"):
        jh = der.model.frames[der.frame_id(der.hand(side))].parentJoint
        assert der.model.names[jh] == f"arm_{side}_7_joint"


def test_sole_fit_from_geometry_alone_is_close_to_talos_profile(robots):
    """Without the SRDF (geometry only): the fitted sole is still within 1 cm and 15 % of the profile."""
    files = robot_files("talos")
    r = from_urdf(files.urdf, None, "derived", package_dirs=files.package_dirs, variant=Variant(name="talos"))
    prof = robots("talos")
    for side in ("left", "right"):
        Md = r.model.frames[r.frame_id(r.foot(side))].placement
        Mp = prof.model.frames[prof.frame_id(prof.foot(side))].placement
        assert np.linalg.norm(Md.translation - Mp.translation) < 1e-2
        assert abs(Md.translation[2] - Mp.translation[2]) < 1e-3  # the sole plane: the mesh's bottom
    for a, b in zip(r.sole_size, prof.sole_size, strict=True):
        assert abs(a - b) <= 0.15 * b


@pytest.mark.slow
def test_derived_talos_stands_two_seconds():
    """The derived description with the QP controller on the stand behaviour, in MuJoCo."""
    from wbc.runner import RunConfig, run

    res = run(RunConfig(task="stand", controller="qp", robot="talos", robot_profile="derived", duration=2.0))
    s = res.summary()
    assert s["success"] and not s["fell"], s["failure"]
    assert s["metrics"]["com_max_m"] < 0.01


#: the humanoids whose URDF limits leave no flat-soled stance (refused by the behaviours on feet)
NO_STANCE = ("simple_humanoid",)


def joints_past_limits(r) -> list[str]:
    """The joints of ``r.q_nominal`` beyond the model's position limits."""
    iq = np.arange(r.nq - r.na, r.nq)
    q, lo, hi = r.q_nominal[iq], r.model.lowerPositionLimit[iq], r.model.upperPositionLimit[iq]
    return [r.joint_names[k] for k in np.flatnonzero((q < lo - 1e-12) | (q > hi + 1e-12))]


def assert_stands(r) -> None:
    """Soles flat on the ground within 1 mrad, facing +x, left on the left; the CoM over the
    middle of the soles within 5 mm."""
    r.update(r.q_nominal, np.zeros(r.nv))
    soles = [r.placement(r.foot(s)) for s in ("left", "right")]
    for X in soles:
        assert abs(X.translation[2]) < 1e-6
        tilt = np.arccos(np.clip(X.rotation[2, 2], -1, 1))
        assert tilt < 1e-3
        assert X.rotation[0, 0] > 0.99  # x forward along the world's x
    centre = (soles[0].translation[:2] + soles[1].translation[:2]) / 2
    assert np.linalg.norm(r.com[:2] - centre) < 5e-3
    assert soles[0].translation[1] > soles[1].translation[1]  # left is left
    assert r.com[2] > 0.2


@pytest.mark.parametrize("name", EXAMPLE_HUMANOIDS)
def test_derived_standing_posture(robots, name):
    """Every humanoid's derived posture has every joint within its limits; it stands (soles flat
    within 1 mrad, CoM over the middle of the soles within 5 mm) or says why not."""
    r = robots(name, derived=True)
    assert joints_past_limits(r) == []
    if name in NO_STANCE:
        assert "no flat-soled stance within its joint limits" in r.description.stance
        return
    assert r.description.stance == ""
    assert_stands(r)


def test_simple_humanoid_limits_forbid_its_own_half_sitting(robots):
    """Why simple_humanoid has no stance: its URDF's limits exclude its SRDF's bent-knee
    half_sitting (ankle pitch >= 0 on both feet, the left knee <= 0.7 rad); the behaviours on
    feet refuse it before simulating."""
    r = robots("simple_humanoid")
    m = pin.buildModelFromUrdf(robot_files("simple_humanoid").urdf, pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(m, robot_files("simple_humanoid").srdf, False)
    q = m.referenceConfigurations["half_sitting"]
    past = {m.names[j] for j in range(2, m.njoints) if not (
        m.lowerPositionLimit[m.joints[j].idx_q] <= q[m.joints[j].idx_q] <= m.upperPositionLimit[m.joints[j].idx_q])}
    assert {"LLEG_KNEE", "LLEG_ANKLE_P", "RLEG_ANKLE_P"} <= past
    for task in ("stand", "one_foot", "walk", "jump"):
        with pytest.raises(BehaviourRefused, match=f"{task}: simple_humanoid has no flat-soled stance"):
            load_behaviour(task)(r)


def test_a_limit_the_stance_needs_past_costs_the_height_not_the_soles(tmp_path):
    """A biped whose ankles may flex up only 0.15 rad: the stance IK holds them at the limit
    (less the margin) and finds the stance with straighter knees (the CoM higher than the
    solve without the limit, which takes the ankles past it)."""
    from wbc.robots import posture

    r = load_robot(write_biped(str(tmp_path), ankle=(-0.15, 1.5)))
    assert joints_past_limits(r) == []
    assert r.description.stance == ""
    assert_stands(r)
    assert "held at their limits: l_ankle_pitch, r_ankle_pitch" in r.description.notes[-1]
    i = [r.model.joints[r.model.getJointId(f"{s}_ankle_pitch")].idx_q for s in "lr"]
    np.testing.assert_allclose(r.q_nominal[i], -0.15 + posture.LIMIT_MARGIN, atol=1e-12)
    free = load_robot(write_biped(str(tmp_path)))
    assert free.q_nominal[i[0]] < -0.2  # the same stance without the limit: the ankles past it
    assert r.com[2] > free.com[2] + 1e-3


def test_a_biped_whose_ankles_cannot_flex_up_does_not_stand(tmp_path):
    """Ankle pitch >= 0 (toes down only), as simple_humanoid's URDF: no flat-soled stance puts
    the CoM over the soles (their centre 2 cm ahead of the ankles), so it is refused."""
    r = load_robot(write_biped(str(tmp_path), ankle=(0.0, 1.5)))
    assert joints_past_limits(r) == []
    assert "ankle_pitch" in r.description.stance
    with pytest.raises(BehaviourRefused, match="stand: box_biped has no flat-soled stance"):
        load_behaviour("stand")(r)


@pytest.mark.parametrize("name", EXAMPLE_HUMANOIDS)
def test_every_humanoid_loads_described_and_simulable(robots, name):
    """Each loads with a description, and MuJoCo builds it with the same mass matrix as pinocchio."""
    r = robots(name)
    assert r.description.source in ("profile", "derived")
    assert r.profile is not None and set(r.profile.feet) == {"left", "right"}
    sim = Simulator(build_scene(r))
    assert mass_matrix_gap(r, sim) < 1e-9
    # MuJoCo's sole sites at the nominal posture: where pinocchio has them, on the ground (a robot
    # without a stance: where pinocchio has them)
    sim.reset(r.q_nominal)
    r.update(r.q_nominal, np.zeros(r.nv))
    for side in ("left", "right"):
        R, p = sim.frame_placement(r.foot(side))
        np.testing.assert_allclose(p, r.placement(r.foot(side)).translation, atol=1e-6)
        assert name in NO_STANCE or (abs(p[2]) < 1e-6 and R[2, 2] > np.cos(3e-3))


# ---------------------------------------------------------------------- SRDF conventions
def test_srdf_sizes_read_with_a_checked_axis_order(robots):
    """romeo.srdf writes width = y (0.121 × 0.1935), talos.srdf width = x (0.205 × 0.122): both
    read the right way round by comparing with the feet's geometry."""
    assert robots("talos", derived=True).sole_size == (0.205, 0.122)
    romeo = robots("romeo")
    assert romeo.description.source == "derived"
    assert romeo.sole_size == (0.1935, 0.121)
    assert checked_srdf_size((0.121, 0.1935), (0.19, 0.12))[0] == (0.1935, 0.121)
    assert checked_srdf_size((0.205, 0.122), (0.21, 0.13))[0] == (0.205, 0.122)
    size, note = checked_srdf_size((0.3, 0.3), (0.1, 0.05))
    assert size is None and "not used" in note
    # without geometry: the longer side along x
    assert checked_srdf_size((0.121, 0.1935), None)[0] == (0.1935, 0.121)


def test_a_correct_profile_size_is_never_overridden_by_the_srdf(robots):
    romeo = robots("romeo")
    files = robot_files("romeo")
    prof = RobotProfile("romeo", feet=romeo.profile.feet, hands={}, sole_size=(0.19, 0.12),
                            torso=romeo.profile.torso, extra_frames=romeo.profile.extra_frames)
    r = from_urdf(files.urdf, files.srdf, prof, package_dirs=files.package_dirs, variant=Variant(name="romeo"))
    assert r.sole_size == (0.19, 0.12)
    # a profile size the SRDF contradicts stays too, with a note
    bad = replace(prof, sole_size=(0.3, 0.2))
    r = from_urdf(files.urdf, files.srdf, bad, package_dirs=files.package_dirs, variant=Variant(name="romeo"))
    assert r.sole_size == (0.3, 0.2)
    assert any("kept" in n for n in r.description.notes)


# ---------------------------------------------------------------------- a user's URDF
def _leg(side: str, y: float, ankle: tuple[float, float] = (-1.5, 1.5)) -> str:
    axes = (("hip_yaw", "0 0 1", "0 0 0"), ("hip_roll", "1 0 0", "0 0 0"), ("hip_pitch", "0 1 0", "0 0 0"),
            ("knee", "0 1 0", "0 0 -0.4"), ("ankle_pitch", "0 1 0", "0 0 -0.4"), ("ankle_roll", "1 0 0", "0 0 0"))
    out, parent = [], "pelvis"
    for k, (j, axis, xyz) in enumerate(axes):
        link = f"{side}_{j}_link"
        origin = f"0 {y} -0.1" if k == 0 else xyz
        lo, hi = (0.0, 2.5) if j == "knee" else ankle if j == "ankle_pitch" else (-1.5, 1.5)
        lim = f'lower="{lo}" upper="{hi}"'
        out.append(f'<joint name="{side}_{j}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
                   f'<origin xyz="{origin}"/><axis xyz="{axis}"/><limit effort="100" velocity="10" {lim}/></joint>')
        geom = ""
        if j == "ankle_roll":  # the foot: a 0.22 × 0.1 × 0.05 box, 2 cm ahead of the ankle, 6 cm below
            geom = ('<collision><origin xyz="0.02 0 -0.06"/><geometry><box size="0.22 0.1 0.05"/></geometry>'
                    '</collision>')
        out.append(f'<link name="{link}"><inertial><mass value="2"/><inertia ixx="0.02" iyy="0.02" izz="0.02" '
                   f'ixy="0" ixz="0" iyz="0"/></inertial>{geom}</link>')
        parent = link
    return "\n".join(out)


def write_biped(folder, ankle: tuple[float, float] = (-1.5, 1.5)) -> str:
    """A box-footed biped's URDF in ``folder`` (its ankle pitch limits ``ankle`` [rad])."""
    urdf = ['<robot name="box_biped">', '<link name="pelvis"><inertial><mass value="10"/><inertia ixx="0.1" '
            'iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>', _leg("l", 0.1, ankle),
            _leg("r", -0.1, ankle), "</robot>"]
    name = "box_biped.urdf" if ankle == (-1.5, 1.5) else f"box_biped_{ankle[0]}_{ankle[1]}.urdf"
    path = os.path.join(folder, name)
    with open(path, "w") as fh:
        fh.write("\n".join(urdf))
    return path


def test_a_user_urdf_by_path_is_derived_from_its_geometry(tmp_path):
    path = write_biped(str(tmp_path))
    r = load_robot(path)
    assert r.description.source == "derived"
    assert r.sole_size == pytest.approx((0.22, 0.1), abs=1e-9)
    for side, joint in (("left", "l_ankle_roll"), ("right", "r_ankle_roll")):
        fr = r.model.frames[r.frame_id(r.foot(side))]
        assert r.model.names[fr.parentJoint] == joint
        np.testing.assert_allclose(fr.placement.translation, [0.02, 0.0, -0.085], atol=1e-9)  # the box's bottom
    assert r.profile.hands == {} and r.profile.torso == r.base_frame  # no arms, no upper body
    sim = Simulator(build_scene(r))
    assert mass_matrix_gap(r, sim) < 1e-9


def test_a_profile_file_overrides_what_it_names(tmp_path):
    path = write_biped(str(tmp_path))
    toml = tmp_path / "biped.toml"
    toml.write_text('name = "boxy"\nsole_size = [0.2, 0.09]\n[armature]\nl_knee = 0.05\n')
    r = load_robot(path, profile=str(toml))
    assert r.name == "boxy" and r.description.source == "file"
    assert r.sole_size == (0.2, 0.09)  # the file's, not the geometry's
    assert r.description.fields["sole_size"] == "file biped.toml"
    assert r.model.armature[r.model.joints[r.model.getJointId("l_knee")].idx_v] == 0.05
    sc = build_scene(r)
    assert sc.model.dof_armature[sc.dof_adr[r.joint_names.index("l_knee")]] == 0.05
    bad = tmp_path / "bad.toml"
    bad.write_text('sole_sise = [0.2, 0.1]\n')
    with pytest.raises(UnknownNameError, match="sole_size"):
        load_robot(path, profile=str(bad))
    with pytest.raises(ConfigError, match="TOML"):
        load_robot(path, profile=str(tmp_path / "box_biped.urdf"))


# ---------------------------------------------------------------------- model clean-up
def test_zero_inertias_bounded_in_pinocchio_and_mujoco(robots):
    """iCub's URDF has bodies of zero rotational inertia: bounded, the mass matrix well conditioned,
    MuJoCo's equal to pinocchio's."""
    files = robot_files("icub")
    raw = pin.buildModelFromUrdf(files.urdf, pin.JointModelFreeFlyer())
    r = robots("icub")
    kinds = {c.kind: c.count for c in r.description.changes}
    assert kinds["inertia bounded"] == len(r.description.edits.inertias) > 0
    for j in range(1, r.model.njoints):
        lam = np.linalg.eigvalsh(r.model.inertias[j].inertia)
        assert r.model.inertias[j].mass > 0 and lam[0] > 0 and lam[0] + lam[1] >= lam[2] * (1 - 1e-9)
    q = r.q_nominal
    A_raw = pin.crba(raw, raw.createData(), q)
    A_raw = np.triu(A_raw) + np.triu(A_raw, 1).T
    r.update(q, np.zeros(r.nv))
    assert np.linalg.cond(A_raw) > 1e12 and np.linalg.cond(r.A) < 1e7
    sim = Simulator(build_scene(r))
    assert mass_matrix_gap(r, sim) < 1e-9
    assert float(sim.model.body_mass.sum()) == pytest.approx(r.mass, rel=1e-12)


def test_motorless_joints_locked_in_pinocchio_and_mujoco(robots):
    """Romeo's 24 hand joints have no effort limit: locked in both models (and their mimic constraints go)."""
    r = robots("romeo")
    files = robot_files("romeo")
    raw = pin.buildModelFromUrdf(files.urdf, pin.JointModelFreeFlyer())
    locked = r.description.edits.locked
    assert len(locked) == 24 and {c.kind: c.count for c in r.description.changes}["joints locked"] == 24
    assert r.nv == raw.nv - 24 and not set(locked) & set(r.joint_names)
    assert np.all(r.tau_max > 0)
    sc = build_scene(r)
    mj_joints = {sc.model.joint(i).name for i in range(sc.model.njnt)} - {"root"}
    assert mj_joints == set(r.joint_names)
    assert sc.model.nv == r.nv
    assert mass_matrix_gap(r, Simulator(sc)) < 1e-9
    assert r.mass == pytest.approx(float(pin.computeTotalMass(raw)), abs=24 * 0.011)  # + the bounded fingers


def test_talos_legs_is_example_robot_data_s(robots):
    """talos_legs as example-robot-data builds it: its joints, placements and limits, each kept
    joint with Talos's own body inertia (example-robot-data's loader adds the sole links' 0.01 kg
    a second time, by re-adding their frames with their inertia: not copied)."""
    import example_robot_data as erd

    ref = erd.load("talos_legs").model
    r, talos = robots("talos_legs"), robots("talos")
    assert (r.nq, r.nv) == (ref.nq, ref.nv)
    assert list(r.model.names) == list(ref.names)
    for j in range(1, ref.njoints):
        assert r.model.jointPlacements[j].isApprox(ref.jointPlacements[j])
        assert r.model.inertias[j].isApprox(talos.model.inertias[j])
    np.testing.assert_array_equal(r.model.effortLimit[6:], ref.effortLimit[6:])
    np.testing.assert_array_equal(r.model.armature, ref.armature)
    double = sum(f.inertia.mass for f in ref.frames if f.parentJoint > 1)  # the fixed links, re-added
    assert r.mass == pytest.approx(float(pin.computeTotalMass(ref)) - double, rel=1e-12)
    assert {c.kind for c in r.description.changes} >= {"joints dropped", "rotor inertia"}
    sim = Simulator(build_scene(r))
    assert mass_matrix_gap(r, sim) < 1e-9
    assert float(sim.model.body_mass.sum()) == pytest.approx(r.mass, rel=1e-12)


def test_rotor_inertia_from_the_srdf_and_the_profile(robots):
    import example_robot_data as erd

    r = robots("talos")
    np.testing.assert_allclose(r.model.armature, erd.load("talos").model.armature, atol=0)
    files = robot_files("talos")
    prof = replace(profile_for("talos"), armature={"leg_left_4_joint": 0.5})
    r2 = from_urdf(files.urdf, files.srdf, prof, package_dirs=files.package_dirs)
    iv = r2.model.joints[r2.model.getJointId("leg_left_4_joint")].idx_v
    assert r2.model.armature[iv] == 0.5
    sc = build_scene(r2)
    assert sc.model.dof_armature[sc.dof_adr[r2.joint_names.index("leg_left_4_joint")]] == 0.5


def _dae_vertices(path: str) -> np.ndarray:
    root = ET.parse(path).getroot()
    ns = root.tag.split("}")[0] + "}"
    arr = next(a for a in root.iter(f"{ns}float_array") if "position" in (a.get("id") or ""))
    return np.array(arr.text.split(), float).reshape(-1, 3)


def test_meshes_mujoco_cannot_read_are_converted(robots):
    """iCub's COLLADA and simple_humanoid's ASCII STL meshes: converted to binary STL with the
    same vertices (the COLLADA file's own position array as the reference)."""
    icub = robots("icub")
    sc = build_scene(icub)
    assert len(sc.converted_meshes) == {c.kind: c.count for c in icub.description.changes}[
        "meshes converted for MuJoCo"]
    src = next(f for f in sc.converted_meshes if f.endswith("l_foot.dae"))
    out = next(m.file for m in sc._spec.meshes if os.path.basename(m.file).startswith("icub_simple_collision_l_foot-"))
    assert out.endswith(".stl") and out.startswith(mesh_cache_dir())
    with open(out, "rb") as fh:
        data = fh.read()
    n = int(np.frombuffer(data[80:84], "<u4")[0])
    rows = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([("f", "<f4", (12,)), ("a", "<u2")]))
    Vs = rows["f"][:, 3:].reshape(-1, 3)
    V = _dae_vertices(src)
    np.testing.assert_allclose(Vs.min(0), V.min(0), atol=1e-6)
    np.testing.assert_allclose(Vs.max(0), V.max(0), atol=1e-6)
    assert sc.model.nmesh >= len(sc.converted_meshes) and sc.model.mesh_vertnum.min() > 0
    sh = robots("simple_humanoid")
    sc = build_scene(sh)
    assert [os.path.basename(f) for f in sc.converted_meshes] == ["box.stl"]
    assert any(c.kind == "meshes converted for MuJoCo" for c in sh.description.changes)


def test_package_triple_slash_paths_resolve(robots):
    r = robots("talos_full")
    assert any(c.kind == "package:/// paths" for c in r.description.changes)
    sc = build_scene(r)
    assert all(os.path.isfile(m.file) for m in sc._spec.meshes)


def test_every_link_of_a_hand_is_its_contact_body(robots):
    """g1_with_hands: the fingers are moving bodies of the hand; their contacts are the hand's."""
    r = robots("g1_with_hands")
    sim = Simulator(build_scene(r))
    hand = r.hand("left")
    names = sim.contact_bodies(hand)
    assert sim.body_of(hand) == names[0]
    assert any("index" in n for n in names) and any("thumb" in n for n in names)
    assert not any("right" in n for n in names)
    assert sim.contact_bodies(r.foot("left")) == [sim.body_of(r.foot("left"))]


def test_each_kind_of_change_is_reported_once(caplog, monkeypatch):
    monkeypatch.setattr(desc_mod, "_reported", set())
    with caplog.at_level(logging.WARNING, logger="wbc.robots"):
        load_robot("icub")
        load_robot("icub")
    lines = [r.getMessage() for r in caplog.records if r.name == "wbc.robots"]
    assert sum("inertia bounded" in m for m in lines) == 1
    assert sum("meshes converted" in m for m in lines) == 1
    assert all(m.startswith("robot icub: ") for m in lines)


# ---------------------------------------------------------------------- the command line
def test_list_robots_says_how_each_is_described(capsys):
    assert main(["list", "robots"]) == 0
    out = capsys.readouterr().out
    for name in EXAMPLE_HUMANOIDS:
        assert f"  {name} " in out
    assert "derived from the model" in out and "joints locked 24" in out
    no_stance = [line.split()[0] for line in out.splitlines() if "no flat-soled stance" in line]
    assert no_stance == list(NO_STANCE)


@pytest.mark.parametrize("args, needle", [
    (["run", "stand", "--robot", "tallos"], "did you mean 'talos'"),
    (["run", "stand", "--robot", "talos", "--srdf", "x.srdf"], "--srdf goes with a URDF path"),
    (["run", "stand", "--robot", "nope/robot.urdf"], "URDF file not found"),
    (["run", "stand", "--robot", "talos", "--profile", "nope.toml"], "profile file not found"),
    (["bench", "--robots", "tallos", "--tasks", "stand"], "did you mean 'talos'"),
    (["list", "robot"], "did you mean 'robots'"),
])
def test_bad_robots_are_one_line_errors(capsys, args, needle):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_the_supported_list_covers_issue_16():
    assert set(EXAMPLE_HUMANOIDS) <= set(HUMANOIDS)


def test_the_harness_runs_a_user_urdf(tmp_path, capsys):
    """`wbc run` on a URDF path: the box biped stands; `wbc bench` names its cells by the file."""
    import json

    from wbc.matrix import BenchConfig, build_matrix

    path = write_biped(str(tmp_path))
    assert main(["run", "stand", "--robot", path, "--controller", "qp", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == path and out["success"] and out["metrics"]["duration_s"] == pytest.approx(0.5)
    cells = build_matrix(BenchConfig(tasks=["stand"], controllers=["qp"], robots=[path, "icub"]))
    assert {c.robot for c in cells} == {path, "icub"}
    assert all("/" not in c.slug for c in cells) and any("box_biped" in c.slug for c in cells)


def test_a_frame_on_a_hand_takes_the_hands_contact_bodies(robots):
    """talos_full: the gripper's fingertip links move; a contact frame fixed on the hand (the
    profile's fingertips frame, wipe_window's) counts their touches as its own, as the hand frame
    does (it used to count only its own body, so the fingertips on the window read as a foreign
    touch). A frame on another body keeps its own body."""
    r = robots("talos_full")
    sim = Simulator(build_scene(r, frames=["gripper_right_fingertips"]))
    hand, tip = r.hand("right"), "gripper_right_fingertips"
    assert sim.body_of(tip) == sim.body_of(hand)
    names = sim.contact_bodies(tip)
    assert names == sim.contact_bodies(hand) and len(names) > 1
    assert any("fingertip" in n for n in names)
    assert sim.contact_bodies(r.profile.torso) == [sim.body_of(r.profile.torso)]
