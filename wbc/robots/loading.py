"""Loading a robot: example-robot-data's humanoids by name, or a user's URDF by path.

:func:`from_urdf` builds the pinocchio model, makes it simulable (:mod:`wbc.robots.cleanup`),
describes it (a profile, a profile file, or derived from the model: :mod:`wbc.robots.derive`),
finds a standing posture when the description has none (:mod:`wbc.robots.posture`) and reports
each kind of model change once. :func:`load_robot` finds an example-robot-data robot's files and
builds its loader variant as example-robot-data does (:data:`VARIANTS`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, ModelError, UnknownNameError
from . import cleanup
from .derive import derive_profile
from .description import Description, ModelChange, ModelEdits, report
from .posture import standing_posture
from .profiles import FAMILY, PROFILES, REQUIRED, RobotProfile, complete, profile_for, read_profile_file

if TYPE_CHECKING:
    from ..robot import RobotModel

#: humanoids (and bipeds) of example-robot-data that wbc runs: name -> what is special about it
HUMANOIDS: dict[str, str] = {
    "talos": "PAL Talos (talos_reduced.urdf, grippers fixed), built-in profile",
    "talos_full": "Talos with its gripper joints (talos_full_v2.urdf), the talos profile",
    "talos_legs": "Talos's free-flyer and legs only, the rest dropped as example-robot-data does",
    "g1": "Unitree G1 29 DoF, built-in profile",
    "g1_with_hands": "G1 with its dexterous hands, the g1 profile",
    "icub": "IIT iCub (COLLADA meshes, zero inertias)",
    "icub_reduced": "iCub with fewer joints (icub_reduced.urdf)",
    "romeo": "Aldebaran Romeo (COLLADA meshes, 24 hand joints without motors), romeo.srdf",
    "simple_humanoid": "a simple humanoid (no foot geometry: soles from its SRDF; its URDF's leg limits exclude "
                       "its own half_sitting: the behaviours on feet refuse it)",
    "alexander": "Alexander, lower body only",
}

#: SRDFs of the robot's package that its example-robot-data loader does not name
EXTRA_SRDF: dict[str, str] = {"romeo": "romeo.srdf"}


@dataclass(frozen=True)
class Files:
    """Where a robot's files are: URDF, SRDF (or None), package dirs, free-flyer, reference posture."""

    urdf: str
    srdf: str | None
    package_dirs: list[str]
    floating: bool
    ref_posture: str | None


def available_robots() -> list[str]:
    """Names of every robot of example-robot-data."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def is_urdf_path(name: str) -> bool:
    """Whether ``name`` names a URDF file rather than an example-robot-data robot."""
    return name.endswith(".urdf") or os.sep in name


def check_robot(name: str, srdf: str | None = None, profile: str | None = None) -> None:
    """Refuse, before anything loads, a robot that is neither an example-robot-data name nor an
    existing URDF file, an SRDF or profile file that does not exist, or an SRDF with a robot name."""
    if not isinstance(name, str):
        raise ConfigError(f"robot must be a name or a URDF path, got {name!r}")
    if is_urdf_path(name):
        if not os.path.isfile(name):
            raise ConfigError(f"URDF file not found: {name}")
    else:
        robot_files(name)
        if srdf is not None:
            raise ConfigError(f"--srdf goes with a URDF path; robot {name!r} has its own SRDF")
    if srdf is not None and not os.path.isfile(srdf):
        raise ConfigError(f"SRDF file not found: {srdf}")
    if profile not in (None, "derived") and not os.path.isfile(profile):  # type: ignore[arg-type]
        raise ConfigError(f"profile file not found: {profile}")


def robot_files(name: str) -> Files:
    """The files of example-robot-data robot ``name``."""
    from example_robot_data.robots_loader import ROBOTS, getModelPath

    if not isinstance(name, str) or name not in ROBOTS:
        raise UnknownNameError("robot", str(name), ROBOTS, hint=f"Humanoids wbc runs: {', '.join(HUMANOIDS)}; "
                               "or give the path of a URDF file.")
    L = ROBOTS[name]
    if not L.urdf_filename:
        raise ModelError(f"robot {name!r} has no URDF in example-robot-data (SDF only)")
    rel = os.path.join(L.path, L.urdf_subpath, L.urdf_filename)
    model_path = getModelPath(rel)
    srdf = None
    srdf_name = L.srdf_filename or EXTRA_SRDF.get(name)
    if srdf_name:
        srdf = os.path.join(model_path, L.path, L.srdf_subpath, srdf_name)
    return Files(os.path.join(model_path, rel), srdf, [os.path.join(model_path, "../..")], bool(L.free_flyer),
                 L.ref_posture if srdf else None)


@dataclass(frozen=True)
class Variant:
    """How a loader variant of example-robot-data is built from its URDF (:func:`from_urdf`).

    Attributes:
        name: the robot's name (default: the profile's, else the URDF's).
        keep: ``keep(model) -> set of joint ids``: a model of those joints only (a legs-only variant).
        ref_posture: the SRDF group state a derived posture starts from.
        family: the name of the family whose profile the variant shares: the profile's fields
            naming frames the variant lacks are derived instead (otherwise such a field is an error).
    """

    name: str | None = None
    keep: Callable[[pin.Model], set[int]] | None = None
    ref_posture: str | None = None
    family: str | None = None

    def __post_init__(self) -> None:
        if self.family is not None and self.family not in PROFILES:
            raise UnknownNameError("robot family", self.family, PROFILES)


def _legs_of(profile: RobotProfile | None):
    """The ``keep`` rule of a legs-only variant: the joints supporting the profile's feet."""
    def keep(model: pin.Model) -> set[int]:
        assert profile is not None
        return {model.frames[model.getFrameId(f)].parentJoint for f in profile.feet.values()}
    return keep


