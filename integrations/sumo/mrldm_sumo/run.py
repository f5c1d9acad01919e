"""One SUMO run, with or without mrldm lags, and what it measured."""

import csv
import json
import os
import statistics
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import mrldm as ipc
from mrldm.service import Service, ServiceError, Terminated, profile_index, wait_for

from . import network
from .host import Row, SumoHost, sumo_module

# A merge this close to the end of the acceleration lane counts as "at the
# very end", m.
END_MERGE_M = 10.0


@dataclass
class RunOptions:
    """How a run is set up (the command line's options)."""

    steps: int = 600
    seed: int = 1
    mrldm: bool = True
    prefix: str = "mrldm-sumo"
    profile: str = "default"
    config: str | None = None
    mrldm_bin: str | None = None
    deadline_ms: float = 5.0
    wait_mode: str = "event"
    traci: bool = False
    gui: bool = False
    # The merges to pair (their SUMO ramp lanes); None: every merge found.
    ramp_lanes: list[str] | None = None
    main_lane: str | None = None
    upstream_m: float = 400.0
    downstream_m: float = 200.0
    apply: str = "lags"
    speed_mode: int | None = None
    sumo_args: list[str] = field(default_factory=list)
    out: str | None = None
    routes: str | None = None


def config_for(scenario: str, routes: str | None = None, out_dir: str | None = None) -> str:
    """``scenario`` as a ``.sumocfg``: itself, or for a network file
    (``.net.xml``) with ``routes``, a configuration written beside the
    outputs (0.1 s steps, 3 s lane changes)."""
    if not scenario.endswith(".net.xml"):
        return scenario
    if not routes:
        raise network.NetworkError(f"{scenario}: a network file needs --routes (or give a .sumocfg)")
    d = out_dir or os.path.dirname(os.path.abspath(scenario))
    os.makedirs(d, exist_ok=True)
    from .scenarios import write_sumocfg

    return write_sumocfg(os.path.join(d, "mrldm_sumo.sumocfg"), os.path.abspath(scenario), os.path.abspath(routes))


def net_file(sumocfg: str) -> str:
    """The network file a ``.sumocfg`` names (relative to it)."""
    root = ET.parse(sumocfg).getroot()
    node = root.find("./input/net-file")
    if node is None:
        node = root.find(".//net-file")
    value = None if node is None else node.get("value")
    if not value:
        raise network.NetworkError(f"{sumocfg}: no <net-file>")
    return os.path.join(os.path.dirname(os.path.abspath(sumocfg)), value.split(",")[0])


def _percentiles(xs: list[float]) -> dict[str, float | None]:
    if not xs:
        return {"p50": None, "p90": None, "p99": None, "mean": None}
    xs = sorted(xs)

    def q(p: float) -> float:
        return xs[min(len(xs) - 1, int(p * (len(xs) - 1) + 0.5))]

    return {"p50": q(0.5), "p90": q(0.9), "p99": q(0.99), "mean": statistics.fmean(xs)}


def by_time(rows: list[Row]) -> list[tuple[float, list[Row]]]:
    """The zone rows of each step, in time order."""
    steps: dict[float, list[Row]] = {}
    for r in rows:
        steps.setdefault(r.t, []).append(r)
    return sorted(steps.items())


def lags_of(rows_at_t: list[Row], targets: dict[int, int] | None = None) -> dict[str, Row]:
    """Each merging vehicle's lag among one step's rows, by the service's
    rule (wire/README.md, under `AgentState`): the vehicle of the main lane
    its ramp merges into (``targets``: ramp lane id -> main lane id; main
    lane 0 for every ramp when not given), not merging itself, that is
    frontmost among those whose rear has not passed the merger's front (a
    lag driving alongside its merger counts); a vehicle that several
    mergers would claim, from any ramps, lags the nearest of them (front to
    front; the first in row order on a tie). Mergers without a lag are
    absent."""
    # Each lane's vehicles in front order (then row order, as the service
    # breaks ties by snapshot index).
    by_lane: dict[int, list[Row]] = {}
    for r in rows_at_t:
        if r.kind == "main":
            by_lane.setdefault(r.lane, []).append(r)
    for lane_rows in by_lane.values():
        lane_rows.sort(key=lambda r: r.s)
    claimed: dict[str, tuple[Row, Row]] = {}  # lag id -> (lag, merger)
    for m in (r for r in rows_at_t if r.kind == "merging"):
        target = (targets or {}).get(m.lane, network.MAIN_LANE_ID0)
        lag = None
        for c in by_lane.get(target, []):
            if c.s - c.length <= m.s:
                lag = c
        if lag is None:
            continue
        held = claimed.get(lag.vehicle)
        if held is None or abs(m.s - lag.s) < abs(held[1].s - lag.s):
            claimed[lag.vehicle] = (lag, m)
    return {m.vehicle: lag for lag, m in claimed.values()}


