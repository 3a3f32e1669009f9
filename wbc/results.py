"""The benchmark's results table: one row per run, keyed by what made it.

``results.csv`` is flat and resumable. A row is identified by its cell (behaviour,
controller, robot, condition, seed) and carries the **settings** that shaped it, as a
JSON object in the ``settings`` column and a short hash of them in ``settings_id``:
the package version, a hash of the behaviour's source file, the simulated duration
asked for [s], the control period [s], the run's parameters (push, μ, mass scale,
velocity noise, latency) and the controller options. A resumed sweep reuses a row only
when the cell *and* the ``settings_id`` match (see :func:`wbc.bench.plan`).

The real-time factor ``rtf`` is the run's simulated time over the wall time of its loop
(setup excluded, MuJoCo included; :func:`wbc.metrics.real_time_factor`); ``wall_time_s`` is
the whole run's, setup included. A table written before ``rtf`` existed reads with that
column empty.

The wall-clock budget ``timeout_s`` is recorded in the settings too but is not part of
the hash: a run that finished within its budget is not shaped by it, and a run that
exceeded it is a ``timeout`` row (:func:`is_timeout`), which a resume retries. Nor is the
environment's pinocchio version (``pinocchio``): the peers run in environments of their
own (PlaCo pins pinocchio 3.8.0), and their rows and ours share one table, so each row says
which pinocchio made it without making the other environment's rows stale. A peer's own
library version (``peer``, on its rows only) is part of the hash.

This module imports nothing of the harness or of the report, so both import it.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
from collections import defaultdict

from .errors import ConfigError

COLUMNS = [
    "task", "controller", "robot", "condition", "seed", "success", "fell", "failure", "time_to_fall_s",
    "duration_s", "com_rms_m", "com_max_m", "feet_rms_m", "feet_max_m", "hands_rms_m", "hands_max_m",
    "friction_ratio_max", "cop_margin_min_m", "violation_fraction", "slip_mm_max", "tilt_deg_max",
    "force_rms_error_n", "torque_rms", "saturated_fraction", "dtau_switch_max", "step_us_median", "step_us_p99",
    "controller_failures", "rtf", "wall_time_s", "extra", "settings_id", "settings",
]
KEY_COLUMNS = COLUMNS[:5]
#: columns a table must have to be read at all (older tables lack the settings ones)
REQUIRED_COLUMNS = (*KEY_COLUMNS, "success", "failure")
#: settings that are recorded but do not identify a row
UNKEYED_SETTINGS = ("timeout_s", "pinocchio")
TIMEOUT_PREFIX = "timeout"


def row_key(row: dict) -> tuple[str, ...]:
    """The cell a row belongs to: (task, controller, robot, condition, seed) as strings."""
    return tuple(row[k] for k in KEY_COLUMNS)


def settings_id(settings: dict) -> str:
    """A 12-hex-digit hash of the settings that identify a row (all but :data:`UNKEYED_SETTINGS`)."""
    keyed = {k: v for k, v in settings.items() if k not in UNKEYED_SETTINGS}
    text = json.dumps(keyed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def row_settings(row: dict) -> dict:
    """The settings a row was made under ({} for a row written before they were recorded)."""
    text = row.get("settings") or ""
    try:
        out = json.loads(text) if text else {}
    except json.JSONDecodeError:
        return {}
    return out if isinstance(out, dict) else {}


def settings_difference(old: dict, new: dict) -> str:
    """A short text naming the keyed settings that differ: ``duration_s 0.5 → 10.0; wbc 0.1.0 → 0.2.0``."""
    if not old:
        return "made before settings were recorded"
    parts = []
    for k in sorted(set(old) | set(new)):
        if k in UNKEYED_SETTINGS or old.get(k) == new.get(k):
            continue
        parts.append(f"{k} {_show(old.get(k))} → {_show(new.get(k))}")
    return "; ".join(parts) or "same settings"


def _show(v) -> str:
    if v is None:
        return "unset"
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return str(v)


def is_timeout(row: dict) -> bool:
    """Whether a row is a run that exceeded its wall-clock budget (not a controller failure)."""
    return str(row.get("failure", "")).startswith(TIMEOUT_PREFIX)


def make_row(key: tuple, settings: dict, summary: dict | None, failure: str | None, wall: float) -> dict:
    """The table row of one run from :meth:`wbc.runner.RunResult.summary` (or a failure text).

    Args:
        key: the cell's (task, controller, robot, condition, seed).
        settings: what made the row (see the module docstring).
        summary: the run's summary, or None when the run did not finish.
        failure: why the run did not finish (used when ``summary`` is None).
        wall: the run's wall-clock time [s].
    """
    row = dict(zip(KEY_COLUMNS, key, strict=True))
    m = dict(summary["metrics"]) if summary else {}
    row["success"] = bool(summary["success"]) if summary else False
    row["fell"] = bool(summary["fell"]) if summary else False
    row["failure"] = (summary["failure"] if summary else failure) or ""
    for name, group in (("feet", "foot_"), ("hands", "hand_")):
        rms = [v for k, v in m.items() if k.startswith(group) and k.endswith("_rms_m") and _finite(v)]
        mx = [v for k, v in m.items() if k.startswith(group) and k.endswith("_max_m") and _finite(v)]
        row[f"{name}_rms_m"] = max(rms) if rms else ""
        row[f"{name}_max_m"] = max(mx) if mx else ""
    row["force_rms_error_n"] = m.get("normal_force_rms_error_n", "")
    for c in COLUMNS[8:COLUMNS.index("wall_time_s")]:
        if c not in row:
            v = m.get(c, "")
            row[c] = "" if v is None else v
    row["wall_time_s"] = round(wall, 3)
    extra = {k: v for k, v in m.items() if k not in row and _jsonable(v)}
    row["extra"] = json.dumps(extra, sort_keys=True)
    row["settings_id"] = settings_id(settings)
    row["settings"] = json.dumps(settings, sort_keys=True)
    return row


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _jsonable(v) -> bool:
    return v is None or isinstance(v, (bool, int, str)) or (isinstance(v, float) and math.isfinite(v))


def read_table(path: str) -> list[dict]:
    """The rows of ``results.csv`` as dicts of strings ([] when the file does not exist).

    Raises:
        ConfigError: the file is not a results table (no header, missing key columns,
            or a line the CSV reader cannot parse).
    """
    if not os.path.exists(path):
        return []
    if os.path.isdir(path):
        raise ConfigError(f"{path} is a folder, not a results table")
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames
            if header is None:
                return []  # an empty file: a sweep that was stopped before its first row
            missing = [c for c in REQUIRED_COLUMNS if c not in header]
            if missing:
                raise ConfigError(f"{path} is not a wbc results table: no column {', '.join(missing)} "
                                  f"(found {', '.join(header[:6])}{', …' if len(header) > 6 else ''})")
            rows = []
            for r in reader:
                if None in r or any(r.get(k) is None for k in REQUIRED_COLUMNS):
                    raise ConfigError(f"{path} line {reader.line_num}: {len(header)} columns expected; "
                                      "the table is damaged (move it away or fix that line)")
                rows.append({k: (r.get(k) or "") for k in COLUMNS} | {k: v for k, v in r.items() if k not in COLUMNS})
            return rows
    except (csv.Error, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path} is not a readable results table: {exc}") from None


class Table:
    """The results table on disk: rows appended and flushed (fsync) as runs finish.

    A table written by an older version (other columns) is rewritten once with today's
    columns; its rows keep their values, the new columns empty.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.rows = read_table(path)
        header = _header(path)
        if header != COLUMNS:
            self._rewrite()
        self._open()

    def _open(self) -> None:
        self._fh = open(self.path, "a", newline="")  # noqa: SIM115  (kept open for the sweep)
        self._writer = csv.DictWriter(self._fh, fieldnames=COLUMNS, extrasaction="ignore")

    def _rewrite(self) -> None:
        tmp = self.path + ".tmp"
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(self.rows)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def append(self, row: dict) -> None:
        self._writer.writerow(row)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows.append({k: str(row.get(k, "")) for k in COLUMNS})

    def drop(self, keys: set[tuple]) -> None:
        """Remove the rows of these cells (to run them again): rewrite the file without them."""
        if not any(row_key(r) in keys for r in self.rows):
            return
        self._fh.close()
        self.rows = [r for r in self.rows if row_key(r) not in keys]
        self._rewrite()
        self._open()

    def close(self) -> None:
        self._fh.close()


def _header(path: str) -> list[str] | None:
    if not os.path.exists(path):
        return None
    with open(path, newline="") as fh:
        return next(csv.reader(fh), None)


def condition_order(name: str) -> tuple:
    """Sort key of a condition name: nominal first, then by kind and value (push=50 before push=100)."""
    m = re.match(r"([a-z]+)=([-+0-9.]+)", name)
    return (0, "", 0.0) if name == "nominal" else ((1, m.group(1), float(m.group(2))) if m else (2, name, 0.0))


def push_recovery(rows: list[dict]) -> dict[str, dict[float, bool]]:
    """controller (``controller@robot`` off Talos) -> {push [N]: survived}, over the ``stand`` rows."""
    out: dict[str, dict[float, bool]] = defaultdict(dict)
    for r in rows:
        if r["task"] != "stand":
            continue
        m = re.fullmatch(r"push=([0-9.]+)", r["condition"])
        p = float(m.group(1)) if m else (0.0 if r["condition"] == "nominal" else None)
        if p is None:
            continue
        ok = r["success"] == "True"
        key = r["controller"] if r["robot"] == "talos" else f"{r['controller']}@{r['robot']}"
        out[key][p] = out[key].get(p, True) and ok
    return dict(out)
