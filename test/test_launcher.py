"""``avoidman-launch`` respects the user: domain, logs beside the bag, node arguments, status.

Two real runs share the module (inside one private network namespace, see test/netns.py):

* a complete three-preview one with ``ROS_DOMAIN_ID`` unset and ``TMPDIR`` pointing at an empty
  private directory, ``--node-param planner:marker_period_s=0.5`` and ``-- --ros-args --log-level
  debug``;
* one on ``ROS_DOMAIN_ID=57`` whose controller is killed mid-episode.

The rest needs no node: argument checks, the domain id reservation against DDS's port rule.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from launcher_run import REPO_ROOT, LauncherRun, wait_until_gone
from netns import PrivateNetwork

from avoidman_ros.bag import BagReader
from avoidman_ros.cli.launch import command_line, log_directory_for, split_ros_arguments
from avoidman_ros.cli.launch_parameters import NODE_NAMES, parse_node_parameter
from avoidman_ros.ros_environment import (
    CHOSEN_DOMAIN_IDS,
    check_ros_arguments,
    domain_id_from_environment,
)

SCENARIO = "planar_af"
MODE = "local"
#: planar_af steps at 0.03 s: 1.0 s of sim time is 33 states stamped 0 .. 0.96 s.
DURATION_S = 1.0
STEP_S = 0.03
PLANNER_MARKER_PERIOD_S = 0.5
#: The simulator keeps its default marker period (graph.MARKER_PERIOD_S).
SIMULATOR_MARKER_PERIOD_S = 0.1


def _markers_expected(period_s: float, steps: int) -> int:
    """One marker array per period of sim time: the distinct slots floor(k h / period)."""
    return len({math.floor(round(k * STEP_S, 9) / period_s) for k in range(steps)})


# -- the argument checks (no node) ---------------------------------------------------------------


def test_node_parameter_is_checked_against_the_node_and_its_type():
    assert parse_node_parameter("planner:marker_period_s=0.5", NODE_NAMES) == (
        "planner",
        "marker_period_s",
        0.5,
    )
    assert parse_node_parameter("controller:answer_at_once=true", NODE_NAMES) == (
        "controller",
        "answer_at_once",
        True,
    )
    assert parse_node_parameter("recorder:queue_depth=10", NODE_NAMES) == (
        "recorder",
        "queue_depth",
        10,
    )
    # An integer is a valid double (as in a parameter file), a float is not an integer.
    assert parse_node_parameter("simulator:command_timeout_s=3", NODE_NAMES)[2] == 3.0
    bad = {
        "planer:marker_period_s=0.5": "unknown node 'planer'; expected one of recorder, camera_window",  # noqa: E501 (literal data)
        "planner:marker_period=0.5": "unknown parameter 'marker_period' of planner; expected one of camera_timeout_s",  # noqa: E501 (literal data)
        "planner:marker_period_s=fast": "parameter 'marker_period_s' of planner: expected a number, got 'fast'",  # noqa: E501 (literal data)
        "recorder:queue_depth=1.5": "parameter 'queue_depth' of recorder: expected an integer, got '1.5'",  # noqa: E501 (literal data)
        "controller:answer_at_once=1": "expected true or false, got '1'",
        "planner=0.5": "expected NODE:KEY=VALUE, got 'planner=0.5'",
        "foxglove_bridge:topic_poll_period_s=1": "unknown node 'foxglove_bridge'",
    }
    for text, fragment in bad.items():
        with pytest.raises(ValueError, match=re.escape(fragment)):
            parse_node_parameter(text, NODE_NAMES)


def test_arguments_after_the_double_dash_go_to_the_nodes_and_are_parsed_by_rcl():
    assert split_ros_arguments(["--mode", "local", "--", "--ros-args", "-p", "a:=1"]) == (
        ["--mode", "local"],
        ["--ros-args", "-p", "a:=1"],
    )
    assert split_ros_arguments(["--mode", "local"]) == (["--mode", "local"], [])
    assert (
        check_ros_arguments(["--ros-args", "-p", "use_sim_time:=true", "--log-level", "debug"])
        == ""
    )
    assert "Couldn't parse log level" in check_ros_arguments(["--ros-args", "--log-level", "loud"])
    assert "Couldn't parse parameter override rule" in check_ros_arguments(
        ["--ros-args", "-p", "novalue"]
    )


def test_log_directory_is_beside_the_bag():
    assert log_directory_for(Path("bags/run.mcap")) == Path("bags/run.logs")
    assert log_directory_for(Path("/x/y/z")) == Path("/x/y/z.logs")


def test_domain_id_from_the_environment_is_validated():
    assert domain_id_from_environment({}) is None
    assert domain_id_from_environment({"ROS_DOMAIN_ID": ""}) is None
    assert domain_id_from_environment({"ROS_DOMAIN_ID": "0"}) == 0
    assert domain_id_from_environment({"ROS_DOMAIN_ID": "232"}) == 232
    for text in ("233", "-1", "seven", "1.5"):
        with pytest.raises(
            ValueError,
            match=re.escape(f"ROS_DOMAIN_ID: expected an integer in 0..232, got {text!r}"),
        ):
            domain_id_from_environment({"ROS_DOMAIN_ID": text})


def test_a_free_domain_id_skips_ids_held_by_launchers_and_ids_with_participants():
    assert (CHOSEN_DOMAIN_IDS.start, CHOSEN_DOMAIN_IDS.stop - 1) == (1, 101)
    with PrivateNetwork() as network:
        script = (
            "import socket\n"
            "from avoidman_ros.ros_environment import reserve_free_domain_id, "
            "domain_has_participants\n"
            "first = reserve_free_domain_id(range(40, 45))\n"
            "second = reserve_free_domain_id(range(40, 45))\n"
            # A participant of domain 42 with index 3 binds 7400 + 250 * 42 + 10 + 2 * 3 (RTPS port
            # rule).
            "participant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); "
            "participant.bind(('0.0.0.0', 7400 + 250 * 42 + 16))\n"
            "third = reserve_free_domain_id(range(40, 45))\n"
            "print(first.domain_id, second.domain_id, third.domain_id, "
            "domain_has_participants(42), domain_has_participants(43))\n"
            "first.release()\n"
            "print(reserve_free_domain_id(range(40, 45)).domain_id)\n"
        )
        completed = network.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
        )
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.split() == ["40", "41", "43", "True", "False", "40"]


def _launch(arguments, cwd, environment=None):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    env.update(environment or {})
    return subprocess.run(
        [sys.executable, "-m", "avoidman_ros.cli.launch", *arguments],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    "arguments,environment,fragment",
    [
        (
            ("--node-param", "planer:seed=1"),
            {},
            "--node-param 'planer:seed=1': unknown node 'planer'",
        ),
        (("--node-param", "planner:seed=1"), {}, "unknown parameter 'seed' of planner"),
        (("--node-param", "planner:camera_timeout_s=soon"), {}, "expected a number, got 'soon'"),
        (("--", "-p", "a:=1"), {}, "arguments after --: expected --ros-args ..., got '-p a:=1'"),
        (
            ("--", "--ros-args", "--log-level", "loud"),
            {},
            "arguments after --: Couldn't parse log level",
        ),
        (
            ("--foxglove", "70000"),
            {},
            "argument --foxglove: expected a TCP port in 0..65535, got '70000'",
        ),
        ((), {"ROS_DOMAIN_ID": "300"}, "ROS_DOMAIN_ID: expected an integer in 0..232, got '300'"),
    ],
)
def test_bad_launcher_input_is_one_line_status_2_and_creates_nothing(
    tmp_path, arguments, environment, fragment
):
    completed = _launch(("--scenario", SCENARIO, "--mode", MODE, *arguments), tmp_path, environment)
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.splitlines()
    assert (
        len(lines) == 1 and lines[0].startswith("avoidman-launch: error: ") and fragment in lines[0]
    ), completed.stderr
    assert list(tmp_path.iterdir()) == []


def test_help_documents_the_domain_rule_and_the_exit_status(tmp_path):
    completed = _launch(("--help",), tmp_path)
    assert completed.returncode == 0
    text = " ".join(completed.stdout.split())
    assert "ROS_DOMAIN_ID from the environment when set" in text and "1..101" in text
    assert (
        "Exit status: 0 the episode completed; 1 it ended incomplete" in text
        and "2 bad input" in text
        and "130 interrupted" in text
    )


# -- two real runs ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def network():
    with PrivateNetwork() as private:
        yield private


@pytest.fixture(scope="module")
def complete_run(network, tmp_path_factory):
    directory = tmp_path_factory.mktemp("complete")
    temporary = directory / "tmp"
    temporary.mkdir()
    environment = {"TMPDIR": str(temporary)}
    bag = directory / "complete.mcap"
    command = command_line(
        SCENARIO,
        "multi_preview",
        1,
        bag,
        directory / "complete.json",
        600.0,
        "--set",
        f"simulation.duration_s={DURATION_S}",
        "--node-param",
        f"planner:marker_period_s={PLANNER_MARKER_PERIOD_S}",
        "--",
        "--ros-args",
        "--log-level",
        "debug",
    )
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), **environment)
    env.pop("ROS_DOMAIN_ID", None)
    completed = network.run(
        command, cwd=directory, env=env, capture_output=True, text=True, timeout=600
    )
    return completed, bag, temporary


def test_a_complete_run_exits_0_and_prints_the_chosen_domain_and_every_node(complete_run):
    completed, bag, _ = complete_run
    assert completed.returncode == 0, completed.stderr
    match = re.search(
        r"^avoidman-launch: ROS_DOMAIN_ID=(\d+) \(chosen free\)$", completed.stderr, re.MULTILINE
    )
    assert match and int(match.group(1)) in CHOSEN_DOMAIN_IDS, completed.stderr
    assert f"avoidman-launch: node logs in {log_directory_for(bag)}/\n" in completed.stderr, (
        completed.stderr
    )
    for name in NODE_NAMES:
        assert f"avoidman-launch: starting {name}\n" in completed.stderr, completed.stderr
        assert re.search(
            rf"^avoidman-launch: {name} ready \(\d+\.\d s\)$", completed.stderr, re.MULTILINE
        ), completed.stderr


def test_node_logs_are_beside_the_bag_and_nothing_is_left_in_the_temp_directory(complete_run):
    _, bag, temporary = complete_run
    logs = log_directory_for(bag)
    assert list(temporary.iterdir()) == []
    names = {path.name for path in logs.iterdir()}
    assert {f"{name}.log" for name in NODE_NAMES} | {"params.yaml", "summary.json"} <= names
    # ROS_LOG_DIR: rcl's own log file of each of the five node processes is there too.
    assert len(
        [name for name in names if name.startswith("python_") and name.endswith(".log")]
    ) == len(NODE_NAMES)


def test_ros_arguments_reach_every_node_and_a_node_parameter_only_its_node(complete_run):
    _, bag, _ = complete_run
    logs = log_directory_for(bag)
    for name in NODE_NAMES:
        assert "[DEBUG]" in (logs / f"{name}.log").read_text(), name
    reader = BagReader(bag)
    counts = reader.message_counts()
    steps = int(round(DURATION_S / STEP_S))
    # The planner's markers follow its own period; the simulator's keep theirs. Counted by stamp:
    # a state the simulator re-sent (no answer within resend_timeout_s on a loaded host) is
    # answered again with the same messages, markers included.
    planner_stamps = {
        (marker.header.stamp.sec, marker.header.stamp.nanosec)
        for message in reader.messages(["/planner/markers"])
        for marker in message.message.markers
    }
    assert len(planner_stamps) == _markers_expected(PLANNER_MARKER_PERIOD_S, steps) == 2
    # The simulator's marker period stays 0.1 s: at least one array per 0.1 s slot.
    assert counts["/avoidman/markers"] >= _markers_expected(SIMULATOR_MARKER_PERIOD_S, steps) == 10


@pytest.fixture(scope="module")
def controller_killed(network, tmp_path_factory):
    directory = tmp_path_factory.mktemp("controller_killed")
    run = LauncherRun(
        network,
        directory,
        SCENARIO,
        MODE,
        seed=2,
        duration_s=8.0,
        environment={"ROS_DOMAIN_ID": "57"},
        name="killed",
    )
    try:
        nodes = run.wait_for_nodes()
        run.wait_for_metrics(30)
        os.kill(nodes["controller"], signal.SIGKILL)
        result = run.finish(timeout_s=300)
        left = wait_until_gone(nodes)
    finally:
        run.close()
    return result, left


def test_a_controller_killed_mid_episode_gives_exit_1_on_the_users_domain(controller_killed):
    result, left = controller_killed
    assert result.returncode == 1, result.stderr
    assert "avoidman-launch: ROS_DOMAIN_ID=57 (from the environment)\n" in result.stderr
    assert "node controller exited with status -9 mid-episode" in result.stderr
    assert "avoidman-launch: the episode ended incomplete; lost controller" in result.stderr
    assert "INCOMPLETE" in result.stdout.upper() or "halted" in result.stdout, result.stdout
    assert left == []
