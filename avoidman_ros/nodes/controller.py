"""``controller`` node: the redundancy controller q̇ = J⁺(ṙ_d + K_p e) + N l (ALGORITHMS §1, §5).

Waits for the joint state and the plan of the same stamp (and, in potential mode, the camera's
obstacles), then publishes the joint velocity command stamped with the state it answers
(``/joint_command``, sensor_msgs/JointState velocities) and, in predictive modes, the predicted
configurations q̂(t_i*) (``/controller/predictions``). Thin wrapper of
:class:`avoidman_ros.core.episode.ControlStage`; path_planning computes its offline path at start.
"""

from __future__ import annotations

import sys
import time

from avoidman_ros.ros_environment import ensure_ament_prefix_path

ensure_ament_prefix_path()

import numpy as np  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from avoidman_ros.core.episode import PLANNER_MODES, ControlStage, build_controller_parameters  # noqa: E402
from avoidman_ros.core.planner import PlannerOutput  # noqa: E402
from avoidman_ros.nodes import graph, messages  # noqa: E402


class ControllerNode(Node):
    """Publishes the command answering each (joint state, plan) pair."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.settings = graph.ScenarioParameters(self)
        scenario = self.settings.scenario
        self.robot = scenario.build_robot()
        self.parameters = build_controller_parameters(scenario, self.settings.mode)
        self.uses_obstacles = self.settings.mode == "potential"
        self.uses_plan = self.settings.mode in PLANNER_MODES
        self.stage = ControlStage(scenario, self.robot, self.settings.mode, self.parameters)
        self.command_publisher = self.create_publisher(JointState, graph.JOINT_COMMAND, graph.COMMAND_QOS)
        self.predictions_publisher = self.create_publisher(JointTrajectory, graph.CONTROLLER_PREDICTIONS, graph.COMMAND_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, graph.SENSOR_QOS)
        self.create_subscription(JointState, graph.JOINT_STATES, self.on_joint_state, graph.SENSOR_QOS)
        self.create_subscription(JointTrajectory, graph.PLANNER_IMAGINARY, self.on_plan, graph.COMMAND_QOS)
        if self.uses_obstacles:
            self.create_subscription(MarkerArray, graph.CAMERA_OBSTACLES, self.on_obstacles, graph.SENSOR_QOS)
        self.readiness = graph.Readiness(
            self,
            {
                graph.JOINT_COMMAND: self.command_publisher,
                graph.CONTROLLER_PREDICTIONS: self.predictions_publisher,
                graph.DIAGNOSTICS: self.diagnostics_publisher,
            },
        )
        self._inputs = graph.StampedInputs(("state", "plan", "obstacles") if self.uses_obstacles else ("state", "plan"))
        self._last_stamp_ns: int | None = None
        self._cached: list[tuple] = []

    def on_joint_state(self, message: JointState) -> None:
        self._inputs.put("state", messages.time_nanoseconds(message.header.stamp), np.array(message.position, dtype=float))
        self._try_command()

    def on_plan(self, message: JointTrajectory) -> None:
        self._inputs.put("plan", messages.time_nanoseconds(message.header.stamp), message)
        self._try_command()

    def on_obstacles(self, message: MarkerArray) -> None:
        stamp_ns = messages.time_nanoseconds(message.markers[0].header.stamp) if message.markers else -1
        self._inputs.put("obstacles", stamp_ns, message)
        self._try_command()

    def _decode_plan(self, message: JointTrajectory, time_s: float, q: np.ndarray) -> PlannerOutput:
        count = self.parameters.preview_count
        preview_time = self.parameters.preview_time_s
        configurations = np.tile(q, (count, 1))
        valid = np.zeros(count, dtype=bool)
        for offset, point in zip(messages.trajectory_offsets_s(message), message.points):
            index = round(offset / preview_time)
            if 1 <= index <= count:
                configurations[index - 1] = np.array(point.positions, dtype=float)
                valid[index - 1] = True
        future_times = time_s + preview_time * np.arange(1, count + 1)
        return PlannerOutput(time_s, future_times, configurations, np.where(valid, 0.0, -np.inf), valid, [[] for _ in range(count)])

    def _try_command(self) -> None:
        complete = self._inputs.pop_complete()
        if complete is None:
            return
        stamp_ns, inputs = complete
        q, plan_message, obstacles_message = inputs["state"], inputs["plan"], inputs.get("obstacles")
        if stamp_ns == self._last_stamp_ns:
            for publisher, message in self._cached:
                publisher.publish(message)
            return
        started = time.perf_counter()
        time_s = stamp_ns * 1e-9
        plan = self._decode_plan(plan_message, time_s, q) if self.uses_plan else None
        seen = messages.primitives_from_markers(obstacles_message) if obstacles_message is not None else ()
        output = self.stage.compute(time_s, q, plan, seen)
        names = self.robot.joint_names
        outgoing = [(self.command_publisher, messages.joint_state(stamp_ns, names, None, output.joint_velocity))]
        if output.predictions is not None:
            offsets = self.parameters.preview_time_s * np.arange(1, len(output.predictions) + 1)
            outgoing.append((self.predictions_publisher, messages.joint_trajectory(stamp_ns, names, offsets, output.predictions)))
        self._last_stamp_ns, self._cached = stamp_ns, outgoing
        for publisher, message in outgoing:
            publisher.publish(message)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="controller", hardware_id="avoidman")
        status.values = [
            KeyValue(key="compute_time_us", value=f"{(time.perf_counter() - started) * 1e6:.1f}"),
            KeyValue(key="speed_scaled", value=str(bool(output.speed_scaled))),
        ]
        self.diagnostics_publisher.publish(DiagnosticArray(header=messages.header(stamp_ns, ""), status=[status]))


def main(args: list[str] | None = None) -> int:
    return graph.run_node("controller", ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