def load_robot(name: str = "talos", *, compiled_frames: bool | None = None, profile: Any = None,
               srdf: str | None = None) -> RobotModel:
    """Load robot ``name`` of example-robot-data (or the URDF at path ``name``).

    ``profile``: None (the robot's built-in or family profile, else derived from the model),
    ``"derived"`` (derived even when there is a built-in one), a :class:`RobotProfile`, or the
    path of a TOML profile file. ``srdf``: an SRDF for a URDF path. ``compiled_frames``: the frame
    path (None: compiled where the model allows it; see :class:`RobotModel`).
    """
    if isinstance(name, str) and is_urdf_path(name):
        return from_urdf(name, srdf, profile, compiled_frames=compiled_frames)
    files = robot_files(name)
    given = profile if profile is not None else (profile_for(name) or "derived")
    shared = profile is None and name not in PROFILES and profile_for(name) is not None
    variant = Variant(name=name, keep=_legs_of(profile_for(name)) if name == "talos_legs" else None,
                      ref_posture=files.ref_posture, family=FAMILY[name] if shared else None)
    return from_urdf(files.urdf, files.srdf, given, package_dirs=files.package_dirs, floating=files.floating,
                     compiled_frames=compiled_frames, variant=variant)


def _profile_fields(p: RobotProfile) -> dict[str, Any]:
    return {f.name: getattr(p, f.name) for f in fields(RobotProfile)}


