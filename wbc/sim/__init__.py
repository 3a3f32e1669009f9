"""The worlds the controllers are tested in: MuJoCo, and the robot model itself.

Both implement :class:`World` (:mod:`wbc.sim.world`), the protocol the closed loop talks to.
:class:`ModelWorld` integrates the model's rigid-contact dynamics and needs no MuJoCo; the
MuJoCo names below (:class:`Simulator`, :func:`build_scene`, ...) are imported on first use,
so that a model-world run never imports MuJoCo.

MuJoCo bridge:

The scene is built from the SAME URDF as the pinocchio model (:func:`build_scene`), the
:class:`Simulator` steps it with joint torques and reports state and contact wrenches in
pinocchio's conventions:

- ``q = [p_base, quat (x, y, z, w), joints]``, ``v = [v_base, ω_base (base frame), joint
  rates]``; MuJoCo stores (w, x, y, z) and the free joint's linear velocity in the world
  frame: ``v_mj = T v_pin`` with ``T = blkdiag(R, I3, P)`` (P: joints mapped by name).
- Torques and joint arrays in ``robot.joint_names`` order.
- Wrenches [f, m] applied by the environment ON the robot, at a frame's origin, in the
  frame's axes (or world axes for ``*_world``).

Choices, measured on Talos standing under joint PD + pinocchio's static feed-forward
(tests/test_sim.py::StandController), dt = 1 ms:

- integrator ``implicitfast``: implicitfast, Euler and RK4 all stand stably at 1 and 2 ms,
  pushed or not; RK4 costs ~3x per step (≈ 112 vs 35 µs) and leaves the contact data of
  its last stage, while implicitfast does one dynamics evaluation per step, so the contact
  forces read after a step are exactly those that acted in it.
- cone ``elliptic`` with ``impratio`` 10: the exact Coulomb cone ‖f_t‖ ≤ μ f_n that the
  controllers check. Sole creep over 4.5 s of standing: 1.2 µm (pyramidal 1.7 µm; with
  impratio 1: 8.5 / 11 µm; MuJoCo's default soft contacts: 16 µm); under a sustained 25 N
  horizontal push for 2.5 s: 18 µm (pyramidal 28 µm; impratio 1: 190 / 290 µm; adding
  ``noslip_iterations=10``: 0.8 µm). Sole penetration 0.03 mm.
- Newton solver, tolerance 1e-10, 100 iterations (warm-started, it takes 1 iteration per
  step when standing); stiff contacts (solref 5 ms, solimp 0.95-0.99).
- Cost (Talos standing, 8 contact points): ``mj_step`` ≈ 35-41 µs, :meth:`Simulator.step`
  adds ≈ 5 µs, :meth:`Simulator.state` ≈ 5 µs, the contact pass ≈ 20 µs once per step plus
  ≈ 5 µs per :meth:`Simulator.contact_wrench`.
"""

from importlib import import_module

from .props import Box, GeomDesc, Ladder, Prop, Wall
from .world import World

# name -> submodule, imported on first access (PEP 562): MuJoCo loads only when asked for
_LAZY = {
    "GROUND": "scene_spec", "Scene": "scene", "SolverSettings": "scene", "build_scene": "scene",
    "Simulator": "simulator", "ModelWorld": "model_world",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "GROUND",
    "Box",
    "GeomDesc",
    "Ladder",
    "ModelWorld",
    "Prop",
    "Scene",
    "Simulator",
    "SolverSettings",
    "Wall",
    "World",
    "build_scene",
]
