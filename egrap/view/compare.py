"""Several runs side by side: ``egrap view``'s ``/compare?run=A&run=B...`` and ``egrap view FOLDER
--export FILE --run A --run B``. Per run its pack, device, seed, result, makespan, layer times, each
arm's time use (where its report has it), screws and recoveries, read from its report, or from its
journal where its last session wrote none (an interrupted or killed run: labelled so). The charts
are inline SVG drawn here, server-side, like a run's Gantt chart: the page ships no script."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from html import escape
from typing import Any

from egrap.run_show import REPORT_NAME
from egrap.view.model import RunView
from egrap.view.page import document, minutes
from engine.audit.time_use import KINDS

NO_RUNS_PICKED = ("no runs to compare: tick them on the list of runs and press Compare, "
                  "or ask for /compare?run=NAME&run=NAME")
CHAR_PX, CHART_PX, BAR_PX, GAP_PX = 6, 560, 16, 4  # a label's characters are about CHAR_PX wide
RUN_COLOURS = ("#4477aa", "#ee6677", "#228833", "#ccbb44", "#66ccee", "#aa3377", "#bbbbbb", "#332288",
               "#117733", "#882255")  # a run's colour in every chart, in the order the runs are given
KIND_COLOURS = dict(zip(KINDS, ("#66ccee", "#aa3377", "#ccbb44", "#4477aa", "#228833", "#332288", "#99ddff",
                                "#dddddd", "#f4f4f4", "#bbbbbb"), strict=True))
STYLE = ("svg.chart { display: block; margin: 0.5em 0 1em; } .key span { display: inline-block; margin-right: 8px; }"
         " tr.run td { white-space: nowrap; }")


@dataclass(frozen=True)
class Compared:
    """The figures the comparison shows of one run."""

    name: str
    pack: str
    device: str                               # the device model (family) the run took apart
    seed: int
    executor: str
    state: str                                # complete, incomplete, audit failed, interrupted, not ended
    from_journal: bool                        # its last session wrote no report: figures from its journal
    simulated: bool
    makespan_s: float | None
    layers_s: dict[str, float]
    time_use_s: dict[str, dict[str, float]]  # arm -> kind -> seconds over its layers ({}: the report has none)
    screws: str
    recoveries: int


def compared(run: RunView) -> Compared:
    """What the comparison reads of ``run``: its report's figures (its journal's where it has none)."""
    report, config = run.report, run.config
    makespan = report.get("makespan_s")
    return Compared(run.name, str(config["pack"]), str(config["device"]), int(config["seed"]),
                    str(config["executor"]), run.state, run.read_from != REPORT_NAME, bool(report.get("simulated")),
                    float(makespan) if isinstance(makespan, int | float) else None,
                    {layer: float(s) for layer, s in (report.get("layers_s") or {}).items()},
                    _arm_time_use(report.get("time_use_s") or {}), str(report.get("screws_cleared", "-")),
                    len(report.get("recoveries") or []))


def _arm_time_use(by_layer: dict[str, dict[str, dict[str, Any]]]) -> dict[str, dict[str, float]]:
    """The report's time use (layer -> arm -> kind -> seconds) summed over its layers, per arm."""
    arms: dict[str, dict[str, float]] = {}
    for layer in by_layer.values():
        for arm, kinds in layer.items():
            into = arms.setdefault(arm, dict.fromkeys(KINDS, 0.0))
            for kind, seconds in kinds.items():
                into[kind] = into.get(kind, 0.0) + float(seconds)
    return arms


def compare_page(runs: Sequence[RunView], links: bool) -> str:
    """The page of ``runs`` side by side: a table of their figures, then their makespans, layer
    times and each arm's time use as bar charts on one time scale each; ``links``: each run's name
    links to its page (not in an exported file, which has no server behind it)."""
    shown = [compared(run) for run in runs]
    colours = {c.name: RUN_COLOURS[n % len(RUN_COLOURS)] for n, c in enumerate(shown)}
    kind = "simulated" if all(c.simulated for c in shown) else "measured" if not any(c.simulated for c in shown) \
        else "simulated and measured: see each run's source"
    body = (f"<h1>{len(shown)} runs side by side</h1>"
            + ("<p><a href='/'>all runs</a></p>" if links else "")
            + _table(shown, colours, links) + _makespans(shown, colours, kind) + _layers(shown, colours, kind)
            + _time_use(shown, kind))
    return document("eGRAP: " + ", ".join(c.name for c in shown), f"<style>{STYLE}</style>{body}")


def _table(shown: Sequence[Compared], colours: dict[str, str], links: bool) -> str:
    """A row a run: what it was, how it ended and its figures, and where they were read from."""
    rows = "".join(
        f"<tr class='run' data-run='{escape(c.name)}'><td><span style='color:{colours[c.name]}'>&#9632;</span> "
        + (f"<a href='/run/{escape(c.name)}'>{escape(c.name)}</a>" if links else escape(c.name))
        + f"</td><td>{escape(c.pack)}</td><td>{escape(c.device)}</td><td>{c.seed}</td><td>{escape(c.executor)}</td>"
        f"<td>{escape(c.state)}</td><td class='makespan'>{minutes(c.makespan_s)}</td>"
        f"<td>{escape(c.screws)}</td><td>{c.recoveries}</td><td>{_source(c)}</td></tr>" for c in shown)
    return ("<table><tr><th>run</th><th>pack</th><th>device</th><th>seed</th><th>executor</th><th>result</th>"
            f"<th>makespan (min)</th><th>screws</th><th>recoveries</th><th>read from</th></tr>{rows}</table>")


