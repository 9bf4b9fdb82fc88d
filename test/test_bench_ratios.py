"""avoidman-bench ratios: each figure over its reference of the same run, met or not."""

from __future__ import annotations

import pytest
from bench_results import bench_results, bench_stats

from avoidman_ros.bench.targets import evaluate
from avoidman_ros.cli import bench


def _ratio_results() -> dict:
    """Computed inputs of every ratio, with the expected ratios worked out by hand below."""
    results = bench_results(pink=True)
    pa10 = results["compute"]["pa10_straight"]
    pa10["pinocchio_pinv_projector_us"] = bench_stats(32.0)
    pa10["pink_solve_ik_us[daqp]"] = bench_stats(50.0)  # faster than quadprog's 80: the reference
    pa10["controller_step_us"]["predictive2"] = bench_stats(60.0)
    results["step_s"] = {"pa10_straight": 0.03, "planar_af": 0.03}
    results["import_peak_rss_mib"] = {"median_mib": 100.0, "runs_mib": [100.0]}
    results["node_peak_rss_mib"] = {"planner": 240.0, "recorder": 170.0, "camera_window": 260.0}
    return results


def test_ratios_divide_each_figure_by_its_reference_of_the_same_run():
    from avoidman_ros.bench.ratios import compute_ratios

    ratios = compute_ratios(_ratio_results())
    expected = {
        # figure, reference, ratio, met
        "pa10_controller_step_over_pinocchio[multi_preview]": (40.0, 32.0, 1.25, True),
        "pa10_controller_step_over_pinocchio[predictive2]": (60.0, 32.0, 1.875, False),
        "pa10_controller_step_over_pink[single_preview]": (40.0, 50.0, 0.8, True),
        "pa10_controller_step_over_pink[predictive2]": (60.0, 50.0, 1.2, False),
        # h / 6 = 0.03 s / 6 = 5000 µs
        "pa10_planner_generation_over_period_share": (6000.0, 5000.0, 1.2, False),
        # 4 hops × 300 µs = 1200 µs
        "graph_overhead_over_round_trips": (10000.0, 1200.0, 10000.0 / 1200.0, False),
        "inprocess_realtime_factor_over_20": (6.0, 20.0, 0.3, False),
        "node_peak_rss_over_import[planner]": (240.0, 100.0, 2.4, True),  # ≤ 2.5
        # No compiled kernel in the recorder: ≤ 1.6; the camera runs kernels: ≤ 2.5.
        "node_peak_rss_over_import[recorder]": (170.0, 100.0, 1.7, False),
        "node_peak_rss_over_import[camera_window]": (260.0, 100.0, 2.6, False),
    }
    for key, (figure, reference, ratio, met) in expected.items():
        record = ratios[key]
        assert record["figure"] == figure and record["reference"] == reference, key
        assert record["ratio"] == pytest.approx(ratio, rel=1e-12) and record["met"] is met, key
    assert "daqp" in ratios["pa10_controller_step_over_pink[multi_preview]"]["note"]
    assert ratios["node_peak_rss_over_import[planner]"]["target"] == "≤ 2.5"
    assert ratios["node_peak_rss_over_import[recorder]"]["target"] == "≤ 1.6"
    assert ratios["node_peak_rss_over_import[camera_window]"]["target"] == "≤ 2.5"
    assert ratios["inprocess_realtime_factor_over_20"]["target"] == "≥ 1"
    # Every preview and predictive mode against both references, then the planner, the graph,
    # the episode and each node.
    assert len(ratios) == 4 + 4 + 1 + 1 + 1 + 3


def test_the_composed_graph_has_its_own_overhead_and_a_per_node_share_of_its_memory():
    from avoidman_ros.bench.ratios import compute_ratios

    results = _ratio_results()
    results["episodes"]["graph_lockstep_composed"] = {
        "planar_af": {"overhead_per_step_us": 3000.0, "hops": 4}
    }
    results["composed_peak_rss_mib"] = {"recorder": 80.0, "episode_container": 280.0}
    ratios = compute_ratios(results)
    composed = ratios["graph_overhead_over_round_trips[composed]"]
    # The separate graph's reference: 4 hops × 300 µs.
    assert (composed["figure"], composed["reference"]) == (3000.0, 1200.0)
    assert composed["ratio"] == pytest.approx(2.5, rel=1e-12) and composed["met"] is True
    per_node = ratios["node_peak_rss_over_import[episode_container, per node]"]
    # 280 MiB shared by camera_window, planner, controller and simulator, / the 100 MiB import.
    assert per_node["figure"] == pytest.approx(70.0, rel=1e-12)
    assert per_node["ratio"] == pytest.approx(0.7, rel=1e-12) and per_node["target"] == "≤ 2.5"
    assert "280 MiB for its 4 nodes" in per_node["note"]
    # The separate processes' ratios are still there, each on its own.
    assert ratios["graph_overhead_over_round_trips"]["figure"] == 10000.0
    assert len(ratios) == 4 + 4 + 1 + 1 + 1 + 3 + 2


def test_a_ratio_without_its_figure_or_reference_is_not_measured():
    from avoidman_ros.bench.ratios import Ratio, compute_ratios, format_ratios

    assert Ratio("k", "n", None, 2.0, "µs", 1.0).met is None
    assert Ratio("k", "n", 1.0, None, "µs", 1.0).ratio is None
    assert Ratio("k", "n", 1.0, 0.0, "µs", 1.0).ratio is None  # no division by a zero reference
    assert Ratio("k", "n", 2.0, 1.0, "×", 2.0, at_least=True).met is True  # 2 ≥ 2
    assert Ratio("k", "n", 2.0, 1.0, "µs", 2.0).met is True  # 2 ≤ 2
    ratios = compute_ratios(bench_results(pink=False))  # no pinocchio figure, no graph, no pink
    pink = ratios["pa10_controller_step_over_pink[multi_preview]"]
    assert pink["ratio"] is None and pink["met"] is None and pink["note"] == "pink not installed"
    assert ratios["node_peak_rss_over_import[*]"]["met"] is None
    lines = format_ratios(ratios)
    met = sum(1 for record in ratios.values() if record["met"])
    missed = sum(1 for record in ratios.values() if record["met"] is False)
    assert (
        lines[-1]
        == f"ratios: {met} met, {missed} missed, {len(ratios) - met - missed} not measured"
    )


def test_the_ratios_object_is_plain_json_and_the_report_prints_it():
    import json

    from avoidman_ros.bench.ratios import compute_ratios

    results = _ratio_results()
    results["targets"] = [c.to_dict() for c in evaluate(results)]
    results["ratios"] = compute_ratios(results)
    loaded = json.loads(json.dumps(results))
    assert list(loaded["ratios"]) == list(results["ratios"])  # table order kept
    for record in loaded["ratios"].values():
        assert set(record) == {
            "name",
            "figure",
            "reference",
            "unit",
            "ratio",
            "limit",
            "target",
            "met",
            "note",
        }
    text = "\n".join(bench.report(results))
    assert "PA10 multi_preview step / pinocchio J + pinv + projector" in text
    line = next(row for row in text.splitlines() if row.startswith("recorder peak RSS"))
    assert "1.70" in line and "MISSED" in line
