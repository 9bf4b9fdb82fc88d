r"""``avoidman-launch``: one episode through the ROS 2 node graph, recorded to MCAP.

Starts ``recorder``, ``camera_window``, ``planner``, ``controller`` and ``simulator`` (and, with
``--foxglove``, ``foxglove_bridge`` first) as separate processes with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, lets them discover each other (each node announces
ready once its subscribers, the recorder included, are matched; the simulator starts stepping only
then), shows progress, waits for the episode to end, stops every node with SIGINT (the recorder
finalises the bag) and prints the same summary as ``avoidman-run`` plus ``bag``.

The domain: the user's ``ROS_DOMAIN_ID`` when set, else the first id in 1..101 that no other
launcher on this host holds and on which no DDS participant is seen (held for the run, released
at exit). Node logs (each node's output and its ROS log files), the parameter file and the
simulator's summary go to ``<bag without .mcap>.logs/`` beside the bag; nothing is written to the
temp directory.

The node parameter file is built in :mod:`avoidman_ros.cli.launch_parameters`, and the node
processes are started, followed and stopped by :mod:`avoidman_ros.cli.launch_processes`.

Usage::

    avoidman-launch --scenario planar_af --mode multi_preview --seed 0 --json out.json
    avoidman-launch --scenario pa10_straight --mode predictive1 --realtime --bag bags/rt.mcap
    avoidman-launch --scenario planar_af --mode local --node-param planner:marker_period_s=0.5 \
        -- --ros-args --log-level debug
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
from avoidman_ros.cli.launch_parameters import (
    CONTAINER_PROCESS,
    NODE_NAMES,
    ParameterFileDumper,
    node_parameters,
    parse_node_parameter,
    process_names,
)
from avoidman_ros.cli.launch_parameters import RECORDED_TOPICS as RECORDED_TOPICS  # re-exported
from avoidman_ros.cli.launch_processes import (
    NodeProcesses,
    StartupReport,
    follow_progress,
    stop_all,
)
from avoidman_ros.core.controllers import CONTROLLER_MODES
from avoidman_ros.core.episode import warm_up_kernels
from avoidman_ros.core.metrics import format_summary
from avoidman_ros.ros_environment import (
    CHOSEN_DOMAIN_IDS,
    DomainReservation,
    check_ros_arguments,
    domain_id_from_environment,
    node_environment,
    reserve_free_domain_id,
)

#: Nodes whose loss mid-episode the graph handles (fallback or halt), so the run goes on.
FAULT_TOLERANT_NODES = ("camera_window", "planner", "controller")

#: Signals that end a run like Ctrl-C: SIGINT, SIGTERM (kill, timeout, systemd) and SIGHUP
#: (terminal closed). The nodes run in their own sessions, so on SIGTERM/SIGHUP's default action
#: they would outlive the launcher with the bag unfinalised.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: Exit statuses (``--help`` and the README list them).
EXIT_COMPLETE = 0
EXIT_INCOMPLETE = 1
EXIT_BAD_INPUT = 2
#: Ctrl-C, SIGTERM or SIGHUP: the shell's status of a command ended by SIGINT (128 + 2); the bag is
#: finalised, the episode incomplete.
EXIT_INTERRUPTED = 130

#: Default port of ``--foxglove`` (the Foxglove app's default for a WebSocket connection).
FOXGLOVE_DEFAULT_PORT = 8765


def command_line(
    scenario: str,
    mode: str,
    seed: int,
    bag: Path,
    summary: Path,
    timeout_s: float,
    *arguments: str,
) -> list[str]:
    """The argv of ``avoidman-launch`` for one episode, its bag and its ``--json`` summary.

    Run with this interpreter (``python -m avoidman_ros.cli.launch``), as the bench and the tests
    start it; ``arguments`` follow (``--compose``, ``--set``, ``-- --ros-args ...`` last).
    """
    return [
        sys.executable,
        "-m",
        "avoidman_ros.cli.launch",
        "--scenario",
        scenario,
        "--mode",
        mode,
        "--seed",
        str(seed),
        "--bag",
        str(bag),
        "--json",
        str(summary),
        "--timeout",
        f"{timeout_s:g}",
        *arguments,
    ]


def default_bag_path(scenario: str, mode: str, seed: int) -> Path:
    """``bags/<scenario>_<mode>_s<seed>_<UTC time>.mcap`` under the current directory."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return Path("bags") / f"{scenario}_{mode}_s{seed}_{stamp}.mcap"


