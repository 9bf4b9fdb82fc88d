"""``avoidman-launch``: one episode through the ROS 2 node graph, recorded to MCAP.

Starts ``recorder``, ``camera_window``, ``planner``, ``controller`` and ``simulator`` as separate
processes on a run-specific ``ROS_DOMAIN_ID`` with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
lets them discover each other (each node announces ready once its subscribers, the recorder
included, are matched; the simulator starts stepping only then), shows progress, waits for the
episode to end, stops every node with SIGINT (the recorder finalises the bag) and prints the same
summary as ``avoidman-run`` plus ``bag``.

Usage::

    avoidman-launch --scenario planar_af --mode multi_preview --seed 0 --json out.json
    avoidman-launch --scenario pa10_straight --mode predictive1 --realtime --bag bags/rt.mcap
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import yaml

from avoidman_ros.cli.common import (
    OneLineParser,
    TerminalProgress,
    check_creatable,
    check_output_file,
    load_scenario_or_exit,
    parse_positive_seconds,
    parse_seed,
)
from avoidman_ros.core.controllers import CONTROLLER_MODES
from avoidman_ros.core.episode import warm_up_kernels
from avoidman_ros.core.metrics import format_summary
from avoidman_ros.ros_environment import MAX_DOMAIN_ID, node_environment

#: Episode nodes in start order (the simulator last: it waits for the others anyway).
NODE_NAMES = ("recorder", "camera_window", "planner", "controller", "simulator")

#: Every topic of the graph, recorded into the bag (README "Topics").
RECORDED_TOPICS = (
    "/clock",
    "/joint_states",
    "/joint_command",
    "/camera/targets",
    "/camera/obstacles",
    "/camera/window",
    "/planner/imaginary_manipulators",
    "/planner/peaks",
    "/planner/amsip",
    "/planner/markers",
    "/controller/predictions",
    "/avoidman/metrics",
    "/avoidman/markers",
    "/avoidman/summary",
    "/avoidman/ready",
    "/diagnostics",
)

#: Nodes whose loss mid-episode the graph handles (fallback or halt), so the run goes on.
FAULT_TOLERANT_NODES = ("camera_window", "planner", "controller")

#: Seconds to wait for nodes to stop after SIGINT before SIGKILL.
STOP_TIMEOUT_S = 20.0

#: Signals that end a run like Ctrl-C: SIGINT, SIGTERM (kill, timeout, systemd) and SIGHUP
#: (terminal closed). The nodes run in their own sessions, so on SIGTERM/SIGHUP's default action
#: they would outlive the launcher with the bag unfinalised.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class _PlainDumper(yaml.SafeDumper):
    """YAML without anchors/aliases: rcl's parameter-file parser rejects them."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def default_bag_path(scenario: str, mode: str, seed: int) -> Path:
    """``bags/<scenario>_<mode>_s<seed>_<UTC time>.mcap`` under the current directory."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return Path("bags") / f"{scenario}_{mode}_s{seed}_{stamp}.mcap"


def run_domain_id() -> int:
    """A domain id for this run, spread by process id so concurrent runs rarely share one."""
    return 1 + os.getpid() % MAX_DOMAIN_ID


def node_parameters(
    scenario: str, mode: str, seed: int, overrides: Sequence[str], bag: Path, summary_path: Path, realtime: bool, metadata: dict
) -> dict:
    """The ``--params-file`` contents for every node (``ros__parameters`` per node name)."""
    shared = {"scenario": scenario, "mode": mode, "seed": seed, "overrides": list(overrides) or [""], "use_sim_time": True}
    # Each count names who must be subscribed before the node may announce ready (the recorder is
    # one of them on every topic), so nothing published after the start is lost.
    sim_time_nodes = 4  # camera_window, planner, controller, recorder subscribe /clock
    camera_obstacle_readers = 2 + (1 if mode == "potential" else 0)
    # The inputs whose writers each node's readers must have matched before it announces ready
    # (graph.Readiness: a best-effort reader drops what an unmatched writer sends).
    controller_inputs = ["/joint_states:1", "/planner/imaginary_manipulators:1", "/camera/targets:1"]
    controller_inputs += ["/camera/obstacles:1"] if mode == "potential" else []
    # On the wall clock the arm keeps moving on the last command while a node waits, so the
    # fault timeouts are short (lockstep keeps the nodes' defaults: there the arm stands still
    # while waiting). Each wait is shorter than the next node's (docs/reliability/faults.md).
    realtime_timeouts = (
        {
            "planner": {"camera_timeout_s": 0.2},
            # The planner runs asynchronously: the controller answers each state at once with the
            # newest plan (its age checked against plan_staleness_s), as a servo loop must.
            "controller": {"plan_timeout_s": 0.3, "answer_at_once": True},
            "simulator": {"command_timeout_s": 0.5},
        }
        if realtime else {}
    )
    return {
        "recorder": {
            "ros__parameters": {
                "bag_path": str(bag),
                "topics": list(RECORDED_TOPICS),
                "discovery_timeout_s": 120.0,
                # JSON is YAML, and one line of it survives rcl's parameter-file parser intact.
                "metadata_yaml": json.dumps(metadata, ensure_ascii=False),
            }
        },
        "camera_window": {
            "ros__parameters": {
                **shared,
                "expected_subscribers": ["/camera/targets:2", f"/camera/obstacles:{camera_obstacle_readers}", "/camera/window:1", "/diagnostics:1"],
                "expected_publishers": ["/joint_states:1"],
            }
        },
        "planner": {
            "ros__parameters": {
                **shared,
                "expected_subscribers": [
                    "/planner/imaginary_manipulators:2",
                    "/planner/peaks:1",
                    "/planner/amsip:1",
                    "/planner/markers:1",
                    "/diagnostics:1",
                ],
                "expected_publishers": ["/joint_states:1", "/camera/targets:1", "/camera/obstacles:1"],
                **realtime_timeouts.get("planner", {}),
            }
        },
        "controller": {
            "ros__parameters": {
                **shared,
                "expected_subscribers": ["/joint_command:2", "/controller/predictions:1", "/diagnostics:1"],
                "expected_publishers": controller_inputs,
                **realtime_timeouts.get("controller", {}),
            }
        },
        "simulator": {
            "ros__parameters": {
                **shared,
                "use_sim_time": False,  # it is the clock
                "stepping": "realtime" if realtime else "lockstep",
                "required_nodes": ["camera_window", "planner", "controller"],
                "summary_path": str(summary_path),
                "progress_interval_s": 0.2,
                "expected_subscribers": [
                    "/joint_states:4",
                    f"/clock:{sim_time_nodes}",
                    "/avoidman/metrics:1",
                    "/avoidman/markers:1",
                    "/avoidman/summary:1",
                    "/diagnostics:1",
                ],
                "expected_publishers": ["/joint_command:1"],
                **realtime_timeouts.get("simulator", {}),
            }
        },
    }


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="avoidman-launch", description="Run one episode through the ROS 2 node graph and record it.")
    parser.add_argument("--scenario", required=True, help="scenario name or YAML path")
    parser.add_argument("--mode", required=True, help=f"controller mode: {', '.join(CONTROLLER_MODES)}")
    parser.add_argument("--seed", type=parse_seed, default=0, help="seed of the GA and the camera noise, 0..2147483647 (default 0)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    parser.add_argument("--bag", help="output MCAP file (default bags/<scenario>_<mode>_s<seed>_<time>.mcap)")
    parser.add_argument("--realtime", action="store_true", help="step on the wall clock at 1/h instead of lockstep")
    parser.add_argument("--json", metavar="FILE", help="write the summary (with 'bag') as one JSON object")
    parser.add_argument(
        "--timeout", type=parse_positive_seconds, default=3600.0, help="give up after this many wall seconds (default 3600)"
    )
    return parser


class NodeProcesses:
    """The node processes of one run, started and stopped together."""

    def __init__(self) -> None:
        self.processes: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.peak_rss_mib: dict[str, float] = {}
        #: Each node's CPU time (all threads, user + system) at its latest sample, and at its first
        #: sample once the episode was stepping, s.
        self.cpu_s: dict[str, float] = {}
        self.cpu_at_stepping_s: dict[str, float] = {}

    def start(self, name: str, params_file: Path, environment: dict, log_directory: Path, capture_stdout: bool = False) -> subprocess.Popen:
        log = log_directory / f"{name}.log"
        self.logs[name] = log
        command = [sys.executable, "-m", f"avoidman_ros.nodes.{name}", "--ros-args", "--params-file", str(params_file)]
        stream = open(log, "w")
        process = subprocess.Popen(
            command,
            env=environment,
            stdout=subprocess.PIPE if capture_stdout else stream,
            stderr=stream,
            text=True,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the nodes in order
        )
        self.processes[name] = process
        return process

    def failed(self, ignore: set[str] | frozenset[str] = frozenset()) -> tuple[str, int] | None:
        """A node (not in ``ignore``) that exited with an error status, if any."""
        for name, process in self.processes.items():
            if name in ignore:
                continue
            code = process.poll()
            if code not in (None, 0):
                return name, code
        return None

    def sample_usage(self, names: Sequence[str] | None = None, stepping: bool = False) -> None:
        """Read the peak RSS and CPU time of the (named) nodes still running.

        A node that ends by itself (the simulator, at the end of its episode) takes its /proc
        entry with it, so the launcher samples every node while it waits; VmHWM only grows, so the
        last sample is the peak up to then.

        Args:
            names: The nodes to sample (default: all).
            stepping: The episode is stepping: a node's first such sample starts its CPU window.
        """
        for name in self.processes if names is None else names:
            process = self.processes.get(name)
            if process is not None and process.poll() is None:
                peak = read_peak_rss_mib(process.pid)
                if peak is not None:
                    self.peak_rss_mib[name] = peak
                cpu = read_cpu_seconds(process.pid)
                if cpu is not None:
                    self.cpu_s[name] = cpu
                    if stepping:
                        self.cpu_at_stepping_s.setdefault(name, cpu)

    def cpu_per_step_us(self, steps: int) -> dict[str, float]:
        """Each node's CPU time from its first stepping sample to its last sample, per step, µs."""
        if steps <= 0:
            return {}
        return {
            name: round(1e6 * (self.cpu_s[name] - start) / steps, 1)
            for name, start in self.cpu_at_stepping_s.items()
            if name in self.cpu_s
        }

    def stop(self, names: Sequence[str]) -> None:
        """SIGINT the named nodes, wait, SIGKILL what is left (their peak RSS is read first)."""
        self.sample_usage(names)
        for name in names:
            process = self.processes.get(name)
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for name in names:
            process = self.processes.get(name)
            if process is None:
                continue
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

    def log_tail(self, name: str, lines: int = 1) -> str:
        try:
            text = self.logs[name].read_text().strip().splitlines()
        except (KeyError, OSError):
            return ""
        return " | ".join(text[-lines:])


