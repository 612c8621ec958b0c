"""The HTML of ``egrap view``: the list of runs, a run's page and its live body, and one run as a
self-contained file. Everything is drawn here, server-side: the Gantt chart is inline SVG (hover
an action for its details and outcome; the page's buttons zoom it), the layer graphs the run's end
drew are embedded as PNG data, and the page loads nothing from anywhere else."""
from __future__ import annotations

import base64
import json
from collections.abc import Iterable, Sequence
from html import escape

from egrap.view.frames import ENLARGE_SCRIPT, FRAMES_STYLE, Source, embedded, frames_section, served
from egrap.view.model import BLOCKED, REMOVED, WAITING, WORKING, Part, RunView
from engine.actions.roles import Role
from engine.records import Interval

ROW_PX, LABEL_PX, PX_PER_S = 28, 110, 2.0
ROLE_COLOURS = {Role.OPERATE: "#4477aa", Role.TAKE_HOLD: "#66ccee", Role.HOLDING: "#99ddff",
                Role.LET_GO: "#66ccee", Role.REORIENT: "#aa3377", Role.TOOL_CHANGE: "#ccbb44",
                Role.RETREAT: "#bbbbbb", Role.TRANSIT: "#dddddd"}
FAILED_COLOUR = "#ee6677"
STATE_COLOURS = {REMOVED: "#228833", WORKING: "#ccbb44", WAITING: "#bbbbbb", BLOCKED: "#ee6677"}

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; } td, th { padding: 0.2em 0.6em; border-bottom: 1px solid #ddd; text-align: left; }
.gantt { overflow-x: auto; border: 1px solid #ccc; } .parts span { display: inline-block; margin: 2px;
padding: 2px 6px; border-radius: 3px; color: #fff; font-size: 12px; } .muted { color: #777; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; } img { max-width: 100%; }
""" + FRAMES_STYLE

ZOOM_SCRIPT = """
function zoom(f) { const svg = document.querySelector('.gantt svg'); if (!svg) return;
  svg.setAttribute('width', Math.max(200, svg.getAttribute('width') * f)); }
"""

LIVE_SCRIPT = """
const events = new EventSource(location.pathname + '/events');
events.onmessage = async () => {
  const reply = await fetch(location.pathname + '/body');
  document.getElementById('body').innerHTML = await reply.text();
};
"""


def runs_page(runs: Sequence[RunView], unread: Sequence[str], where: str) -> str:
    """The list of runs: device, family, seed, result, makespan, screws, recoveries, date; a box a
    run to pick those the Compare button shows side by side."""
    rows = "".join(
        f"<tr><td><input type='checkbox' name='run' value='{escape(r.name)}' aria-label='compare {escape(r.name)}'>"
        f"</td><td><a href='/run/{escape(r.name)}'>{escape(r.name)}</a></td><td>{escape(r.config['pack'])}</td>"
        f"<td>{escape(str(r.config['device']))}</td><td>{r.config['seed']}</td><td>{escape(r.state)}</td>"
        f"<td>{minutes(r.report.get('makespan_s'))}</td><td>{escape(str(r.report.get('screws_cleared', '')))}</td>"
        f"<td>{len(r.report.get('recoveries') or [])}</td><td>{escape(r.updated)}</td></tr>" for r in runs)
    problems = "".join(f"<li>{escape(line)}</li>" for line in unread)
    body = (f"<h1>Runs in {escape(where)}</h1><form action='/compare' method='get'><table><tr><th></th><th>run</th>"
            f"<th>pack</th><th>device</th><th>seed</th><th>result</th><th>makespan (min)</th><th>screws</th>"
            f"<th>recoveries</th><th>last record</th></tr>{rows}</table>"
            f"<p><button type='submit'>Compare the runs ticked</button></p></form>"
            + (f"<h2>Not read</h2><ul>{problems}</ul>" if problems else "")
            + ("" if runs else "<p class='muted'>No run folders here.</p>"))
    return document("eGRAP runs", body)


def run_page(run: RunView, live: bool) -> str:
    """A run's page; ``live`` adds the script that redraws its body as its journal grows."""
    return document(f"eGRAP run {run.name}", f"<div id='body'>{run_body(run)}</div>",
                    ZOOM_SCRIPT + ENLARGE_SCRIPT + (LIVE_SCRIPT if live else ""))


def export_page(run: RunView) -> str:
    """One run as one file to attach to a report: the run's page, its drawings and a bounded subset
    of its camera frames inside it."""
    return document(f"eGRAP run {run.name}", run_body(run, embedded(run.folder, run.frames)),
                    ZOOM_SCRIPT + ENLARGE_SCRIPT)


def run_body(run: RunView, frames: Source | None = None) -> str:
    """What a run's page shows: the summary, the arms now, the Gantt chart, the parts per layer,
    the camera frames (``frames``: where their images come from; None: served), the events, the
    audit, the drawings and the report."""
    config, report = run.config, run.report
    kind = "simulated" if report.get("simulated") else "measured"
    head = (f"<h1>{escape(config['pack'])}: {escape(str(config['device']))}, seed {config['seed']}</h1>"
            f"<p><b>{escape(run.state)}</b>{' (running: ' + escape(run.running) + ')' if run.running else ''}"
            f" &middot; executor {escape(config['executor'])} &middot; makespan "
            f"{minutes(report.get('makespan_s'))} min ({kind}) &middot; {run.records} journal records"
            f" &middot; <span class='muted'>{escape(str(report.get('scanner', '')))}</span></p>")
    now = "".join(f"<li>{escape(arm)}: {escape(action)}</li>" for arm, action in sorted(run.in_flight.items()))
    arms = f"<h2>Now</h2><ul>{now}</ul>" if now else ""
    gantt = (f"<h2>Timeline ({kind})</h2><p><button onclick='zoom(1.5)'>zoom in</button> "
             f"<button onclick='zoom(1/1.5)'>zoom out</button></p><div class='gantt'>"
             f"{gantt_svg(run.arms, run.intervals)}</div>")
    violations = report.get("audit_violations") or []
    audit = (f"<h2>Audit</h2><p>{escape(str(report.get('audit', 'not run yet')))}</p>"
             + (f"<ul>{''.join(f'<li>{escape(str(v))}</li>' for v in violations)}</ul>" if violations else ""))
    events = "".join(f"<tr><td>{escape(e.kind)}</td><td>{escape(e.text)}</td></tr>" for e in run.events)
    drawings = "".join(f"<h3>{escape(path.name)}</h3><img alt='{escape(path.name)}' src='data:image/png;base64,"
                       f"{base64.b64encode(path.read_bytes()).decode()}'>" for path in run.figures)
    shots = frames_section(run.folder, run.frames, str(config["scanner"]), frames or served(run.name))
    return (head + arms + gantt + f"<h2>Parts</h2>{parts_by_layer(run.parts)}" + shots + audit
            + (f"<h2>Events</h2><table>{events}</table>" if events else "")
            + (f"<h2>Drawings</h2>{drawings}" if drawings else "")
            + f"<h2>Report</h2><pre>{escape(json.dumps(report, indent=2))}</pre>")


def gantt_svg(arms: Sequence[str], intervals: Iterable[Interval]) -> str:
    """The arms' time as SVG: a row an arm, a bar an interval coloured by its role (red: failed),
    each with a title that a hover shows (action, part, times, outcome)."""
    intervals = list(intervals)
    end = max((i.end for i in intervals), default=0.0)
    width = LABEL_PX + max(200.0, end * PX_PER_S) + 10
    height = ROW_PX * max(1, len(arms)) + 20
    out = [f"<svg xmlns='http://www.w3.org/2000/svg' width='{width:.0f}' height='{height}' "
           f"viewBox='0 0 {width:.0f} {height}' preserveAspectRatio='none'>"]
    rows = {arm: n for n, arm in enumerate(arms)}
    for arm, n in rows.items():
        out.append(f"<text x='4' y='{n * ROW_PX + 18}' font-size='12'>{escape(arm)}</text>")
    for i in intervals:
        row = rows.get(i.arm)
        if row is None:
            continue
        colour = ROLE_COLOURS.get(i.role, "#999999") if i.outcome == "success" else FAILED_COLOUR
        tip = (f"{i.action} ({i.role.value}) on {i.arm}: {i.start:.1f}-{i.end:.1f} s, {i.outcome}"
               + (f", try {i.attempt + 1}" if i.attempt else ""))
        out.append(f"<rect class='action' x='{LABEL_PX + i.start * PX_PER_S:.1f}' y='{row * ROW_PX + 4}' "
                   f"width='{max(1.0, (i.end - i.start) * PX_PER_S):.1f}' height='{ROW_PX - 8}' "
                   f"fill='{colour}'><title>{escape(tip)}</title></rect>")
    for t in range(0, int(end) + 1, 60):
        x = LABEL_PX + t * PX_PER_S
        out.append(f"<text x='{x:.0f}' y='{height - 4}' font-size='10' fill='#777'>{t // 60} min</text>")
    return "".join(out) + "</svg>"


def parts_by_layer(parts: Sequence[Part]) -> str:
    """Each layer's parts, each coloured by its state (removed, working, waiting, blocked)."""
    layers: dict[str, list[Part]] = {}
    for part in parts:
        layers.setdefault(part.layer, []).append(part)
    key = " ".join(f"<span style='background:{c}'>{s}</span>" for s, c in STATE_COLOURS.items())
    rows = "".join(f"<p><b>{escape(layer)}</b> " + "".join(
        f"<span class='part {p.state}' title='{escape(p.label)}: {p.state}' "
        f"style='background:{STATE_COLOURS[p.state]}'>{escape(p.id)}</span>" for p in members) + "</p>"
        for layer, members in sorted(layers.items()))
    return f"<div class='parts'><p class='muted'>{key}</p>{rows}</div>"


def minutes(seconds: object) -> str:
    """Seconds as minutes with one decimal, ``-`` where there is no figure."""
    return f"{float(seconds) / 60:.1f}" if isinstance(seconds, int | float) else "-"


def document(title: str, body: str, script: str = "") -> str:
    """A whole page: ``body`` under the view's style, ``script`` inline; nothing loaded from elsewhere."""
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{escape(title)}</title>"
            f"<style>{STYLE}</style></head><body>{body}"
            + (f"<script>{script}</script>" if script else "") + "</body></html>")
