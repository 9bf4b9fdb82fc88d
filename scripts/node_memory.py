#!/usr/bin/env python3
"""Where a kernel-running node's memory goes, stage by stage, in one fresh interpreter.

Usage: .venv/bin/python scripts/node_memory.py [--scenario planar_af] [--mode multi_preview]

Prints, after each stage a node goes through before its first step, the resident set (VmRSS),
its peak (VmHWM) and its two parts from /proc/self/status: anonymous pages (this process's own)
and file-backed pages (shared libraries, shared with every other process that maps them):

1. ``rclpy + pinocchio + numpy``: the floor every node has (the bench's reference);
2. ``+ numba``: the compiler's modules and llvmlite's library; numba also imports ``coverage``
   and ``scipy`` when they are installed (for coverage reports and BLAS), printed as it finds;
3. ``+ one kernel called``: one small compiled kernel (the Jacobi SVD of a 2 × 2 matrix) loaded
   from numba's cache and called: what any process that runs a compiled kernel holds at least
   (numba sets up its CPU target, LLVM's code is paged in);
4. ``+ node modules``: the scenario, the core and the node graph modules;
5. ``+ kernels``: :func:`avoidman_ros.core.episode.warm_up_kernels` loads (or compiles) every
   compiled kernel the nodes run and calls each once, as a node does before announcing ready.
"""

from __future__ import annotations

import argparse
import sys


def status_mib() -> dict[str, float]:
    """VmRSS, VmHWM, RssAnon and RssFile of this process, MiB."""
    values = {}
    with open("/proc/self/status") as stream:
        for line in stream:
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM", "RssAnon", "RssFile"):
                values[key] = int(rest.split()[0]) / 1024.0
    return values


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="planar_af")
    parser.add_argument("--mode", default="multi_preview")
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    rows = []

    import numpy  # noqa: F401
    import pinocchio  # noqa: F401
    import rclpy  # noqa: F401

    rows.append(("rclpy + pinocchio + numpy", status_mib()))
    import numba  # noqa: F401

    found = [name for name in ("coverage", "scipy") if sys.modules.get(name) is not None]
    rows.append(
        (f"+ numba (imported {', '.join(found) or 'neither coverage nor scipy'})", status_mib())
    )
    import numpy as np

    from avoidman_ros.core.small_svd import compute_jacobi_svd

    compute_jacobi_svd(np.eye(2))
    rows.append(("+ one kernel called (numba's floor)", status_mib()))
    from avoidman_ros.core.episode import warm_up_kernels
    from avoidman_ros.core.scenario import load_scenario
    from avoidman_ros.nodes import graph  # noqa: F401

    scenario = load_scenario(arguments.scenario)
    rows.append(("+ node modules and scenario", status_mib()))
    print("avoidman: loading the compiled kernels (a first run compiles them)", file=sys.stderr)
    warm_up_kernels(scenario, arguments.mode, arguments.seed)
    rows.append((f"+ kernels ({arguments.scenario}, {arguments.mode})", status_mib()))

    width = max(len(name) for name, _ in rows)
    print(f"{'stage':<{width}}  VmRSS  VmHWM  RssAnon  RssFile  (MiB)")
    for name, values in rows:
        print(
            f"{name:<{width}}  {values['VmRSS']:5.0f}  {values['VmHWM']:5.0f}  "
            f"{values['RssAnon']:7.0f}  {values['RssFile']:7.0f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