def log_directory_for(bag: Path) -> Path:
    """``<bag without .mcap>.logs``: the run's node logs, parameter file and summary."""
    return (
        bag.with_name(bag.stem + ".logs")
        if bag.suffix == ".mcap"
        else bag.with_name(bag.name + ".logs")
    )


def split_ros_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """The launcher's own arguments and what follows ``--`` (passed to every node)."""
    argv = list(argv)
    if "--" not in argv:
        return argv, []
    index = argv.index("--")
    return argv[:index], argv[index + 1 :]


#: The domain ids a launcher chooses from, as the help prints them.
_CHOSEN_IDS_TEXT = f"{CHOSEN_DOMAIN_IDS.start}..{CHOSEN_DOMAIN_IDS.stop - 1}"

EPILOG = f"""\
ROS domain: ROS_DOMAIN_ID from the environment when set (0..232); otherwise the first id in
{_CHOSEN_IDS_TEXT} that no other avoidman-launch on this host holds and on which no DDS
participant is seen. The id and the log directory are printed on stderr at start; inspect the
running graph from another shell with ROS_DOMAIN_ID=<id> ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

Node logs: <bag without .mcap>.logs/ beside the bag (each node's output, its ROS log files, the
parameter file and the simulator's summary); nothing is left in the temp directory.

Arguments after -- go to every node: -- --ros-args -p NAME:=VALUE --log-level debug (a -p must
name a parameter every node declares, such as use_sim_time; --node-param sets one node's).

Exit status: {EXIT_COMPLETE} the episode completed; {EXIT_INCOMPLETE} it ended incomplete (a node
died, the simulator halted, the timeout passed); {EXIT_BAD_INPUT} bad input (nothing started);
{EXIT_INTERRUPTED} interrupted by Ctrl-C, SIGTERM or SIGHUP (the bag is finalised, the episode
incomplete).
"""


def build_parser() -> OneLineParser:
    """The command line of ``avoidman-launch``."""
    parser = OneLineParser(
        prog="avoidman-launch",
        usage="%(prog)s --scenario NAME --mode MODE [options] [-- --ros-args ...]",
        description="Run one episode through the ROS 2 node graph and record it.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scenario", required=True, help="scenario name or YAML path")
    parser.add_argument(
        "--mode", required=True, help=f"controller mode: {', '.join(CONTROLLER_MODES)}"
    )
    parser.add_argument(
        "--seed",
        type=parse_seed,
        default=0,
        help="seed of the GA and the camera noise, 0..2147483647 (default 0)",
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key"
    )
    parser.add_argument(
        "--bag", help="output MCAP file (default bags/<scenario>_<mode>_s<seed>_<time>.mcap)"
    )
    parser.add_argument(
        "--realtime", action="store_true", help="step on the wall clock at 1/h instead of lockstep"
    )
    parser.add_argument(
        "--json", metavar="FILE", help="write the summary (with 'bag') as one JSON object"
    )
    parser.add_argument(
        "--timeout",
        type=parse_positive_seconds,
        default=3600.0,
        help="give up after this many wall seconds (default 3600)",
    )
    parser.add_argument(
        "--node-param",
        action="append",
        default=[],
        metavar="NODE:KEY=VALUE",
        help="set one node's parameter, e.g. planner:marker_period_s=0.5 (repeatable)",
    )
    parser.add_argument(
        "--compose",
        action="store_true",
        help="run camera_window, planner, controller and simulator in one process "
        f"({CONTAINER_PROCESS}): a quarter of their memory, but a node that fails ends all four",
    )
    parser.add_argument(
        "--foxglove",
        nargs="?",
        type=parse_port,
        const=FOXGLOVE_DEFAULT_PORT,
        default=None,
        metavar="PORT",
        help="serve the graph's topics live to the Foxglove app over its WebSocket protocol"
        f" (default port {FOXGLOVE_DEFAULT_PORT})",
    )
    parser.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="address the Foxglove server binds (default 127.0.0.1: this host only)",
    )
    return parser


