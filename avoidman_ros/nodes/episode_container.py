"""``episode_container``: the four episode nodes composed in one process (ROS 2 composition).

Runs ``camera_window``, ``planner``, ``controller`` and ``simulator`` as four rclpy nodes, with
their own names, parameters (one parameter file holds each node's section) and topics, in one
process and one executor, as a component container runs composable nodes. Each node process of
the graph pays for numba, LLVM and a DDS participant before its first message: measured in
docs/PERFORMANCE.md (*Memory*), a process that has called one compiled kernel holds 2.4 times
what ``import rclpy, pinocchio, numpy`` holds, and every episode node runs kernels. Composed, the
four share that once: the container holds about what one episode node process holds, a quarter
of the four.

What it gives up: isolation. A node that fails ends the container, so the graph's fallback for a
lost camera, planner or controller (docs/reliability/faults.md) cannot happen, and the four
callbacks share one thread, so nothing of one node's work overlaps another's. ``avoidman-launch
--compose`` starts it in place of the four processes. The episode is the same: lockstep messages
are the same messages, and the summary equals the separate processes' one.
"""

from __future__ import annotations

import sys

from avoidman_ros.nodes import lifecycle
from avoidman_ros.nodes.camera_window import CameraWindowNode
from avoidman_ros.nodes.controller import ControllerNode
from avoidman_ros.nodes.planner import PlannerNode
from avoidman_ros.nodes.simulator import SimulatorNode, spin_until_finished


def main(args: list[str] | None = None) -> int:
    """Console entry point of the ``episode_container`` process."""
    # Built in this order, the simulator last: it starts stepping once the others are ready.
    return lifecycle.run_nodes(
        "episode_container",
        (CameraWindowNode, PlannerNode, ControllerNode, SimulatorNode),
        args,
        lambda executor, nodes: spin_until_finished(executor, nodes[-1]),
    )


if __name__ == "__main__":
    sys.exit(main())
