"""Each node process imports only what it runs: numba and pinocchio only where a kernel runs.

numba alone adds about 65 MiB to a process and its first kernel another 40 (its typing and
lowering registries), so a node that runs no compiled kernel (recorder, player, Foxglove bridge)
must never import it. Each node module is imported in a fresh interpreter; the kernel-free nodes
also build the core objects their work uses, and the episode nodes run one step of their stage
(``core/episode.py``) and count the compiled kernels it called, so that both halves of the claim,
"imports numba exactly where a kernel runs", are computed rather than assumed.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from launcher_run import REPO_ROOT

from avoidman_ros.ros_environment import node_environment

#: Modules of heavy libraries a kernel-free node must not load.
HEAVY_MODULES = ("numba", "llvmlite", "pinocchio", "coal")

#: Per kernel-free node: its module, then the core objects its work builds (a bag written, read
#: back, a robot description turned into /tf).
KERNEL_FREE_WORK = {
    "recorder": """
import avoidman_ros.nodes.recorder
from avoidman_ros.bag import BagWriter
from avoidman_ros.bag.tf_messages import JointStateTransforms
from avoidman_ros.bag.timeline import SimTimeline
with BagWriter(bag) as writer:
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    data = serialize_message(JointState(name=["a", "b"], position=[0.1, 0.2]))
    writer.write("/joint_states", data, 1_000)
transforms = JointStateTransforms()
transforms.set_robot_description(serialize_message(String(data=urdf)))
transforms.static_message(1_000)
transforms.moving_message(data)
SimTimeline()
""",
    "player": """
import avoidman_ros.nodes.player
from avoidman_ros.bag import BagReader, BagWriter
with BagWriter(bag) as writer:
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    writer.write("/joint_states", serialize_message(JointState(name=["a"], position=[0.1])), 1_000)
with BagReader(bag) as reader:
    assert [message.topic for message in reader.messages()] == ["/joint_states"]
""",
    "foxglove_bridge": """
import avoidman_ros.nodes.foxglove_bridge
from avoidman_ros.bag.tf_messages import encode_tf_message
from avoidman_ros.core.frames import LinkFrames
from avoidman_ros.nodes import cdr
frames = LinkFrames(urdf)
encode_tf_message(1_000, frames.static_transforms())
cdr.decode_joint_state(serialize_message(JointState(name=["a"], position=[0.1])), JointState)
""",
}

PRELUDE = """
import json, sys, pathlib
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
bag = str(pathlib.Path(sys.argv[1]) / "probe.mcap")
urdf = (pathlib.Path({root!r}) / "avoidman_ros" / "urdf" / "planar4_100.urdf").read_text()
"""

#: Per episode node: the stage it runs, built and stepped once.
EPISODE_WORK = {
    "camera_window": "stages.measuring.compute(0.0, q)",
    "planner": "stages.planning.compute(0.0, q, stages.measuring.compute(0.0, q))",
    "controller": "stages.control.compute(0.0, q, None, ())",
    "simulator": "stages.simulation.step(np.zeros_like(q))",
}
#: The container of the first four (``--compose``) runs all four stages.
EPISODE_WORK["episode_container"] = "\n".join(EPISODE_WORK.values())

EPISODE_PROGRAM = """
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
import avoidman_ros.nodes.{node}
from avoidman_ros.core.episode import build_stages
from avoidman_ros.core.scenario import load_scenario


def kernels_called():
    return sorted(
        f"{{name}}.{{attribute}}"
        for name, module in list(sys.modules.items())
        if name.startswith("avoidman_ros.")
        for attribute, value in list(vars(module).items())
        if isinstance(value, CPUDispatcher) and value.signatures
    )


scenario = load_scenario("planar_af", ["simulation.duration_s=0.1"])
stages = build_stages(scenario, "multi_preview", 0)
q = np.array(scenario.initial_q_rad, dtype=float)
{work}
print(json.dumps(kernels_called()))
"""


def run_python(program: str, *arguments: str) -> str:
    """Stdout of ``program`` in a fresh interpreter (the node environment, domain 0, no DDS)."""
    result = subprocess.run(
        [sys.executable, "-c", program, *arguments],
        capture_output=True,
        text=True,
        timeout=300,
        env=node_environment(0),
        cwd=REPO_ROOT,
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.strip().splitlines()[-1]


def node_modules() -> set[str]:
    """Every module of ``avoidman_ros/nodes`` that defines a node's ``main``."""
    folder = REPO_ROOT / "avoidman_ros" / "nodes"
    return {path.stem for path in folder.glob("*.py") if "\ndef main(" in path.read_text("utf-8")}


def test_every_node_is_either_kernel_free_or_an_episode_node():
    assert node_modules() == set(KERNEL_FREE_WORK) | set(EPISODE_WORK)
    assert not set(KERNEL_FREE_WORK) & set(EPISODE_WORK)


@pytest.mark.parametrize("node", sorted(KERNEL_FREE_WORK))
def test_a_kernel_free_node_never_imports_numba_or_pinocchio(node, tmp_path):
    program = (
        PRELUDE.format(root=str(REPO_ROOT))
        + KERNEL_FREE_WORK[node]
        + f"\nprint(json.dumps([m for m in {HEAVY_MODULES!r} if m in sys.modules]))\n"
    )
    assert json.loads(run_python(program, str(tmp_path))) == []


@pytest.mark.parametrize("node", sorted(EPISODE_WORK))
def test_an_episode_node_runs_compiled_kernels(node):
    program = EPISODE_PROGRAM.format(node=node, work=EPISODE_WORK[node])
    kernels = json.loads(run_python(program))
    assert kernels, f"{node}: its stage called no compiled kernel, so it need not import numba"