def parse_port(text: str) -> int:
    """Argparse type of a TCP port, 0..65535 (0: any free port)."""
    if not text.isdigit() or int(text) > 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port in 0..65535, got {text!r}")
    return int(text)


def _raise_interrupt(signum: int, frame: object) -> None:
    """Signal handler: stop the run the way Ctrl-C does."""
    raise KeyboardInterrupt(signum)


def check_bag_path(parser: OneLineParser, bag: Path) -> None:
    """Fail (one line, status 2) unless the recorder could create ``bag``; creates nothing."""
    if bag.exists():
        kind = "directory" if bag.is_dir() else "file"
        parser.error(
            f"--bag {bag}: expected a new file, got an existing {kind} (the recorder never "
            "overwrites a bag)"
        )
    check_creatable(parser, "--bag", bag)


def check_arguments(
    parser: OneLineParser, arguments: argparse.Namespace, ros_arguments: list[str]
) -> tuple[str, ...]:
    """Every check of the command line that needs no scenario; returns the nodes to start.

    Exits through ``parser.error`` (one line, status 2) on bad input.
    """
    if arguments.mode not in CONTROLLER_MODES:
        parser.error(
            f"--mode: unknown mode '{arguments.mode}'; expected one of "
            f"{', '.join(CONTROLLER_MODES)}"
        )
    if arguments.json is not None:
        check_output_file(parser, "--json", arguments.json)
    names = (("foxglove_bridge",) if arguments.foxglove is not None else ()) + NODE_NAMES
    for text in arguments.node_param:
        try:
            parse_node_parameter(text, names)
        except ValueError as error:
            parser.error(f"--node-param {error}")
    if ros_arguments:
        if ros_arguments[0] != "--ros-args":
            parser.error(
                f"arguments after --: expected --ros-args ..., got {' '.join(ros_arguments)!r}"
            )
        problem = check_ros_arguments(ros_arguments)
        if problem:
            parser.error(
                f"arguments after --: {problem}; expected --ros-args -p NAME:=VALUE --log-level "
                "LEVEL ..."
            )
    return names