def lag_of(rows_at_t: list[Row], merger: Row, targets: dict[int, int] | None = None) -> Row | None:
    """The lag of ``merger`` (a merging vehicle) among one step's rows, by
    the service's rule (:func:`lags_of`); None without one."""
    return lags_of(rows_at_t, targets).get(merger.vehicle)


def follower_of(rows_at_t: list[Row], vehicle: Row) -> Row | None:
    """The vehicle nearest behind ``vehicle`` in its lane (its front at or
    behind ``vehicle``'s): a merged vehicle's new follower."""
    behind = [r for r in rows_at_t if r.vehicle != vehicle.vehicle and r.lane == vehicle.lane and r.s <= vehicle.s]
    return max(behind, key=lambda r: r.s) if behind else None


# After its lane change, a merger's new follower is still watched for this long, s.
AFTER_MERGE_S = 5.0


def lag_gaps(
    rows: list[Row], road: network.Road, merged_at: dict[str, tuple[float, float]], ramp_of: dict[str, int]
) -> tuple[dict[str, float], dict[str, float]]:
    """Per merger: the minimum time gap and time-to-collision of its lag
    from the moment it starts moving over until ``AFTER_MERGE_S`` after its
    lane change (on the ramp, alongside, the two do not interact). The lag
    at a step is :func:`lags_of`'s (the service's rule) while it merges, its
    follower (:func:`follower_of`) in the lane it merged into once it has
    merged; the time gap is the gap from the lag's front to the merger's
    rear over the lag's speed (0 when they overlap); TTC that gap over the
    closing speed, when closing. ``ramp_of`` is each merger's ramp lane id."""
    targets = road.targets()
    lanes = {lane.id: lane for lane in road.lanes}

    def moving(m: Row) -> bool:
        # A fifth of a lane width from the ramp's centre towards its main lane.
        ramp = lanes.get(m.lane)
        if ramp is None or ramp.kind == "main":
            return True
        toward = 1.0 if lanes[targets.get(m.lane, network.MAIN_LANE_ID0)].center_d > ramp.center_d else -1.0
        return (m.d - ramp.center_d) * toward >= 0.2 * ramp.width

    gaps: dict[str, float] = {}
    ttcs: dict[str, float] = {}
    for t, rs in by_time(rows):
        lags = lags_of(rs, targets)
        for m in rs:
            if m.kind == "merging":
                if not moving(m):
                    continue
                lag = lags.get(m.vehicle)
            elif not (
                m.vehicle in merged_at
                and m.lane == targets.get(ramp_of.get(m.vehicle, -1), network.MAIN_LANE_ID0)
                and t <= merged_at[m.vehicle][0] + AFTER_MERGE_S
            ):
                continue
            else:
                lag = follower_of(rs, m)
            if lag is None:
                continue
            gap = m.s - m.length - lag.s
            if lag.v > 0.1:
                gaps[m.vehicle] = min(gaps.get(m.vehicle, float("inf")), max(gap, 0.0) / lag.v)
            closing = lag.v - m.v
            if closing > 0.01 and gap > 0:
                ttcs[m.vehicle] = min(ttcs.get(m.vehicle, float("inf")), gap / closing)
    return gaps, ttcs