def _fitting(model: pin.Model, over: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The overrides whose frames the model has (with their extra frames); the names of the others."""
    extra = tuple(f for f in over.get("extra_frames", ()) if model.existFrame(f.parent))
    known = {f.name for f in model.frames} | {f.name for f in extra}
    out = dict(over)
    if "extra_frames" in over:
        out["extra_frames"] = extra
    dropped: list[str] = []
    for key in ("feet", "hands"):
        if key in out and not all(f in known for f in out[key].values()):
            dropped.append(key)
            del out[key]
    if "torso" in out and out["torso"] not in known:
        dropped.append("torso")
        del out["torso"]
    if "feet" not in out and "sole_size" in out:
        del out["sole_size"]  # the size of soles the model does not have
        dropped.append("sole_size")
    for key in ("nominal", "armature"):
        if key in out:
            out[key] = {j: a for j, a in out[key].items() if model.existJointName(j)}
    return out, dropped


def _reference_posture(model: pin.Model, srdf_path: str | None, name: str | None) -> np.ndarray | None:
    """The SRDF's group state ``name`` (nq,), or None (none, or one beyond the joint limits)."""
    if not (srdf_path and name):
        return None
    try:
        pin.loadReferenceConfigurations(model, srdf_path, False)
    except Exception:  # an SRDF pinocchio cannot read the states of
        return None
    if not model.referenceConfigurations.__contains__(name):
        return None
    q = np.array(model.referenceConfigurations[name])
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    if np.any(q[7:] < lo - 1e-6) or np.any(q[7:] > hi + 1e-6):
        return None  # a posture beyond the joint limits (the simulator's hard stops) is no reference
    return q


def from_urdf(
    urdf_path: str,
    srdf_path: str | None = None,
    profile: Any = None,
    *,
    package_dirs: list[str] | None = None,
    floating: bool = True,
    q_nominal: np.ndarray | None = None,
    compiled_frames: bool | None = None,
    variant: Variant | None = None,
) -> RobotModel:
    """Load a URDF (with an optional SRDF) as a RobotModel, made simulable and described.

    Args:
        urdf_path, srdf_path: the files; meshes are looked for in ``package_dirs`` (default: the
            folders above the URDF's, so that ``package://<pkg>/...`` next to it resolves).
        profile: a :class:`RobotProfile`, the path of a TOML profile file (partial: the rest is
            derived), ``"derived"`` (from the model, an error if it cannot be), ``"none"`` (no
            profile: a bare model) or None (derived when the robot is floating, bare when that
            fails, with the reason in ``robot.description.notes``).
        floating: add a free-flyer root joint: the paper's six virtual joints.
        q_nominal: (nq,) nominal posture (default: the profile's, or a standing posture by IK).
        compiled_frames: the frame path (None: compiled where the model allows it, True: compiled,
            False: pinocchio's; :class:`RobotModel`).
        variant: how a loader variant is built (:class:`Variant`: its name, the joints it keeps,
            its reference posture, the family whose profile it shares).
    """
    from ..robot import RobotModel

    variant = variant or Variant()
    package_dirs = _checked_paths(urdf_path, srdf_path, package_dirs)
    full = _parse_urdf(urdf_path, floating)
    given = _given(profile, variant)
    model, changes, edits = _simulable(full, urdf_path, srdf_path, package_dirs, given.fields, variant, floating)
    prof, source, how, notes = _describe(model, full, urdf_path, srdf_path, package_dirs, profile, given, variant,
                                         floating)
    derive_posture = prof is not None and floating and q_nominal is None and not (
        "nominal" in given.fields or "srdf_posture" in given.fields)
    desc = Description(source=source, fields=how, changes=tuple(changes), edits=edits, notes=tuple(notes))
    robot = RobotModel(model, prof, urdf_path=urdf_path, srdf_path=srdf_path, package_dirs=package_dirs,
                       q_nominal=q_nominal, compiled_frames=False, description=desc)
    robot.name = variant.name or robot.name
    if derive_posture:
        _derive_posture(robot, srdf_path)
    report(robot.name, changes)
    if compiled_frames or (compiled_frames is None and robot.compiled_frames_supported):
        robot.use_compiled_frames(True)
    return robot


def _checked_paths(urdf_path: str, srdf_path: str | None, package_dirs: list[str] | None) -> list[str]:
    """Refuse missing files; the package dirs (default: the URDF's folder and the two above it)."""
    if not os.path.exists(urdf_path):
        raise ModelError(f"URDF file not found: {urdf_path}")
    if srdf_path is not None and not os.path.exists(srdf_path):
        raise ModelError(f"SRDF file not found: {srdf_path}")
    if package_dirs is not None:
        return package_dirs
    here = os.path.dirname(os.path.abspath(urdf_path))
    return [here, os.path.dirname(here), os.path.dirname(os.path.dirname(here))]


def _parse_urdf(urdf_path: str, floating: bool) -> pin.Model:
    """pinocchio's model of the URDF (with a free-flyer root when ``floating``)."""
    try:
        if floating:
            return pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        return pin.buildModelFromUrdf(urdf_path)
    except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
        raise ModelError(f"pinocchio cannot parse {urdf_path}: {exc}") from exc


@dataclass(frozen=True)
class _Given:
    """What the caller's profile gives: its fields, ``source`` (profile, file, derived) and the
    ``label`` that says where a field came from."""

    fields: dict[str, Any]
    source: str
    label: str


def _given(profile: Any, variant: Variant) -> _Given:
    """The fields a profile argument of :func:`from_urdf` gives (none for derived/none)."""
    if isinstance(profile, RobotProfile):
        label = f"family profile {variant.family}" if variant.family is not None else f"profile {profile.name}"
        return _Given(_profile_fields(profile), "profile", label)
    if isinstance(profile, str) and profile not in ("derived", "none"):
        return _Given(read_profile_file(profile), "file", f"file {os.path.basename(profile)}")
    if profile not in (None, "derived", "none"):
        raise ConfigError("profile must be a RobotProfile, a TOML file path, 'derived', 'none' or None; "
                          f"got {profile!r}")
    return _Given({}, "derived", "derived")


def _simulable(full: pin.Model, urdf_path: str, srdf_path: str | None, package_dirs: list[str],
               over: dict[str, Any], variant: Variant, floating: bool) -> tuple[pin.Model, list[ModelChange],
                                                                                 ModelEdits]:
    """The model made simulable (:mod:`wbc.robots.cleanup`): the variant's joints kept, rotor
    inertias, bounded inertias and motorless joints locked (floating robots), meshes MuJoCo
    cannot read, finite free-flyer limits; with the changes made and the edits MuJoCo repeats."""
    model = full
    changes: list[ModelChange] = []
    dropped: tuple[str, ...] = ()
    if variant.keep is not None:
        model, ch, dropped = cleanup.keep_joints(model, variant.keep(model))
        changes += [ch] if ch else []
    changes += cleanup.rotor_inertia(model, srdf_path, {j: a for j, a in over.get("armature", {}).items()
                                                        if model.existJointName(j)})
    inertia_change, inertias = cleanup.bound_inertias(model) if floating else (None, {})
    changes += [inertia_change] if inertia_change else []
    model, lock_change, locked = cleanup.lock_effortless(model) if floating else (model, None, {})
    changes += [lock_change] if lock_change else []
    changes += cleanup.mesh_changes(urdf_path, package_dirs)
    if floating:
        # the free-flyer has infinite limits in pinocchio's default; keep them finite
        ub, lb = model.upperPositionLimit.copy(), model.lowerPositionLimit.copy()
        ub[:7], lb[:7] = 1e3, -1e3
        model.upperPositionLimit, model.lowerPositionLimit = ub, lb
    return model, changes, ModelEdits(dropped=dropped, locked=locked, inertias=inertias)


def _describe(model: pin.Model, full: pin.Model, urdf_path: str, srdf_path: str | None, package_dirs: list[str],
              profile: Any, given: _Given, variant: Variant, floating: bool) -> tuple[
                  RobotProfile | None, str, dict[str, str], list[str]]:
    """(profile or None, source, field -> where it came from, notes): the given fields when they
    are complete, otherwise those over a profile derived from the model (:func:`_derived`)."""
    notes: list[str] = []
    over, unfit = _fitting(model, given.fields) if variant.family is not None else (given.fields, [])
    if unfit:
        notes.append(f"{given.label}: {', '.join(unfit)} name frames this model lacks: derived instead")
    name = variant.name or model.name
    prof: RobotProfile | None = None
    how: dict[str, str] = {}
    source = given.source
    if profile == "none" or (not floating and not complete(over)):
        source = "none"
    elif complete(over):
        prof = RobotProfile(**{"name": name, **over})
        how = {k: given.label for k in over}
    else:
        prof, how, more = _derived(model, full, urdf_path, srdf_path, package_dirs, over, given, variant,
                                   strict=profile == "derived" or source == "file")
        notes += more
        source = "none" if prof is None else (source if source == "file" else ("profile" if over else "derived"))
    if prof is not None and srdf_path is not None and "sole_size" in over:
        notes += _srdf_size_disagrees(srdf_path, prof, given.label)
    if prof is not None and "srdf_posture" not in over and variant.ref_posture and srdf_path:
        prof = replace(prof, srdf_posture=variant.ref_posture)
    return prof, source, how, notes


def _derived(model: pin.Model, full: pin.Model, urdf_path: str, srdf_path: str | None, package_dirs: list[str],
             over: dict[str, Any], given: _Given, variant: Variant, strict: bool) -> tuple[
                 RobotProfile | None, dict[str, str], list[str]]:
    """A profile derived from the model (:func:`~wbc.robots.derive.derive_profile`, with the full
    model's collision geometry) under the given fields ``over``; (None, {}, [why]) when it
    cannot be derived, unless ``strict`` (then the ModelError goes up)."""
    notes: list[str] = []
    try:
        geom = pin.buildGeomFromUrdf(full, urdf_path, pin.GeometryType.COLLISION, package_dirs=package_dirs)
    except Exception as exc:  # a mesh that cannot be read: derive without geometry
        geom = None
        notes.append(f"collision geometry not loaded ({exc}); soles from the SRDF")
    q_ref = _reference_posture(model, srdf_path, variant.ref_posture)
    try:
        derived, how, dnotes = derive_profile(variant.name or model.name, model, geom, srdf_path, full, q_ref)
    except ModelError as exc:
        if strict:
            raise
        return None, {}, notes + [f"not described: {exc}"]
    fields_given = dict(over)
    if "extra_frames" in fields_given:  # both: the derived sole frames and the given ones
        fields_given["extra_frames"] = tuple(derived.extra_frames) + tuple(fields_given["extra_frames"])
    prof = replace(derived, **{k: v for k, v in fields_given.items() if k != "name"},
                   name=variant.name or over.get("name") or model.name)
    how.update({k: given.label for k in fields_given})
    return prof, how, notes + dnotes


def _srdf_size_disagrees(srdf_path: str, prof: RobotProfile, label: str) -> list[str]:
    """A note when the SRDF's sole size is off the given profile's by more than 10 % (the
    profile's kept)."""
    from .derive import checked_srdf_size, srdf_sole_size

    srdf = srdf_sole_size(srdf_path)
    if srdf is None:
        return []
    checked, note = checked_srdf_size(srdf, prof.sole_size)
    if checked is None or max(abs(a - b) / b for a, b in zip(checked, prof.sole_size, strict=True)) > 0.1:
        return [f"{note}; the {label} size {prof.sole_size} kept"]
    return []


def _derive_posture(robot: RobotModel, srdf_path: str | None) -> None:
    """Give ``robot`` (described, without a nominal posture) a standing posture by the stance IK
    (:func:`~wbc.robots.posture.standing_posture`, from the SRDF's reference posture when it has
    one), noted in its description; a robot that has no stance within its joint limits gets
    the reason in ``description.stance``."""
    prof = robot.profile
    assert prof is not None
    q_start = _reference_posture(robot.model, srdf_path, prof.srdf_posture)
    q, pnotes, stance = standing_posture(robot, q_start)
    robot.set_nominal(q)
    desc = robot.description
    desc.fields["nominal"] = "stance IK from " + (f"the SRDF's {prof.srdf_posture}"
                                                  if q_start is not None and "instead" not in pnotes[0]
                                                  else "the neutral posture, knees bent, arms out")
    robot.description = replace(desc, notes=desc.notes + tuple(pnotes), stance=stance)


def describe_robots(names=None) -> list[tuple[str, str, str]]:
    """(name, how it is described, what its model needed and whether it cannot stand) for each
    robot of ``names`` (default: :data:`HUMANOIDS`), loading each; a robot that fails to load
    says why."""
    out = []
    for n in names or HUMANOIDS:
        try:
            r = load_robot(n)
        except Exception as exc:  # a robot that cannot be loaded: its row says why
            out.append((n, "fails to load", f"{type(exc).__name__}: {exc}"))
            continue
        d = r.description
        how = {"profile": "profile", "file": "profile file", "derived": "derived from the model",
               "none": "not described"}[d.source]
        if d.source == "profile" and any("derived" in n_ for n_ in d.notes):
            how += " + derived"
        needed = ", ".join(f"{c.kind} {c.count}" for c in d.changes) or "-"
        out.append((n, how, needed + ("; no flat-soled stance within its joint limits" if d.stance else "")))
    return out


__all__ = ["HUMANOIDS", "REQUIRED", "Variant", "available_robots", "check_robot", "describe_robots", "from_urdf",
           "load_robot", "robot_files"]
