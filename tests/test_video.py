"""Video, pictures and the scene's looks: the mp4 and gif writers, the OpenGL choice, the output
checks before a run, filmstrips, and a dressed scene that simulates exactly as an undressed one."""

import os
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

import wbc.sim.scene as scene_mod
from wbc.errors import ConfigError
from wbc.robot import load_robot
from wbc.sim import Simulator, build_scene
from wbc.sim.appearance import FLOOR_MATERIAL, MAX_IMAGE
from wbc.sim.filmstrip import Frame, KeyFrames, compose, key_times
from wbc.sim.video import HEIGHT, WIDTH, OffscreenRenderer, VideoRecorder, gl_backend

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="offscreen rendering is tested with EGL")


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


@pytest.fixture(scope="module")
def standing(talos):
    """A simulator at Talos's nominal posture, forward-computed (nothing stepped)."""
    sim = Simulator(talos)
    sim.reset(talos.q_nominal, np.zeros(talos.nv))
    mujoco.mj_forward(sim.model, sim.data)
    return sim


def _play(hook, sim, n: int, dt: float) -> None:
    """Call ``hook`` as the runner does, n steps of dt [s], the robot held still (nothing integrated)."""
    for i in range(n):
        sim.data.time = i * dt
        hook(i, i * dt, sim, None)


def test_gl_backend_is_egl_without_a_display(monkeypatch):
    for var in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(var, raising=False)
    assert gl_backend() == "egl"
    monkeypatch.setenv("DISPLAY", ":0")
    assert gl_backend() == "glfw"
    monkeypatch.setenv("MUJOCO_GL", "OSMesa ")
    assert gl_backend() == "osmesa"


def test_an_unknown_gl_backend_is_a_config_error(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "vulkan")
    with pytest.raises(ConfigError, match="egl, osmesa, glfw"):
        OffscreenRenderer(64, 48)


