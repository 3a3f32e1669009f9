"""The benchmark report's plots, drawn from ``results.csv``'s rows and the runs' traces.

:func:`make_plots` writes into ``<out>/plots``:

- ``com_<task>.png`` (stand, walk): the CoM's distance from its reference [mm] on a log axis,
  one panel per condition, one curve per controller;
- ``contact_forces.png``: per controller (a column each), the true normal force of each foot,
  its friction ratio against the limit 1, its CoP in x and in y against the sole's edges;
- ``push_recovery.png``: the verdict per controller and push size;
- ``compute_time.png``: histograms of the control step's wall time per controller;

and lists beside them the filmstrips (``filmstrip_*.png``) that the report composed from the
runs' key frames (:func:`wbc.report.compose_filmstrips`) or ``benchmarks/make_filmstrips.py`` left
in the folder.

What every plot does so that it can be trusted:

- One condition per panel. The runs compared in a panel ran the same behaviour, robot and
  condition, named in its title. The CoM figure has a panel per condition; the contact figure
  shows one condition, the hardest that at least two controllers survived
  (:func:`choose_condition`), with every controller that ran it. A failed run is marked so.
- Every curve is named in a legend, and the legend sits outside the axes, never on the data.
- Curves that can coincide (two controllers tracking the same reference) are drawn with
  different dash patterns, the first widest and below, so that none hides another.
- Axes that a failed run would squash are fitted to the runs that succeeded (and say so), or
  logarithmic (the CoM error: a µm at rest and a fall's decimetres in one panel).
- Constrained layout and a tight bounding box on save: no title, label or legend is clipped.
- Compute times on a logarithmic axis with logarithmic bins: the controllers' step times
  differ by multiples, and a linear axis squashes the slower one's distribution.
"""

from __future__ import annotations

import glob
import math
import os
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from .results import condition_order as _cond_order
from .results import push_recovery

DPI = 100
FLOOR_MM = 1e-3  # the CoM plots' lower limit [mm]: 1 µm, below which errors are numerical noise
LOAD_THRESHOLD_N = 5.0  # a foot with less normal force [N] is not judged (friction ratio, CoP)
RATIO_TOP = 1.5  # the friction-ratio axis ends here: the limit is 1
_FOOT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f")
_DASHES = ("-", "--", "-.", ":")
_WIDTHS = (2.8, 2.0, 1.5, 1.2)


@dataclass(frozen=True)
class TracedRun:
    """A table row with a non-empty trace file."""

    task: str
    controller: str
    robot: str
    condition: str
    seed: int
    success: bool
    failure: str
    path: str

    @property
    def label(self) -> str:
        return self.controller if self.success else f"{self.controller} (failed: {_clip(self.failure, 40)})"


def _clip(text: str, n: int) -> str:
    text = (text or "criteria not met").replace("\n", " ")
    return text if len(text) <= n else text[: n - 1] + "…"


def style(controllers) -> dict[str, dict]:
    """Line style per controller (colour, dash, width, z-order), fixed by the sorted names."""
    out = {}
    for k, c in enumerate(sorted(set(controllers))):
        out[c] = {"color": _COLORS[k % len(_COLORS)], "ls": _DASHES[k % len(_DASHES)],
                  "lw": _WIDTHS[min(k, len(_WIDTHS) - 1)], "zorder": 3 + k}
    return out


def row_slug(r: dict) -> str | None:
    """The file stem of a row's trace and key frames (its cell's slug); None: a condition this version cannot parse."""
    from .errors import ConfigError
    from .matrix import Cell, parse_condition

    try:
        return Cell(r["task"], r["controller"], r["robot"], parse_condition(r["condition"]), int(r["seed"])).slug
    except (ConfigError, ValueError):
        return None


