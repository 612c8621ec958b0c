"""The Gantt chart of a run, in the paper's colours."""
from __future__ import annotations

from collections.abc import Sequence
from io import BytesIO
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Patch

from engine.atomic_file import write_bytes_atomic
from engine.audit.time_use import Stretch
from engine.records import Interval

CATEGORY_COLOURS = {"unscrew": "#f4d03f", "remove": "#8e44ad", "drop": "#f39c12",
                    "hold": "#d5d8dc", "reorient": "#5dade2", "other": "#aab7b8"}
BETWEEN_COLOURS = {"scanning": "#48c9b0", "waiting": "#f5b7b1"}  # engine.audit.time_use's kinds
NOTHING_TO_DRAW = "nothing to draw: no arm ran an action"
ARM_OUTLINES = ["#1f5fbf", "#1e8449", "#7f8c8d", "#a04000"]  # 1st arm blue, 2nd green, ...


def draw_gantt(intervals: Sequence[Interval], arms: Sequence[str], path: Path, title: str,
               between: Sequence[Stretch] = ()) -> None:
    """One row per arm; bars filled by action kind, outlined by arm; failed tries hatched; the
    stretches ``between`` the actions (an arm scanning, an arm waiting for the other) as thin bars
    of their own. A run in which no arm did anything is drawn as empty rows with a note saying so."""
    fig, ax = plt.subplots(figsize=(12, 1.2 + 0.9 * len(arms)))
    rows = {arm: i for i, arm in enumerate(reversed(list(arms)))}
    for stretch in between:
        ax.barh(rows[stretch.arm], stretch.end - stretch.start, left=stretch.start, height=0.3,
                color=BETWEEN_COLOURS.get(stretch.kind, CATEGORY_COLOURS["other"]), linewidth=0)
    for interval in intervals:
        row = rows[interval.arm]
        outline = ARM_OUTLINES[list(arms).index(interval.arm) % len(ARM_OUTLINES)]
        failed = interval.outcome != "success"
        ax.barh(row, interval.duration, left=interval.start, height=0.6,
                color=CATEGORY_COLOURS.get(interval.category, CATEGORY_COLOURS["other"]),
                edgecolor="#c0392b" if failed else outline, linewidth=1.4 if failed else 1.0,
                hatch="xx" if failed else None)
    ax.set_yticks(list(rows.values()), list(rows.keys()))
    ax.set_xlabel("time (s, simulated)" if "simulated" in title else "time (s)")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    if intervals:
        legend = [Patch(facecolor=c, label=k) for k, c in CATEGORY_COLOURS.items()
                  if any(i.category == k for i in intervals)]
        legend += [Patch(facecolor=c, label=k) for k, c in BETWEEN_COLOURS.items()
                   if any(s.kind == k for s in between)]
        legend += [Patch(facecolor="white", edgecolor="#c0392b", hatch="xx", label="failed try")] \
            if any(i.outcome != "success" for i in intervals) else []
        ax.legend(handles=legend, loc="upper center", bbox_to_anchor=(0.5, -0.35 if len(arms) < 3 else -0.2),
                  ncol=len(legend), frameon=False, fontsize=8)
    else:
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.6, len(arms) - 0.4)
        ax.text(0.5, 0.5, NOTHING_TO_DRAW, transform=ax.transAxes, ha="center", va="center",
                fontsize=10, color="#7f8c8d")
    fig.tight_layout()
    png = BytesIO()
    try:
        fig.savefig(png, dpi=120, format="png")
    finally:
        plt.close(fig)
    write_bytes_atomic(path, png.getvalue())
