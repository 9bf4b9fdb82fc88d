"""avoidman-bench plumbing (not the figures): targets, report, and pink as an optional peer."""

from __future__ import annotations

import builtins

import numpy as np
import pytest
from bench_results import bench_results

from avoidman_ros.bench import peer
from avoidman_ros.bench.targets import TargetCheck, evaluate, format_checks
from avoidman_ros.bench.timing import median_run
from avoidman_ros.cli import bench


def test_targets_are_checked_against_their_numbers():
    checks = {c.name: c for c in evaluate(bench_results(pink=True))}
    assert checks["PA10 controller step, multi_preview (µs, median)"].met is True
    assert checks["PA10 controller step, potential (µs, median)"].met is True  # 40 <= 150
    assert checks["PA10 multi_preview step faster than pink solve_ik"].met is True  # 40 < 80
    assert checks["PA10 planner generation p=3 × 64 (µs, median)"].met is False
    assert checks["planar_af in-process episode (× real time)"].met is False
    overhead = checks["planar_af graph overhead per step (µs)"]
    assert overhead.met is False and overhead.target.endswith("= 3600")  # 3 × 4 hops × 300
    assert "≤ 1800, over" in overhead.note  # the strict reading: 3 × 4 hops × 300/2
    realtime = next(c for c in checks.values() if c.name.startswith("planar_af realtime 100 Hz"))
    assert realtime.value == 0.5 and realtime.met is True


def test_without_pink_the_comparison_says_so():
    results = bench_results(pink=False)
    checks = evaluate(results)
    versus = [c for c in checks if "faster than pink" in c.name]
    assert versus and all(c.met is None and c.note == "pink not installed" for c in versus)
    results["targets"] = [c.to_dict() for c in checks]
    text = "\n".join(bench.report(results))
    assert "pink: pink not installed" in text
    assert "not measured" in text


def test_pink_available_is_none_without_pink(monkeypatch):
    real_import = builtins.__import__

    def without_pink(name, *args, **kwargs):
        if name == "pink" or name.startswith("pink."):
            raise ImportError("No module named 'pink'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", without_pink)
    assert peer.pink_available() is None


def test_format_checks_counts_results():
    lines = format_checks(
        [TargetCheck("a", 1.0, "≤ 2", True), TargetCheck("b", None, "≤ 2", None, "why")]
    )
    assert lines[-1] == "1 met, 0 missed, 1 not measured"
    assert "(why)" in lines[2]


def test_median_run_picks_the_middle_episode_and_keeps_every_run():
    runs = [
        {"wall_per_step_us": 3000.0, "realtime_factor": 10.0, "id": "a"},
        {"error": "simulator exited"},
        {"wall_per_step_us": 2500.0, "realtime_factor": 12.0, "id": "b"},
        {"wall_per_step_us": 4000.0, "realtime_factor": 7.5, "id": "c"},
    ]
    chosen = median_run(runs)
    assert chosen["id"] == "a"  # 2500 < 3000 < 4000; the failed run is left out
    assert chosen["runs_wall_per_step_us"] == [3000.0, 2500.0, 4000.0]
    assert chosen["runs_realtime_factor"] == [10.0, 12.0, 7.5]
    assert "runs_wall_per_step_us" not in runs[0]  # a copy, the inputs are unchanged
    # An even count takes the lower middle run; all failed: the first failure.
    assert median_run(runs[2:])["id"] == "b"  # 2500 and 4000: the lower one
    assert median_run([{"error": "x"}, {"error": "y"}]) == {"error": "x"}


def _proc_stat(path, user, nice, system, idle, iowait, irq, softirq, steal):
    path.write_text(
        f"cpu  {user} {nice} {system} {idle} {iowait} {irq} {softirq} {steal} 0 0\n"
        "cpu0 1 2 3 4 5 6 7 8 0 0\n"
    )
    return str(path)


