"""How fast the host runs just now: a fixed piece of pure-Python work, timed before and after a benchmark.

On a shared or throttled machine the same code can run 1.5-2x slower from one minute to the next, so
a benchmark's figures compare only with figures measured when this probe read about the same. It is
no score of the machine: it times the interpreter's loop, which is what most of skydesign's
per-element Python code is bound by.
"""

from __future__ import annotations

import time

#: Iterations of the probe's loop (about 0.8 s on a 2 GHz core).
PROBE_LOOPS = 3_000_000


def probe_s(repeats: int = 3) -> float:
    """The least of ``repeats`` timings of `PROBE_LOOPS` iterations of ``s += i * i``, seconds."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        s = 0
        for i in range(PROBE_LOOPS):
            s += i * i
        best = min(best, time.perf_counter() - t)
    return best


def say_probe(when: str) -> None:
    """Print the probe's time with ``when`` (``before``, ``after``) and the wall clock (UTC)."""
    print(f"host probe {when}: {probe_s():.3f} s for {PROBE_LOOPS:,} Python loop iterations "
          f"({time.strftime('%H:%M', time.gmtime())} UTC; slower than usual = a loaded or throttled host)", flush=True)
