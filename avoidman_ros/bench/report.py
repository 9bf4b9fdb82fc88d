"""The printed report of ``avoidman-bench``: machine, figures, episodes, geometry, targets, ratios.

Every line is made from the results dict alone (:mod:`avoidman_ros.cli.bench` builds it), so a
stored ``--json`` record prints the same report.
"""

from __future__ import annotations

from avoidman_ros.bench.compute import CRITICAL_PATH_STAGES
from avoidman_ros.bench.ratios import format_ratios
from avoidman_ros.bench.targets import TargetCheck, format_checks, format_value


def _header(results: dict) -> list[str]:
    machine = results["machine"]
    return [
        f"avoidman-bench{' --quick' if results['quick'] else ''}: {machine['date_utc']},"
        f" {machine['cpu']}, {machine['cores']} cores, {machine['memory_gib']} GiB,"
        f" load {machine['load_average_1_5_15']}"
        f" (at the end {machine.get('load_average_at_end', 'n/a')})",
        f"python {machine['python']}, numpy {machine['numpy']},"
        f" pinocchio {machine['pinocchio']}, pink: {results['pink']}",
    ]


def _compute_lines(compute: dict) -> list[str]:
    """Median / p99 of every compute figure, one column per scenario."""
    scenarios = list(compute)
    first = compute[scenarios[0]]
    header = f"{'figure':<44}" + "".join(f" {name:>22}" for name in scenarios)
    lines = [header, f"{'(µs per call: median / p99)':<44}"]
    keys: list[tuple[str, tuple[str, ...]]] = [
        (f"controller_step_us[{mode}]", ("controller_step_us", mode))
        for mode in first["controller_step_us"]
    ]
    keys += [(key, (key,)) for key in first if key != "controller_step_us"]

    def cell(name: str, path: tuple[str, ...]) -> str:
        node = compute.get(name, {})
        for key in path:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if not node:
            return "n/a"
        return f"{format_value(node['median_us'])} / {format_value(node['p99_us'])}"

    for label, path in keys:
        lines.append(f"{label:<44}" + "".join(f" {cell(name, path):>22}" for name in scenarios))
    return lines


def _episode_lines(episodes: dict) -> list[str]:
    lines = [
        f"{'episodes (multi_preview)':<44} {'steps':>6} {'sim s':>7} {'wall s':>7}"
        f" {'× real time':>12} {'wall/step µs':>13}"
    ]
    for kind in ("inprocess", "graph_lockstep", "graph_lockstep_composed", "graph_realtime"):
        for name, summary in episodes.get(kind, {}).items():
            label = kind.replace("graph_lockstep_composed", "composed")
            if "error" in summary:
                lines.append(f"  {label:<12} {name:<30} error: {summary['error']}")
                continue
            runs = summary.get("runs_realtime_factor") or []
            line = (
                f"  {label:<14} {name:<27} {summary['steps']:>6} {summary['sim_time']:>7.1f}"
                f" {summary['wall_time']:>7.2f} {format_value(summary['realtime_factor']):>12}"
                f" {summary['wall_per_step_us']:>13.0f}"
            )
            if "missed_deadlines" in summary:
                line += (
                    f"   missed {summary['missed_deadlines']}, stale {summary['stale_commands']}"
                )
            if len(runs) > 1:
                line += f"   median of {len(runs)} runs: " + " / ".join(map(format_value, runs))
                line += " ×"
            lines.append(line)
    return lines


def _round_trip_lines(results: dict) -> list[str]:
    if "dds_roundtrip_us" not in results:
        return []
    dds = results["dds_roundtrip_us"]
    if "error" in dds:
        return [f"dds_roundtrip_us: error: {dds['error']}"]
    probes = dds.get("runs_median_us") or []
    line = (
        "dds_roundtrip_us (JointState, 2 processes, loopback, EventsExecutor):"
        f" median {dds['median_us']:.0f}, p99 {dds['p99_us']:.0f}"
    )
    if len(probes) > 1:
        line += f"   median of {len(probes)} probes: " + " / ".join(f"{p:.0f}" for p in probes)
    return [line]


def _lockstep_lines(results: dict) -> list[str]:
    """The lockstep pairs, the nodes' compute and CPU, the in-process critical path."""
    lines = []
    lockstep = results["episodes"].get("graph_lockstep", {}).get("planar_af", {})
    if lockstep.get("pairs"):
        lines.append(
            "lockstep pairs, back to back (µs: round trip; per step in-process → graph ="
            " overhead): "
            + "; ".join(
                f"{pair['roundtrip_us']:.0f}; {pair['inprocess_wall_per_step_us']:.0f}"
                f" → {pair['graph_wall_per_step_us']:.0f} = {pair['overhead_per_step_us']:.0f}"
                for pair in lockstep["pairs"]
            )
        )
    computes = lockstep.get("node_compute_us")
    if computes and "error" not in computes:
        parts = ", ".join(f"{name} {value['median_us']:.0f}" for name, value in computes.items())
        lines.append(
            f"lockstep step (µs, medians): nodes' own compute {parts};"
            f" sum {lockstep['node_compute_sum_us']:.0f},"
            f" rest (transport, executors, waiting) {lockstep['residual_per_step_us']:.0f}"
        )
    critical_path = results.get("critical_path")
    if critical_path and critical_path.get("after_idle"):

        def path_line(times: dict) -> str:
            stages = " + ".join(f"{times[name]:.0f}" for name in CRITICAL_PATH_STAGES)
            return f"{stages} = {times['critical_path_us']:.0f}"

        ceilings = critical_path.get("runs_realtime_factor_ceiling") or []
        line = (
            f"lockstep critical path in-process (µs, medians: {', '.join(CRITICAL_PATH_STAGES)}):"
            f" back to back {path_line(critical_path['back_to_back'])};"
            f" each after {1e3 * critical_path['idle_s']:.0f} ms asleep"
            f" {path_line(critical_path['after_idle'])},"
            f" so at most {format_value(critical_path['realtime_factor_ceiling'])}×"
        )
        if len(ceilings) > 1:
            line += " (runs: " + " / ".join(format_value(c) for c in ceilings) + " ×)"
        lines.append(line)
    cpu = lockstep.get("node_cpu_per_step_us")
    if cpu and lockstep.get("wall_per_step_us"):
        total = sum(cpu.values())
        cores = results["machine"].get("cores") or 1
        share = 100.0 * total / (cores * lockstep["wall_per_step_us"])
        lines.append(
            "lockstep node CPU per step (µs, every thread, /proc): "
            + ", ".join(f"{name} {value:.0f}" for name, value in cpu.items())
            + f"; sum {total:.0f} = {share:.0f} % of {cores} CPUs"
        )
    return lines


