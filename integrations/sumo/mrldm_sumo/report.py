"""The comparison report: a Markdown table of what each run measured, a
space-time diagram of the merge zone per run coloured by decision, and
histograms of merge position and of the lag's minimum time gap."""

import os
from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .host import COLOURS, SumoHost  # noqa: E402
from .run import lag_gaps  # noqa: E402


def _rgb(c: tuple[int, int, int, int]) -> tuple[float, float, float]:
    return c[0] / 255.0, c[1] / 255.0, c[2] / 255.0


def space_time(path: str, host: SumoHost, title: str) -> None:
    """Per ramp, a panel of its target main lane and its mergers: position
    over time, lags coloured by their decision, mergers black, other
    vehicles grey."""
    road = host.road
    ramps = road.ramps
    fig, axes = plt.subplots(len(ramps), 1, figsize=(10, 4.2 * len(ramps)), squeeze=False)
    for ax, r in zip((a[0] for a in axes), ramps, strict=True):
        lo, hi = r.start_s - 300.0, r.end_s + 100.0
        groups: dict[str, tuple[list[float], list[float]]] = {"other": ([], []), "merger": ([], [])}
        for d in COLOURS:
            groups[d] = ([], [])
        for t, _vid, kind, lane, s, _d, _v, _len, decision in host.rows:
            if not lo <= s <= hi:
                continue
            if kind == "merging" and lane == r.lane_id:
                key = "merger"
            elif kind == "merging" or lane != r.target:
                continue
            else:
                key = decision or "other"
            groups[key][0].append(t)
            groups[key][1].append(s)
        ax.scatter(*groups["other"], s=1, color=(0.75, 0.75, 0.75), label="target lane, no merger to react to")
        ax.scatter(*groups["merger"], s=1, color="black", label="merger (ramp, or moving over)")
        for d, c in COLOURS.items():
            if groups[d][0]:
                ax.scatter(*groups[d], s=2, color=_rgb(c), label=f"lag: {d}")
        ax.axhline(r.end_s, color="black", lw=0.8, ls="--")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("s (m)")
        what = {"ramp": "acceleration lane", "auxiliary": "weave", "junction": "junction merge"}[r.kind]
        ax.set_title(f"{title}: ramp {r.lane_id}, {r.ramp_lane} ({what}, {r.side}) into {r.main_lane}")
        ax.legend(loc="upper left", markerscale=6, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def histograms(path: str, runs: dict[str, tuple[dict[str, Any], SumoHost]]) -> None:
    """Merge position (from the start of its ramp) and the lag's minimum
    time gap, one line per run, every ramp together."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, (_summary, host) in runs.items():
        starts = {r.lane_id: r for r in host.road.ramps}
        pos = [s - starts[host.ramp_of[v]].start_s for v, (_, s) in host.merged_at.items() if v in host.ramp_of]
        longest = max((r.end_s - r.start_s for r in host.road.ramps), default=0.0)
        gaps = [g for g in lag_gaps(host.rows, host.road, host.merged_at, host.ramp_of)[0].values() if g < 10]
        a1.hist(pos, bins=20, range=(0, max(longest, 1.0)), histtype="step", lw=1.5, label=name)
        a2.hist(gaps, bins=20, range=(0, 5), histtype="step", lw=1.5, label=name)
    a1.set_xlabel("merge position from the start of its ramp (m)")
    a1.set_ylabel("merges")
    a2.set_xlabel("lag's minimum time gap to the merger (s)")
    a2.set_ylabel("mergers")
    for a in (a1, a2):
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _shares(shares: dict[str, float]) -> str:
    """Decision shares as text, "-" for none."""
    return ", ".join(f"{k} {v:.0%}" for k, v in shares.items()) or "-"


ROWS: list[tuple[str, Callable[[dict[str, Any]], Any]]] = [
    ("ramp vehicles", lambda s: s["ramp_vehicles"]),
    ("merges completed", lambda s: s["merges"]),
    ("merges in the last 10 m", lambda s: s["merges_at_end"]),
    ("still on the ramp at the end", lambda s: s["still_merging_at_end"]),
    ("never merged (left or removed)", lambda s: s["never_merged"]),
    ("teleports", lambda s: s["teleports"]),
    ("collisions", lambda s: s["collisions"]),
    ("emergency braking (SUMO warnings)", lambda s: s["emergency_braking"]),
    ("lag min time gap p50 (s)", lambda s: s["min_time_gap_s"]["p50"]),
    ("mergers whose lag came within 1 s", lambda s: s["min_time_gap_below_1s"]),
    ("lag min TTC p50 (s)", lambda s: s["min_ttc_s"]["p50"]),
    ("merge position p50 (m)", lambda s: s["merge_position_m"]["p50"]),
    ("throughput past the merge (veh/h)", lambda s: s["throughput_veh_per_h"]),
    ("lag decisions", lambda s: _shares(s["decision_share"])),
    ("steps without an answer", lambda s: s["timeouts"]),
    ("SUMO step p50 (ms)", lambda s: s["step_ms"]["sumo"]["p50"]),
    ("host read+write p50 (ms)", lambda s: s["step_ms"]["host"]["p50"]),
    ("service round trip p50 (ms)", lambda s: s["step_ms"]["service"]["p50"]),
]


RAMP_ROWS: list[tuple[str, Callable[[dict[str, Any]], Any]]] = [
    ("ramp vehicles", lambda r: r["ramp_vehicles"]),
    ("merges completed", lambda r: r["merges"]),
    ("merges in the last 10 m", lambda r: r["merges_at_end"]),
    ("never merged", lambda r: r["never_merged"]),
    ("left by the exit", lambda r: r["leaving_by_exit"]),
    ("lag min time gap p50 (s)", lambda r: r["min_time_gap_s"]["p50"]),
    ("throughput past it (veh/h)", lambda r: r["throughput_veh_per_h"]),
    ("lag decisions", lambda r: _shares(r["decision_share"])),
]


def _fmt(x: object) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"
    return str(x)


def _cells(get: Callable[[dict[str, Any]], Any], summaries: list[dict[str, Any]]) -> list[str]:
    """One table cell per run's summary: ``get`` of it, "-" where it has
    no such value."""
    cells = []
    for s in summaries:
        try:
            cells.append(_fmt(get(s)))
        except (KeyError, TypeError, IndexError):
            cells.append("-")
    return cells


def write(out_dir: str, scenario: str, runs: dict[str, tuple[dict[str, Any], SumoHost]]) -> str:
    """Writes ``report.md`` and its PNGs into ``out_dir``; ``runs`` maps a
    run's name to (summary, host)."""
    os.makedirs(out_dir, exist_ok=True)
    names = list(runs)
    lines = [f"# SUMO alone and with mrldm lags: {scenario}", ""]
    first = runs[names[0]][0]
    ramps = first["ramps"]
    lines.append(
        f"Seed {first['seed']}, {first['steps']} steps of {first['dt_s']} s; {len(ramps)} merge(s) paired at once "
        "(below, each on its own). Every number below was measured in this run."
    )
    lines += ["", "| | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for label, get in ROWS:
        lines.append(f"| {label} | " + " | ".join(_cells(get, [runs[n][0] for n in names])) + " |")
    lines += ["", "Per ramp:", ""]
    lines += ["| ramp | kind, side | SUMO lane into | | " + " | ".join(names) + " |"]
    lines += ["| --- | --- | --- | --- |" + " ---: |" * len(names)]
    for k, r in enumerate(ramps):
        for label, get in RAMP_ROWS:
            vals = _cells(get, [runs[n][0]["ramps"][k] if k < len(runs[n][0]["ramps"]) else {} for n in names])
            lines.append(
                f"| {r['lane_id']} | {r['kind']}, {r['side']} | `{r['ramp_lane']}` into `{r['main_lane']}` "
                f"| {label} | " + " | ".join(vals) + " |"
            )
    lines.append("")
    histograms(os.path.join(out_dir, "histograms.png"), runs)
    lines += ["![merge position and minimum time gap](histograms.png)", ""]
    for n in names:
        png = f"space_time_{n}.png"
        space_time(os.path.join(out_dir, png), runs[n][1], f"{scenario}: {n}")
        lines += [f"![{n}]({png})", ""]
    with open(os.path.join(out_dir, "report.md"), "w") as f:
        f.write("\n".join(lines))
    return os.path.join(out_dir, "report.md")
