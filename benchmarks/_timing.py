"""What the benchmark scripts share: sample statistics, the machine's record, a clock pair, and
the interleaving of variants over the same states.

* :func:`stats`: median, p99, mean, min, max and count of a sample (seconds → µs by default).
* :func:`machine`: the CPU (:func:`wbc.report.cpu_name`), cores, load average before and after,
  Python, numpy, pinocchio and numba versions and the BLAS threads in use; a script takes
  :func:`load_average` when it starts and passes it in.
* :class:`Clocks`: the wall clock (``perf_counter_ns``) and this thread's CPU clock
  (``thread_time_ns``) read together: the CPU clock does not count the time other jobs on a
  shared machine preempt this one.
* :func:`interleave`: every variant on the same states, in blocks of consecutive states (warm,
  as in a replay), the variants' order drawn afresh for each block from a seeded generator, so
  that no variant always follows the same one; per variant and state its wall and CPU time.
* :func:`ratio`: variant A over variant B, state by state (median, p99) and of the medians.
* :func:`write_json`: a result document, dated, to its file.
* :func:`speed_probe`: the time of one fixed workload now, recorded beside a timed run so that a
  reader can tell the runs a shared machine's slow phase fell on (it corrects nothing).

Imported by the scripts of this folder as ``from _timing import ...`` (each puts its own folder
on ``sys.path``).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np


def stats(samples, scale: float = 1e6, suffix: str = "_us") -> dict:
    """``median``, ``p99``, ``mean``, ``min``, ``max`` (each times ``scale``, keys ending in
    ``suffix``) and ``n`` of a sample; the values are None for an empty sample.

    Args:
        samples: the sample (k,), seconds by default.
        scale: the factor to the reported unit (1e6: seconds to µs; 1: as given).
        suffix: what the keys end with (``"_us"``; ``""`` for a unitless sample).
    """
    a = np.asarray(samples, dtype=float).ravel() * scale
    keys = ("median", "p99", "mean", "min", "max")
    if a.size == 0:
        return {**{k + suffix: None for k in keys}, "n": 0}
    vals = (np.median(a), np.percentile(a, 99), a.mean(), a.min(), a.max())
    return {**{k + suffix: float(v) for k, v in zip(keys, vals, strict=True)}, "n": int(a.size)}


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages now."""
    return [float(x) for x in os.getloadavg()]


def blas_threads() -> dict[str, int]:
    """The thread count of each BLAS and OpenMP library loaded (threadpoolctl), by library name."""
    from threadpoolctl import threadpool_info

    return {f"{i['user_api']}:{i.get('internal_api', i.get('prefix', '?'))}": int(i["num_threads"])
            for i in threadpool_info()}


def machine(load_before: Sequence[float], **extra) -> dict:
    """The record of the machine and software a benchmark ran on (``extra``: more entries,
    e.g. a reference library's version)."""
    from importlib.metadata import PackageNotFoundError, version

    import pinocchio as pin

    from wbc.report import cpu_name

    try:
        numba = version("numba")
    except PackageNotFoundError:
        numba = "-"
    return {"cpu": cpu_name(), "cpu_count": os.cpu_count(), "load_average_before": list(load_before),
            "load_average_after": load_average(), "python": platform.python_version(), "numpy": np.__version__,
            "pinocchio": pin.__version__, "numba": numba, "blas_threads": blas_threads(), **extra}


class Clocks:
    """The wall clock and this thread's CPU clock read together.

    ``c = Clocks(); ...; wall, cpu = c.lap()`` gives the seconds since the last read (or the
    construction) on each clock."""

    def __init__(self) -> None:
        self._t, self._c = time.perf_counter_ns(), time.thread_time_ns()

    def lap(self) -> tuple[float, float]:
        c, t = time.thread_time_ns(), time.perf_counter_ns()
        out = ((t - self._t) * 1e-9, (c - self._c) * 1e-9)
        self._t, self._c = time.perf_counter_ns(), time.thread_time_ns()
        return out


def interleave(variants: dict[str, Callable[..., object]], n: int, block: int = 25,
               seed: int = 0, prepare: dict[str, Callable[[int], object]] | None = None) -> dict[str, np.ndarray]:
    """Run ``variants[name](i)`` for every state i < n and every variant, in blocks of ``block``
    consecutive states, the variants' order drawn afresh for each block (``seed``).

    ``prepare[name](i)``, where given, runs before the clock starts (loading state i's task
    references into the live objects, as a behaviour does outside the control step) and its
    result is passed on: ``variants[name](i, prepare[name](i))``, only the second call timed.

    Returns:
        name -> (n, 2) array: per state, the call's wall and CPU time [s].
    """
    out = {k: np.zeros((n, 2)) for k in variants}
    names = list(variants)
    prepare = prepare or {}
    unknown = sorted(set(prepare) - set(variants))
    if unknown:
        raise KeyError(f"interleave: prepare names no variant: {unknown}; the variants are {names}")
    rng = np.random.default_rng(seed)
    for b0 in range(0, n, block):
        for k in rng.permutation(len(names)):
            name = names[k]
            step, times, pre = variants[name], out[name], prepare.get(name)
            for i in range(b0, min(b0 + block, n)):
                if pre is None:
                    clocks = Clocks()
                    step(i)
                else:
                    arg = pre(i)
                    clocks = Clocks()
                    step(i, arg)
                times[i] = clocks.lap()
    return out


def ratio(a, b) -> dict[str, float]:
    """A over B on the same states: the state-by-state ratio's median and p99, and the ratio of
    the medians."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    r = a / b
    return {"median": float(np.median(r)), "p99": float(np.percentile(r, 99)),
            "of_medians": float(np.median(a) / np.median(b))}


#: the probe's operands: a contact Jacobian's size (6, 38) times a velocity (38,)
_PROBE_J, _PROBE_V = np.linspace(0.0, 1.0, 6 * 38).reshape(6, 38), np.linspace(1.0, 2.0, 38)


def _probe_once() -> float:
    """One probe workload: the kinds of work a control step is made of (a small numpy product and
    sum, a Python loop of float arithmetic)."""
    x = float(np.sum(_PROBE_J @ _PROBE_V))
    for i in range(50):
        x = x * 0.5 + i
    return x


def speed_probe(blocks: int = 5, calls: int = 400) -> float:
    """The machine's speed now [µs]: the median over ``blocks`` blocks of the mean time of one
    :func:`_probe_once` (``calls`` per block) on this thread's CPU clock. The same workload every
    time: on one machine it reads the same in the same phase and higher in a slow one (a shared
    machine's other tenants), so a run's probe tells which phase it ran in."""
    times = []
    for _ in range(blocks):
        t0 = time.thread_time()
        for _ in range(calls):
            _probe_once()
        times.append((time.thread_time() - t0) / calls)
    return float(np.median(times) * 1e6)


def write_json(path: Path, doc: dict) -> None:
    """Write ``doc`` (its ``date`` set to now, UTC, after ``benchmark`` when it has one) to ``path``."""
    doc = {k: v for k, v in doc.items() if k == "benchmark"} | {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")} | doc
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))
    print(f"wrote {path}")
