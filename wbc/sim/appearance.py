"""How a scene looks: sky, textured floor, lights, offscreen buffer. Nothing here is physics.

:func:`dress` adds to a scene's ``mujoco.MjSpec`` only assets and options that MuJoCo's
renderer reads (textures, materials, lights, the ``visual`` block): contact, inertia,
friction and solver parameters are untouched, so a run is bit-identical with or without it
(tests/test_video.py compares a stand run's log with an undressed scene's).

- Sky: a vertical gradient skybox, pale blue overhead to near white at the horizon.
- Floor: a checker of 0.5 m squares in two greys (``texuniform``: the same whatever the plane's
  size) with a faint reflectance; its material is :data:`FLOOR_MATERIAL`, applied by
  :func:`wbc.sim.build_scene` to the ground plane.
- Lights: a key spot light high above and to the side, aimed at the robot's centre of mass
  wherever it walks or climbs, that casts shadows (a directional light's fixed shadow map
  leaves speckles on the floor once the robot has walked away from the origin); a soft
  directional fill light without shadows; a dimmed headlight (the side away from the key is
  not black).
- Robot: the URDF's collision meshes are what is drawn (MuJoCo drops its visual meshes); a
  light warm grey makes their shading readable against the floor.
- Offscreen buffer: :data:`MAX_IMAGE` (width, height) [px], the largest image a
  :class:`~wbc.sim.video.OffscreenRenderer` of the scene can render.
"""

from __future__ import annotations

import mujoco

FLOOR_MATERIAL = "wbc_floor"
MAX_IMAGE = (1920, 1080)
ROBOT_RGBA = (0.78, 0.76, 0.72, 1.0)
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's geom rgba when none is given


def dress(spec: mujoco.MjSpec, robot_root: mujoco.MjsBody | None = None) -> None:
    """Add the sky, the floor material, the lights and the visual options to ``spec``.

    Args:
        spec: the scene being built (before compilation).
        robot_root: the robot's root body; its geoms left at MuJoCo's default grey are given
            :data:`ROBOT_RGBA` (geoms with a colour of their own, such as the soles, keep it).
    """
    # the URDF's visual meshes were dropped when it was parsed; left on, the flag would drop the
    # textures and materials below at compile time too
    spec.compiler.discardvisual = False
    spec.add_texture(
        name="wbc_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.42, 0.62, 0.86], rgb2=[0.93, 0.95, 0.98], width=256, height=1536,
    )
    spec.add_texture(
        name="wbc_floor", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.74, 0.75, 0.77], rgb2=[0.56, 0.58, 0.61], mark=mujoco.mjtMark.mjMARK_EDGE,
        markrgb=[0.45, 0.47, 0.50], width=512, height=512,
    )
    mat = spec.add_material(name=FLOOR_MATERIAL, texrepeat=[1.0, 1.0], texuniform=True, reflectance=0.08)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "wbc_floor"

    wb = spec.worldbody
    key = wb.add_light(name="wbc_key", type=mujoco.mjtLightType.mjLIGHT_SPOT, pos=[3.0, -3.0, 8.0],
                       dir=[-0.35, 0.35, -1.0], diffuse=[0.75, 0.75, 0.72], specular=[0.2, 0.2, 0.2],
                       ambient=[0.0, 0.0, 0.0], castshadow=True, cutoff=60.0, exponent=0.0)
    if robot_root is not None:  # aimed at the robot wherever it goes: its shadow map follows it
        key.mode = mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODYCOM
        key.targetbody = robot_root.name
    wb.add_light(name="wbc_fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[-3.0, 3.0, 4.0],
                 dir=[0.5, -0.5, -0.6], diffuse=[0.25, 0.26, 0.30], specular=[0.0, 0.0, 0.0],
                 ambient=[0.0, 0.0, 0.0], castshadow=False)

    vis = spec.visual
    vis.headlight.ambient = [0.25, 0.25, 0.25]
    vis.headlight.diffuse = [0.25, 0.25, 0.25]
    vis.headlight.specular = [0.05, 0.05, 0.05]
    vis.global_.offwidth, vis.global_.offheight = MAX_IMAGE
    vis.quality.shadowsize = 4096
    vis.quality.offsamples = 4
    vis.map.znear = 0.01
    vis.map.zfar = 60.0

    if robot_root is not None:
        stack = [robot_root]
        while stack:
            body = stack.pop()
            stack.extend(body.bodies)
            for g in body.geoms:
                if tuple(round(float(c), 6) for c in g.rgba) == _DEFAULT_RGBA:
                    g.rgba = list(ROBOT_RGBA)