def test_cpu_share_splits_elapsed_ticks_into_busy_stolen_and_idle(tmp_path):
    from avoidman_ros.bench.timing import cpu_share, read_cpu_ticks

    before = read_cpu_ticks(_proc_stat(tmp_path / "a", 100, 0, 50, 1000, 10, 0, 5, 20))
    after = read_cpu_ticks(_proc_stat(tmp_path / "b", 160, 0, 70, 1090, 10, 0, 5, 40))
    # Elapsed: user 60 + system 20 + idle 90 + steal 20 = 190 ticks.
    assert before == (100, 0, 50, 1000, 10, 0, 5, 20)
    assert cpu_share(before, after) == {
        "busy_percent": round(8000 / 190, 1),
        "steal_percent": round(2000 / 190, 1),
        "idle_percent": round(9000 / 190, 1),
    }
    assert cpu_share(before, before) is None  # no time elapsed
    assert cpu_share(None, after) is None
    assert read_cpu_ticks(str(tmp_path / "missing")) is None
    (tmp_path / "short").write_text("cpu 1 2 3\n")
    assert read_cpu_ticks(str(tmp_path / "short")) is None


def test_lockstep_pairs_subtract_within_each_back_to_back_triple():
    from avoidman_ros.bench.graph import lockstep_pairs

    probes = [
        {"median_us": 300.0},
        {"median_us": 500.0},
        {"error": "discovery failed"},
        {"median_us": 400.0},
    ]
    inprocess = [
        {"wall_per_step_us": 700.0},
        {"wall_per_step_us": 1000.0},
        {"wall_per_step_us": 800.0},
        {"error": "x"},
    ]
    graphs = [
        {"wall_per_step_us": 2500.0},
        {"wall_per_step_us": 3100.0},
        {"wall_per_step_us": 2900.0},
        {"wall_per_step_us": 2000.0},
    ]
    pairs = lockstep_pairs(probes, inprocess, graphs)
    # Triples 3 (failed probe) and 4 (failed in-process run) are left out.
    assert [pair["overhead_per_step_us"] for pair in pairs] == [1800.0, 2100.0]
    assert [pair["roundtrip_us"] for pair in pairs] == [300.0, 500.0]
    chosen = median_run(probes, key="median_us")  # the probes' median, as the bench reports it
    assert chosen["median_us"] == 400.0 and chosen["runs_median_us"] == [300.0, 500.0, 400.0]
    assert "runs_realtime_factor" not in chosen  # probes are not episodes
    assert median_run([{"error": "no echo"}], key="median_us") == {"error": "no echo"}


def test_report_prints_the_pairs_and_the_host_share():
    results = bench_results(pink=False)
    results["episodes"]["graph_lockstep"]["planar_af"]["pairs"] = [
        {
            "roundtrip_us": 300.0,
            "inprocess_wall_per_step_us": 5000.0,
            "graph_wall_per_step_us": 15000.0,
            "overhead_per_step_us": 10000.0,
        }
    ]
    results["host_cpu"] = {
        "graph_lockstep": {"busy_percent": 63.0, "steal_percent": 11.0, "idle_percent": 26.0}
    }
    results["episodes"]["graph_lockstep"]["planar_af"]["node_cpu_per_step_us"] = {
        "planner": 9000.0,
        "simulator": 3000.0,
    }
    results["targets"] = [c.to_dict() for c in evaluate(results)]
    text = "\n".join(bench.report(results))
    assert "300; 5000 → 15000 = 10000" in text
    assert "graph_lockstep 63 / 11" in text
    assert "planner 9000, simulator 3000; sum 12000 = 40 % of 2 CPUs" in text  # 12000 / (2 × 15000)