def run(sumocfg: str, opts: RunOptions) -> tuple[dict[str, Any], SumoHost]:
    """Runs ``sumocfg`` (or a network with ``opts.routes``) for
    ``opts.steps`` steps; returns the summary dict (and writes summary.json,
    controlled.csv, zone.csv and sumo.log into ``opts.out`` when given).

    Stopped by :class:`Terminated` (SIGTERM, SIGHUP or Ctrl-C, once
    :func:`mrldm.service.handle_termination` is installed) during the
    steps, it still closes SUMO and the service, writes the outputs of the
    steps run (the summary's ``stopped_by`` names the signal) and then
    raises it again, with the summary and the host in its ``partial``
    attribute for a caller that writes outputs of its own."""
    sumocfg = config_for(sumocfg, opts.routes, opts.out)
    road = network.find_road(net_file(sumocfg), opts.ramp_lanes, opts.upstream_m, opts.downstream_m, opts.main_lane)
    out = opts.out
    if out:
        os.makedirs(out, exist_ok=True)
    log = os.path.join(out, "sumo.log") if out else os.devnull
    sim = sumo_module(opts.traci)
    binary = "sumo-gui" if opts.gui else "sumo"
    if opts.traci:
        from .scenarios import tool

        binary = tool(binary)
    args = [binary, "-c", sumocfg, "--seed", str(opts.seed), "--no-step-log", "true", "--log", log]
    args += ["--collision.action", "warn", "--collision.check-junctions", "true"] + list(opts.sumo_args)
    client: ipc.Host | None = None
    service: Service | None = None
    stopped: Terminated | None = None
    try:
        if opts.mrldm:
            profile = profile_index(opts.profile, opts.config)
            client = ipc.Host(opts.prefix, max_agents=2048)
            if not client.service_connected():
                slog = os.path.join(out, "serve.log") if out else None
                service = Service(opts.prefix, opts.mrldm_bin, opts.config, wait_mode=opts.wait_mode, log=slog)
            wait_for(client, service)
        else:
            profile = 0
        sim.start(args)
        host = SumoHost(
            sim,
            road,
            client,
            profile,
            opts.deadline_ms / 1e3,
            opts.upstream_m,
            opts.downstream_m,
            opts.apply,
            speed_mode=opts.speed_mode,
        )
        started = time.perf_counter()
        try:
            for _ in range(opts.steps):
                if sim.simulation.getMinExpectedNumber() == 0:
                    break
                host.step()
        except Terminated as t:
            stopped = t
        wall = time.perf_counter() - started
        still_merging = set(host.merging)
        sim.close()
    finally:
        if client is not None:
            client.close()
        if service is not None:
            service.close()
    summary = summarize(host, road, opts, wall, still_merging, log)
    summary["stopped_by"] = str(stopped) if stopped is not None else None
    if out:
        write_outputs(out, host, summary)
    if stopped is not None:
        stopped.partial = (summary, host)
        raise stopped
    return summary, host


def _throughput(host: SumoHost, lanes: set[int], cross: float) -> float:
    """Vehicles an hour in ``lanes`` that passed ``cross`` (seen before it,
    then at or after it)."""
    passed: set[str] = set()
    seen_before: set[str] = set()
    for r in host.rows:
        if r.kind == "main" and r.lane in lanes:
            if r.s < cross:
                seen_before.add(r.vehicle)
            elif r.vehicle in seen_before:
                passed.add(r.vehicle)
    duration_s = host.step_index * host.dt
    return len(passed) / duration_s * 3600 if duration_s > 0 else 0.0