def test_rendered_image_shows_sky_floor_and_robot(standing):
    r = OffscreenRenderer()
    img = r.render(standing.model, standing.data)
    r.close()
    assert img.shape == (HEIGHT, WIDTH, 3) == (480, 640, 3) and img.dtype == np.uint8
    top = img[:40].reshape(-1, 3).astype(float).mean(axis=0)
    assert top[2] > top[0] + 40, f"the sky above the horizon is blue, got mean RGB {top}"
    floor = img[HEIGHT // 2:, : WIDTH // 4].reshape(-1, 3).astype(float)  # left of the robot and its shadow
    # the checker floor: greys (R ≈ G ≈ B) of two shades, not one flat colour
    assert np.all(np.abs(floor.mean(axis=0) - floor.mean()) < 12)
    assert floor.mean(axis=1).std() > 8, "the floor has no texture"
    assert floor.mean(axis=1).min() > 90
    # the robot (its dark links) is in the middle of the picture, and nowhere else
    dark = img.astype(float).mean(axis=2) < 60
    assert dark[HEIGHT // 4: 3 * HEIGHT // 4, WIDTH // 3: 2 * WIDTH // 3].mean() > 0.05
    assert not dark[:, : WIDTH // 4].any() and not dark[:, -WIDTH // 4:].any()


def test_image_larger_than_the_offscreen_buffer_is_refused(standing):
    r = OffscreenRenderer(MAX_IMAGE[0] + 2, 64)
    with pytest.raises(ConfigError, match="offscreen buffer"):
        r.render(standing.model, standing.data)
    r.close()


def test_mp4_writer_writes_what_was_rendered(standing, tmp_path):
    path = str(tmp_path / "stand.mp4")
    rec = VideoRecorder(path, fps=25.0)
    _play(rec, standing, n=200, dt=0.001)  # 0.2 s at 25 fps: frames at 0, 0.04, ..., 0.16 s
    assert len(rec.frames) == 5
    first = rec.frames[0].astype(float)
    rec.close()
    frames = _read_ffmpeg(path)
    assert frames.shape == (5, HEIGHT, WIDTH, 3)
    # H.264 is lossy: the decoded picture is the rendered one within a few grey levels
    assert np.abs(frames[0].astype(float) - first).mean() < 4.0
    meta = _ffmpeg_meta(path)
    assert meta["fps"] == pytest.approx(25.0)
    assert meta["codec"].startswith("h264")


def _read_ffmpeg(path: str) -> np.ndarray:
    import imageio.v2 as iio

    with iio.get_reader(path, format="ffmpeg") as rd:
        return np.stack(list(rd.iter_data()))


def _ffmpeg_meta(path: str) -> dict:
    import imageio.v2 as iio

    with iio.get_reader(path, format="ffmpeg") as rd:
        return rd.get_meta_data()


def test_gif_writer(standing, tmp_path):
    from PIL import Image

    path = str(tmp_path / "stand.gif")
    rec = VideoRecorder(path, fps=50.0, width=160, height=120)
    _play(rec, standing, n=60, dt=0.001)  # frames at 0, 0.02, 0.04 s
    assert len(rec.frames) == 3
    rec.close()
    with Image.open(path) as im:
        assert im.size == (160, 120)
        total = 0
        for k in range(im.n_frames):  # Pillow merges identical frames, adding their durations
            im.seek(k)
            total += im.info["duration"]
    assert total == 60


@pytest.mark.parametrize("name, match", [
    ("no_such_folder/run.mp4", "does not exist"),
    ("run.avi", r"\.gif, \.mp4"),
])
def test_bad_video_path_fails_at_construction(tmp_path, name, match):
    with pytest.raises(ConfigError, match=match):
        VideoRecorder(str(tmp_path / name))


def test_mp4_needs_even_sizes_and_its_writer(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="even width"):
        VideoRecorder(str(tmp_path / "a.mp4"), width=641)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    with pytest.raises(ConfigError, match=r'pip install "imageio\[ffmpeg\]"'):
        VideoRecorder(str(tmp_path / "a.mp4"))


def test_cli_checks_the_video_path_before_it_simulates(tmp_path):
    env = dict(os.environ)
    env.pop("DISPLAY", None)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "wbc.cli", "run", "stand", "--video", str(tmp_path / "nope" / "a.mp4")],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2
    assert "does not exist" in p.stderr and "nope" in p.stderr
    assert "SUCCESS" not in p.stdout and "FAILURE" not in p.stdout  # no run happened
    assert time.perf_counter() - t0 < 120


def test_key_frames_and_filmstrip(standing, tmp_path):
    from PIL import Image

    hook = KeyFrames(key_times(0.1, 3), width=96, height=72)
    _play(hook, standing, n=70, dt=0.001)  # the run "ends" at 0.069 s, before the last key time 0.1 s
    frames = hook.close()
    assert [round(f.t, 3) for f in frames] == [0.0, 0.05, 0.069]
    assert [f.last for f in frames] == [False, False, True]
    full = KeyFrames(key_times(0.1, 3), width=96, height=72)
    _play(full, standing, n=100, dt=0.001)  # to 0.099 s: one step short of 0.1 s is the end, not a stop
    assert [(round(f.t, 3), f.last) for f in full.close()] == [(0.0, False), (0.05, False), (0.099, False)]
    path = compose([("analytic\nsuccess", frames), ("qp", frames[:2])], str(tmp_path / "strip.png"), title="t")
    with Image.open(path) as im:
        sheet = np.asarray(im.convert("RGB"))
    assert sheet.shape == (34 + 2 * (72 + 4), 150 + 3 * (96 + 4), 3)
    # each cell holds its frame (below the time stamp in its top-left corner)
    cell = sheet[34 + 30: 34 + 72, 150 + 100: 150 + 100 + 96]
    assert np.array_equal(cell, frames[1].image[30:])
    assert np.all(sheet[34 + 76 + 30:34 + 76 + 72, 150 + 200: 150 + 296] == 255)  # the short row's empty cell
    with pytest.raises(ConfigError, match="png"):
        compose([("a", frames)], str(tmp_path / "strip.jpg"))
    with pytest.raises(ConfigError, match="differ in size"):
        compose([("a", [frames[0], Frame(np.zeros((10, 10, 3), np.uint8), 1.0)])], str(tmp_path / "b.png"))
    with pytest.raises(ConfigError, match="at least 2"):
        key_times(1.0, 1)


def test_looks_leave_the_physics_bit_identical(talos, monkeypatch):
    """The dressed scene (sky, floor material, lights) steps exactly as one without any of it."""
    dressed = build_scene(talos)
    monkeypatch.setattr(scene_mod, "dress", lambda spec, root=None: None)
    bare = build_scene(talos)
    gid = mujoco.mj_name2id(dressed.model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert dressed.model.geom_matid[gid] == mujoco.mj_name2id(dressed.model, mujoco.mjtObj.mjOBJ_MATERIAL,
                                                                FLOOR_MATERIAL) >= 0
    assert dressed.model.ntex == 2 and dressed.model.nlight == bare.model.nlight + 2
    assert dressed.model.ngeom == bare.model.ngeom and dressed.model.nbody == bare.model.nbody
    rng = np.random.default_rng(3)
    tau = rng.normal(scale=20.0, size=(300, talos.na))
    runs = []
    for sc in (dressed, bare):
        m = sc.model
        d = mujoco.MjData(m)
        d.qpos[:] = sc.q_pin_to_mj(talos.q_nominal)
        traj = []
        for k in range(300):
            d.ctrl[:] = tau[k]
            mujoco.mj_step(m, d)
            traj.append(np.concatenate([d.qpos, d.qvel, d.efc_force[: d.nefc].sum(keepdims=True)]))
        runs.append(np.array(traj))
    assert np.array_equal(runs[0], runs[1])
