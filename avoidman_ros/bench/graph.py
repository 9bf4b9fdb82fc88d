"""Node-graph benchmarks: episodes through ``avoidman-launch``, DDS round trip, node memory.

Lockstep and realtime episodes through ``avoidman-launch``, the DDS round trip between two
processes, the peak memory of every node process and of the bare imports every node needs.

Every process gets :func:`avoidman_ros.ros_environment.node_environment` (loopback discovery only)
on a random domain id; the launcher does the same for its nodes. Nothing is sent beyond loopback.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import tempfile
from pathlib import Path

from avoidman_ros.cli.launch import command_line
from avoidman_ros.ros_environment import MAX_DOMAIN_ID, node_environment

#: Messages per lockstep step on the critical path: state → camera → planner → controller → command.
LOCKSTEP_HOPS = 4

#: What the reference interpreter of the nodes' memory imports, then its own peak RSS in KiB.
_IMPORT_REFERENCE = (
    "import rclpy, pinocchio, numpy\n"
    "with open('/proc/self/status') as stream:\n"
    "    print(next(line.split()[1] for line in stream if line.startswith('VmHWM:')))\n"
)


def measure_import_peak_rss(runs: int, timeout_s: float = 60.0) -> dict:
    """Peak RSS (VmHWM) of fresh interpreters that import rclpy, pinocchio and numpy, nothing else.

    The floor of a node's memory: every node needs those three. Each run is a new process
    with the nodes' environment, so it loads what a node loads before its own modules.

    Args:
        runs: Interpreters started one after the other.
        timeout_s: Limit per interpreter, s.

    Returns:
        ``{"median_mib", "runs_mib"}``, or ``{"error"}`` if no run succeeded.
    """
    environment = node_environment(random_domain_id())
    peaks = []
    error = "no run"
    for _ in range(runs):
        process = subprocess.run(
            [sys.executable, "-c", _IMPORT_REFERENCE],
            env=environment,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
        if process.returncode == 0 and process.stdout.strip().isdigit():
            peaks.append(int(process.stdout.strip()) / 1024.0)
        else:
            error = (process.stderr.strip().splitlines() or ["import failed"])[-1]
    if not peaks:
        return {"error": error}
    ordered = sorted(peaks)
    return {"median_mib": ordered[(len(ordered) - 1) // 2], "runs_mib": peaks}


def lockstep_pairs(
    probes: list[dict], inprocess_runs: list[dict], graph_runs: list[dict]
) -> list[dict]:
    """Each (round trip, in-process run, graph run) triple run back to back, as one record.

    The runs of a triple share the host's state of the moment (a shared VM's speed drifts by tens
    of % over minutes), so ``overhead_per_step_us`` = graph wall/step − in-process wall/step is
    the graph's own cost rather than the drift, and ``roundtrip_us`` the transport floor of the
    same minute. Triples with a failed run are left out.

    Returns:
        Records ``{"roundtrip_us", "inprocess_wall_per_step_us", "graph_wall_per_step_us",
        "overhead_per_step_us"}`` (µs), in run order.
    """
    pairs = []
    for probe, inprocess, graph in zip(probes, inprocess_runs, graph_runs):
        if "error" in probe or "error" in inprocess or "error" in graph:
            continue
        pairs.append(
            {
                "roundtrip_us": probe["median_us"],
                "inprocess_wall_per_step_us": inprocess["wall_per_step_us"],
                "graph_wall_per_step_us": graph["wall_per_step_us"],
                "overhead_per_step_us": graph["wall_per_step_us"] - inprocess["wall_per_step_us"],
            }
        )
    return pairs


def random_domain_id() -> int:
    """A domain id for one benchmark run (1..232)."""
    return random.SystemRandom().randint(1, MAX_DOMAIN_ID)


def measure_dds_roundtrip(count: int, timeout_s: float = 90.0) -> dict:
    """JointState round trip between two processes (pong echoes), statistics in µs."""
    environment = node_environment(random_domain_id())
    pong = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "avoidman_ros.bench.dds_probe",
            "pong",
            "--timeout",
            str(timeout_s + 10.0),
        ],
        env=environment,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        ping = subprocess.run(
            [
                sys.executable,
                "-m",
                "avoidman_ros.bench.dds_probe",
                "ping",
                "--count",
                str(count),
                "--timeout",
                str(timeout_s),
            ],
            env=environment,
            capture_output=True,
            text=True,
            timeout=timeout_s + 30.0,
        )
    finally:
        pong.terminate()
        try:
            pong.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong.wait()
    lines = [line for line in ping.stdout.splitlines() if line.startswith("{")]
    if ping.returncode != 0 or not lines:
        return {
            "error": (
                lines[-1] if lines else ping.stderr.strip().splitlines()[-1:] or ["ping failed"]
            )[0]
        }
    return json.loads(lines[-1])


def node_compute_times(bag: Path) -> dict[str, dict[str, float]]:
    """Median and p99 of each node's per-step ``compute_time_us`` from the bag's /diagnostics."""
    import numpy as np

    from avoidman_ros.analysis.bag_run import status_compute_times
    from avoidman_ros.bag.reader import BagReader

    times: dict[str, list[float]] = {}
    try:
        reader = BagReader(bag)
        for message in reader.messages(["/diagnostics"]):
            stamp = int(message.message.header.stamp.sec) * 1_000_000_000 + int(
                message.message.header.stamp.nanosec
            )
            for status in message.message.status:
                for _, compute_us in status_compute_times(
                    {value.key: value.value for value in status.values}, stamp
                ):
                    times.setdefault(status.name.split("/")[0], []).append(compute_us)
        reader.close()
    except Exception as error:  # the figure is a diagnostic; never fail the run for it
        return {"error": {"message": str(error)}}  # type: ignore[dict-item]
    return {
        name: {
            "median_us": float(np.median(values)),
            "p99_us": float(np.percentile(values, 99)),
            "count": len(values),
        }
        for name, values in sorted(times.items())
    }


def run_launch(
    scenario: str,
    mode: str,
    overrides: list[str],
    realtime: bool = False,
    seed: int = 0,
    timeout_s: float = 1800.0,
    compose: bool = False,
) -> dict:
    """One ``avoidman-launch`` episode in a temporary directory (``--compose`` if ``compose``).

    Returns:
        Its summary (with ``node_peak_rss_mib``) plus ``realtime_factor`` = sim_time / stepping
        wall time, or ``{"error"}``.
    """
    with tempfile.TemporaryDirectory(prefix="avoidman-bench-") as directory:
        bag = Path(directory) / "run.mcap"
        summary_file = Path(directory) / "summary.json"
        command = command_line(scenario, mode, seed, bag, summary_file, timeout_s)
        for override in overrides:
            command += ["--set", override]
        if realtime:
            command.append("--realtime")
        if compose:
            command.append("--compose")
        process = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s + 60.0)
        if process.returncode != 0 or not summary_file.exists():
            tail = (process.stderr.strip() or process.stdout.strip()).splitlines()[-1:] or [
                "launch failed"
            ]
            return {"error": tail[0]}
        summary = json.loads(summary_file.read_text())
        summary["node_compute_us"] = node_compute_times(bag)
    stepping_wall = summary.get("wall_time") or 0.0
    summary["realtime_factor"] = summary["sim_time"] / stepping_wall if stepping_wall > 0 else None
    summary["wall_per_step_us"] = 1e6 * stepping_wall / max(summary["steps"], 1)
    return summary