def _ramp_rows(
    host: SumoHost, road: network.Road, opts: RunOptions, still_merging: set[str], gaps: dict[str, float]
) -> list[dict[str, Any]]:
    """One summary row per ramp: what it is and what its mergers did."""
    merged = host.merged_at
    out = []
    for r in road.ramps:
        vehicles = [v for v, rid in host.ramp_of.items() if rid == r.lane_id]
        done = [v for v in vehicles if v in merged]
        mains = {lane.id for lane in road.lanes if lane.kind == "main" and lane.id // 10 == r.target // 10}
        decisions: dict[str, int] = {}
        for c in host.commands:
            if host.ramp_of.get(c["merger"]) == r.lane_id and c["decision"] != "none":
                decisions[c["decision"]] = decisions.get(c["decision"], 0) + 1
        total = sum(decisions.values())
        out.append(
            {
                "lane_id": r.lane_id,
                "kind": r.kind,
                "side": r.side,
                "edge": r.edge,
                "ramp_lane": r.ramp_lane,
                "main_lane": r.main_lane,
                "start_s": r.start_s,
                "end_s": r.end_s,
                "ramp_vehicles": len(vehicles),
                "merges": len(done),
                "merges_at_end": sum(1 for v in done if merged[v][1] >= r.end_s - END_MERGE_M),
                "still_merging_at_end": sum(1 for v in vehicles if v in still_merging),
                "never_merged": sum(1 for v in vehicles if v not in merged and v not in still_merging),
                "leaving_by_exit": sum(1 for rid in host.leaving_from.values() if rid == r.lane_id),
                "min_time_gap_s": _percentiles([gaps[v] for v in vehicles if v in gaps]),
                "merge_position_m": _percentiles([merged[v][1] - r.start_s for v in done]),
                "throughput_veh_per_h": _throughput(host, mains, r.end_s + 0.5 * opts.downstream_m),
                "decision_share": {k: v / total for k, v in sorted(decisions.items())} if total else {},
            }
        )
    return out


def summarize(
    host: SumoHost, road: network.Road, opts: RunOptions, wall: float, still_merging: set[str], log: str
) -> dict[str, Any]:
    """The run's summary: merges, safety, throughput, decisions and timings,
    in all and per ramp (``ramps``)."""
    c = host.counts
    merged = host.merged_at
    ends = {r.lane_id: r.end_s for r in road.ramps}
    end_merges = sum(1 for v, (_, s) in merged.items() if s >= ends.get(host.ramp_of.get(v, -1), 0.0) - END_MERGE_M)
    never = [v for v in host.ramp_seen if v not in merged and v not in still_merging]
    gaps, ttcs = lag_gaps(host.rows, road, host.merged_at, host.ramp_of)
    emergency = 0
    if log != os.devnull and os.path.exists(log):
        with open(log, errors="replace") as f:
            emergency = sum(1 for line in f if "emergency braking" in line)
    # Throughput: past each corridor's last ramp, summed over the corridors.
    throughput = 0.0
    for corridor in sorted({r.target // 10 for r in road.ramps}):
        mains = {lane.id for lane in road.lanes if lane.kind == "main" and lane.id // 10 == corridor}
        last = max(r.end_s for r in road.ramps if r.target // 10 == corridor)
        throughput += _throughput(host, mains, last + 0.5 * opts.downstream_m)
    decisions = {k[len("decision_") :]: v for k, v in c.items() if k.startswith("decision_")}
    total_dec = sum(decisions.values())

    def ms(xs: list[float]) -> dict[str, float | None]:
        return {k: (v * 1e3 if v is not None else None) for k, v in _percentiles(xs).items()}

    return {
        "scenario": opts.out and os.path.basename(os.path.normpath(opts.out)),
        "mrldm": opts.mrldm,
        "profile": opts.profile if opts.mrldm else None,
        "speed_mode": opts.speed_mode,
        "seed": opts.seed,
        "steps": host.step_index,
        "dt_s": host.dt,
        "ramps": _ramp_rows(host, road, opts, still_merging, gaps),
        "ramp_vehicles": len(host.ramp_seen),
        "merges": len(merged),
        "merges_at_end": end_merges,
        "still_merging_at_end": len(still_merging),
        "never_merged": len(never),
        # Vehicles seen on the ramp lane bound for a weave's exit (not merging).
        "leaving_by_exit": sum(host.leaving.values()),
        "teleports": c["teleports"],
        "collisions": len(host.collisions),
        "emergency_braking": emergency,
        "min_time_gap_s": _percentiles(list(gaps.values())),
        "min_time_gap_below_1s": sum(1 for g in gaps.values() if g < 1.0),
        "min_ttc_s": _percentiles([x for x in ttcs.values() if x != float("inf")]),
        "merge_position_m": _percentiles(
            [
                s - {r.lane_id: r.start_s for r in road.ramps}.get(host.ramp_of.get(v, -1), 0.0)
                for v, (_, s) in merged.items()
            ]
        ),
        "throughput_veh_per_h": throughput,
        "decision_share": {k: v / total_dec for k, v in sorted(decisions.items())} if total_dec else {},
        "timeouts": c["timeouts"],
        "snapshot_not_ok": c["snapshot_not_ok"],
        "not_ok_agent_steps": c["not_ok_agent_steps"],
        "unanswered_agent_steps": c["unanswered_agent_steps"],
        "commands_applied": c["commands_applied"],
        "controlled_agent_steps": c["controlled_agent_steps"],
        "wall_s": wall,
        "step_ms": {
            "sumo": ms(host.timing["sumo"]),
            "host": ms(host.timing["host"]),
            "service": ms(host.timing["service"]),
        },
    }


def write_outputs(out: str, host: SumoHost, summary: dict[str, Any]) -> None:
    """summary.json, controlled.csv and zone.csv in ``out``."""
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    fields = [
        "t",
        "vehicle",
        "s",
        "d",
        "v",
        "accel",
        "decision",
        "p_yield_behind",
        "p_yield_ahead",
        "p_block",
        "p_do_nothing",
        "merger",
    ]
    with open(os.path.join(out, "controlled.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(host.commands)
    with open(os.path.join(out, "zone.csv"), "w", newline="") as f:
        z = csv.writer(f)
        z.writerow(["t", "vehicle", "kind", "lane", "s", "d", "v", "length", "decision"])
        z.writerows(host.rows)


__all__ = ["RunOptions", "run", "net_file", "lag_gaps", "lag_of", "lags_of", "follower_of", "by_time", "ServiceError"]
