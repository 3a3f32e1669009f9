"""The benchmark report: ``report.md`` and PNG plots rebuilt from ``results.csv``.

The filmstrips (``plots/filmstrip_<task>.png``) are composed from the key frames the sweep
recorded (``frames/``, :func:`compose_filmstrips`); runs whose frames could not be rendered
are one line of the report, never a change to their rows.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
from collections import defaultdict
from datetime import UTC, datetime

import numpy as np

from .results import condition_order as _cond_order
from .results import is_timeout, push_recovery, row_settings

SHIFT = 10.0  # shifted geometric mean shift (qpbenchmark's convention)


def _f(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def cpu_name() -> str:
    """The CPU model and core count, for benchmark headers."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} cores)"
    except OSError:
        pass
    return platform.processor() or "unknown"


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("wbc", "pin", "mujoco", "proxsuite", "qpsolvers", "numpy", "scipy", "example-robot-data", "tsid-local",
                "placo"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "-"
    out["python"] = platform.python_version()
    return out


def shifted_geometric_mean(values, shift: float = SHIFT) -> float:
    """exp(mean(log(x + shift))) - shift over finite values (NaN when there are none)."""
    x = np.array([v for v in values if math.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(np.maximum(x, 0.0) + shift))) - shift)


def _cell(r: dict) -> str:
    if r["success"] == "True":
        return "✓"
    if is_timeout(r):
        return "⏱ timeout (not judged)"
    return "✗ " + _short(r["failure"])


def _short(text: str, n: int = 48) -> str:
    text = (text or "failed").replace("|", "/").replace("\n", " ")
    return text if len(text) <= n else text[: n - 1] + "…"


def _mm(x) -> str:
    v = _f(x)
    return "–" if not math.isfinite(v) else f"{v * 1e3:.1f}"


def _num(x, fmt="{:.2f}") -> str:
    v = _f(x)
    return "–" if not math.isfinite(v) else fmt.format(v)


def summary_table(rows: list[dict]) -> str:
    """One Markdown table of every row: the README's results table."""
    lines = [
        "| behaviour | robot | condition | controller | result | CoM RMS [mm] | max friction ratio "
        "| min CoP margin [mm] | slip [mm] | step median / p99 [µs] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["task"], r["robot"], _cond_order(r["condition"]), r["controller"],
                                         r["seed"])):
        lines.append(
            f"| {r['task']} | {r['robot']} | {r['condition']} | {r['controller']} | {_cell(r)} "
            f"| {_mm(r['com_rms_m'])} "
            f"| {_num(r['friction_ratio_max'])} | {_mm(r['cop_margin_min_m'])} | {_num(r['slip_mm_max'], '{:.1f}')} "
            f"| {_num(r['step_us_median'], '{:.0f}')} / {_num(r['step_us_p99'], '{:.0f}')} |"
        )
    return "\n".join(lines)


#: the conditions that disturb nothing, the first preferred: a real-time factor's row
UNDISTURBED = ("nominal", "push=0")