def traced_runs(out_dir: str, rows: list[dict]) -> list[TracedRun]:
    """The rows of ``rows`` whose trace ``<out_dir>/traces/<slug>.npz`` exists and holds steps."""
    runs = []
    for r in rows:
        slug = row_slug(r)
        if slug is None:  # no trace to find
            continue
        path = os.path.join(out_dir, "traces", slug + ".npz")
        if not os.path.exists(path):
            continue
        with np.load(path) as d:
            if d["t"].size == 0:
                continue
        runs.append(TracedRun(r["task"], r["controller"], r["robot"], r["condition"], int(r["seed"]),
                              r["success"] == "True", r.get("failure", ""), path))
    return runs


def runs_by_condition(runs: list[TracedRun], task: str) -> tuple[str, dict[str, list[TracedRun]]] | None:
    """(robot, {condition: one run per controller, by name}) of ``task``, conditions in the report's order.

    Robot: Talos if it ran the task, else the robot with most runs; the lowest seed of each cell.
    None when ``task`` has no traced run.
    """
    rs = [r for r in runs if r.task == task]
    if not rs:
        return None
    count: dict[str, int] = defaultdict(int)
    for r in rs:
        count[r.robot] += 1
    robot = "talos" if "talos" in count else max(sorted(count), key=lambda k: count[k])
    by: dict[str, dict[str, TracedRun]] = defaultdict(dict)
    for r in sorted((r for r in rs if r.robot == robot), key=lambda r: -r.seed):  # the lowest seed wins
        by[r.condition][r.controller] = r
    return robot, {c: [by[c][k] for k in sorted(by[c])] for c in sorted(by, key=_cond_order)}


def choose_condition(runs: list[TracedRun], task: str) -> tuple[str, str, list[TracedRun]] | None:
    """(robot, condition, one run per controller) to compare in one figure, or None without runs.

    The hardest condition (by the report's order) that every controller ran and at least two
    survived (one, when one controller ran): every controller that ran it is shown, a failed
    run marked so; else the easiest condition that every controller ran; else the one most
    controllers ran.
    """
    found = runs_by_condition(runs, task)
    if found is None:
        return None
    robot, by = found
    ctrls = {r.controller for rs in by.values() for r in rs}
    full = [c for c in by if {r.controller for r in by[c]} == ctrls]
    need = min(2, len(ctrls))
    good = [c for c in full if sum(r.success for r in by[c]) >= need]
    if good:
        cond = good[-1]
    elif full:
        cond = full[0]
    else:
        cond = max(by, key=lambda c: len(by[c]))  # the first (easiest) of the most complete
    return robot, cond, by[cond]


def _figure(nrows: int, ncols: int, size: tuple[float, float], **kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, figsize=size, layout="constrained", squeeze=False, **kw)


def _legend_below(fig, axes, ncols: int | None = None) -> None:
    """One legend for the figure, outside the axes, below them; duplicate labels merged."""
    seen: dict[str, object] = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncols=ncols or min(len(seen), 4),
                   fontsize=9, frameon=False)