def _memory_lines(results: dict) -> list[str]:
    lines = []
    reference = results.get("import_peak_rss_mib")
    if results.get("node_peak_rss_mib"):
        rss = ", ".join(
            f"{name} {value:.0f}" for name, value in results["node_peak_rss_mib"].items()
        )
        lines.append(f"node peak RSS (MiB, VmHWM): {rss}")
    if results.get("composed_peak_rss_mib"):
        rss = ", ".join(
            f"{name} {value:.0f}" for name, value in results["composed_peak_rss_mib"].items()
        )
        lines.append(f"composed (--compose), process peak RSS (MiB, VmHWM): {rss}")
    if reference:
        if "error" in reference:
            lines.append(f"bare rclpy + pinocchio + numpy import: error: {reference['error']}")
        else:
            runs = " / ".join(f"{value:.0f}" for value in reference["runs_mib"])
            lines.append(
                "bare rclpy + pinocchio + numpy import, fresh interpreter (MiB, VmHWM):"
                f" {reference['median_mib']:.0f} (runs: {runs})"
            )
    return lines


def _peer_lines(peer: dict | None) -> list[str]:
    if not peer:
        return []
    if "error" in peer:
        return ["", f"peer: {peer['error']}"]
    lines = [
        "",
        f"{'peer side by side':<24} {'runner':<15} {'collided':<9} {'min clearance m':>15}"
        f" {'mean AMSIP':>11} {'tracking RMS mm':>16}  compute/step µs (median / p99)",
    ]
    for name, runs in peer["episodes"].items():
        for runner, summary in runs.items():
            timing = peer["compute_per_step_us"][name][runner]
            clearance = (
                "n/a" if summary["min_clearance"] is None else f"{summary['min_clearance']:.4f}"
            )
            lines.append(
                f"  {name:<22} {runner:<15} {str(summary['collided']):<9} {clearance:>15}"
                f" {summary['amsip_mean']:>11.4g} {1e3 * summary['tracking_rms']:>16.3f}"
                f" {timing['median_us']:>12.0f} / {timing['p99_us']:.0f}"
            )
    return lines


def format_geometry(geometry: dict | None) -> list[str]:
    """The geometry table: µs per query, share of h, coal / ours and agreement, both queries."""
    if not geometry:
        return []
    lines = [
        "",
        f"capsule clearances, {geometry['scenario']}, ours vs coal (pin.computeDistances),"
        f" h = {1e3 * geometry['period_s']:g} ms",
        f"  {'query':<14} {'size':<40} {'ours µs (% of h)':>18} {'coal µs (% of h)':>18}"
        f" {'coal/ours':>10} {'max |Δ| m':>10} {'contact ≠':>9}",
    ]
    for label, key in (("planner batch", "planner_batch"), ("truth check", "truth_check")):
        record = geometry.get(key, {})
        if "error" in record:
            lines.append(f"  {label:<14} error: {record['error']}")
            continue
        size = (
            f"{record['configurations']} q × {record['links']} links ×"
            f" {max(record['obstacles_per_input'])} obstacles"
        )
        ours, coal = (
            f"{format_value(record[f'{who}_us']['median_us'])}"
            f" ({100 * record[f'{who}_period_share']:.2f})"
            for who in ("ours", "coal")
        )
        lines.append(
            f"  {label:<14} {size:<40} {ours:>18} {coal:>18}"
            f" {format_value(record['coal_over_ours']):>10} {record['max_difference_m']:>10.2g}"
            f" {record['contact_disagreements']:>9}"
        )
    return lines


def format_report(results: dict) -> list[str]:
    """The printed report of a results dict."""
    lines = _header(results) + [""] + _compute_lines(results["compute"]) + [""]
    lines += _episode_lines(results["episodes"])
    lines += _round_trip_lines(results) + _lockstep_lines(results) + _memory_lines(results)
    lines += _peer_lines(results.get("peer"))
    if results.get("host_cpu"):
        shares = ", ".join(
            f"{phase} {share['busy_percent']:.0f} / {share['steal_percent']:.0f}"
            for phase, share in results["host_cpu"].items()
        )
        lines.append(f"host CPU per phase (% busy / % stolen by the hypervisor): {shares}")
    lines += format_geometry(results.get("geometry"))
    lines += [""] + format_checks([TargetCheck(**check) for check in results["targets"]])
    if results.get("ratios"):
        lines += [""] + format_ratios(results["ratios"])
    lines.append(f"bench wall time {results['bench_wall_s']:.0f} s")
    return lines
