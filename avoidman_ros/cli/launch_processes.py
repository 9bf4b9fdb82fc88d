"""The node processes of an ``avoidman-launch`` run: started, followed, sampled and stopped.

Each node runs in its own session with its output in ``<name>.log`` of the run's log directory;
:class:`StartupReport` reads those logs to say when each node is up or what it waits for, and
:func:`follow_progress` turns the simulator's progress lines into the terminal's progress bar.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from avoidman_ros.cli.common import TerminalProgress
from avoidman_ros.cli.launch_parameters import COMPOSED_NODE_NAMES, CONTAINER_PROCESS
from avoidman_ros.ros_environment import node_command

#: Seconds to wait for nodes to stop after SIGINT before SIGKILL.
STOP_TIMEOUT_S = 20.0

#: A node's log line once it is up: :data:`avoidman_ros.nodes.readiness.READY_LOG_LINE` for the
#: nodes that announce ready, the recorder's first line, the bridge's serving line.
_READY_MARKERS = {"recorder": "]: recording ", "foxglove_bridge": "]: serving "}
#: Ready lines a process logs once all its nodes are up: the container, one per composed node.
_READY_COUNTS = {CONTAINER_PROCESS: len(COMPOSED_NODE_NAMES)}
#: Wall seconds a node may take to come up before the launcher says what it waits for.
_WAIT_REPORT_S = 2.0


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

    def start(
        self,
        name: str,
        params_file: Path,
        environment: dict,
        log_directory: Path,
        capture_stdout: bool = False,
        ros_arguments: Sequence[str] = (),
    ) -> subprocess.Popen:
        """Start node ``name`` with the run's parameter file, then ``ros_arguments``.

        ``ros_arguments`` begin with ``--ros-args``; the rest follows the parameter file.
        """
        log = log_directory / f"{name}.log"
        self.logs[name] = log
        # ros_arguments without their own leading --ros-args
        command = node_command(
            name, ["--ros-args", "--params-file", str(params_file), *ros_arguments[1:]]
        )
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
                print(
                    f"avoidman-launch: warning: {name} did not stop within {STOP_TIMEOUT_S:.0f} s "
                    "of SIGINT; killed",
                    file=sys.stderr,
                    flush=True,
                )
                process.kill()
                process.wait()

    def log_tail(self, name: str, lines: int = 1) -> str:
        """The last ``lines`` lines of node ``name``'s log, joined by `` | `` ('' if none)."""
        try:
            text = self.logs[name].read_text().strip().splitlines()
        except (KeyError, OSError):
            return ""
        return " | ".join(text[-lines:])


class StartupReport:
    """Says on stderr when each node is up, and after :data:`_WAIT_REPORT_S` what it waits for.

    Reads the nodes' logs as they grow: a node logs its ready line
    (``readiness.READY_LOG_LINE``) and, when its peers are slow to match, one line starting
    ``readiness.WAITING_LOG_PREFIX``. A container is up once each of its nodes logged its line.
    """

    def __init__(self, nodes: NodeProcesses, ready_line: str, waiting_prefix: str) -> None:
        self._nodes = nodes
        self._ready_line = ready_line
        self._markers: dict[str, str] = {}
        self._waiting = f"]: {waiting_prefix} "
        self._read: dict[str, int] = {}
        self._started_s: dict[str, float] = {}
        self._reported_wait: set[str] = set()
        self._ready_lines: dict[str, int] = {}
        self.ready: set[str] = set()

    def started(self, name: str) -> None:
        """Note (and print) that node ``name`` has just been started."""
        self._started_s[name] = time.monotonic()
        self._markers[name] = _READY_MARKERS.get(name, f"]: {self._ready_line}")
        print(f"avoidman-launch: starting {name}", file=sys.stderr, flush=True)

    def poll(self) -> None:
        """Read what the nodes logged since the last call and report it."""
        for name, started_s in self._started_s.items():
            if name in self.ready:
                continue
            try:
                with open(self._nodes.logs[name], errors="replace") as stream:
                    stream.seek(self._read.get(name, 0))
                    text = stream.read()
            except OSError:
                continue
            complete = text[: text.rfind("\n") + 1]  # whole lines only
            self._read[name] = self._read.get(name, 0) + len(complete.encode(errors="replace"))
            for line in complete.splitlines():
                if self._markers[name] in line:
                    self._ready_lines[name] = self._ready_lines.get(name, 0) + 1
                if self._ready_lines.get(name, 0) >= _READY_COUNTS.get(name, 1):
                    self.ready.add(name)
                    print(
                        f"avoidman-launch: {name} ready ({time.monotonic() - started_s:.1f} s)",
                        file=sys.stderr,
                        flush=True,
                    )
                    break
                if self._waiting in line:
                    print(
                        f"avoidman-launch: {name} is {line.split(']: ', 1)[1]}",
                        file=sys.stderr,
                        flush=True,
                    )
            if (
                name not in self.ready
                and name not in self._reported_wait
                and time.monotonic() - started_s > _WAIT_REPORT_S
            ):
                self._reported_wait.add(name)
                print(
                    f"avoidman-launch: waiting for {name} to start (imports, scenario, compiled "
                    "kernels)",
                    file=sys.stderr,
                    flush=True,
                )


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
        return (int(fields[11]) + int(fields[12])) / os.sysconf(
            "SC_CLK_TCK"
        )  # utime, stime (fields 14, 15)
    except (OSError, ValueError, IndexError):
        return None


def stop_all(nodes: NodeProcesses, names: Sequence[str]) -> None:
    """Producers first, the recorder last, so it drains everything before finalising the bag."""
    nodes.stop([name for name in names if name != "recorder"])
    nodes.stop(["recorder"])


def follow_progress(
    process: subprocess.Popen, progress: TerminalProgress, stepping: threading.Event
) -> None:
    """Feed the simulator's ``progress <step> <total>`` lines to ``progress``; set ``stepping``."""
    for line in process.stdout:
        parts = line.split()
        if len(parts) == 3 and parts[0] == "progress":
            stepping.set()
            progress(int(parts[1]), int(parts[2]))
