"""System test: whole episodes through the real node graph, compared with the in-process runner.

``avoidman-launch`` starts every node as its own process (real rclpy, real Fast DDS; in one case
the four episode nodes composed in one process, ``--compose``) inside a
private network namespace when root; the episode is recorded to MCAP. The bag must hold every
documented topic with the right type and count, ``/clock`` must be monotonic, an independent reader
(rosbags) must open it and parse its schemas, and the graph's summary must equal
``avoidman-run``'s for the same scenario, mode and seed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from netns import PrivateNetwork

from avoidman_ros.bag import (
    BagReader,  # noqa: E402  (after ros_environment setup in avoidman_ros.bag)
)
from avoidman_ros.cli.launch import command_line
from avoidman_ros.cli.launch_parameters import NODE_NAMES, RECORDED_TOPICS, process_names
from avoidman_ros.core.episode import run_episode
from avoidman_ros.core.scenario import load_scenario

#: Topic -> type, as README's "Topics" table documents them.
DOCUMENTED_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_command": "sensor_msgs/msg/JointState",
    "/camera/targets": "nav_msgs/msg/Path",
    "/camera/obstacles": "visualization_msgs/msg/MarkerArray",
    "/camera/window": "visualization_msgs/msg/MarkerArray",
    "/planner/imaginary_manipulators": "trajectory_msgs/msg/JointTrajectory",
    "/planner/peaks": "trajectory_msgs/msg/JointTrajectory",
    "/planner/amsip": "std_msgs/msg/Float64MultiArray",
    "/planner/markers": "visualization_msgs/msg/MarkerArray",
    "/controller/predictions": "trajectory_msgs/msg/JointTrajectory",
    "/avoidman/metrics": "std_msgs/msg/Float64MultiArray",
    "/avoidman/markers": "visualization_msgs/msg/MarkerArray",
    "/avoidman/summary": "std_msgs/msg/String",
    "/avoidman/ready": "std_msgs/msg/String",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/robot_description": "std_msgs/msg/String",
}
#: Topics the recorder writes itself, derived from /robot_description and /joint_states.
DERIVED_TYPES = {"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"}

#: Summary keys that legitimately differ between the runners.
RUNNER_SPECIFIC_KEYS = {
    "wall_time",
    "bag",
    "graph_wall_time",
    "ros_domain_id",
    "stepping",
    "resent_states",
}

CASES = [
    # (scenario, mode, composed): the planar seed-000 path with the GA planner, the PA10 with
    # predictions, and the planar case again with the episode nodes composed in one process.
    ("planar_af", "multi_preview", False),
    ("pa10_straight", "predictive1", False),
    ("planar_af", "multi_preview", True),
]


@pytest.fixture(scope="module")
def network():
    with PrivateNetwork() as private:
        yield private


@pytest.fixture(
    scope="module",
    params=CASES,
    ids=[f"{s}-{m}" + ("-composed" if c else "") for s, m, c in CASES],
)
def graph_run(request, network, tmp_path_factory):
    scenario, mode, composed = request.param
    directory = tmp_path_factory.mktemp(f"{scenario}_{mode}")
    bag = directory / "run.mcap"
    summary_file = directory / "summary.json"
    command = command_line(
        scenario, mode, 3, bag, summary_file, 900.0, *(["--compose"] if composed else [])
    )
    completed = network.run(command, capture_output=True, text=True, timeout=1000)
    assert completed.returncode == 0, completed.stderr[-2000:]
    expected = run_episode(load_scenario(scenario), mode, seed=3).summary
    return {
        "bag": bag,
        "summary": json.loads(summary_file.read_text()),
        "expected": expected,
        "mode": mode,
        "stdout": completed.stdout,
        "processes": process_names(NODE_NAMES, composed),
    }


def test_runs_inside_a_private_network_when_root(network):
    import os

    if os.geteuid() == 0:
        assert network.isolated, network.reason
        assert network.interfaces() == ["lo"]


def test_summary_equals_the_in_process_run(graph_run):
    summary, expected = graph_run["summary"], graph_run["expected"]
    assert summary["bag"] == str(graph_run["bag"])
    for key, value in expected.items():
        if key in RUNNER_SPECIFIC_KEYS:
            continue
        assert summary[key] == value, key
    assert summary["resent_states"] == 0  # lockstep never needed a re-send on loopback


def test_every_node_reports_its_peak_memory(graph_run):
    """The simulator too, although it ends by itself and takes its /proc entry with it.

    Composed, the container reports one figure for its four nodes.
    """
    peaks = graph_run["summary"]["node_peak_rss_mib"]
    assert set(peaks) == set(graph_run["processes"])
    # Every node imports rclpy and numpy (tens of MiB); none holds more than a few hundred.
    assert all(30.0 < peak < 1024.0 for peak in peaks.values()), peaks


def test_every_node_reports_its_cpu_time_per_step_within_the_machine(graph_run):
    """Each node's CPU time over the stepping window is positive, and their sum is bounded.

    All of them together cannot exceed what the machine's CPUs had in that window (+ 50 ms
    sampling at each end).
    """
    import os

    summary = graph_run["summary"]
    per_step = summary["node_cpu_per_step_us"]
    assert set(per_step) == set(graph_run["processes"])
    assert all(value > 0.0 for value in per_step.values()), per_step
    total_s = sum(per_step.values()) * summary["steps"] * 1e-6
    assert total_s <= os.cpu_count() * (summary["wall_time"] + 0.1), (total_s, summary["wall_time"])


def test_bag_holds_every_documented_topic_with_type_and_count(graph_run):
    reader = BagReader(graph_run["bag"])
    assert reader.profile == "ros2"
    topics = reader.topics()
    assert set(RECORDED_TOPICS) == set(DOCUMENTED_TYPES)
    assert set(topics) == set(DOCUMENTED_TYPES) | set(DERIVED_TYPES)
    for topic, type_name in {**DOCUMENTED_TYPES, **DERIVED_TYPES}.items():
        assert topics[topic] == type_name, topic
    counts = reader.message_counts()
    steps = graph_run["expected"]["steps"]
    # One message per step on every lockstep stream (state k = 0..N-1 is answered once each).
    for topic in (
        "/joint_states",
        "/joint_command",
        "/camera/targets",
        "/camera/obstacles",
        "/planner/imaginary_manipulators",
        "/avoidman/metrics",
    ):
        assert counts[topic] == steps, topic
    assert counts["/avoidman/summary"] == 1
    assert counts["/avoidman/ready"] == 5  # recorder, camera_window, planner, controller, simulator
    assert counts["/controller/predictions"] == (
        steps if graph_run["mode"].startswith("predictive") else 0
    )
    assert counts["/planner/peaks"] == steps
    metadata = reader.metadata()
    assert metadata["avoidman_run"]["mode"] == graph_run["mode"]
    assert "rosbag2" in metadata


def test_clock_is_monotonic_and_follows_its_period(graph_run):
    reader = BagReader(graph_run["bag"])
    stamps = [
        m.message.clock.sec * 1_000_000_000 + m.message.clock.nanosec
        for m in reader.messages(["/clock"])
    ]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # One clock per 0.1 s of sim time (clock_period_s), with the first state of each period:
    # at h = 0.03 s the stamps 0, 0.12, 0.21, 0.3, 0.42, ... s, one for every 10/3 states.
    step_ns = round(load_scenario(graph_run["expected"]["scenario"]).simulation.step_s * 1e9)
    steps = graph_run["expected"]["steps"]
    state_stamps = [round(k * step_ns) for k in range(steps)]
    slots = {}
    for stamp in state_stamps:
        slots.setdefault(stamp // 100_000_000, stamp)
    assert stamps == sorted(slots.values())
    assert stamps[0] == 0
    assert all(step_ns <= b - a < 100_000_000 + step_ns for a, b in zip(stamps, stamps[1:]))


def test_metrics_in_the_bag_reproduce_the_summary(graph_run):
    from avoidman_ros.core.metrics import EpisodeMetrics, sample_from_metrics_row

    reader = BagReader(graph_run["bag"])
    summary = graph_run["summary"]
    metrics = EpisodeMetrics(summary["scenario"], summary["mode"], summary["seed"])
    for message in reader.messages(["/avoidman/metrics"]):
        metrics.add(sample_from_metrics_row(message.message.data))
    rebuilt = metrics.compute_summary(True, summary["wall_time"])
    for key, value in rebuilt.items():
        assert summary[key] == value, key
    recorded = json.loads(next(reader.messages(["/avoidman/summary"])).message.data)
    assert recorded["steps"] == summary["steps"]


def test_independent_reader_opens_the_bag_and_parses_every_schema(graph_run):
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(graph_run["bag"])]) as reader:
        assert {c.topic for c in reader.connections} == set(DOCUMENTED_TYPES) | set(DERIVED_TYPES)
        # rosbags parses each connection's ros2msg schema into its type store on open; a message of
        # every type must decode (JointState is checked with our reader: rosbags 0.11.9 rejects
        # the 4 pad bytes Fast CDR writes before an empty trailing float64[], see
        # test_bag_round_trip.py).
        decoded = set()
        for connection, _, raw in reader.messages():
            if connection.msgtype in decoded or connection.msgtype == "sensor_msgs/msg/JointState":
                continue
            reader.deserialize(raw, connection.msgtype)
            decoded.add(connection.msgtype)
    every_type = set(DOCUMENTED_TYPES.values()) | set(DERIVED_TYPES.values())
    assert len(decoded) == len(every_type) - 1


def test_launcher_rejects_bad_input_with_one_line_and_status_2(tmp_path):
    cases = [
        (["--scenario", "nope", "--mode", "local"], "nope"),
        (["--scenario", "planar_af", "--mode", "fast"], "unknown mode 'fast'"),
        (
            ["--scenario", "planar_af", "--mode", "local", "--set", "controller.kv=-1"],
            "controller.kv",
        ),
    ]
    for arguments, fragment in cases:
        completed = subprocess.run(
            [sys.executable, "-m", "avoidman_ros.cli.launch", *arguments],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert completed.returncode == 2
        lines = completed.stderr.strip().splitlines()
        assert len(lines) == 1 and fragment in lines[0], completed.stderr


def test_read_cpu_seconds_agrees_with_the_process_times():
    """/proc/<pid>/stat's utime + stime, read for ourselves, against times(2) (os.times)."""
    import os

    from avoidman_ros.cli.launch_processes import read_cpu_seconds

    sum(i * i for i in range(2_000_000))  # some CPU time to read
    before = os.times()
    measured = read_cpu_seconds(os.getpid())
    after = os.times()
    tick = 1.0 / os.sysconf("SC_CLK_TCK")
    assert before.user + before.system - tick <= measured <= after.user + after.system + tick
    assert read_cpu_seconds(2**22 + 12345) is None  # no such process
