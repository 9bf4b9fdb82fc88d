"""Each figure beside a reference measured in the same run, as a ratio with its target.

On a shared VM an absolute figure moves with the host (the bare pinocchio reference alone varied
by a factor of 1.7 within an hour), so the performance targets are held as ratios: the figure
over a reference that met the same minutes of the host. The limits live in
:mod:`avoidman_ros.bench.targets`; :func:`evaluate_ratios` reads them against a results dict
(:mod:`avoidman_ros.cli.bench`) and :func:`format_ratios` prints them.
"""

from __future__ import annotations

from dataclasses import dataclass

from avoidman_ros.bench import targets
from avoidman_ros.bench.targets import format_value
from avoidman_ros.cli.launch_parameters import COMPOSED_NODE_NAMES, CONTAINER_PROCESS


@dataclass(frozen=True)
class Ratio:
    """One figure over its reference, and its target.

    Attributes:
        key: Stable name of the ratio in the JSON record.
        name: What is divided by what, as printed.
        figure: The figure (None: not measured in this run).
        reference: Its reference from the same run (None: not measured).
        unit: Unit of both figure and reference.
        limit: The target ratio.
        at_least: True: the ratio must reach ``limit``; False: it must stay at or below it.
        note: How the reference was obtained, or why a value is missing.
    """

    key: str
    name: str
    figure: float | None
    reference: float | None
    unit: str
    limit: float
    at_least: bool = False
    note: str = ""

    @property
    def ratio(self) -> float | None:
        """The figure over its reference; None if either is missing or the reference is not > 0."""
        if self.figure is None or self.reference is None or not self.reference > 0.0:
            return None
        return self.figure / self.reference

    @property
    def met(self) -> bool | None:
        """Whether the ratio meets its target, None when it was not measured."""
        ratio = self.ratio
        if ratio is None:
            return None
        return ratio >= self.limit if self.at_least else ratio <= self.limit

    @property
    def target(self) -> str:
        """The target as printed, e.g. ``≤ 1.5``."""
        return f"{'≥' if self.at_least else '≤'} {self.limit:g}"

    def to_dict(self) -> dict:
        """The JSON record: every attribute, the ratio, the target and whether it is met."""
        return {
            "name": self.name,
            "figure": self.figure,
            "reference": self.reference,
            "unit": self.unit,
            "ratio": self.ratio,
            "limit": self.limit,
            "target": self.target,
            "met": self.met,
            "note": self.note,
        }


def _median(node: object, *keys: str) -> float | None:
    """``node[keys...]["median_us"]`` (or the value itself if it is a number), None if absent."""
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if isinstance(node, dict):
        return node.get("median_us")
    return node if isinstance(node, (int, float)) else None


def _controller_ratios(pa10: dict) -> list[Ratio]:
    pinocchio = _median(pa10, "pinocchio_pinv_projector_us")
    pink_solves = {
        key[len("pink_solve_ik_us[") : -1]: value["median_us"]
        for key, value in pa10.items()
        if key.startswith("pink_solve_ik_us[")
    }
    solver = min(pink_solves, key=pink_solves.get) if pink_solves else None
    ratios = []
    for mode in targets.RATIO_CONTROLLER_MODES:
        step = _median(pa10, "controller_step_us", mode)
        ratios.append(
            Ratio(
                f"pa10_controller_step_over_pinocchio[{mode}]",
                f"PA10 {mode} step / pinocchio J + pinv + projector",
                step,
                pinocchio,
                "µs",
                targets.CONTROLLER_OVER_PINOCCHIO_MAX,
            )
        )
    for mode in targets.RATIO_CONTROLLER_MODES:
        ratios.append(
            Ratio(
                f"pa10_controller_step_over_pink[{mode}]",
                f"PA10 {mode} step / pink solve_ik",
                _median(pa10, "controller_step_us", mode),
                None if solver is None else pink_solves[solver],
                "µs",
                targets.CONTROLLER_OVER_PINK_MAX,
                note="pink not installed" if solver is None else f"{solver}, the faster solver",
            )
        )
    return ratios


def _rss_ratios(results: dict) -> list[Ratio]:
    reference = results.get("import_peak_rss_mib", {})
    reference_mib = reference.get("median_mib") if isinstance(reference, dict) else None
    nodes = results.get("node_peak_rss_mib") or {}
    if not nodes:
        return [
            Ratio(
                "node_peak_rss_over_import[*]",
                "node peak RSS / rclpy + pinocchio + numpy import",
                None,
                reference_mib,
                "MiB",
                targets.NODE_RSS_OVER_IMPORT_MAX,
                note="no node graph in this run",
            )
        ]
    ratios = []
    for node, peak_mib in nodes.items():
        compiled = node in targets.COMPILED_KERNEL_NODES
        ratios.append(
            Ratio(
                f"node_peak_rss_over_import[{node}]",
                f"{node} peak RSS / rclpy + pinocchio + numpy import",
                peak_mib,
                reference_mib,
                "MiB",
                targets.COMPILED_NODE_RSS_OVER_IMPORT_MAX
                if compiled
                else targets.NODE_RSS_OVER_IMPORT_MAX,
                note=(
                    "the limit of a node running compiled kernels"
                    if compiled
                    else "the limit of a node running no compiled kernel"
                )
                + ("" if reference_mib else "; no reference"),
            )
        )
    container_mib = (results.get("composed_peak_rss_mib") or {}).get(CONTAINER_PROCESS)
    if container_mib is not None:
        # Composed, the four nodes share one process: each node's share of its peak.
        ratios.append(
            Ratio(
                f"node_peak_rss_over_import[{CONTAINER_PROCESS}, per node]",
                f"{CONTAINER_PROCESS} peak RSS / {len(COMPOSED_NODE_NAMES)} nodes / rclpy + "
                "pinocchio + numpy import",
                container_mib / len(COMPOSED_NODE_NAMES),
                reference_mib,
                "MiB",
                targets.COMPILED_NODE_RSS_OVER_IMPORT_MAX,
                note=f"the container: {container_mib:.0f} MiB for its "
                f"{len(COMPOSED_NODE_NAMES)} nodes (--compose)"
                + ("" if reference_mib else "; no reference"),
            )
        )
    return ratios


