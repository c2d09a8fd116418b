"""How fast the host runs just now: fixed pieces of work, timed before and after a benchmark.

On a shared or throttled machine the same code can run 1.5-2x slower from one minute to the next, so
a benchmark's figures compare only with figures measured when this probe read about the same. It is
no score of the machine: it times the interpreter's loop (what skydesign's per-element Python code is
bound by) and a numpy sort of a few megabytes (array passes through memory).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

#: Iterations of the probe's Python loop (about 0.3 s on a 2 GHz core).
PROBE_LOOPS = 3_000_000
#: Values the probe sorts (8 MB of float64).
PROBE_SORT = 1_000_000


def _loop() -> float:
    t = time.perf_counter()
    s = 0
    for i in range(PROBE_LOOPS):
        s += i * i
    return time.perf_counter() - t


def _sort() -> float:
    values = np.random.default_rng(0).random(PROBE_SORT)
    t = time.perf_counter()
    np.sort(values)
    return time.perf_counter() - t


def probe_s(repeats: int = 5) -> tuple[float, float]:
    """The median of ``repeats`` timings of `PROBE_LOOPS` iterations of ``s += i * i`` and of a sort of
    `PROBE_SORT` random floats, seconds."""
    return statistics.median(_loop() for _ in range(repeats)), statistics.median(_sort() for _ in range(repeats))


def say_probe(when: str) -> None:
    """Print the probe's times with ``when`` (``before``, ``after``) and the wall clock (UTC)."""
    loop_s, sort_s = probe_s()
    print(f"host probe {when} ({time.strftime('%H:%M', time.gmtime())} UTC): {PROBE_LOOPS:,} Python loop iterations "
          f"{loop_s:.3f} s, a sort of {PROBE_SORT:,} floats {1000 * sort_s:.1f} ms (slower = a loaded or throttled host)",
          flush=True)
