"""``avoidman-bench``: performance of the controllers, the planner, AMSIP and whole episodes.

Usage::

    avoidman-bench [--quick] [--json FILE] [--peer pink] [--skip-graph]

Reports, for the PA10 (``pa10_straight``) and the planar 4-link arm (``planar_af``), median and
p99 over many repetitions on this machine (see docs/PERFORMANCE.md):

* ``controller_step_us`` per mode: one ``compute_command`` (pinocchio kinematics, DLS, N l);
* ``planner_generation_us``: one planner period, p = 3 populations of 64 (IK + AMSIP of every
  individual, niching, breeding, reachability DP with its transition checks), and
  ``planner_candidates_us``, the IK + AMSIP part alone, and ``planner_generation_after_idle_us``,
  the period after 3 ms asleep as a node waits for its inputs (on a shared host the caches lose
  the planner's data meanwhile);
* ``amsip_eval_us`` (one configuration) and ``amsip_batch_us_per_config`` (a batch of 256);
* ``episode_realtime_factor_inprocess`` (``avoidman-run``'s loop) and
  ``episode_realtime_factor_graph`` (``avoidman-launch`` in lockstep), with the graph's overhead
  per step next to the DDS transport floor ``dds_roundtrip_us`` (a serialized JointState round
  trip between two processes through the nodes' ``EventsExecutor``) and the peak RSS of every
  node process; each episode runs 3 times (once with ``--quick``) and the median run is reported,
  with every run's factor. Each lockstep run follows a round trip and the same episode
  in-process, back to back: the overhead is the median of those pairs' differences;
* the lockstep step's critical path in-process (camera measurement, plan, command, RK4 step),
  back to back and with each stage after 3 ms asleep as a node waits for its input: what the
  host's caches leave of the graph's speed before any message is sent;
* the share of the machine's CPU time each phase used and the share the hypervisor stole
  (``/proc/stat``): on a shared VM, what a slow figure owes to the host;
* the realtime mode at 100 Hz (``--realtime --set simulation.step_s=0.01``): missed deadlines;
* references measured side by side: pinocchio Jacobian + numpy pinv + projector, and (if pin-pink
  is installed: ``pip install -e .[peer]``) pink's solve_ik; ``--peer pink`` adds whole episodes of
  pink's differential IK next to our multi-preview and predictive runs.

* ``geometry``: our capsule clearances against coal (``pin.computeDistances``) on the same
  inputs, the planner's batch of 3 × 64 PA10 configurations and the per-step truth check: µs
  each, share of the period h, coal / ours (:mod:`avoidman_ros.bench.geometry`);
* the peak RSS of a fresh interpreter importing rclpy, pinocchio and numpy, the reference of the
  nodes' memory (with the node graph).

Every figure is printed next to its target and whether it is met, and the targets that are held
as ratios (``ratios`` in the JSON: :mod:`avoidman_ros.bench.ratios`) beside the reference of the
same run they are divided by; the clearance and AMSIP of our
episodes against pink's are printed as comparisons (whose is larger), counted apart. ``--quick``
(< 2 min) uses fewer repetitions and shortened episodes; the figures are then indicative. DDS
stays on loopback: every process runs with ``node_environment`` (localhost discovery) on a random
domain id.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from avoidman_ros.cli.common import OneLineParser

if TYPE_CHECKING:  # the bench's modules are imported when a run starts, not at --help
    from avoidman_ros.bench.fixtures import Recording

#: Scenarios of the compute figures: the PA10 and the planar 4-link arm.
SCENARIOS = ("pa10_straight", "planar_af")

#: Scenario of the geometry figures (our capsule clearances against coal).
GEOMETRY_SCENARIO = "pa10_straight"


def _settings(quick: bool) -> dict:
    if quick:
        return {
            "recording_s": {"pa10_straight": 2.0, "planar_af": 3.0},
            "controller_repetitions": 300,
            "planner_repetitions": 40,
            "amsip_repetitions": 300,
            "batch_repetitions": 20,
            "geometry_batch_repetitions": 20,
            "geometry_single_repetitions": 300,
            "import_rss_runs": 1,
            "reference_repetitions": 300,
            "inprocess_s": {"pa10_straight": 3.0, "planar_af": 6.0},
            "lockstep_s": 6.0,
            "critical_path_s": 6.0,
            "realtime_s": 10.0,
            "dds_count": 300,
            "episode_runs": 1,
            "peer_s": {"pa10_straight": 3.0, "planar_af": 6.0},
        }
    return {
        "recording_s": {"pa10_straight": 6.0, "planar_af": 10.0},
        "controller_repetitions": 3000,
        "planner_repetitions": 300,
        "amsip_repetitions": 3000,
        "batch_repetitions": 100,
        "geometry_batch_repetitions": 100,
        "geometry_single_repetitions": 2000,
        "import_rss_runs": 3,
        "reference_repetitions": 2000,
        "inprocess_s": {"pa10_straight": None, "planar_af": None},  # whole episodes
        "lockstep_s": None,
        "critical_path_s": 12.0,
        "realtime_s": 60.0,
        "dds_count": 2000,
        "episode_runs": 3,
        "peer_s": {"pa10_straight": None, "planar_af": None},
    }


def build_parser() -> OneLineParser:
    """The command line of ``avoidman-bench``."""
    parser = OneLineParser(
        prog="avoidman-bench", description="Benchmarks with targets (see docs/PERFORMANCE.md)."
    )
    parser.add_argument(
        "--quick", action="store_true", help="fewer repetitions, shortened episodes (< 2 min)"
    )
    parser.add_argument("--json", metavar="FILE", help="write every figure as one JSON object")
    parser.add_argument(
        "--peer", choices=("pink",), help="also run pink's differential IK episodes side by side"
    )
    parser.add_argument(
        "--skip-graph",
        action="store_true",
        help="skip the node-graph, realtime and DDS measurements",
    )
    return parser


def _log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def _stats_dict(stats) -> dict:
    return stats.to_dict()


def _compute_figures(name: str, settings: dict, pink_version: str | None) -> tuple[dict, Recording]:
    """Controller, reference, planner and AMSIP timings of one scenario, and its recording."""
    from avoidman_ros.bench import compute, fixtures
    from avoidman_ros.bench import peer as peer_module
    from avoidman_ros.bench.timing import measure_interleaved

    _log(f"{name}: recording {settings['recording_s'][name]} s of a multi_preview episode")
    recording = fixtures.record(name, settings["recording_s"][name])
    figures: dict = {}
    # Our controller modes and the references they are compared with, timed in the same rounds.
    _log(
        f"{name}: controller steps, pinocchio reference"
        + (", pink solve_ik (hand + posture tasks)" if pink_version else "")
    )
    steps = compute.controller_step_calls(recording, settings["controller_repetitions"])
    subjects = {f"controller_step_us[{mode}]": call for mode, call in steps.items()}
    subjects["pinocchio_pinv_projector_us"] = compute.pinocchio_pseudo_inverse_call(
        recording, settings["reference_repetitions"]
    )
    if pink_version:
        subjects.update(peer_module.pink_solve_calls(recording, settings["reference_repetitions"]))
    timed = measure_interleaved(subjects)
    figures["controller_step_us"] = {
        mode: _stats_dict(timed[f"controller_step_us[{mode}]"]) for mode in steps
    }
    for key, stats in timed.items():
        if not key.startswith("controller_step_us["):
            figures[key] = _stats_dict(stats)
    _log(f"{name}: planner")
    for key, stats in compute.time_planner(recording, settings["planner_repetitions"]).items():
        figures[key] = _stats_dict(stats)
    _log(f"{name}: AMSIP")
    for key, stats in compute.time_amsip(
        recording, settings["amsip_repetitions"], settings["batch_repetitions"]
    ).items():
        figures[key] = _stats_dict(stats)
    return figures, recording


def _lockstep_record(
    probes: list[dict], inprocess_runs: list[dict], graph_runs: list[dict]
) -> dict:
    """The median graph run, with its hops and the overhead of the back-to-back triples."""
    from avoidman_ros.bench import graph
    from avoidman_ros.bench.timing import median_run

    record = median_run(graph_runs)
    if "error" in record:
        return record
    record["hops"] = graph.LOCKSTEP_HOPS
    pairs = graph.lockstep_pairs(probes, inprocess_runs, graph_runs)
    if pairs:
        record["overhead_per_step_us"] = median_run(pairs, key="overhead_per_step_us")[
            "overhead_per_step_us"
        ]
        record["pairs"] = pairs
    return record


def _graph_lockstep(results: dict, settings: dict) -> None:
    """The lockstep graph on planar_af, each run paired with a round trip and an in-process run.

    Each repetition measures, back to back, the DDS round trip, the same episode in-process and
    through the graph: the overhead per step is the median of the pairs' differences and its bound
    comes from round trips of the same minutes, since a shared VM's speed drifts between phases
    (the in-process factor alone has been seen to swing from 23× to 42× within an hour).
    """
    from avoidman_ros.bench import compute, graph
    from avoidman_ros.bench.timing import median_run

    lockstep_s = settings["lockstep_s"]
    overrides = [] if lockstep_s is None else [f"simulation.duration_s={lockstep_s}"]
    probes, inprocess_runs, critical_paths, graph_runs = [], [], [], []
    composed_runs = []
    for index in range(settings["episode_runs"]):
        _log(
            f"planar_af: pair {index + 1} of {settings['episode_runs']}: DDS round trip,"
            " in-process episode, its critical path after idle, node graph (lockstep), the same"
            " graph composed"
        )
        probes.append(graph.measure_dds_roundtrip(settings["dds_count"]))
        inprocess_runs.append(
            compute.run_inprocess_episode("planar_af", "multi_preview", lockstep_s)
        )
        critical_paths.append(
            compute.time_critical_path("planar_af", "multi_preview", settings["critical_path_s"])
        )
        graph_runs.append(graph.run_launch("planar_af", "multi_preview", overrides))
        composed_runs.append(
            graph.run_launch("planar_af", "multi_preview", overrides, compose=True)
        )
    results["dds_roundtrip_us"] = median_run(probes, key="median_us")
    lockstep = _lockstep_record(probes, inprocess_runs, graph_runs)
    # The run with the median after-idle path (the lower middle for an even count), as median_run
    # picks episodes; its key is nested, so it is picked here.
    ordered = sorted(
        critical_paths, key=lambda path: path["after_idle"].get("critical_path_us", math.inf)
    )
    critical_path = dict(ordered[(len(ordered) - 1) // 2])
    critical_path["runs_realtime_factor_ceiling"] = [
        path["realtime_factor_ceiling"] for path in critical_paths
    ]
    results["critical_path"] = critical_path
    if "error" not in lockstep:
        if critical_path["realtime_factor_ceiling"] is not None:
            lockstep["note"] = (
                f"in-process critical path after {1e3 * critical_path['idle_s']:.0f} ms asleep:"
                f" {critical_path['after_idle']['critical_path_us']:.0f} µs,"
                f" at most {critical_path['realtime_factor_ceiling']:.1f}×"
            )
        computes = lockstep.get("node_compute_us", {})
        if computes and "error" not in computes:
            # Where a lockstep step goes: each node's own compute (median, from the bag's
            # /diagnostics) and the rest (transport, executors, serialisation, waiting).
            total = sum(value["median_us"] for value in computes.values())
            lockstep["node_compute_sum_us"] = total
            lockstep["residual_per_step_us"] = lockstep["wall_per_step_us"] - total
        results["node_peak_rss_mib"] = lockstep.get("node_peak_rss_mib", {})
    results["episodes"]["graph_lockstep"] = {"planar_af": lockstep}
    composed = _lockstep_record(probes, inprocess_runs, composed_runs)
    if "error" not in composed:
        results["composed_peak_rss_mib"] = composed.get("node_peak_rss_mib", {})
    results["episodes"]["graph_lockstep_composed"] = {"planar_af": composed}


def run(quick: bool, peer: str | None, skip_graph: bool) -> dict:
    """Every measurement; the results dict that :func:`report` prints."""
    from avoidman_ros.bench import compute, graph
    from avoidman_ros.bench import peer as peer_module
    from avoidman_ros.bench.timing import host_cpu_during, machine_record, median_run

    settings = _settings(quick)
    pink_version = peer_module.pink_available()
    results: dict = {
        "machine": machine_record(),
        "quick": quick,
        "settings": settings,
        "pink": pink_version if pink_version else "pink not installed",
        "compute": {},
        "episodes": {},
    }
    started = time.perf_counter()
    host = results["host_cpu"] = {}
    results["step_s"] = {}
    with host_cpu_during(host, "compute"):
        for name in SCENARIOS:
            figures, recording = _compute_figures(name, settings, pink_version)
            results["compute"][name] = figures
            results["step_s"][name] = recording.scenario.simulation.step_s
            if name == GEOMETRY_SCENARIO:
                from avoidman_ros.bench.geometry import time_geometry

                _log(f"{name}: capsule clearances, ours and coal (planner batch, truth check)")
                results["geometry"] = time_geometry(
                    recording,
                    settings["geometry_batch_repetitions"],
                    settings["geometry_single_repetitions"],
                )
    results["episodes"]["inprocess"] = {}
    with host_cpu_during(host, "inprocess"):
        for name in SCENARIOS:
            _log(f"{name}: in-process multi_preview episode")
            results["episodes"]["inprocess"][name] = median_run(
                [
                    compute.run_inprocess_episode(
                        name, "multi_preview", settings["inprocess_s"][name]
                    )
                    for _ in range(settings["episode_runs"])
                ]
            )
    if not skip_graph:
        _log("peak RSS of a fresh interpreter importing rclpy, pinocchio and numpy")
        results["import_peak_rss_mib"] = graph.measure_import_peak_rss(settings["import_rss_runs"])
        with host_cpu_during(host, "graph_lockstep"):
            _graph_lockstep(results, settings)
        _log(f"planar_af: node graph, realtime 100 Hz for {settings['realtime_s']} s")
        with host_cpu_during(host, "graph_realtime"):
            realtime = graph.run_launch(
                "planar_af",
                "multi_preview",
                ["simulation.step_s=0.01", f"simulation.duration_s={settings['realtime_s']}"],
                realtime=True,
            )
        results["episodes"]["graph_realtime"] = {"planar_af": realtime}
    if peer == "pink":
        results["peer"] = {"episodes": {}, "compute_per_step_us": {}}
        if not pink_version:
            results["peer"]["error"] = "pink not installed (pip install -e .[peer])"
        else:
            with host_cpu_during(host, "peer"):
                for name in SCENARIOS:
                    runs, computes = {}, {}
                    for runner in ("multi_preview", "predictive1", "pink"):
                        _log(f"{name}: side-by-side episode, {runner}")
                        run_result = peer_module.run_compared_episode(
                            name, runner, settings["peer_s"][name]
                        )
                        runs[runner] = run_result.summary
                        computes[runner] = _stats_dict(run_result.compute)
                    results["peer"]["episodes"][name] = runs
                    results["peer"]["compute_per_step_us"][name] = computes
    results["bench_wall_s"] = time.perf_counter() - started
    try:
        results["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    from avoidman_ros.bench.ratios import compute_ratios
    from avoidman_ros.bench.targets import evaluate

    results["targets"] = [check.to_dict() for check in evaluate(results)]
    results["ratios"] = compute_ratios(results)
    return results


def report(results: dict) -> list[str]:
    """The printed report (:func:`avoidman_ros.bench.report.format_report`)."""
    from avoidman_ros.bench.report import format_report

    return format_report(results)


def main(argv: Sequence[str] | None = None) -> int:
    """``avoidman-bench``: measure, print the report, write ``--json``; exit status 0."""
    parser = build_parser()
    arguments = parser.parse_args(argv)
    results = run(arguments.quick, arguments.peer, arguments.skip_graph)
    from avoidman_ros.bench.peer import pink_available

    if arguments.peer == "pink" and not pink_available():
        print(
            "avoidman-bench: pink not installed (pip install -e .[peer]);"
            " the peer runs are skipped",
            file=sys.stderr,
        )
    print("\n".join(report(results)))
    if arguments.json is not None:
        with open(arguments.json, "w") as stream:
            json.dump(results, stream, indent=2, default=float)
            stream.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
