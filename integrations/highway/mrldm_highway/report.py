"""The planner benchmark's report: ``report.md`` with its table and PNGs
(docs/HIGHWAY.md, "The planner benchmark")."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .bench import Episode, Summary, summarise  # noqa: E402

# Colour-blind safe, one per planner.
PLANNER_COLOURS = {"idm": "#0072B2", "gap": "#D55E00", "policy": "#009E73"}


def fmt(x: float, unit: str = "") -> str:
    """A cell: one decimal, or a dash for no value."""
    return "-" if not math.isfinite(x) else f"{x:.1f}{unit}"


def wilson(share: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a share seen in ``n`` episodes."""
    if n == 0:
        return (math.nan, math.nan)
    centre = (share + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(share * (1 - share) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def share(x: float, n: int) -> str:
    """A share with its 95 % interval."""
    lo, hi = wilson(x, n)
    return f"{x:.1%} ({lo:.1%}-{hi:.1%})"


def table(summaries: Sequence[Summary]) -> str:
    """The Markdown table, one row per planner and traffic."""
    head = (
        "| planner | traffic | episodes | merged | collisions (95 % interval) "
        "| episodes where another vehicle crashed (95 % interval) | forced stops (95 % interval) "
        "| TTC below 1.5 s (95 % interval) | time to merge p50 "
        "| min TTC p10 | min TTC p50 | min time gap p10 | min time gap p50 |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    rows = [
        f"| {s.planner} | {s.traffic} | {s.episodes} | {s.merged:.1%} | {share(s.crashed, s.episodes)} "
        f"| {share(s.other_crashed, s.episodes)} | {share(s.forced_stop, s.episodes)} | {share(s.conflict, s.episodes)} "
        f"| {fmt(s.time_to_merge_p50_s, ' s')} | {fmt(s.min_ttc_p10_s, ' s')} | {fmt(s.min_ttc_p50_s, ' s')} "
        f"| {fmt(s.min_time_gap_p10_s, ' s')} | {fmt(s.min_time_gap_p50_s, ' s')} |"
        for s in summaries
    ]
    return head + "\n".join(rows) + "\n"


# The shares drawn by :func:`bars`: (title, Summary field).
PANELS = [
    ("merged", "merged"),
    ("collisions", "crashed"),
    ("another vehicle crashed", "other_crashed"),
    ("forced stops", "forced_stop"),
    ("min TTC below 1.5 s", "conflict"),
]


def bars(summaries: Sequence[Summary], path: Path) -> None:
    """Merges, collisions, forced stops and conflicts by traffic, one bar
    per planner."""
    traffics = list(dict.fromkeys(s.traffic for s in summaries))
    planners = list(dict.fromkeys(s.planner for s in summaries))
    by = {(s.planner, s.traffic): s for s in summaries}
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.75 * len(PANELS), 4.5), sharey=True)
    width = 0.8 / max(len(planners), 1)
    for ax, (name, attr) in zip(axes, PANELS, strict=False):
        for k, p in enumerate(planners):
            xs = [i + (k - (len(planners) - 1) / 2) * width for i in range(len(traffics))]
            ys = [100 * getattr(by[(p, t)], attr) if (p, t) in by else 0.0 for t in traffics]
            ax.bar(xs, ys, width, label=p, color=PLANNER_COLOURS.get(p))
        ax.set_xticks(range(len(traffics)), traffics, rotation=30, ha="right")
        ax.set_title(f"{name}, % of episodes")
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(title="ego planner", loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def distributions(episodes: Sequence[Episode], path: Path) -> None:
    """Distributions of the minimum TTC and time gap per episode."""
    traffics = list(dict.fromkeys(e.traffic for e in episodes))
    planners = list(dict.fromkeys(e.planner for e in episodes))
    fig, axes = plt.subplots(len(planners), 2, figsize=(13, 3.2 * len(planners)), squeeze=False)
    for row, p in enumerate(planners):
        for col, (attr, label, top) in enumerate(
            [("min_ttc_s", "min TTC, s", 10.0), ("min_time_gap_s", "min time gap, s", 3.0)]
        ):
            ax = axes[row][col]
            data = []
            for t in traffics:
                vs = [min(getattr(e, attr), top) for e in episodes if e.planner == p and e.traffic == t]
                data.append([v for v in vs if math.isfinite(v)] or [math.nan])
            ax.boxplot(data, tick_labels=traffics, showfliers=False)
            ax.set_title(f"{p}: {label} (capped at {top:g})")
            ax.tick_params(axis="x", rotation=30)
            ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(episodes: Sequence[Episode], out: Path, note: str = "") -> list[Summary]:
    """``out/report.md``, ``out/outcomes.png`` and ``out/gaps.png``."""
    summaries = summarise(episodes)
    bars(summaries, out / "outcomes.png")
    distributions(episodes, out / "gaps.png")
    text = (
        "# Planner benchmark\n\n"
        + (note + "\n\n" if note else "")
        + table(summaries)
        + "\n![outcomes](outcomes.png)\n\n![TTC and time gaps](gaps.png)\n"
    )
    (out / "report.md").write_text(text)
    return summaries