def choose_domain(parser: OneLineParser) -> tuple[int, str, DomainReservation | None]:
    """The run's domain id, where it comes from, and the reservation to release at the end."""
    try:
        from_environment = domain_id_from_environment()
    except ValueError as error:
        parser.error(str(error))
    if from_environment is not None:
        return from_environment, "from the environment", None
    reservation = reserve_free_domain_id()
    if reservation is None:
        print(
            "avoidman-launch: error: no free ROS domain id in "
            f"{CHOSEN_DOMAIN_IDS.start}..{CHOSEN_DOMAIN_IDS.stop - 1}; "
            "set ROS_DOMAIN_ID",
            file=sys.stderr,
        )
        sys.exit(EXIT_INCOMPLETE)
    return reservation.domain_id, "chosen free", reservation


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point of ``avoidman-launch``; returns its exit status."""
    parser = build_parser()
    own_arguments, ros_arguments = split_ros_arguments(sys.argv[1:] if argv is None else argv)
    arguments = parser.parse_args(own_arguments)
    # Every check comes before the first side effect: a bad input creates no directory, no
    # parameter file, no bag and no process.
    names = check_arguments(parser, arguments, ros_arguments)
    scenario = load_scenario_or_exit(parser, arguments.scenario, arguments.set)
    bag = (
        Path(arguments.bag)
        if arguments.bag
        else default_bag_path(scenario.name, arguments.mode, arguments.seed)
    )
    check_bag_path(parser, bag)
    log_directory = log_directory_for(bag)
    if log_directory.exists():
        parser.error(
            f"--bag {bag}: its log directory {log_directory} exists already; expected a new bag "
            "name"
        )
    domain_id, domain_source, reservation = choose_domain(parser)
    try:
        return _run(
            arguments,
            names,
            ros_arguments,
            scenario,
            bag,
            log_directory,
            domain_id,
            domain_source,
            parser,
        )
    finally:
        if reservation is not None:
            reservation.release()


def _run(
    arguments: argparse.Namespace,
    names: tuple[str, ...],
    ros_arguments: list[str],
    scenario: Any,
    bag: Path,
    log_directory: Path,
    domain_id: int,
    domain_source: str,
    parser: OneLineParser,
) -> int:
    try:
        log_directory.mkdir(parents=True)
    except OSError as error:
        parser.error(
            f"--bag {bag}: cannot create its log directory {log_directory} "
            f"({error.strerror or error})"
        )
    # Imported once the input is known good: rclpy and the node modules take a second to load.
    from avoidman_ros.nodes.readiness import READY_LOG_LINE, WAITING_LOG_PREFIX

    print(f"avoidman-launch: ROS_DOMAIN_ID={domain_id} ({domain_source})", file=sys.stderr)
    print(f"avoidman-launch: node logs in {log_directory}/", file=sys.stderr, flush=True)
    environment = node_environment(domain_id)
    environment["ROS_LOG_DIR"] = str(log_directory.resolve())
    summary_path = log_directory.resolve() / "summary.json"
    metadata = {
        "avoidman_run": {
            "scenario": scenario.name,
            "scenario_source": scenario.source,
            "scenario_yaml": yaml.safe_dump(dict(scenario.raw), sort_keys=False),
            "mode": arguments.mode,
            "seed": arguments.seed,
            "overrides": list(arguments.set),
            "stepping": "realtime" if arguments.realtime else "lockstep",
            "processes": "composed" if arguments.compose else "one per node",
            "ros_domain_id": domain_id,
        }
    }
    parameters = node_parameters(
        scenario.source,
        arguments.mode,
        arguments.seed,
        arguments.set,
        bag.resolve(),
        summary_path,
        arguments.realtime,
        metadata,
    )
    if arguments.foxglove is not None:
        parameters["foxglove_bridge"] = {
            "ros__parameters": {"host": arguments.foxglove_host, "port": arguments.foxglove}
        }
    for text in arguments.node_param:
        node, key, value = parse_node_parameter(text, names)
        parameters[node]["ros__parameters"][key] = value
    params_file = log_directory / "params.yaml"
    params_file.write_text(
        yaml.dump(
            parameters,
            Dumper=ParameterFileDumper,
            sort_keys=False,
            width=float("inf"),
            allow_unicode=True,
        )
    )
    # One process fills numba's disk cache before the nodes start, so that they load the kernels
    # instead of each compiling them at once on the same 2 cores.
    print(
        "avoidman-launch: loading the compiled kernels (a first run compiles them)",
        file=sys.stderr,
        flush=True,
    )
    warm_up_kernels(scenario, arguments.mode, arguments.seed)
    processes = process_names(names, arguments.compose)
    # The process whose output carries the simulator's progress, and whose end ends the episode.
    stepping_process = CONTAINER_PROCESS if arguments.compose else "simulator"
    nodes = NodeProcesses()
    report = StartupReport(nodes, READY_LOG_LINE, WAITING_LOG_PREFIX)
    progress = TerminalProgress(f"{scenario.name}/{arguments.mode} (graph)")
    started = time.perf_counter()
    interrupted = False
    lost: set[str] = set()
    previous_handlers = {
        signum: signal.signal(signum, _raise_interrupt) for signum in STOP_SIGNALS[1:]
    }
    previous_handlers[signal.SIGINT] = signal.getsignal(signal.SIGINT)
    try:
        for name in processes:
            report.started(name)
            nodes.start(
                name,
                params_file,
                environment,
                log_directory,
                capture_stdout=(name == stepping_process),
                ros_arguments=ros_arguments,
            )
        simulator = nodes.processes[stepping_process]
        stepping = threading.Event()
        threading.Thread(
            target=follow_progress, args=(simulator, progress, stepping), daemon=True
        ).start()
        while simulator.poll() is None:
            report.poll()
            failure = nodes.failed(ignore=lost)
            if (
                failure is not None
                and stepping.is_set()
                and failure[0] in FAULT_TOLERANT_NODES + ("foxglove_bridge",)
            ):
                # Mid-episode the graph copes without it: fallback or halt
                # (docs/reliability/faults.md).
                name, code = failure
                print(
                    f"avoidman-launch: warning: node {name} exited with status {code} mid-episode; "
                    "the graph continues without it",
                    file=sys.stderr,
                )
                lost.add(name)
            elif failure is not None:
                name, code = failure
                print(
                    f"avoidman-launch: error: node {name} exited with status {code}: "
                    f"{nodes.log_tail(name)}",
                    file=sys.stderr,
                )
                stop_all(nodes, processes)
                # A node rejects a bad -p or --log-level value after -- with status 2 before it
                # starts.
                return (
                    EXIT_BAD_INPUT
                    if code == EXIT_BAD_INPUT and not stepping.is_set()
                    else EXIT_INCOMPLETE
                )
            if time.perf_counter() - started > arguments.timeout:
                print(
                    "avoidman-launch: error: episode did not finish within "
                    f"{arguments.timeout:.0f} s",
                    file=sys.stderr,
                )
                stop_all(nodes, processes)
                return EXIT_INCOMPLETE
            nodes.sample_usage(stepping=stepping.is_set())
            time.sleep(0.05)
        report.poll()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        # A second Ctrl-C must not cut the orderly stop short: the recorder, stopped last, would be
        # left running with its bag unfinalised. The stop is bounded (STOP_TIMEOUT_S, then SIGKILL).
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)
        stop_all(nodes, processes)
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)
    if interrupted:
        print(f"avoidman-launch: interrupted; bag finalised at {bag}", file=sys.stderr)
        return EXIT_INTERRUPTED
    code = nodes.processes[stepping_process].returncode
    if code != 0 or not summary_path.exists():
        # The container's status is that of its four nodes: name it, or a SIGKILL reads as the
        # simulator's own failure.
        what = (
            "simulator failed"
            if stepping_process == "simulator"
            else f"node {stepping_process} exited with status {code}"
        )
        print(
            f"avoidman-launch: error: {what}: {nodes.log_tail(stepping_process, 3)}",
            file=sys.stderr,
        )
        return EXIT_INCOMPLETE
    summary = json.loads(summary_path.read_text())
    summary["bag"] = str(bag)
    summary["graph_wall_time"] = time.perf_counter() - started
    summary["ros_domain_id"] = domain_id
    summary["lost_nodes"] = sorted(lost)
    summary["node_peak_rss_mib"] = {
        name: round(value, 1) for name, value in nodes.peak_rss_mib.items()
    }
    # Sampled every 50 ms, so each end of the window may miss up to 50 ms of a node's work.
    summary["node_cpu_per_step_us"] = nodes.cpu_per_step_us(int(summary.get("steps", 0)))
    print(format_summary(summary))
    print(f"  bag: {bag}")
    if arguments.json is not None:
        with open(arguments.json, "w") as stream:
            json.dump(summary, stream, indent=2)
            stream.write("\n")
    if not summary.get("completed") or lost:
        episode_lost = f"; lost {', '.join(sorted(lost))}" if lost else ""
        print(f"avoidman-launch: the episode ended incomplete{episode_lost}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_COMPLETE


if __name__ == "__main__":
    sys.exit(main())