def rtf_section(rows: list[dict], heading: str = "##") -> list[str]:
    """The report's ``## Real-time factor`` lines: per behaviour (and robot, Talos first) and
    controller, the simulated time over the loop's wall time of the undisturbed run (the
    nominal condition, else ``push=0``; its lowest seed; MuJoCo included, setup excluded),
    ``–`` where there is no such row or it has no ``rtf`` (a table written before the column
    existed, a run that did not start)."""
    quiet = [r for r in rows if r["condition"] in UNDISTURBED and not is_timeout(r)]
    if not quiet:
        return []
    ctrls = sorted({r["controller"] for r in quiet})
    cells: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    # the preferred condition and the lowest seed written last
    for r in sorted(quiet, key=lambda r: (-UNDISTURBED.index(r["condition"]), -int(r["seed"] or 0))):
        cells[(r["task"], r["robot"])][r["controller"]] = _f(r.get("rtf"))
    L = [f"{heading} Real-time factor (nominal condition)", "",
         "Simulated time over the wall time of the run's loop (MuJoCo included, setup excluded), one process "
         "per run, in the nominal condition (`push=0` for a behaviour swept by push); on a shared machine it "
         "measures the machine as much as the controller.", "",
         "| behaviour | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for task, robot in sorted(cells, key=lambda k: (k[0], k[1] != "talos", k[1])):
        label = task if robot == "talos" else f"{task} ({robot})"
        row = cells[(task, robot)]
        L.append(f"| {label} | " + " | ".join(_num(row.get(c), "{:.2f}×") for c in ctrls) + " |")
    return [*L, ""]


def largest_push(curve: dict[float, bool]) -> float:
    """The largest push survived with every smaller push survived too."""
    best = math.nan
    for p in sorted(curve):
        if not curve[p]:
            break
        best = p
    return best


def aggregate(rows: list[dict]) -> list[dict]:
    """Per controller: success rate and shifted geometric means (normalised to the best).

    Timeout rows are counted apart (``timeouts``) and left out of ``runs`` and every mean.
    """
    by = defaultdict(list)
    timeouts: dict[str, int] = defaultdict(int)
    for r in rows:
        if is_timeout(r):  # past its wall-clock budget: not a verdict on the controller
            timeouts[r["controller"]] += 1
        else:
            by[r["controller"]].append(r)
    for ctrl in timeouts:
        by.setdefault(ctrl, [])
    agg = []
    for ctrl, rs in sorted(by.items()):
        agg.append({
            "controller": ctrl,
            "runs": len(rs),
            "timeouts": timeouts.get(ctrl, 0),
            "success_rate": sum(r["success"] == "True" for r in rs) / len(rs) if rs else math.nan,
            "step_us": shifted_geometric_mean([_f(r["step_us_median"]) for r in rs]),
            "com_rms_mm": shifted_geometric_mean([_f(r["com_rms_m"]) * 1e3 for r in rs], shift=1.0),
            "violation_pct": shifted_geometric_mean([_f(r["violation_fraction"]) * 100 for r in rs]),
            "torque_rms": shifted_geometric_mean([_f(r["torque_rms"]) for r in rs]),
        })
    for key in ("step_us", "com_rms_mm", "violation_pct", "torque_rms"):
        vals = [a[key] for a in agg if math.isfinite(a[key])]
        best = min(vals) if vals else math.nan
        for a in agg:
            a[key + "_rel"] = a[key] / best if best and math.isfinite(best) and best > 0 else math.nan
    return agg


KNOWN_LIMITATIONS = [
    "Contact-condition metrics use MuJoCo's true wrenches with a 5 N load threshold: instants with a nearly "
    "unloaded foot are not judged for friction or CoP.",
    "MuJoCo contacts are soft (solref 5 ms); the controllers assume rigid contacts. The first milliseconds "
    "after a reset or a touch-down show the mismatch.",
    "The model-mismatch condition scales every link's mass and inertia by the same factor in the controller's "
    "model only; it does not perturb the centre-of-mass positions.",
    "Compute times are Python wall-clock times on a shared 2-core machine; compare ratios within one run.",
]


def approximations_lines(rows: list[dict]) -> list[str]:
    """What each peer controller approximated of a behaviour's tasks and contacts (its rows'
    ``approximations``, :meth:`wbc.controllers.Controller.approximations`), one line a controller."""
    by: dict[str, set[str]] = defaultdict(set)
    for r in rows:
        try:
            extra = json.loads(r.get("extra") or "{}")
        except json.JSONDecodeError:
            continue
        text = extra.get("approximations") if isinstance(extra, dict) else None
        if text:  # "; "-joined notes, each naming its object first ("contact '…'", "task '…'", …)
            by[r["controller"]].update(re.split(r"; (?=(?:contact|task|force task) ')", text))
    if not by:
        return []
    L = ["What a library could not express here (the nearest equivalent was used):", ""]
    for ctrl, notes in sorted(by.items()):
        L.append(f"- {ctrl}: " + "; ".join(sorted(notes)))
    return [*L, ""]


def settings_section(rows: list[dict]) -> list[str]:
    """The report's ``## Settings`` lines: what made the rows, one table line per distinct setting.

    Rows are grouped by behaviour and by the settings recorded with them (package
    version, the pinocchio of the environment that ran them, behaviour file hash, simulated
    time, control period, controller options, wall-clock budget); every row of the table belongs to exactly one line.
    """
    groups: dict[tuple, int] = defaultdict(int)
    for r in rows:
        st = row_settings(r)
        run = st.get("run", {})
        key = (r["task"], st.get("wbc", "unrecorded"), st.get("pinocchio", "–"), st.get("behaviour_sha", "–"),
               _num(st.get("duration_s"), "{:g}"), _num(run.get("dt", math.nan) * 1e3 if run else math.nan, "{:g}"),
               json.dumps(run.get("controller_options", {}), sort_keys=True) if run else "–",
               _num(st.get("timeout_s"), "{:.0f}"))
        groups[key] += 1
    if not groups:
        return []
    L = ["## Settings", "", "| behaviour | rows | wbc | pinocchio | behaviour file sha256 | simulated [s] | dt [ms] "
         "| controller options | wall-clock budget [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for key, n in sorted(groups.items()):
        task, *rest = key
        L.append(f"| {task} | {n} | " + " | ".join(rest) + " |")
    return [*L, ""]


def write_report(out_dir: str) -> str:
    """Write ``report.md`` and the plots of ``out_dir/results.csv``; return the report's path."""
    from .results import read_table

    rows = read_table(os.path.join(out_dir, "results.csv"))
    settings = {}
    sp = os.path.join(out_dir, "settings.json")
    if os.path.exists(sp):
        with open(sp) as fh:
            settings = json.load(fh)
    film_notes = compose_filmstrips(out_dir, rows)
    plots = make_plots(out_dir, rows)
    v = _versions()
    L = ["# wbc benchmark report", ""]
    L.append(f"- wbc {v['wbc']}, generated {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}")
    L.append(f"- CPU: {cpu_name()}; Python {v['python']}")
    L.append("- dependencies: " + ", ".join(f"{k} {val}" for k, val in v.items() if k not in ("wbc", "python")))
    if settings:
        cmds = settings.get("commands") or [settings.get("command", "")]
        L.append("- made by: " + "; then ".join(f"`{c}`" for c in cmds))
        L.append(f"- matrix: tasks {', '.join(settings.get('tasks', []))}; "
                 f"controllers {', '.join(settings.get('controllers', []))}; "
                 f"conditions {', '.join(settings.get('conditions', []))}; seeds {settings.get('seeds')}; "
                 f"workers {settings.get('workers')}")
    n_ok = sum(r["success"] == "True" for r in rows)
    n_to = sum(is_timeout(r) for r in rows)
    timeouts = f", {n_to} past their wall-clock budget (not judged; a resume retries them)" if n_to else ""
    L += ["", f"{len(rows)} runs, {n_ok} succeeded{timeouts}. Every metric is measured from MuJoCo (true contact "
          "wrenches, true placements), not from the controllers' belief.", ""]
    L += settings_section(rows)
    # per behaviour
    tasks = sorted({r["task"] for r in rows})
    for task in tasks:
        rs = [r for r in rows if r["task"] == task]
        ctrls = sorted({r["controller"] for r in rs})
        L += [f"## {task}", ""]
        L.append("| condition | " + " | ".join(ctrls) + " |")
        L.append("|---|" + "---|" * len(ctrls))
        conds = sorted({(r["robot"], r["condition"]) for r in rs}, key=lambda x: (x[0], _cond_order(x[1])))
        for robot, cond in conds:
            cells = []
            for c in ctrls:
                rc = [r for r in rs if r["condition"] == cond and r["controller"] == c and r["robot"] == robot]
                if not rc:
                    cells.append("–")
                    continue
                r = rc[0]
                detail = (f"CoM {_mm(r['com_rms_m'])} mm, fr {_num(r['friction_ratio_max'])}, "
                          f"CoP {_mm(r['cop_margin_min_m'])} mm, slip {_num(r['slip_mm_max'], '{:.1f}')} mm, "
                          f"{_num(r['step_us_median'], '{:.0f}')}/{_num(r['step_us_p99'], '{:.0f}')} µs")
                cells.append(f"{_cell(r)} ({detail})")
            label = cond if robot == "talos" else f"{cond} ({robot})"
            L.append(f"| {label} | " + " | ".join(cells) + " |")
        L.append("")
        L += approximations_lines(rs)
    # push recovery
    curve = push_recovery(rows)
    if curve:
        L += ["## Push recovery (stand, lateral push on the torso, 0.1 s)", "",
              "| controller | largest push survived [N] | pushes tried (✓ survived) |", "|---|---|---|"]
        for ctrl, cv in sorted(curve.items()):
            tried = ", ".join(f"{p:g}{'✓' if ok else '✗'}" for p, ok in sorted(cv.items()))
            L.append(f"| {ctrl} | {_num(largest_push(cv), '{:g}')} | {tried} |")
        L.append("")
    L += rtf_section(rows)
    # aggregate
    agg = aggregate(rows)
    if agg:
        L += ["## Aggregate (shifted geometric mean; ratio to the best in brackets)", "",
              "| controller | runs | timeouts (not judged) | success rate | step time [µs] | CoM RMS [mm] "
              "| violation [%] | torque RMS [N·m] |",
              "|---|---|---|---|---|---|---|---|"]
        for a in agg:
            L.append(
                f"| {a['controller']} | {a['runs']} | {a['timeouts']} | {_num(a['success_rate'] * 100, '{:.0f}')} % "
                f"| {_num(a['step_us'], '{:.0f}')} ({_num(a['step_us_rel'])}) "
                f"| {_num(a['com_rms_mm'])} ({_num(a['com_rms_mm_rel'])}) "
                f"| {_num(a['violation_pct'])} ({_num(a['violation_pct_rel'])}) "
                f"| {_num(a['torque_rms'])} ({_num(a['torque_rms_rel'])}) |"
            )
        L.append("")
    if plots or film_notes:
        L += ["## Plots", ""]
        for name in plots:
            L.append(f"![{name}](plots/{name})")
        L += [*film_notes, ""]
    L += ["## Known limitations", ""]
    failed = [r for r in rows if r["success"] != "True"]
    for r in failed:
        L.append(f"- {r['task']} × {r['controller']} × {r['condition']} (seed {r['seed']}): "
                 f"{r['failure'] or 'criteria not met'}")
    for text in KNOWN_LIMITATIONS:
        L.append(f"- {text}")
    L.append("")
    path = os.path.join(out_dir, "report.md")
    with open(path, "w") as fh:
        fh.write("\n".join(L))
    return path


# ---------------------------------------------------------------------- plots


def _film_condition(task: str, by_cond: dict[str, list[dict]]) -> str:
    """The condition a behaviour's filmstrip shows: the one make_filmstrips shows, else nominal,
    else the one most controllers survived (the hardest of those, last in the report's order)."""
    from .sim.filmstrip import SHOWN_CONDITION

    for name in (SHOWN_CONDITION.get(task, "nominal"), "nominal"):
        if name in by_cond:
            return name
    latest_first = sorted(by_cond, key=_cond_order, reverse=True)
    return max(latest_first, key=lambda c: sum(r["success"] == "True" for r in by_cond[c]))


def compose_filmstrips(out_dir: str, rows: list[dict]) -> list[str]:
    """Compose ``plots/filmstrip_<task>.png`` from the runs' key frames (``frames/<slug>.npz``).

    Per behaviour: one robot (Talos when it ran), one condition (:func:`_film_condition`),
    a row per controller (its lowest seed), labelled with its verdict. Returns the report's
    lines about runs whose key frames could not be rendered (the first reason given).
    """
    from .plots import row_slug
    from .sim.filmstrip import compose, load_frames, strip_label, strip_title

    fdir = os.path.join(out_dir, "frames")
    if not os.path.isdir(fdir):
        return []
    filmed: dict[str, list[tuple[dict, str]]] = defaultdict(list)
    errors = []
    for r in rows:
        stem = os.path.join(fdir, row_slug(r) or "-")
        if os.path.exists(stem + ".npz"):
            filmed[r["task"]].append((r, stem + ".npz"))
        elif os.path.exists(stem + ".error"):
            with open(stem + ".error") as fh:
                errors.append(fh.read().strip())
    for task, runs in sorted(filmed.items()):
        robots = sorted({r["robot"] for r, _ in runs}, key=lambda x: (x != "talos", x))
        runs = [(r, p) for r, p in runs if r["robot"] == robots[0]]
        by_cond: dict[str, list[dict]] = defaultdict(list)
        for r, _ in runs:
            by_cond[r["condition"]].append(r)
        cond = _film_condition(task, by_cond)
        chosen: dict[str, tuple[dict, str]] = {}
        for r, p in sorted(runs, key=lambda x: int(x[0]["seed"])):
            if r["condition"] == cond:
                chosen.setdefault(r["controller"], (r, p))
        strips = [(strip_label(c, r["success"] == "True", r["failure"]), load_frames(p))
                  for c, (r, p) in sorted(chosen.items())]
        compose(strips, os.path.join(out_dir, "plots", f"filmstrip_{task}.png"),
                title=strip_title(task, robots[0], cond))
    if not errors:
        return []
    return [f"No filmstrip from {len(errors)} run{'s' * (len(errors) > 1)}: their key frames could not be "
            f"rendered on this machine ({_short(errors[0], 200)})."]


def make_plots(out_dir: str, rows: list[dict]) -> list[str]:
    """The report's PNG plots; returns their file names (in ``out_dir/plots``): see :mod:`wbc.plots`."""
    from .plots import make_plots as _make_plots

    return _make_plots(out_dir, rows)
