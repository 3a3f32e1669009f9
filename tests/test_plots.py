"""The report's plots on synthetic traces: one condition per figure, legends outside the data, every
text inside the picture, a log axis for compute times, distinct styles for curves that coincide."""

import os
import shutil

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from wbc.bench import Cell, parse_condition  # noqa: E402
from wbc.plots import (  # noqa: E402
    choose_condition,
    com_figure,
    compute_time_figure,
    contact_figure,
    make_plots,
    push_figure,
    runs_by_condition,
    style,
    traced_runs,
)
from wbc.report import push_recovery  # noqa: E402

PUSHES = (0, 100, 200, 300)
#: controller -> largest push it survives
SURVIVES = {"analytic": 300, "qp": 200}


def _trace(path: str, seed: int, push: float, fell: bool) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 0.01)
    ref = np.tile([0.0, 0.001, 0.87], (t.size, 1))
    com = ref + 1e-3 * push / 100 * np.exp(-((t - 2.1) / 0.2) ** 2)[:, None] * np.array([0.2, 1.0, 0.1])
    if fell:
        com[t > 2.2, 2] -= (t[t > 2.2] - 2.2) * 0.5
    data = {"t": t, "com": com, "com_ref": ref, "step_time": rng.lognormal(np.log(3e-4 * (1 + seed % 2 * 3)), 0.2,
                                                                            t.size * 10)}
    for side, y in (("left", 0.1), ("right", -0.1)):
        w = np.zeros((t.size, 6))
        w[:, 2] = 440 + 300 * y * push / 100 * np.exp(-((t - 2.1) / 0.2) ** 2)
        w[:, 0] = 0.05 * w[:, 2]
        w[:, 3] = 0.01 * w[:, 2]
        data[f"wrench_foot_{side}"] = w
        data[f"planned_foot_{side}"] = np.ones(t.size, bool)
        data[f"params_foot_{side}"] = np.array([0.7, 0.2, 0.12])
    np.savez(path, **data)


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    os.makedirs(out / "traces")
    rows = []
    for k, (ctrl, top) in enumerate(sorted(SURVIVES.items())):
        for p in PUSHES:
            cond = f"push={p}"
            ok = p <= top
            rows.append({"task": "stand", "controller": ctrl, "robot": "talos", "condition": cond, "seed": "0",
                         "success": str(ok), "failure": "" if ok else "fell at 2.4 s"})
            slug = Cell("stand", ctrl, "talos", parse_condition(cond), 0).slug
            _trace(str(out / "traces" / f"{slug}.npz"), k, p, not ok)
    return str(out), rows


def _inside(fig) -> None:
    """Every drawn axes (with its tick labels, axis labels, title), legend and the title of ``fig``
    lies inside the figure: nothing is clipped."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    boxes = [(ax, ax.get_tightbbox(r)) for ax in fig.axes] + [(lg, lg.get_window_extent(r)) for lg in fig.legends]
    if fig._suptitle is not None:
        boxes.append((fig._suptitle.get_text(), fig._suptitle.get_window_extent(r)))
    for what, bb in boxes:
        assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= W + 1 and bb.y1 <= H + 1, (what, bb, (W, H))


def _legends_off_the_axes(fig) -> None:
    """Each legend of ``fig`` overlaps no axes' data area."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends, "no legend"
    for lg in legends:
        lb = lg.get_window_extent(r)
        for ax in fig.axes:
            ab = ax.get_window_extent(r)
            assert not lb.overlaps(ab), (lg, ax)


def test_the_contact_figure_condition_is_the_hardest_two_survived(bench_dir):
    out, rows = bench_dir
    runs = traced_runs(out, rows)
    assert len(runs) == 8
    robot, cond, chosen = choose_condition(runs, "stand")
    assert (robot, cond) == ("talos", "push=200")  # analytic survived 300, qp only 200
    assert [r.controller for r in chosen] == ["analytic", "qp"]
    assert {r.condition for r in chosen} == {"push=200"}
    # nobody survived anything: the easiest condition that every controller ran
    failed = [dict(r, success="False") for r in rows]
    assert choose_condition(traced_runs(out, failed), "stand")[1] == "push=0"
    # a third controller that fails from 100 N on does not pin the choice to the easiest push
    extra = [dict(r, controller="baseline", success=str(r["condition"] == "push=0")) for r in rows
             if r["controller"] == "qp"]
    for r in extra:
        src = Cell("stand", "qp", "talos", parse_condition(r["condition"]), 0).slug
        dst = Cell("stand", "baseline", "talos", parse_condition(r["condition"]), 0).slug
        shutil.copy(os.path.join(out, "traces", src + ".npz"), os.path.join(out, "traces", dst + ".npz"))
    robot, cond, chosen = choose_condition(traced_runs(out, rows + extra), "stand")
    assert cond == "push=200" and [(r.controller, r.success) for r in chosen] == [
        ("analytic", True), ("baseline", False), ("qp", True)]
    assert choose_condition(runs, "walk") is None