def _raise_interrupt(signum: int, frame: object) -> None:
    """Signal handler: stop the run the way Ctrl-C does."""
    raise KeyboardInterrupt(signum)


def read_peak_rss_mib(pid: int) -> float | None:
    """Peak resident set size (``VmHWM`` of /proc/<pid>/status) in MiB, None where unreadable."""
    try:
        with open(f"/proc/{pid}/status") as stream:
            for line in stream:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def read_cpu_seconds(pid: int) -> float | None:
    """CPU time of every thread of process ``pid`` so far (user + system, /proc/<pid>/stat), s.

    Returns:
        The time (clock-tick resolution, 10 ms here), None where unreadable.
    """
    try:
        with open(f"/proc/{pid}/stat") as stream:
            text = stream.read()
        # The command name, in parentheses, may hold spaces: fields count from after it (state = 3).
        fields = text[text.rindex(")") + 2 :].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime (fields 14, 15)
    except (OSError, ValueError, IndexError):
        return None


def check_bag_path(parser: OneLineParser, bag: Path) -> None:
    """Fail (one line, status 2) unless the recorder could create ``bag``; creates nothing itself."""
    if bag.exists():
        kind = "directory" if bag.is_dir() else "file"
        parser.error(f"--bag {bag}: expected a new file, got an existing {kind} (the recorder never overwrites a bag)")
    check_creatable(parser, "--bag", bag)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    # Every check comes before the first side effect: a bad input creates no directory, no
    # parameter file, no bag and no process.
    if arguments.mode not in CONTROLLER_MODES:
        parser.error(f"--mode: unknown mode '{arguments.mode}'; expected one of {', '.join(CONTROLLER_MODES)}")
    if arguments.json is not None:
        check_output_file(parser, "--json", arguments.json)
    scenario = load_scenario_or_exit(parser, arguments.scenario, arguments.set)
    bag = Path(arguments.bag) if arguments.bag else default_bag_path(scenario.name, arguments.mode, arguments.seed)
    check_bag_path(parser, bag)
    try:
        bag.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        parser.error(f"--bag {bag}: cannot create its directory ({error.strerror or error})")

    domain_id = run_domain_id()
    environment = node_environment(domain_id)
    work = Path(tempfile.mkdtemp(prefix="avoidman-launch-"))
    summary_path = work / "summary.json"
    metadata = {
        "avoidman_run": {
            "scenario": scenario.name,
            "scenario_source": scenario.source,
            "scenario_yaml": yaml.safe_dump(dict(scenario.raw), sort_keys=False),
            "mode": arguments.mode,
            "seed": arguments.seed,
            "overrides": list(arguments.set),
            "stepping": "realtime" if arguments.realtime else "lockstep",
            "ros_domain_id": domain_id,
        }
    }
    params_file = work / "params.yaml"
    params_file.write_text(
        yaml.dump(
            node_parameters(scenario.source, arguments.mode, arguments.seed, arguments.set, bag.resolve(), summary_path, arguments.realtime, metadata),
            Dumper=_PlainDumper,
            sort_keys=False,
            width=float("inf"),
            allow_unicode=True,
        )
    )
    # One process fills numba's disk cache before the nodes start, so that they load the kernels
    # instead of each compiling them at once on the same 2 cores.
    warm_up_kernels(scenario, arguments.mode, arguments.seed)
    nodes = NodeProcesses()
    progress = TerminalProgress(f"{scenario.name}/{arguments.mode} (graph)")
    started = time.perf_counter()
    interrupted = False
    previous_handlers = {signum: signal.signal(signum, _raise_interrupt) for signum in STOP_SIGNALS[1:]}
    previous_handlers[signal.SIGINT] = signal.getsignal(signal.SIGINT)
    try:
        for name in NODE_NAMES:
            nodes.start(name, params_file, environment, work, capture_stdout=(name == "simulator"))
        simulator = nodes.processes["simulator"]
        stepping = threading.Event()
        threading.Thread(target=_follow_progress, args=(simulator, progress, stepping), daemon=True).start()
        lost: set[str] = set()
        while simulator.poll() is None:
            failure = nodes.failed(ignore=lost)
            if failure is not None and stepping.is_set() and failure[0] in FAULT_TOLERANT_NODES:
                # Mid-episode the graph copes without it: fallback or halt (docs/reliability/faults.md).
                name, code = failure
                print(f"avoidman-launch: warning: node {name} exited with status {code} mid-episode; the graph continues without it", file=sys.stderr)
                lost.add(name)
            elif failure is not None:
                name, code = failure
                print(f"avoidman-launch: error: node {name} exited with status {code}: {nodes.log_tail(name)}", file=sys.stderr)
                nodes.stop(NODE_NAMES)
                return 1
            if time.perf_counter() - started > arguments.timeout:
                print(f"avoidman-launch: error: episode did not finish within {arguments.timeout:.0f} s", file=sys.stderr)
                nodes.stop(NODE_NAMES)
                return 1
            nodes.sample_usage(stepping=stepping.is_set())
            time.sleep(0.05)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        # A second Ctrl-C must not cut the orderly stop short: the recorder, stopped last, would be
        # left running with its bag unfinalised. The stop is bounded (STOP_TIMEOUT_S, then SIGKILL).
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
        # Producers first, the recorder last, so it drains everything before finalising the bag.
        nodes.stop([name for name in NODE_NAMES if name != "recorder"])
        nodes.stop(["recorder"])
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)
    if interrupted:
        print(f"avoidman-launch: interrupted; bag finalised at {bag}", file=sys.stderr)
        return 130
    if nodes.processes["simulator"].returncode != 0 or not summary_path.exists():
        print(f"avoidman-launch: error: simulator failed: {nodes.log_tail('simulator', 3)}", file=sys.stderr)
        return 1
    summary = json.loads(summary_path.read_text())
    summary["bag"] = str(bag)
    summary["graph_wall_time"] = time.perf_counter() - started
    summary["ros_domain_id"] = domain_id
    summary["node_peak_rss_mib"] = {name: round(value, 1) for name, value in nodes.peak_rss_mib.items()}
    # Sampled every 50 ms, so each end of the window may miss up to 50 ms of a node's work.
    summary["node_cpu_per_step_us"] = nodes.cpu_per_step_us(int(summary.get("steps", 0)))
    print(format_summary(summary))
    print(f"  bag: {bag}")
    if arguments.json is not None:
        with open(arguments.json, "w") as stream:
            json.dump(summary, stream, indent=2)
            stream.write("\n")
    return 0


def _follow_progress(process: subprocess.Popen, progress: TerminalProgress, stepping: threading.Event) -> None:
    for line in process.stdout:
        parts = line.split()
        if len(parts) == 3 and parts[0] == "progress":
            stepping.set()
            progress(int(parts[1]), int(parts[2]))


if __name__ == "__main__":
    sys.exit(main())
