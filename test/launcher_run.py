"""``avoidman-launch`` as a real process for fault tests: start it, watch its bag, find its nodes.

The launcher runs in its own session (``start_new_session``), so a test can send a signal to its
process group exactly as a terminal's Ctrl-C does, and inside the test's private network namespace
(test/netns.py) when root. Waiting is always on a condition with a deadline (messages in the bag,
process exit), never a fixed sleep.

Example::

    with PrivateNetwork() as network:
        run = LauncherRun(network, tmp_path, "planar_af", "multi_preview", seed=3, duration_s=15.0)
        run.wait_for_metrics(100)
        os.killpg(run.process.pid, signal.SIGINT)
        result = run.finish()
"""

from __future__ import annotations

import os
import re
import subprocess
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

from netns import PrivateNetwork

from avoidman_ros.bag import BagDamagedWarning, BagError, BagReader
from avoidman_ros.cli.launch import command_line

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Node start-up (imports, discovery) on a loaded 2-core machine takes up to ~20 s.
START_TIMEOUT_S = 90.0
POLL_PERIOD_S = 0.05


def read_live_bag(path: Path) -> BagReader | None:
    """The bag as it is on disk now (a live file reads as damaged), None if not readable yet."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagDamagedWarning)
        try:
            return BagReader(path)
        except BagError:
            return None


class LauncherRun:
    """One ``avoidman-launch`` process with a short episode.

    Args:
        network: The private network the launcher (and so its nodes) runs in.
        directory: Where the bag, the summary JSON and the launcher's output go.
        scenario: Scenario name.
        mode: Controller mode.
        seed: Run seed.
        duration_s: ``simulation.duration_s`` override (episode length, sim seconds).
        environment: Extra environment variables of the launcher.
        name: File name stem of the bag and outputs.
        arguments: Further launcher arguments (``--compose``).
    """

    def __init__(
        self,
        network: PrivateNetwork,
        directory: Path,
        scenario: str,
        mode: str,
        *,
        seed: int,
        duration_s: float,
        environment: dict[str, str] | None = None,
        name: str = "run",
        arguments: Sequence[str] = (),
    ) -> None:
        self.bag = directory / f"{name}.mcap"
        self.summary_path = directory / f"{name}.json"
        self.stdout_path = directory / f"{name}.out"
        self.stderr_path = directory / f"{name}.err"
        command = command_line(
            scenario,
            mode,
            seed,
            self.bag,
            self.summary_path,
            600.0,
            "--set",
            f"simulation.duration_s={duration_s}",
            *arguments,
        )
        launcher_environment = dict(os.environ)
        launcher_environment["PYTHONPATH"] = os.pathsep.join(
            filter(None, [str(REPO_ROOT), launcher_environment.get("PYTHONPATH", "")])
        )
        launcher_environment.update(environment or {})
        with open(self.stdout_path, "w") as stdout, open(self.stderr_path, "w") as stderr:
            self.process = network.popen(
                command,
                env=launcher_environment,
                cwd=directory,
                stdout=stdout,
                stderr=stderr,
                start_new_session=True,  # its own process group, like a shell job
            )
        self._node_pids: dict[str, int] = {}

    def node_pids(self) -> dict[str, int]:
        """Node name -> pid of the launcher's children (``python -m avoidman_ros.nodes.<name>``)."""
        pid = self.process.pid
        try:
            children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        except OSError:
            return dict(self._node_pids)
        for child in children:
            try:
                argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            for part in argv[:-1]:
                found = re.search(rb"from avoidman_ros\.nodes\.(\w+) import main", part)
                if found:
                    self._node_pids[found.group(1).decode()] = int(child)
        return dict(self._node_pids)

    def wait_for_nodes(self, count: int = 5, timeout_s: float = START_TIMEOUT_S) -> dict[str, int]:
        """Wait until the launcher has started ``count`` nodes; returns :meth:`node_pids`."""
        deadline = time.monotonic() + timeout_s
        while len(self.node_pids()) < count:
            self._check_running(deadline, f"{count} node processes")
            time.sleep(POLL_PERIOD_S)
        return self.node_pids()

    def wait_for_metrics(self, count: int, timeout_s: float = START_TIMEOUT_S) -> BagReader:
        """Wait until ``count`` /avoidman/metrics messages are readable from the bag on disk."""
        deadline = time.monotonic() + timeout_s
        while True:
            bag = read_live_bag(self.bag) if self.bag.exists() else None
            if bag is not None and bag.message_counts().get("/avoidman/metrics", 0) >= count:
                return bag
            self._check_running(deadline, f"{count} metrics messages in {self.bag}")
            time.sleep(POLL_PERIOD_S)

    def finish(self, timeout_s: float = 120.0) -> SimpleNamespace:
        """Wait for the launcher to exit; its status and output."""
        try:
            returncode = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise AssertionError(
                f"launcher did not exit within {timeout_s} s: {self.output()}"
            ) from None
        return SimpleNamespace(
            returncode=returncode,
            stdout=self.stdout_path.read_text(),
            stderr=self.stderr_path.read_text(),
        )

    def output(self) -> str:
        """The launcher's stdout and stderr so far (for assertion messages)."""
        stdout, stderr = self.stdout_path.read_text(), self.stderr_path.read_text()
        return f"--- stdout\n{stdout}\n--- stderr\n{stderr}"

    def close(self) -> None:
        """Kill the launcher and its nodes if still running (test teardown)."""
        pids = self.node_pids()
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        for pid in pids.values():
            if process_is_alive(pid):
                os.kill(pid, 9)

    def _check_running(self, deadline: float, what: str) -> None:
        if self.process.poll() is not None:
            raise AssertionError(
                f"launcher exited ({self.process.returncode}) before {what}: {self.output()}"
            )
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} within the timeout: {self.output()}")


def process_is_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def wait_until_gone(pids: dict[str, int], timeout_s: float = 30.0) -> list[str]:
    """Wait until none of the processes is alive; the names of those still alive at the deadline."""
    deadline = time.monotonic() + timeout_s
    while True:
        alive = [name for name, pid in pids.items() if process_is_alive(pid)]
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(POLL_PERIOD_S)