def _source(c: Compared) -> str:
    """Where a run's figures come from, and what that means for them."""
    kind = "simulated" if c.simulated else "measured"
    if not c.from_journal:
        return f"its report ({kind})"
    return (f"<b class='from-journal' title='its last session wrote no report: the figures are as far as its "
            f"journal got'>its journal, no report</b> ({kind})")


def _makespans(shown: Sequence[Compared], colours: dict[str, str], kind: str) -> str:
    rows = [(_label(c), False, [(c.makespan_s or 0.0, colours[c.name], f"{c.name}: {minutes(c.makespan_s)} min",
                          "makespan")]) for c in shown]
    return f"<h2>Makespans ({kind})</h2>" + _chart(rows)


def _layers(shown: Sequence[Compared], colours: dict[str, str], kind: str) -> str:
    """A group a layer, in it a bar a run: the layers' times side by side."""
    layers = list(dict.fromkeys(layer for c in shown for layer in c.layers_s))
    rows: list[Row] = []
    for layer in layers:
        rows.append((layer, True, []))
        rows += [(_label(c), False, [(c.layers_s[layer], colours[c.name],
                                      f"{c.name}, {layer}: {c.layers_s[layer]:.1f} s", "layer")])
                 if layer in c.layers_s else (f"{_label(c)}: not reached", False, []) for c in shown]
    return f"<h2>Layer times ({kind})</h2>" + (_chart(rows) if layers else "<p class='muted'>No layer times.</p>")


def _time_use(shown: Sequence[Compared], kind: str) -> str:
    """A bar a run's arm, cut by what its time went to (``engine.audit.time_use``'s kinds)."""
    rows: list[Row] = []
    used: set[str] = set()
    for c in shown:
        if not c.time_use_s:
            rows.append((_label(c) + ": its report has no time use", False, []))
        for arm, kinds in c.time_use_s.items():
            used |= {kind for kind, seconds in kinds.items() if seconds > 0}
            rows.append((f"{_label(c)}: {arm}", False,
                         [(seconds, KIND_COLOURS.get(kind, "#999999"),
                           f"{c.name}, {arm}: {kind.replace('_', ' ')} {seconds:.1f} s", "use")
                          for kind, seconds in kinds.items() if seconds > 0]))
    key = "".join(f"<span><span style='color:{KIND_COLOURS[kind]}'>&#9632;</span> {kind.replace('_', ' ')}</span>"
                  for kind in KINDS if kind in used)
    return (f"<h2>Each arm's time, over the layers ({kind})</h2>"
            f"<p class='key muted'>{key}</p>{_chart(rows)}")


Segment = tuple[float, str, str, str]  # seconds, colour, hover text, class
Row = tuple[str, bool, list[Segment]]   # label, in bold (a group's head), segments one after the other


def _chart(rows: Sequence[Row]) -> str:
    """Horizontal bars, a row each, on one time scale (a tick a minute, or every few), each
    segment with its hover text; a row's total is written after its bar."""
    end = max((sum(s[0] for s in segments) for _, _, segments in rows), default=0.0) or 1.0
    per_s = CHART_PX / end
    label_px = max((len(label) for label, _, _ in rows), default=0) * CHAR_PX + 10
    height = len(rows) * (BAR_PX + GAP_PX) + 20
    width = label_px + CHART_PX + 70
    out = [f"<svg class='chart' xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' "
           f"viewBox='0 0 {width} {height}'>"]
    for n, (label, bold, segments) in enumerate(rows):
        y = n * (BAR_PX + GAP_PX)
        weight = "bold" if bold else "normal"
        out.append(f"<text x='4' y='{y + BAR_PX - 4}' font-size='12' font-weight='{weight}'>{escape(label)}</text>")
        at = 0.0
        for seconds, colour, tip, kind in segments:
            out.append(f"<rect class='{kind}' x='{label_px + at * per_s:.1f}' y='{y}' "
                       f"width='{max(0.5, seconds * per_s):.1f}' height='{BAR_PX}' fill='{colour}'>"
                       f"<title>{escape(tip)}</title></rect>")
            at += seconds
        if segments:
            out.append(f"<text x='{label_px + at * per_s + 4:.1f}' y='{y + BAR_PX - 4}' font-size='11' "
                       f"fill='#555'>{minutes(at)} min</text>")
    step = 60 * next(m for m in (1, 2, 5, 10, 15, 30, 60, 120, 240, 480, 10**9) if end / (60 * m) <= 10)
    for t in range(0, int(end) + 1, step):
        out.append(f"<text x='{label_px + t * per_s:.0f}' y='{height - 4}' font-size='10' fill='#777'>"
                   f"{t // 60} min</text>")
    return "".join(out) + "</svg>"


def _label(c: Compared) -> str:
    return c.name + (" (journal)" if c.from_journal else "")
