"""Compute benchmarks: controller step, planner generation, AMSIP, in-process episodes."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from avoidman_ros.bench.fixtures import Recording
from avoidman_ros.bench.timing import Stats, TimedCall, measure, measure_interleaved
from avoidman_ros.core.controllers import make_controller
from avoidman_ros.core.episode import build_controller_parameters, build_firas, build_planner, run_episode
from avoidman_ros.core.planner import build_amsip_evaluator
from avoidman_ros.core.scenario import load_scenario

#: Controller modes timed per step (path_planning needs its offline path and steps like local).
TIMED_CONTROLLER_MODES = ("local", "potential", "single_preview", "multi_preview", "predictive1", "predictive2")

#: Batch size of ``amsip_batch_us_per_config``.
AMSIP_BATCH = 256

#: Sleep before each period of ``planner_generation_after_idle_us``, s: about what the planner node
#: waits for its inputs in a lockstep step.
PLANNER_IDLE_S = 0.003


def controller_step_calls(recording: Recording, repetitions: int) -> dict[str, TimedCall]:
    """One ``compute_command`` per call, cycling through the recorded inputs, for every mode.

    The step is everything a controller does per period: pinocchio kinematics (task Jacobian,
    error, and for the potential mode link Jacobians and clearances), the DLS inverse and the
    null-space term.
    """
    inputs = recording.controller_inputs
    calls = {}
    for mode in TIMED_CONTROLLER_MODES:
        controller = make_controller(mode, recording.robot, build_controller_parameters(recording.scenario, mode))
        calls[mode] = TimedCall(lambda i, controller=controller: controller.compute_command(inputs[i % len(inputs)]), repetitions)
    return calls


def pinocchio_pseudo_inverse_call(recording: Recording, repetitions: int) -> TimedCall:
    """The bare reference of the issue: pinocchio hand Jacobian + numpy pinv + projector."""
    robot = recording.robot
    model, data, frame = robot.model, robot.model.createData(), robot.hand_frame_id
    rows = robot.task_dimension
    q_all = recording.configurations
    identity = np.eye(robot.nq)

    def step(i: int) -> None:
        q = q_all[i % len(q_all)]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, frame)
        jacobian = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:rows]
        inverse = np.linalg.pinv(jacobian)
        _ = identity - inverse @ jacobian

    return TimedCall(step, repetitions)


def time_planner(recording: Recording, repetitions: int, seed: int = 0) -> dict[str, Stats]:
    """``planner_generation_us``: one planner period (1 GA generation for each of the p future
    times at the scenario's population, IK + AMSIP of every individual, niching, breeding and the
    reachability DP with its transition checks), cycling through the recorded measurements;
    ``planner_candidates_us``: the IK + AMSIP part alone (all p populations in one batch);
    ``planner_generation_after_idle_us``: the period after :data:`PLANNER_IDLE_S` asleep, timed in
    the same rounds as ``planner_generation_us``. On the shared AMD VM of 2026-12-20 the second
    was 1.4–1.8× the first in a bench (planar_af 747 → 1 377 µs, PA10 1 718 → 2 418 µs) and
    1.9–2.8× with 3–10 ms sleeps in a script: a working set of megabytes was evicted from the caches within
    milliseconds of not being touched, however that time was spent. A node waits for its inputs
    every step, so this is the planner's speed in the graph, and the pair says how much of a
    graph's overhead the host's caches account for."""
    scenario, robot = recording.scenario, recording.robot
    planner = build_planner(scenario, robot, "multi_preview", seed)
    measurements, configurations, times = recording.measurements, recording.configurations, recording.times_s

    def period(i: int) -> None:
        k = i % len(measurements)
        planner.compute_plan(times[k], configurations[k], measurements[k].future_targets, measurements[k].seen_obstacles)

    timed = measure_interleaved({
        "planner_generation_us": TimedCall(period, repetitions),
        "planner_generation_after_idle_us": TimedCall(period, repetitions, prepare=lambda i: time.sleep(PLANNER_IDLE_S)),
    }, rounds=5)  # few rounds: the first hot period after an idle block starts cold

    def candidates(i: int) -> None:
        k = i % len(measurements)
        targets = [t for t in measurements[k].future_targets if t is not None]
        populations = planner.populations[: len(targets)]
        parameters = np.concatenate([p.parameters for p in populations], axis=0)
        branches = np.concatenate([p.branches for p in populations])
        counts = [p.parameters.shape[0] for p in populations]
        evaluator = planner.compute_evaluator(measurements[k].seen_obstacles)
        planner.compute_candidates(targets, parameters, branches, counts, configurations[k], evaluator)

    return {**timed, "planner_candidates_us": measure(candidates, repetitions)}


def time_amsip(recording: Recording, repetitions: int, batch_repetitions: int) -> dict[str, Stats]:
    """``amsip_eval_us`` (one configuration, as the truth monitor calls it every step) and
    ``amsip_batch_us_per_config`` (a batch of 256 around the recorded arm), against the true
    obstacles at t = 0."""
    scenario, robot = recording.scenario, recording.robot
    obstacles = tuple(scenario.world.compute_obstacles(0.0))
    evaluator = build_amsip_evaluator(robot, obstacles, build_firas(scenario), robot.link_radius_m, None, None)
    q_all = recording.configurations
    single = measure(lambda i: evaluator.compute_batch(q_all[i % len(q_all)][None]), repetitions)
    rng = np.random.default_rng(0)
    batches = [
        q_all[rng.integers(0, len(q_all), AMSIP_BATCH)] + rng.normal(0.0, 0.2, (AMSIP_BATCH, robot.nq)) for _ in range(8)
    ]
    batch = measure(lambda i: evaluator.compute_batch(batches[i % len(batches)]), batch_repetitions, warmup=2)
    return {"amsip_eval_us": single, "amsip_batch_us_per_config": batch.scaled(1.0 / AMSIP_BATCH)}


def run_inprocess_episode(scenario_name: str, mode: str, duration_s: float | None, seed: int = 0) -> dict:
    """A whole ``avoidman-run`` episode (or its first ``duration_s``); summary plus realtime factor."""
    overrides = [] if duration_s is None else [f"simulation.duration_s={duration_s}"]
    scenario = load_scenario(scenario_name, overrides)
    started = time.perf_counter()
    result = run_episode(scenario, mode, seed)
    wall = time.perf_counter() - started
    summary = dict(result.summary)
    summary["realtime_factor"] = summary["sim_time"] / summary["wall_time"] if summary["wall_time"] > 0 else None
    summary["wall_per_step_us"] = 1e6 * summary["wall_time"] / max(summary["steps"], 1)
    summary["wall_including_setup_s"] = wall
    return summary
