"""The compiled kernels' cold start: numba compiles each kernel on its first call in a fresh
install (tens of seconds each under load), then loads it from its disk cache (numba's
``cache=True``, beside the module or under ``NUMBA_CACHE_DIR``) in later processes.

:func:`warm` wraps the warm-ups that the controllers and the compiled frame path run at
construction: where numba had to compile (a cache miss), it says so on the console (stderr),
with the time it took, once per warm-up; a start that loads every kernel from the cache says
nothing.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable


def cache_misses(dispatchers: Iterable) -> int:
    """Compilations so far of these numba dispatchers (``stats.cache_misses``)."""
    return sum(sum(d.stats.cache_misses.values()) for d in dispatchers)


def warm(what: str, run: Callable[[], None], dispatchers: Iterable) -> int:
    """Run ``run`` (a warm-up that calls ``dispatchers``); if any was compiled rather than
    loaded from numba's cache, print that to stderr. Returns the number compiled."""
    ds = list(dispatchers)
    before = cache_misses(ds)
    t0 = time.perf_counter()
    run()
    n = cache_misses(ds) - before
    if n:
        print(f"wbc: compiled {n} numba kernel specialisation(s) for {what} in {time.perf_counter() - t0:.0f} s "
              "(a cold start: they are cached on disk, the next start loads them)", file=sys.stderr, flush=True)
    return n


__all__ = ["cache_misses", "warm"]
