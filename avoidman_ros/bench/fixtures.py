"""Realistic benchmark inputs: what the controller and planner see along a real episode.

Timing one configuration over and over would measure a best case (the branch predictor and the
caches learn it, no link is ever near an obstacle). Instead a short in-process ``multi_preview``
episode is run with the same stages as :func:`~avoidman_ros.core.episode.run_episode`, and each
step's measurement, arm state and plan is kept; the benchmarks cycle through them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidman_ros.core import encoding
from avoidman_ros.core.camera import Measurement
from avoidman_ros.core.controllers import ControllerInput
from avoidman_ros.core.episode import (
    ControlStage,
    MeasurementStage,
    PlanningStage,
    SimulationStage,
    build_controller_parameters,
)
from avoidman_ros.core.robot import Robot
from avoidman_ros.core.scenario import Scenario, load_scenario

#: Mode whose episode provides the recorded inputs (its plans feed every preview mode).
RECORDING_MODE = "multi_preview"


@dataclass
class Recording:
    """Per-step inputs of a recorded episode.

    Attributes:
        scenario: The scenario (possibly shortened).
        robot: Its robot.
        times_s: t_k.
        configurations: q_k, (K, n).
        measurements: The camera measurement at each step (as the planner receives it).
        controller_inputs: The multi_preview controller input at each step.
    """

    scenario: Scenario
    robot: Robot
    times_s: list[float]
    configurations: np.ndarray
    measurements: list[Measurement]
    controller_inputs: list[ControllerInput]

    def __len__(self) -> int:
        return len(self.times_s)


def record(scenario_name: str, duration_s: float, seed: int = 0) -> Recording:
    """Run the first ``duration_s`` of a multi_preview episode and keep its inputs."""
    scenario = load_scenario(scenario_name, [f"simulation.duration_s={duration_s}"])
    robot = scenario.build_robot()
    parameters = build_controller_parameters(scenario, RECORDING_MODE)
    measuring = MeasurementStage(scenario, robot, parameters, seed)
    planning = PlanningStage(scenario, robot, RECORDING_MODE, seed)
    control = ControlStage(scenario, robot, RECORDING_MODE, parameters)
    simulation = SimulationStage(scenario, robot)
    h = scenario.simulation.step_s
    times, configurations, measurements, inputs = [], [], [], []
    for k in range(simulation.step_count):
        time_s = encoding.step_time_s(k, h)
        q = simulation.simulator.q.copy()
        measurement = measuring.compute(time_s, q)
        plan = planning.compute(time_s, q, measurement)
        target = encoding.round_trip_target(scenario.trajectory.compute_target(time_s))
        velocity = scenario.trajectory.compute_task_velocity(time_s, robot.task_kind)
        history = np.array(control.history) if control.history else np.zeros((0, robot.nq))
        inputs.append(ControllerInput(time_s, q, history, target, velocity, plan, measurement.seen_obstacles))
        output = control.compute(time_s, q, plan, measurement.seen_obstacles)
        simulation.step(output.joint_velocity)
        times.append(time_s)
        configurations.append(q)
        measurements.append(measurement)
    return Recording(scenario, robot, times, np.array(configurations), measurements, inputs)
