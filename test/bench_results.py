"""Small results dicts in the shape ``avoidman-bench`` writes, for the bench's plumbing tests."""

from __future__ import annotations


def bench_stats(median: float) -> dict:
    """A timing record whose every statistic is ``median``, µs."""
    return {
        "median_us": median,
        "p99_us": 2 * median,
        "mean_us": median,
        "min_us": median,
        "cpu_median_us": median,
        "repetitions": 10,
    }


def bench_results(pink: bool) -> dict:
    """A small results dict of every kind the bench writes (``pink``: with a pink figure)."""
    modes = ("local", "potential", "single_preview", "multi_preview", "predictive1", "predictive2")
    steps = {mode: bench_stats(40.0) for mode in modes}
    pa10 = {"controller_step_us": steps, "planner_generation_us": bench_stats(6000.0)}
    if pink:
        pa10["pink_solve_ik_us[quadprog]"] = bench_stats(80.0)
    episode = {
        "steps": 100,
        "sim_time": 3.0,
        "wall_time": 0.5,
        "realtime_factor": 6.0,
        "wall_per_step_us": 5000.0,
    }
    lockstep = dict(
        episode, realtime_factor=2.0, wall_per_step_us=15000.0, overhead_per_step_us=10000.0, hops=4
    )
    realtime = dict(episode, steps=1000, sim_time=10.0, missed_deadlines=5, stale_commands=20)
    return {
        "machine": {
            "date_utc": "2026-01-01 00:00 UTC",
            "cpu": "cpu",
            "cores": 2,
            "memory_gib": 1.0,
            "load_average_1_5_15": [0.0, 0.0, 0.0],
            "python": "3",
            "numpy": "2",
            "pinocchio": "4",
        },
        "quick": True,
        "pink": "4" if pink else "pink not installed",
        "compute": {"pa10_straight": pa10, "planar_af": {"controller_step_us": steps}},
        "episodes": {
            "inprocess": {"planar_af": episode},
            "graph_lockstep": {"planar_af": lockstep},
            "graph_realtime": {"planar_af": realtime},
        },
        "dds_roundtrip_us": bench_stats(300.0),
        "bench_wall_s": 1.0,
    }
