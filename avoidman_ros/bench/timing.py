"""Repetition statistics and the machine record of a benchmark run."""

from __future__ import annotations

import datetime
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Stats:
    """Wall-clock statistics of repeated calls, in microseconds.

    Attributes:
        median_us: Median wall time of one call.
        p99_us: 99th percentile.
        mean_us: Mean.
        min_us: Fastest call.
        cpu_median_us: Median CPU time of the calling thread (less sensitive to other load).
        repetitions: Timed calls (warm-up excluded).
    """

    median_us: float
    p99_us: float
    mean_us: float
    min_us: float
    cpu_median_us: float
    repetitions: int

    def to_dict(self) -> dict:
        return {key: (round(value, 2) if isinstance(value, float) else value) for key, value in asdict(self).items()}

    def scaled(self, factor: float) -> "Stats":
        """Every time multiplied by ``factor`` (e.g. per configuration of a batch)."""
        return Stats(
            self.median_us * factor, self.p99_us * factor, self.mean_us * factor, self.min_us * factor,
            self.cpu_median_us * factor, self.repetitions,
        )


def summarise(wall_s: Sequence[float], cpu_s: Sequence[float]) -> Stats:
    """Statistics of per-call times given in seconds."""
    wall = np.asarray(wall_s, dtype=float) * 1e6
    cpu = np.asarray(cpu_s, dtype=float) * 1e6
    return Stats(
        median_us=float(np.median(wall)),
        p99_us=float(np.percentile(wall, 99)),
        mean_us=float(np.mean(wall)),
        min_us=float(np.min(wall)),
        cpu_median_us=float(np.median(cpu)),
        repetitions=int(wall.size),
    )


def median_run(runs: Sequence[dict], key: str = "wall_per_step_us") -> dict:
    """The run whose ``key`` is the median of ``runs`` (the lower middle one for an even count),
    with every run's ``key`` and realtime factor attached as ``runs_<key>`` and
    ``runs_realtime_factor``.

    A whole episode is one sample of a noisy machine (on the 2-core VM repeated episodes varied
    by ±15 %), so the bench repeats it and reports the middle run instead of whichever came first.
    Runs that failed (an ``error`` key) are left out; if all failed, the first is returned.

    Args:
        runs: Episode summaries, each with ``key`` unless it has ``error``.
        key: The figure that orders the runs.

    Returns:
        A copy of the median run plus the lists (in run order).
    """
    good = [run for run in runs if "error" not in run]
    if not good:
        return dict(runs[0])
    ordered = sorted(good, key=lambda run: run[key])
    chosen = dict(ordered[(len(ordered) - 1) // 2])
    chosen[f"runs_{key}"] = [run[key] for run in good]
    chosen["runs_realtime_factor"] = [run.get("realtime_factor") for run in good]
    return chosen


def measure(call: Callable[[int], object], repetitions: int, warmup: int = 5) -> Stats:
    """Time ``call(i)`` for i = 0..repetitions−1 after ``warmup`` untimed calls.

    ``i`` lets the caller cycle through recorded inputs (a realistic mix of configurations rather
    than one configuration repeated).
    """
    for i in range(warmup):
        call(i)
    wall, cpu = [], []
    wall_clock, cpu_clock = time.perf_counter, time.thread_time
    for i in range(repetitions):
        c0 = cpu_clock()
        w0 = wall_clock()
        call(i)
        w1 = wall_clock()
        c1 = cpu_clock()
        wall.append(w1 - w0)
        cpu.append(c1 - c0)
    return summarise(wall, cpu)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as stream:
            for line in stream:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _memory_gib() -> float | None:
    try:
        with open("/proc/meminfo") as stream:
            for line in stream:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 1024**2, 1)
    except OSError:
        pass
    return None


def machine_record() -> dict:
    """Date, CPU, cores, memory, load and library versions of this run."""
    import numpy
    import pinocchio

    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "memory_gib": _memory_gib(),
        "load_average_1_5_15": load,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "pinocchio": pinocchio.__version__,
        "platform": platform.platform(),
    }
