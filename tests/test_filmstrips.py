"""Filmstrips made by the sweep itself: key frames recorded per run, one PNG per behaviour in the
report, off with --no-filmstrips, and a rendering failure that fails no row and says so."""

import os
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from PIL import Image, ImageDraw, ImageFont

import wbc.sim.filmstrip as filmstrip
from wbc.bench import BenchConfig, run_bench
from wbc.cli import build_parser
from wbc.sim.filmstrip import FRAME_SIZE, load_frames, strip_label

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="offscreen rendering is tested with EGL")

CONTROLLERS = ["analytic", "qp"]


def _cfg(out, **kw) -> BenchConfig:
    return BenchConfig(**{"tasks": ["stand"], "controllers": CONTROLLERS, "conditions": ["nominal"],
                          "duration": 0.3, "out": str(out), "workers": 2, "progress": False, **kw})


@pytest.fixture(scope="module")
def filmed(tmp_path_factory):
    out = tmp_path_factory.mktemp("film")
    return out, run_bench(_cfg(out))


def _label_width(labels) -> int:
    """The label column compose draws: the widest label line + 16 px, at least 150 px."""
    big, small = ImageFont.load_default(size=20), ImageFont.load_default(size=15)
    draw = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    return max(150, max(draw.textbbox((0, 0), line, font=small if k else big)[2] + 16
                        for label in labels for k, line in enumerate(label.split("\n"))))


def test_a_sweep_records_key_frames_and_the_report_shows_one_filmstrip(filmed):
    out, rows = filmed
    assert len(rows) == 2 and all(r["success"] == "True" for r in rows)
    w, h = FRAME_SIZE
    for c in CONTROLLERS:
        frames = load_frames(os.path.join(out, "frames", f"stand__{c}__talos__nominal__s0.npz"))
        assert [round(f.t, 2) for f in frames] == pytest.approx([0.0, 0.06, 0.12, 0.18, 0.24, 0.3], abs=0.011)
        assert not any(f.last for f in frames)  # the run ended at its end, not early
        for f in frames:
            assert f.image.shape == (h, w, 3) and f.image.dtype == np.uint8
            assert f.image.std() > 10.0  # a scene, not a blank buffer
    png = os.path.join(out, "plots", "filmstrip_stand.png")
    img = np.asarray(Image.open(png).convert("RGB"))
    label_w = _label_width([strip_label(c, True, "") for c in CONTROLLERS])
    gap, title_h = 4, 34
    assert img.shape == (title_h + 2 * (h + gap), label_w + 6 * (w + gap), 3)
    for r in range(2):  # every cell of the grid holds a picture
        for c in range(6):
            y, x = title_h + r * (h + gap), label_w + c * (w + gap)
            cell = img[y + 30:y + h, x:x + w].astype(float)  # below the time stamp
            assert cell.std() > 10.0 and (cell < 250).mean() > 0.5
    report = open(os.path.join(out, "report.md")).read()
    assert "![filmstrip_stand.png](plots/filmstrip_stand.png)" in report
    assert "could not be rendered" not in report


def test_filmstrips_leave_the_settings_so_a_sweep_without_them_resumes(filmed, tmp_path):
    out, rows = filmed
    again = run_bench(_cfg(out, filmstrips=False))  # nothing to run: the rows' settings match
    assert [r["settings_id"] for r in again] == [r["settings_id"] for r in rows]
    assert [r["wall_time_s"] for r in again] == [r["wall_time_s"] for r in rows]
    plain = tmp_path / "plain"
    with ThreadPoolExecutor(1) as ex:
        fresh = run_bench(_cfg(plain, filmstrips=False, controllers=["analytic"]), executor=ex)
    assert fresh[0]["settings_id"] == next(r["settings_id"] for r in rows if r["controller"] == "analytic")
    assert not (plain / "frames").exists()
    assert not list((plain / "plots").glob("filmstrip_*"))
    assert "filmstrip_" not in (plain / "report.md").read_text()