def com_figure(task: str, robot: str, by: dict[str, list[TracedRun]], max_panels: int = 12):
    """‖CoM − reference‖ [mm] on a log axis, one panel per condition, one curve per controller.

    The log axis shows a µm offset at rest and a fall's decimetres in one panel, so a failed run
    stays beside the others without squashing them. At most ``max_panels`` conditions (the
    first in the report's order).
    """
    conds = list(by)[:max_panels]
    ncols = min(4, len(conds))
    nrows = math.ceil(len(conds) / ncols)
    fig, axes = _figure(nrows, ncols, (3.6 * ncols + 0.6, 2.9 * nrows + 1.0), sharex=True, sharey=True)
    st = style(r.controller for rs in by.values() for r in rs)
    for ax in axes.ravel()[len(conds):]:
        ax.set_visible(False)
    for ax, cond in zip(axes.ravel(), conds, strict=False):
        failed = []
        for r in by[cond]:
            with np.load(r.path) as d:
                err_mm = np.linalg.norm(d["com"] - d["com_ref"], axis=1) * 1e3
                t = d["t"]
            s = st[r.controller]
            ax.plot(t, np.maximum(err_mm, FLOOR_MM), color=s["color"], ls=s["ls"], lw=s["lw"], zorder=s["zorder"],
                    label=r.controller)
            if not r.success:
                failed.append(r.controller)
        ax.set_yscale("log")
        ax.set_title(cond + (f" (failed: {', '.join(failed)})" if failed else ""), fontsize=10)
        ax.grid(alpha=0.3, which="major")
    for ax in axes[:, 0]:
        ax.set_ylabel("‖CoM − ref‖ [mm]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].set_ylim(bottom=FLOOR_MM)
    fig.suptitle(f"{task} ({robot}): distance of the centre of mass from its reference, per condition "
                 f"(log scale, floored at {FLOOR_MM:g} mm)")
    _legend_below(fig, axes)
    return fig


def contact_figure(task: str, robot: str, cond: str, runs: list[TracedRun]):
    """Per controller (columns): true f_z, friction ratio, CoP x and CoP y per foot, with their bounds."""
    n = len(runs)
    fig, axes = _figure(4, n, (max(4.3 * n + 0.8, 7.0), 9.5), sharex=True, sharey="row")
    foot_colors: dict[str, str] = {}
    fz_top = 0.0  # the f_z axis is fitted to the runs that succeeded (a fall's impacts would squash it)
    for j, r in enumerate(runs):
        with np.load(r.path) as d:
            t = d["t"]
            keys = sorted(k[len("wrench_"):] for k in d.files if k.startswith("wrench_"))
            for key in keys:
                c = foot_colors.setdefault(key, _FOOT_COLORS[len(foot_colors) % len(_FOOT_COLORS)])
                ls = _DASHES[list(foot_colors).index(key) % len(_DASHES)]
                w = d[f"wrench_{key}"]
                mu, lx, ly = d[f"params_{key}"]
                fz = w[:, 2]
                if r.success or not any(x.success for x in runs):
                    fz_top = max(fz_top, float(np.max(fz)))
                loaded = fz > LOAD_THRESHOLD_N
                safe = np.maximum(fz, 1e-9)
                axes[0, j].plot(t, fz, color=c, ls=ls, label=key)
                ratio = np.where(loaded, np.hypot(w[:, 0], w[:, 1]) / (mu * safe), np.nan)
                axes[1, j].plot(t, ratio, color=c, ls=ls, label=key)
                axes[2, j].plot(t, np.where(loaded, -w[:, 4] / safe, np.nan), color=c, ls=ls, label=key)
                axes[3, j].plot(t, np.where(loaded, w[:, 3] / safe, np.nan), color=c, ls=ls, label=key)
                for row, half in ((2, lx / 2), (3, ly / 2)):
                    if half > 0:
                        for b in (half, -half):
                            axes[row, j].axhline(b, color="0.35", lw=1.0, ls=(0, (5, 3)), label="sole edge")
        axes[1, j].axhline(1.0, color="k", lw=1.2, label="friction limit (ratio 1)")
        axes[0, j].set_title(r.label, fontsize=10)
        axes[-1, j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylim(-0.05 * fz_top, 1.15 * fz_top)
    axes[1, 0].set_ylim(0.0, RATIO_TOP)
    axes[0, 0].set_ylabel("true f_z [N]")
    axes[1, 0].set_ylabel(f"|f_t| / (μ f_z), to {RATIO_TOP:g}")
    axes[2, 0].set_ylabel("CoP x in the sole frame [m]")
    axes[3, 0].set_ylabel("CoP y in the sole frame [m]")
    fig.suptitle(f"{task}, {cond} ({robot}): true contact wrenches (MuJoCo) against their bounds\n"
                 f"(friction ratio and CoP where f_z > {LOAD_THRESHOLD_N:g} N; f_z axis fitted to the runs "
                 "that succeeded)")
    _legend_below(fig, axes)
    return fig


def push_figure(curve: dict[str, dict[float, bool]]):
    """Succeeded (green disc) / failed (red cross) per controller (rows) and push size (columns)."""
    pushes = sorted({p for cv in curve.values() for p in cv})
    ctrls = sorted(curve)
    fig, axes = _figure(1, 1, (max(6.0, 4.5 + 0.8 * len(pushes)), 1.4 + 0.5 * len(ctrls)))
    ax = axes[0, 0]
    for i, c in enumerate(ctrls):
        for j, p in enumerate(pushes):
            if p not in curve[c]:
                continue
            if curve[c][p]:
                ax.plot(j, i, "o", color="#2ca02c", ms=12, label="succeeded")
            else:
                ax.plot(j, i, "X", color="#d62728", ms=12, label="failed (fell or broke a criterion)")
    ax.set_xticks(range(len(pushes)), [f"{p:g}" for p in pushes])
    ax.set_yticks(range(len(ctrls)), ctrls)
    ax.set_xlim(-0.6, len(pushes) - 0.4)
    ax.set_ylim(-0.6, len(ctrls) - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel("lateral push on the torso for 0.1 s [N]")
    ax.set_title("stand: the run's verdict per push size")
    seen: dict[str, object] = {}
    for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
        seen.setdefault(lab, h)
    labels = sorted(seen, key=lambda lab: lab != "succeeded")
    ax.legend([seen[k] for k in labels], labels, loc="center left", bbox_to_anchor=(1.02, 0.5), frameon=False)
    return fig


def compute_time_figure(times: dict[str, np.ndarray]):
    """Histograms of step times [µs] per controller on a logarithmic axis, medians marked."""
    fig, axes = _figure(1, 1, (8.5, 3.8))
    ax = axes[0, 0]
    allv = np.concatenate([v[v > 0] for v in times.values()])
    lo, hi = np.percentile(allv, 0.05), np.percentile(allv, 99.95)
    bins = np.geomspace(max(lo * 0.9, 1e-3), hi * 1.1, 70)
    st = style(times)
    for ctrl, v in sorted(times.items()):
        s = st[ctrl]
        med, p99 = np.median(v), np.percentile(v, 99)
        ax.hist(v, bins=bins, histtype="stepfilled", color=s["color"], alpha=0.18, zorder=s["zorder"])
        ax.hist(v, bins=bins, histtype="step", color=s["color"], ls=s["ls"], lw=1.8, zorder=s["zorder"],
                label=f"{ctrl}: median {med:.0f} µs, p99 {p99:.0f} µs")
        ax.axvline(med, color=s["color"], lw=1.0, ls=":", zorder=s["zorder"])
    ax.set_xscale("log")
    ax.set_xlabel("control step: model update + build + solve [µs] (log scale; dotted: medians)")
    ax.set_ylabel("steps (all traced runs)")
    ax.set_title("compute time per control step")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False, fontsize=9)
    return fig


def make_plots(out_dir: str, rows: list[dict]) -> list[str]:
    """Write the report's PNG plots into ``out_dir/plots``; return their file names, filmstrips last."""
    import matplotlib.pyplot as plt

    pdir = os.path.join(out_dir, "plots")
    os.makedirs(pdir, exist_ok=True)
    runs = traced_runs(out_dir, rows)
    made = []

    def save(fig, name: str) -> None:
        fig.savefig(os.path.join(pdir, name), dpi=DPI, bbox_inches="tight", pad_inches=0.08)
        plt.close(fig)
        made.append(name)

    for task in ("stand", "walk"):
        found = runs_by_condition(runs, task)
        if found:
            save(com_figure(task, *found), f"com_{task}.png")
    task = "stand" if any(r.task == "stand" for r in runs) else "walk"
    chosen = choose_condition(runs, task)
    if chosen:
        save(contact_figure(task, *chosen), "contact_forces.png")
    curve = push_recovery(rows)
    if curve:
        save(push_figure(curve), "push_recovery.png")
    times: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in runs:
        with np.load(r.path) as d:
            if d["step_time"].size:
                times[r.controller].append(d["step_time"] * 1e6)
    if times:
        save(compute_time_figure({c: np.concatenate(v) for c, v in times.items()}), "compute_time.png")
    made += sorted(os.path.basename(p) for p in glob.glob(os.path.join(pdir, "filmstrip_*.png")))
    return made
