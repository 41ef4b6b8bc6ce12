"""What the benchmarks share: the processor's name (each prints it) and median wall times.

A benchmark runs as ``python bench/NAME.py``, so this folder is on ``sys.path`` and
``from _common import cpu_name, median_time`` finds this module.
"""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable
from typing import Any


def cpu_name() -> str:
    """The processor's model name (Linux /proc/cpuinfo, else platform.processor())."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def timed(fn: Callable[[], Any], runs: int) -> tuple[Any, float]:
    """(what the last of ``runs`` calls of ``fn`` returned, the median wall time in seconds)."""
    times, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, statistics.median(times)


def median_time(fn: Callable[[], Any], runs: int = 7) -> float:
    """The median wall time in seconds of ``runs`` calls of ``fn``."""
    return timed(fn, runs)[1]