def test_com_figure_one_panel_per_condition(bench_dir):
    out, rows = bench_dir
    robot, by = runs_by_condition(traced_runs(out, rows), "stand")
    assert robot == "talos" and list(by) == [f"push={p}" for p in PUSHES]
    fig = com_figure("stand", robot, by)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["push=0", "push=100", "push=200", "push=300 (failed: qp)"]
    (legend,) = fig.legends
    assert {t.get_text() for t in legend.get_texts()} == {"analytic", "qp"}
    for ax in panels:
        assert ax.get_yscale() == "log"
        assert {line.get_label() for line in ax.get_lines()} == {"analytic", "qp"}
    _inside(fig)
    _legends_off_the_axes(fig)
    # the curves are the distance in mm: the synthetic 200 N push peaks at 2 mm · |(0.2, 1, 0.1)|
    (line,) = [ln for ln in panels[2].get_lines() if ln.get_label() == "analytic"]
    assert np.max(line.get_ydata()) == pytest.approx(2.0 * np.linalg.norm([0.2, 1.0, 0.1]), rel=0.02)
    plt.close(fig)


def test_curves_that_coincide_stay_visible():
    st = style(["qp", "analytic", "analytic_plain"])
    keys = [(s["color"], s["ls"]) for s in st.values()]
    assert len(set(keys)) == 3 and len({s["ls"] for s in st.values()}) == 3
    order = sorted(st)
    assert [st[c]["lw"] for c in order] == sorted((st[c]["lw"] for c in order), reverse=True)  # widest below
    assert [st[c]["zorder"] for c in order] == sorted(st[c]["zorder"] for c in order)


def test_contact_figure_one_column_per_controller_same_condition(bench_dir):
    out, rows = bench_dir
    robot, cond, chosen = choose_condition(traced_runs(out, rows), "stand")
    fig = contact_figure("stand", robot, cond, chosen)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["analytic", "qp"]
    assert "push=200" in fig.get_suptitle()
    labels = {t.get_text() for t in fig.legends[0].get_texts()}
    assert labels == {"foot_left", "foot_right", "sole edge", "friction limit (ratio 1)"}
    _inside(fig)
    _legends_off_the_axes(fig)
    plt.close(fig)


def test_push_figure_marks_each_push(bench_dir):
    _, rows = bench_dir
    fig = push_figure(push_recovery(rows))
    ax = fig.axes[0]
    marks = {(int(line.get_xdata()[0]), int(line.get_ydata()[0])): line.get_label() for line in ax.get_lines()}
    # rows: analytic (0), qp (1); columns: the pushes in order
    ok, bad = "succeeded", "failed (fell or broke a criterion)"
    assert marks == {**{(j, 0): ok for j in range(4)}, **{(j, 1): ok for j in range(3)}, (3, 1): bad}
    _inside(fig)
    _legends_off_the_axes(fig)
    plt.close(fig)


def test_compute_time_on_a_log_axis():
    rng = np.random.default_rng(0)
    times = {"analytic": rng.lognormal(np.log(300), 0.2, 5000), "qp": rng.lognormal(np.log(1200), 0.2, 5000)}
    fig = compute_time_figure(times)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    edges = np.array([p.get_xy()[:, 0] for p in ax.patches if p.get_label() == "analytic: median "
                      f"{np.median(times['analytic']):.0f} µs, p99 {np.percentile(times['analytic'], 99):.0f} µs"][0])
    steps = np.diff(np.log(np.unique(edges)))
    assert np.allclose(steps, steps[0], rtol=1e-6)  # logarithmic bins
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("qp: median 12") for t in texts)
    _inside(fig)
    _legends_off_the_axes(fig)
    plt.close(fig)


def test_make_plots_writes_them_and_lists_filmstrips(bench_dir):
    out, rows = bench_dir
    os.makedirs(os.path.join(out, "plots"), exist_ok=True)
    from PIL import Image

    Image.new("RGB", (8, 8)).save(os.path.join(out, "plots", "filmstrip_stand.png"))
    made = make_plots(out, rows)
    assert made == ["com_stand.png", "contact_forces.png", "push_recovery.png", "compute_time.png",
                    "filmstrip_stand.png"]
    for name in made[:-1]:
        with Image.open(os.path.join(out, "plots", name)) as im:
            assert im.size[0] > 300 and im.size[1] > 150