def _overhead_ratio(
    key: str,
    name: str,
    overhead_us: float | None,
    hops: int | None,
    round_trip_us: float | None,
    note_suffix: str = "",
) -> Ratio:
    measured = round_trip_us is not None and hops is not None
    return Ratio(
        key,
        name,
        overhead_us,
        hops * round_trip_us if measured else None,
        "µs",
        targets.GRAPH_OVERHEAD_OVER_ROUND_TRIPS_MAX,
        note=f"{hops} hops × {round_trip_us:.0f} µs{note_suffix}" if measured else "not measured",
    )


def evaluate_ratios(results: dict) -> list[Ratio]:
    """Every ratio of a results dict (see :mod:`avoidman_ros.cli.bench`), measured or not.

    Args:
        results: The bench's results: ``compute`` (per scenario, the PA10's controller steps,
            ``pinocchio_pinv_projector_us``, ``pink_solve_ik_us[solver]``,
            ``planner_generation_us``), ``step_s`` (h per scenario), ``episodes``, the
            ``dds_roundtrip_us`` probe, ``node_peak_rss_mib`` and ``import_peak_rss_mib``.

    Returns:
        The controller ratios of :data:`~avoidman_ros.bench.targets.RATIO_CONTROLLER_MODES` against
        pinocchio and pink, the planner against h / 6, the graph overhead against hops × round
        trip, the in-process realtime factor against 20 and each node's peak RSS against the bare
        import, in that order.
    """
    pa10 = results.get("compute", {}).get("pa10_straight", {})
    ratios = _controller_ratios(pa10)
    step_s = results.get("step_s", {}).get("pa10_straight")
    ratios.append(
        Ratio(
            "pa10_planner_generation_over_period_share",
            f"PA10 planner generation p = 3 × 64 / (h / {targets.PLANNER_PERIOD_DIVISOR:g})",
            _median(pa10, "planner_generation_us"),
            None if step_s is None else 1e6 * step_s / targets.PLANNER_PERIOD_DIVISOR,
            "µs",
            1.0,
            note="" if step_s is None else f"h = {step_s:g} s",
        )
    )
    episodes = results.get("episodes", {})
    round_trip = _median(results, "dds_roundtrip_us")
    lockstep = episodes.get("graph_lockstep", {}).get("planar_af", {})
    hops = lockstep.get("hops")
    ratios.append(
        _overhead_ratio(
            "graph_overhead_over_round_trips",
            "planar_af lockstep overhead per step / (hops × DDS round trip)",
            lockstep.get("overhead_per_step_us"),
            hops,
            round_trip,
        )
    )
    composed = episodes.get("graph_lockstep_composed", {}).get("planar_af", {})
    if composed:
        # Against the same transport reference: the separate processes' round trip.
        ratios.append(
            _overhead_ratio(
                "graph_overhead_over_round_trips[composed]",
                "the same, episode nodes composed in one process (--compose)",
                composed.get("overhead_per_step_us"),
                hops,
                round_trip,
                "; no node isolation",
            )
        )
    inprocess = episodes.get("inprocess", {}).get("planar_af", {})
    ratios.append(
        Ratio(
            "inprocess_realtime_factor_over_20",
            f"planar_af in-process × real time / {targets.INPROCESS_REALTIME_FACTOR:g}",
            None if "error" in inprocess else inprocess.get("realtime_factor"),
            targets.INPROCESS_REALTIME_FACTOR,
            "×",
            1.0,
            at_least=True,
        )
    )
    return ratios + _rss_ratios(results)


def compute_ratios(results: dict) -> dict[str, dict]:
    """The ``ratios`` object of the JSON record: key → :meth:`Ratio.to_dict`, in table order."""
    return {ratio.key: ratio.to_dict() for ratio in evaluate_ratios(results)}


def format_ratios(ratios: dict[str, dict]) -> list[str]:
    """The printed table of a ``ratios`` object, with a count of met, missed, not measured."""
    width = max(len(record["name"]) for record in ratios.values())
    lines = [
        f"{'ratio (same run)':<{width}}  {'figure':>10}  {'reference':>10}  {'ratio':>7}"
        f"  {'target':<7} result"
    ]
    for record in ratios.values():
        result = "n/a" if record["met"] is None else ("met" if record["met"] else "MISSED")
        line = (
            f"{record['name']:<{width}}  {format_value(record['figure']):>10}"
            f"  {format_value(record['reference']):>10}  {format_value(record['ratio']):>7}"
            f"  {record['target']:<7} {result}"
        )
        details = ", ".join(part for part in (record["unit"], record["note"]) if part)
        lines.append(f"{line}  ({details})")
    met = sum(1 for record in ratios.values() if record["met"] is True)
    missed = sum(1 for record in ratios.values() if record["met"] is False)
    lines.append(f"ratios: {met} met, {missed} missed, {len(ratios) - met - missed} not measured")
    return lines