def test_dds_probe_times_real_round_trips_of_the_bytes_it_sent():
    """Two real processes on a private loopback: every timed ping comes back byte for byte."""
    import json
    import subprocess
    import sys

    from netns import PrivateNetwork

    from avoidman_ros.ros_environment import node_environment

    count = 40
    with PrivateNetwork() as network:
        environment = node_environment(17)
        probe = [sys.executable, "-m", "avoidman_ros.bench.dds_probe"]
        pong = network.popen(
            [*probe, "pong", "--timeout", "90"],
            env=environment,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            ping = network.run(
                [*probe, "ping", "--count", str(count), "--warmup", "5", "--timeout", "60"],
                env=environment,
                capture_output=True,
                text=True,
                timeout=120,
            )
        finally:
            pong.terminate()
            pong.wait(timeout=20)
    assert ping.returncode == 0, ping.stderr[-2000:]
    result = json.loads([line for line in ping.stdout.splitlines() if line.startswith("{")][-1])
    assert result["lost"] == 0 and result["repetitions"] == count
    # A round trip is two deliveries: it cannot take less than the pinger's own CPU for it.
    assert 0.0 < result["cpu_median_us"] <= result["median_us"] <= result["p99_us"]


def test_measure_interleaved_times_every_subject_in_rounds_without_its_preparation(monkeypatch):
    from avoidman_ros.bench import timing

    clock = {"now_s": 0.0}
    monkeypatch.setattr(timing.time, "perf_counter", lambda: clock["now_s"])
    monkeypatch.setattr(timing.time, "thread_time", lambda: clock["now_s"])
    log = []

    def advancing(name, seconds):
        def call(i):
            log.append((name, i))
            clock["now_s"] += seconds

        return call

    subjects = {
        "a": timing.TimedCall(advancing("a", 3e-6), 20),
        "b": timing.TimedCall(advancing("b", 7e-6), 10, prepare=advancing("prepare b", 1e-3)),
    }
    stats = timing.measure_interleaved(subjects, rounds=5, warmup=2)

    assert stats["a"].repetitions == 20 and stats["b"].repetitions == 10
    assert stats["a"].median_us == pytest.approx(3.0) and stats["a"].p99_us == pytest.approx(3.0)
    assert stats["b"].median_us == pytest.approx(7.0) and stats["b"].cpu_median_us == pytest.approx(
        7.0
    )  # not the 1 ms preparation
    warmup = [("a", 0), ("a", 1), ("prepare b", 0), ("b", 0), ("prepare b", 1), ("b", 1)]
    rounds = []
    for r in range(5):
        rounds += [("a", i) for i in range(4 * r, 4 * r + 4)]
        for i in range(2 * r, 2 * r + 2):
            rounds += [("prepare b", i), ("b", i)]
    assert log == warmup + rounds


def test_critical_path_times_the_episodes_stages_in_blocks_warm_and_after_idle(monkeypatch):
    """The real stages run in the episode's order, timed by a fake clock.

    The clock charges each stage a known time, ten times more right after a sleep, so the
    medians, sums and ceiling are known exactly.
    """
    from avoidman_ros.bench import compute
    from avoidman_ros.core import episode
    from avoidman_ros.core.scenario import load_scenario

    clock = {"now_s": 0.0, "slept": False}
    log, commands = [], []
    costs_us = {"camera_window": 10.0, "planner": 200.0, "controller": 30.0, "simulator": 4.0}
    methods = {
        "camera_window": (episode.MeasurementStage, "compute"),
        "planner": (episode.PlanningStage, "compute"),
        "controller": (episode.ControlStage, "compute"),
        "simulator": (episode.SimulationStage, "integrate"),
    }
    for name, (owner, method) in methods.items():
        original = getattr(owner, method)

        def charged(self, *args, _original=original, _name=name):
            log.append(_name)
            if _name == "simulator":
                commands.append(np.array(args[0]))
            result = _original(self, *args)
            clock["now_s"] += 1e-6 * costs_us[_name] * (10.0 if clock["slept"] else 1.0)
            clock["slept"] = False
            return result

        monkeypatch.setattr(owner, method, charged)
    sleeps = []

    def sleep(seconds):
        sleeps.append(seconds)
        clock["slept"] = True

    steps = 50  # blocks of 20: steps 0–19 warm, 20–39 after idle, 40–49 warm
    result = compute.time_critical_path(
        "planar_af",
        "multi_preview",
        steps * 0.03,
        idle_s=0.002,
        clock=lambda: clock["now_s"],
        sleep=sleep,
    )

    assert result["steps"] == steps and result["step_s"] == 0.03 and result["idle_s"] == 0.002
    assert log == list(compute.CRITICAL_PATH_STAGES) * steps
    assert sleeps == [0.002] * (4 * 20)
    warm, cold = result["back_to_back"], result["after_idle"]
    for name, cost in costs_us.items():
        assert warm[name] == pytest.approx(cost) and cold[name] == pytest.approx(10.0 * cost)
    assert warm["critical_path_us"] == pytest.approx(244.0) and cold[
        "critical_path_us"
    ] == pytest.approx(2440.0)
    assert result["realtime_factor_ceiling"] == pytest.approx(0.03 / 2440e-6)
    # The loop is the episode's: the same commands, bit for bit, as avoidman-run's loop.
    monkeypatch.undo()
    reference = episode.run_episode(
        load_scenario("planar_af", [f"simulation.duration_s={steps * 0.03}"]), "multi_preview", 0
    )
    assert len(commands) == len(reference.trace.commands) == steps
    for got, expected in zip(commands, reference.trace.commands):
        assert got.tobytes() == expected.tobytes()


def test_the_lockstep_check_names_the_ceiling_and_the_overhead_both_readings():
    results = bench_results(pink=False)
    results["episodes"]["graph_lockstep"]["planar_af"]["note"] = (
        "in-process critical path after 3 ms asleep: 3000 µs, at most 10.0×"
    )
    checks = {check.name: check for check in evaluate(results)}
    assert "at most 10.0×" in checks["planar_af node graph, lockstep (× real time)"].note
    overhead = checks["planar_af graph overhead per step (µs)"]
    # 10 000 µs against 3 × 4 × 300 = 3 600 (as worded) and 3 × 4 × 150 = 1 800 (strict).
    assert overhead.met is False and overhead.target.endswith("= 3600")
    assert "strict reading, one hop = half a round trip: ≤ 1800, over" in overhead.note
    results["episodes"]["graph_lockstep"]["planar_af"]["overhead_per_step_us"] = 2500.0
    overhead = {check.name: check for check in evaluate(results)}[
        "planar_af graph overhead per step (µs)"
    ]
    assert overhead.met is True and "≤ 1800, over" in overhead.note


def test_peer_comparisons_say_whose_is_larger_and_are_counted_apart_from_the_targets():
    results = bench_results(pink=True)
    ours = {"collided": False, "min_clearance": 0.02, "amsip_mean": -1.0, "tracking_rms": 1e-5}
    pink_run = {"collided": False, "min_clearance": 0.01, "amsip_mean": 0.5, "tracking_rms": 1e-2}
    results["peer"] = {"episodes": {"pa10_straight": {"multi_preview": ours, "pink": pink_run}}}
    checks = evaluate(results)
    compared = {c.name: c for c in checks if c.comparison}
    assert compared["pa10_straight multi_preview min clearance vs pink's (m)"].met is True
    assert compared["pa10_straight multi_preview mean AMSIP vs pink's"].met is False
    lines = format_checks(checks)
    assert any(line.endswith("ours larger") for line in lines) and any(
        line.endswith("pink larger") for line in lines
    )
    targets = [c for c in checks if not c.comparison]
    met = sum(1 for c in targets if c.met)
    missed = sum(1 for c in targets if c.met is False)
    assert lines[-1] == (
        f"{met} met, {missed} missed, {len(targets) - met - missed} not measured;"
        " beside pink: ours larger in 1, pink's in 1 of 2 comparisons"
    )


def test_geometry_record_shares_the_period_and_divides_coal_by_ours():
    from avoidman_ros.bench.geometry import summarise_query
    from avoidman_ros.bench.timing import Stats

    ours = Stats(500.0, 900.0, 550.0, 450.0, 480.0, 10)
    coal = Stats(10000.0, 12000.0, 10100.0, 9000.0, 9900.0, 10)
    record = summarise_query(ours, coal, 0.03, 1.5e-6, 2)
    assert record["ours_period_share"] == pytest.approx(500.0 / 30000.0)
    assert record["coal_period_share"] == pytest.approx(10000.0 / 30000.0)
    assert record["coal_over_ours"] == pytest.approx(20.0)
    assert record["ours_us"] == ours.to_dict() and record["max_difference_m"] == 1.5e-6
    assert record["contact_disagreements"] == 2


def test_answers_are_compared_where_clear_and_by_contact_decision_within_contact():
    from avoidman_ros.bench.geometry import compare_answers

    ours = np.array([0.10, 0.20, -0.05, -0.30, 0.001])
    coal_distances = np.array([0.10 + 2e-6, 0.20 - 1e-6, -0.04, -0.20, -0.002])
    # Clear in both: pairs 0 and 1; contact in exactly one: pair 4; deep pairs 2, 3 agree by sign.
    difference, disagreements = compare_answers(ours, coal_distances)
    assert difference == pytest.approx(2e-6) and disagreements == 1
    assert compare_answers(np.array([-1.0]), np.array([-2.0])) == (0.0, 0)


def test_the_coal_model_of_the_geometry_bench_answers_as_our_kernel():
    """pin.computeDistances on the bench's capsule model gives our clearances (to coal's GJK)."""
    from avoidman_ros.bench import geometry
    from avoidman_ros.core.geometry import Box, Cylinder, Sphere
    from avoidman_ros.core.robots import load_robot

    robot = load_robot("pa10")
    obstacles = (
        Box(
            center_m=np.array([0.55, 0.0, 0.05]),
            half_extents_m=np.array([0.25, 0.6, 0.25]),
            rotation=np.eye(3),
        ),
        Cylinder(
            center_m=np.array([0.06, -0.46, 0.45]),
            radius_m=0.04,
            half_length_m=0.45,
            rotation=np.eye(3),
        ),
        Sphere(center_m=np.array([0.3, 0.2, 0.9]), radius_m=0.1),
    )
    rng = np.random.default_rng(3)
    configurations = rng.uniform(-1.5, 1.5, (40, robot.nq))
    query = geometry.build_input(robot, configurations, obstacles)
    ours = geometry.compute_ours(robot, query)
    coal_distances = geometry.compute_coal(robot, query)
    assert ours.shape == coal_distances.shape == (40, len(robot.checked_link_indices), 3)
    clear, contact = ours > 0.0, ours <= 0.0
    assert clear.any() and contact.any()  # both kinds of pair are checked
    np.testing.assert_allclose(coal_distances[clear], ours[clear], atol=1e-5)
    # Within contact the depths differ by definition (EPA's translation, the segment's depth).
    assert (coal_distances[contact] <= 0.0).all()


def test_quick_bench_without_graph_writes_ratios_and_geometry(tmp_path, monkeypatch):
    """``--quick --skip-graph`` end to end, shortened further to keep the test small."""
    import json

    quick = bench._settings(True)

    def shortened(_quick):
        return dict(
            quick,
            recording_s={"pa10_straight": 0.6, "planar_af": 0.6},
            controller_repetitions=10,
            planner_repetitions=5,
            amsip_repetitions=10,
            batch_repetitions=2,
            reference_repetitions=10,
            inprocess_s={"pa10_straight": 0.3, "planar_af": 0.3},
            geometry_batch_repetitions=5,
            geometry_single_repetitions=10,
        )

    monkeypatch.setattr(bench, "_settings", shortened)
    output = tmp_path / "bench.json"
    assert bench.main(["--quick", "--skip-graph", "--json", str(output)]) == 0
    record = json.loads(output.read_text())
    ratios = record["ratios"]
    assert isinstance(ratios, dict) and ratios
    mode = ratios["pa10_controller_step_over_pinocchio[multi_preview]"]
    pa10 = record["compute"]["pa10_straight"]
    assert mode["figure"] == pa10["controller_step_us"]["multi_preview"]["median_us"]
    assert mode["reference"] == pa10["pinocchio_pinv_projector_us"]["median_us"]
    assert mode["ratio"] == pytest.approx(mode["figure"] / mode["reference"])
    assert ratios["graph_overhead_over_round_trips"]["met"] is None  # no graph in this run
    assert record["step_s"]["pa10_straight"] == 0.03
    assert record["machine"]["cores"] and "load_average_1_5_15" in record["machine"]
    for query in ("planner_batch", "truth_check"):
        geometry = record["geometry"][query]
        assert geometry["coal_over_ours"] == pytest.approx(  # the medians are stored rounded
            geometry["coal_us"]["median_us"] / geometry["ours_us"]["median_us"], rel=1e-3
        )
        assert geometry["max_difference_m"] < 1e-5 and geometry["contact_disagreements"] == 0
    assert record["geometry"]["planner_batch"]["configurations"] == 3 * 64
    assert record["geometry"]["truth_check"]["configurations"] == 1
