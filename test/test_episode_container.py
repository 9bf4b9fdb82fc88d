"""``avoidman-launch --compose``: the four episode nodes in one process, stopped and failed.

The composed graph's episode, bag and summary are checked with the separate processes' ones in
test/test_system.py (the same assertions, one more case). Here: what only a container has. Ctrl-C
stops all four nodes inside it and the recorder finalises the bag; a container that dies takes
all four nodes with it, and the launcher says so and ends the run incomplete (no fallback: that
needs separate processes); the launcher reports the container ready once each of its nodes is.
"""

from __future__ import annotations

import os
import signal

import pytest
from launcher_run import LauncherRun, process_is_alive, wait_until_gone
from netns import PrivateNetwork

from avoidman_ros.bag import BagReader
from avoidman_ros.cli.launch_parameters import (
    COMPOSED_NODE_NAMES,
    CONTAINER_PROCESS,
    NODE_NAMES,
    process_names,
)

SCENARIO, MODE, SEED = "planar_af", "multi_preview", 3
DURATION_S = 15.0
STEPS = 500  # 15 s / 0.03 s


@pytest.fixture(scope="module")
def network():
    with PrivateNetwork() as private:
        yield private


def test_process_names_put_the_composed_nodes_in_one_container():
    assert process_names(NODE_NAMES, compose=False) == NODE_NAMES
    assert process_names(NODE_NAMES, compose=True) == ("recorder", CONTAINER_PROCESS)
    with_bridge = ("foxglove_bridge", *NODE_NAMES)
    assert process_names(with_bridge, compose=True) == (
        "foxglove_bridge",
        "recorder",
        CONTAINER_PROCESS,
    )
    assert set(COMPOSED_NODE_NAMES) | {"recorder"} == set(NODE_NAMES)


def test_ctrl_c_stops_every_composed_node_and_finalises_the_bag(network, tmp_path):
    run = LauncherRun(
        network, tmp_path, SCENARIO, MODE, seed=SEED, duration_s=DURATION_S, arguments=["--compose"]
    )
    try:
        processes = run.wait_for_nodes(count=2)
        assert set(processes) == {"recorder", CONTAINER_PROCESS}
        run.wait_for_metrics(30)
        os.killpg(run.process.pid, signal.SIGINT)
        result = run.finish()
        left = wait_until_gone(processes)
    finally:
        run.close()
    assert result.returncode == 130, result.stderr
    assert f"interrupted; bag finalised at {run.bag}" in result.stderr
    assert "Traceback" not in result.stderr
    assert "did not stop within" not in result.stderr, result.stderr
    assert left == []
    # Reported ready once, after its fourth node's ready line.
    assert result.stderr.count(f"{CONTAINER_PROCESS} ready (") == 1
    log = (tmp_path / "run.logs" / f"{CONTAINER_PROCESS}.log").read_text()
    for name in COMPOSED_NODE_NAMES:
        assert f"[{name}]: " in log, name
    bag = BagReader(run.bag)
    assert not bag.is_damaged
    counts = bag.message_counts()
    assert 30 <= counts["/avoidman/metrics"] < STEPS
    # Every composed node announced ready under its own name, as separate processes do.
    announcements = sorted(m.message.data for m in bag.messages(["/avoidman/ready"]))
    assert announcements == sorted(NODE_NAMES)


def test_a_dead_container_ends_the_run_incomplete(network, tmp_path):
    """SIGKILL of the container mid-episode: no fallback, status 1, the bag still finalised."""
    run = LauncherRun(
        network, tmp_path, SCENARIO, MODE, seed=SEED, duration_s=DURATION_S, arguments=["--compose"]
    )
    try:
        processes = run.wait_for_nodes(count=2)
        run.wait_for_metrics(30)
        os.kill(processes[CONTAINER_PROCESS], signal.SIGKILL)
        result = run.finish()
        wait_until_gone(processes)
    finally:
        run.close()
    assert result.returncode == 1, result.stderr
    assert f"node {CONTAINER_PROCESS} exited with status -9" in result.stderr
    assert "the graph continues without it" not in result.stderr
    assert not process_is_alive(processes["recorder"])
    bag = BagReader(run.bag)
    assert not bag.is_damaged
    assert 30 <= bag.message_counts()["/avoidman/metrics"] < STEPS
