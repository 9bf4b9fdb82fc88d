#!/usr/bin/env python3
"""The seeds' experiments (ALGORITHMS.md §6), in-process, written as README tables.

Usage: python3 scripts/experiments.py [--seeds 15] [--workers 2] [--out docs/experiments.json]

* planar_af (000 §VII): local, potential, single_preview (t̂ = 10 s), multi_preview (t̂ = 5 s,
  k = 0.30/0.65/0.05), path_planning — collided?, first collision time, min clearance, mean AMSIP.
* pa10_straight, pa10_curve (001/002): multi_preview vs predictive1 vs predictive2, mean AMSIP over
  ``--seeds`` seeds with its spread (the GA is random), collisions and tracking.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PLANAR_MODES = ("local", "potential", "single_preview", "multi_preview", "path_planning")
PA10_SCENARIOS = ("pa10_straight", "pa10_curve")
PA10_MODES = ("multi_preview", "predictive1", "predictive2")


def run_one(job: tuple[str, str, int, tuple[str, ...]]) -> dict:
    from avoidman_ros.core.episode import run_episode
    from avoidman_ros.core.scenario import load_scenario

    scenario, mode, seed, overrides = job
    summary = run_episode(load_scenario(scenario, list(overrides)), mode, seed).summary
    summary["overrides"] = list(overrides)
    return summary


def format_planar(rows: list[dict]) -> str:
    lines = [
        "| mode | collided | first collision [s] | min clearance [m] | mean AMSIP | mean AMSIP before first collision | tracking RMS [mm] | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        first = "—" if row["first_collision_time"] is None else f"{row['first_collision_time']:.2f}"
        lines.append(
            f"| {row['mode']} | {'yes' if row['collided'] else 'no'} | {first} | {row['min_clearance']:.3f} |"
            f" {row['amsip_mean']:.4g} | {row['amsip_mean_before_collision']:.4g} | {row['tracking_rms'] * 1e3:.2f} | {row['wall_time']:.1f} |"
        )
    return "\n".join(lines)


def format_pa10(groups: dict[tuple[str, str], list[dict]]) -> str:
    lines = [
        "| scenario | mode | mean AMSIP (mean ± sd over seeds) | min–max | runs with collision | min clearance [m] | tracking RMS [mm] (mean) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (scenario, mode), rows in groups.items():
        means = [r["amsip_mean"] for r in rows]
        spread = statistics.stdev(means) if len(means) > 1 else 0.0
        collided = sum(1 for r in rows if r["collided"])
        clearance = min(r["min_clearance"] for r in rows)
        tracking = statistics.mean(r["tracking_rms"] for r in rows) * 1e3
        lines.append(
            f"| {scenario} | {mode} | {statistics.mean(means):.4g} ± {spread:.2g} | {min(means):.4g}–{max(means):.4g} |"
            f" {collided}/{len(rows)} | {clearance:.3f} | {tracking:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=15)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--variant-seeds", type=int, default=5, help="seeds of the predictive2 m = 20 variant")
    parser.add_argument("--out", default="docs/experiments.json")
    parser.add_argument("--skip-planar", action="store_true")
    parser.add_argument("--skip-pa10", action="store_true")
    arguments = parser.parse_args()
    jobs = []
    if not arguments.skip_planar:
        jobs += [("planar_af", mode, 0, ()) for mode in PLANAR_MODES]
    if not arguments.skip_pa10:
        jobs += [(s, m, seed, ()) for s in PA10_SCENARIOS for m in PA10_MODES for seed in range(arguments.seeds)]
        # predictive2 differencing over m = 20 steps (delta = t-hat) instead of the seeds' h: the
        # seeds' eq.14 loop is unstable at these gains (controllers.PredictiveController).
        variant = ("modes.predictive2.prediction_difference_steps=20",)
        jobs += [(s, "predictive2", seed, variant) for s in PA10_SCENARIOS for seed in range(arguments.variant_seeds)]
    started = time.perf_counter()
    with ProcessPoolExecutor(arguments.workers) as pool:
        results = list(pool.map(run_one, jobs))
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    planar = [r for r in results if r["scenario"] == "planar_af"]
    if planar:
        print(format_planar(planar))
        print()
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        if r["scenario"] in PA10_SCENARIOS:
            label = r["mode"] + (" (m = 20)" if r["overrides"] else "")
            groups.setdefault((r["scenario"], label), []).append(r)
    if groups:
        print(format_pa10(groups))
    print(f"\n{len(jobs)} runs in {time.perf_counter() - started:.0f} s wall with {arguments.workers} workers")


if __name__ == "__main__":
    main()