def test_no_filmstrips_flag():
    p = build_parser()
    assert p.parse_args(["bench", "--no-filmstrips"]).filmstrips is False
    assert p.parse_args(["bench"]).filmstrips is True


def test_a_renderer_that_cannot_start_fails_no_row_and_the_report_says_why(tmp_path, monkeypatch):
    def no_gl(width, height):
        raise RuntimeError("no EGL display (forced by the test)")

    monkeypatch.setattr(filmstrip, "shared_renderer", no_gl)
    with ThreadPoolExecutor(1) as ex:  # in-process, so the patch is seen
        rows = run_bench(_cfg(tmp_path, controllers=["analytic"]), executor=ex)
    assert len(rows) == 1 and rows[0]["success"] == "True" and rows[0]["failure"] == ""
    frames = tmp_path / "frames"
    assert not list(frames.glob("*.npz"))
    assert "forced by the test" in (frames / "stand__analytic__talos__nominal__s0.error").read_text()
    assert not list((tmp_path / "plots").glob("filmstrip_*"))
    report = (tmp_path / "report.md").read_text()
    lines = [ln for ln in report.splitlines() if "could not be rendered" in ln]
    assert len(lines) == 1 and "no EGL display (forced by the test)" in lines[0]


def test_a_frame_that_fails_to_render_mid_run_fails_no_row(tmp_path, monkeypatch):
    class Broken:
        azimuth = distance = 0.0

        def render(self, model, data):
            raise RuntimeError("lost the GL context (forced by the test)")

    monkeypatch.setattr(filmstrip, "shared_renderer", lambda w, h: Broken())
    with ThreadPoolExecutor(1) as ex:
        rows = run_bench(_cfg(tmp_path, controllers=["analytic"]), executor=ex)
    assert rows[0]["success"] == "True"
    assert "lost the GL context" in (tmp_path / "frames" / "stand__analytic__talos__nominal__s0.error").read_text()
    assert "could not be rendered" in (tmp_path / "report.md").read_text()


def test_only_the_cells_a_filmstrip_can_show_are_filmed():
    from wbc.bench import build_matrix, filmed_cells

    def filmed(**kw):
        cells = build_matrix(BenchConfig(tasks=["stand", "walk"], controllers=CONTROLLERS, **kw))
        return sorted((c.task, c.controller, c.robot, c.condition.name, c.seed) for c in filmed_cells(cells))

    assert filmed(conditions=["nominal", "push=150", "mu=0.3"], seeds=[1, 0]) == [
        ("stand", c, "talos", "push=150", 0) for c in CONTROLLERS] + [
        ("walk", c, "talos", "nominal", 0) for c in CONTROLLERS]
    only_pushes = filmed(conditions=["push=50", "push=300"], robots=["g1", "talos"])
    assert {x[3] for x in only_pushes} == {"push=50", "push=300"}  # the report picks among them
    assert {x[2] for x in only_pushes} == {"talos"} and len(only_pushes) == 8


def test_a_failure_label_is_wrapped_not_cut():
    """The verdict of a failed row keeps its reason (wrapped at LABEL_WIDTH characters); only a
    reason longer than LABEL_LINES lines ends in an ellipsis."""
    from wbc.sim.filmstrip import LABEL_LINES, LABEL_WIDTH

    reason = "fell at t = 5.35 s; feet reached rungs L-1 / R0"
    lines = strip_label("analytic_plain", False, reason).split("\n")
    assert lines[0] == "analytic_plain"
    assert " ".join(lines[1:]) == "failed: " + reason
    assert all(len(line) <= LABEL_WIDTH for line in lines[1:])
    long = strip_label("qp", False, "word " * 60).split("\n")
    assert len(long) == 1 + LABEL_LINES and long[-1].endswith("…")
    assert strip_label("qp", True, None) == "qp\nsuccess"
