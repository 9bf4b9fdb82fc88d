"""The node parameter file of an ``avoidman-launch`` run: which node gets which parameters.

Every node reads one ``--params-file`` written by the launcher: the scenario, mode and seed they
share, each node's readiness counts (who must be matched before it announces ready), the
recorder's topics and metadata, the realtime fault timeouts, and what ``--node-param`` sets.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

#: Episode nodes in start order (the simulator last: it waits for the others anyway).
NODE_NAMES = ("recorder", "camera_window", "planner", "controller", "simulator")

#: ``--compose``: these nodes run in one process, :data:`CONTAINER_PROCESS`
#: (:mod:`avoidman_ros.nodes.episode_container`), the recorder in its own.
COMPOSED_NODE_NAMES = ("camera_window", "planner", "controller", "simulator")
CONTAINER_PROCESS = "episode_container"


def process_names(node_names: Sequence[str], compose: bool) -> tuple[str, ...]:
    """The processes that run ``node_names``: one each, or the composed ones in one container."""
    if not compose:
        return tuple(node_names)
    return tuple(name for name in node_names if name not in COMPOSED_NODE_NAMES) + (
        CONTAINER_PROCESS,
    )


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
    # The URDF (latched); the recorder derives /tf and /tf_static from it and /joint_states.
    "/robot_description",
)

#: Writers of the recorded topics that more than one node publishes (the others have one). The
#: recorder announces ready once its readers have matched them all; its own announcement is one
#: of the writers of /avoidman/ready.
RECORDED_TOPIC_PUBLISHERS = {
    "/avoidman/ready": 5,  # recorder, camera_window, planner, controller, simulator
    "/diagnostics": 4,  # camera_window, planner, controller, simulator
}

#: Parameters ``--node-param NODE:KEY=VALUE`` may set, per node, with the type their value must
#: have (a float parameter takes an integer too). The others (scenario, mode, seed, the
#: readiness counts, the bag path) are the launcher's and equal for every node of the run.
TUNABLE_NODE_PARAMETERS: dict[str, dict[str, type]] = {
    "recorder": {
        "discovery_timeout_s": float,
        "chunk_size_bytes": int,
        "compression": str,
        "flush_period_s": float,
        "queue_depth": int,
    },
    "camera_window": {"diagnostics_period_s": float},
    "planner": {
        "camera_timeout_s": float,
        "camera_staleness_s": float,
        "marker_period_s": float,
        "diagnostics_period_s": float,
    },
    "controller": {
        "plan_timeout_s": float,
        "plan_staleness_s": float,
        "camera_staleness_s": float,
        "answer_at_once": bool,
        "diagnostics_period_s": float,
    },
    "simulator": {
        "resend_timeout_s": float,
        "command_timeout_s": float,
        "marker_period_s": float,
        "clock_period_s": float,
        "progress_interval_s": float,
        "diagnostics_period_s": float,
    },
    "foxglove_bridge": {"topic_poll_period_s": float},
}


class ParameterFileDumper(yaml.SafeDumper):
    """YAML without anchors/aliases: rcl's parameter-file parser rejects them."""

    def ignore_aliases(self, data: object) -> bool:
        """Never write an alias (every repeated value is written out)."""
        return True


def parse_node_parameter(text: str, nodes: Sequence[str]) -> tuple[str, str, Any]:
    """``NODE:KEY=VALUE`` of ``--node-param``, the value read as YAML as in a parameter file.

    Raises:
        ValueError: Malformed, an unknown node or key, or a value of the wrong type (one line).
    """
    node, separator, assignment = text.partition(":")
    key, equals, value_text = assignment.partition("=")
    if not separator or not equals or not node or not key:
        raise ValueError(f"expected NODE:KEY=VALUE, got {text!r}")
    if node not in nodes:
        raise ValueError(f"{text!r}: unknown node {node!r}; expected one of {', '.join(nodes)}")
    tunables = TUNABLE_NODE_PARAMETERS[node]
    if key not in tunables:
        raise ValueError(
            f"{text!r}: unknown parameter {key!r} of {node}; expected one of {', '.join(tunables)}"
        )
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else ""
    except yaml.YAMLError:
        value = None
    expected = tunables[key]
    accepted = (int, float) if expected is float else (expected,)
    if isinstance(value, bool) != (expected is bool) or not isinstance(value, accepted):
        names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
        raise ValueError(
            f"{text!r}: parameter {key!r} of {node}: expected {names[expected]}, got {value_text!r}"
        )
    return node, key, float(value) if expected is float else value


def node_parameters(
    scenario: str,
    mode: str,
    seed: int,
    overrides: Sequence[str],
    bag: Path,
    summary_path: Path,
    realtime: bool,
    metadata: dict,
) -> dict:
    """The ``--params-file`` contents for every node (``ros__parameters`` per node name)."""
    shared = {
        "scenario": scenario,
        "mode": mode,
        "seed": seed,
        "overrides": list(overrides) or [""],
        "use_sim_time": True,
    }
    # Each count names who must be subscribed before the node may announce ready (the recorder is
    # one of them on every topic), so nothing published after the start is lost.
    sim_time_nodes = 4  # camera_window, planner, controller, recorder subscribe /clock
    camera_obstacle_readers = 2 + (1 if mode == "potential" else 0)
    # The inputs whose writers each node's readers must have matched before it announces ready
    # (graph.Readiness: a best-effort reader drops what an unmatched writer sends).
    controller_inputs = [
        "/joint_states:1",
        "/planner/imaginary_manipulators:1",
        "/camera/targets:1",
    ]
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
        if realtime
        else {}
    )
    return {
        "recorder": {
            "ros__parameters": {
                "bag_path": str(bag),
                "topics": list(RECORDED_TOPICS),
                "expected_publishers": [
                    f"{topic}:{RECORDED_TOPIC_PUBLISHERS.get(topic, 1)}"
                    for topic in RECORDED_TOPICS
                ],
                "discovery_timeout_s": 120.0,
                # JSON is YAML, and one line of it survives rcl's parameter-file parser intact.
                "metadata_yaml": json.dumps(metadata, ensure_ascii=False),
            }
        },
        "camera_window": {
            "ros__parameters": {
                **shared,
                "expected_subscribers": [
                    "/camera/targets:2",
                    f"/camera/obstacles:{camera_obstacle_readers}",
                    "/camera/window:1",
                    "/diagnostics:1",
                ],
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
                "expected_publishers": [
                    "/joint_states:1",
                    "/camera/targets:1",
                    "/camera/obstacles:1",
                ],
                **realtime_timeouts.get("planner", {}),
            }
        },
        "controller": {
            "ros__parameters": {
                **shared,
                "expected_subscribers": [
                    "/joint_command:2",
                    "/controller/predictions:1",
                    "/diagnostics:1",
                ],
                "expected_publishers": controller_inputs,
                **realtime_timeouts.get("controller", {}),
            }
        },
        "simulator": {
            "ros__parameters": {
                **shared,
                "use_sim_time": False,  # it is the clock
                "stepping": "realtime" if realtime else "lockstep",
                "required_nodes": ["recorder", "camera_window", "planner", "controller"],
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
