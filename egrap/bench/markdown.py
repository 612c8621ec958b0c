"""``bench.md``: the bench's tables in Markdown, each labelled simulated, the paper's beside them."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from engine.audit.time_use import KINDS


def _f(value: Any, digits: int = 1) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _ms(entry: dict[str, Any] | None, digits: int = 1) -> str:
    if not entry or entry.get("mean") is None:
        return "n/a"
    return f"{entry['mean']:.{digits}f} ± {entry['std']:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |",
            *("| " + " | ".join(r) + " |" for r in rows), ""]


def bench_markdown(data: dict[str, Any]) -> str:
    spec, t = data["spec"], data["tables"]
    rates = ", ".join(f"{k}={v:g}" for k, v in data["fault_rates"].items()) or "none"
    out = ["# eGRAP bench (simulated)", "",
           f"Every figure below comes from the simulation (executor `{spec['executor']}`, cell `{spec['cell']}`, "
           f"pack `{spec['pack']}`) and is **simulated**; the paper's columns are its real-cell figures. "
           f"{spec['trials']} trial(s) per family, bench seed {spec['seed']} (each trial's seed derived from it). "
           f"The teardowns perceive through: {data['run_scanner']}; their fine alignment (the `recovery` and "
           f"`no_recovery` runs): {data['run_alignment']}.", "",
           f"Fault rates injected (per occasion, see docs/bench.md): {rates}.", "",
           "Conditions of each trial (one seed): `recovery` (faults, recovery on), `no_recovery` (the same faults, "
           "no retries and no re-scan recoveries), `coarse_only` (the same faults, recovery on, no fine alignment).",
           ""]
    if t["detection"]:
        any_row = next(iter(t["detection"].values()))
        label = any_row["detector"] + (" (ORACLE: the sim's ground truth)" if any_row["oracle"] else "")
        out += [f"## Table 1 analogue: detection per family (simulated images, {label})", "",
                f"{spec['views']} view(s) per layer of each trial's device and seed, every earlier layer taken out; "
                "truth: the visible parts still in the device. The teardown runs did not use this detector: "
                "they used the scanner named above.", ""]
        rows = []
        for family, m in t["detection"].items():
            p = m["paper"]
            rows.append([family, str(m["images"]), str(m["instances"]), _f(m["precision"], 3), _f(m["recall"], 3),
                         _f(m["map50"], 3), _f(m["localisation_px"], 2),
                         " / ".join(_f(p[k], 2 if k != "localisation_px" else 1)
                                    for k in ("precision", "recall", "map50", "localisation_px")) if p else "n/a"])
        out += _table(["family", "images", "instances", "precision", "recall", "mAP@0.5", "loc. error (px)",
                       "paper P / R / mAP / px"], rows)
    layers = [k for k in next(iter(t["layer_times_min"].values())) if k not in ("total", "paper")]
    out += ["## Table 3 analogue: layer times (simulated minutes, mean ± std over the completed `recovery` runs)", ""]
    rows = []
    for family, e in t["layer_times_min"].items():
        p = e["paper"] or {}
        rows.append([family, str(e["total"]["n"]), *(_ms(e[layer]) for layer in layers), _ms(e["total"]),
                     " / ".join(_f(p.get(k)) for k in (*layers, "total"))])
    out += _table(["family", "runs", *layers, "makespan", f"paper {' / '.join(layers)} / total"], rows)
    out += _time_use(t["time_use_min"])
    out += _scans(t.get("scans", {}))
    out += ["## Table 4 analogue: L1 coarse only vs fine alignment (simulated)", "",
            "Clearance: the share of the first layer's screws cleared **on the first try** (first unscrew "
            "succeeded, screw never re-opened), the paper's \"removes roughly three of seven screws\"; "
            "in brackets, the share cleared within the run (retries and recoveries included). Time: the first "
            "layer's span, mean minutes.", ""]
    rows = []
    for family, e in t["l1_coarse_vs_fine"].items():
        p = e["paper"]
        cells = []
        for name in ("coarse_only", "fine"):
            c = e.get(name)
            cells += [f"{_f(c['first_try_pct'])} ({_f(c['in_run_pct'])})", _ms(c["time_min"])] if c else ["n/a"] * 2
        paper_cells = [f"{_f(p[n]['clearance_pct'])} / {_f(p[n]['time_min'])}" for n in ("coarse_only", "fine")] \
            if p else ["n/a", "n/a"]
        rows.append([family, *cells, *paper_cells])
    out += _table(["family", "coarse: clearance % (in run)", "coarse: time (min)", "fine: clearance % (in run)",
                   "fine: time (min)", "paper coarse % / min", "paper fine % / min"], rows)
    out += ["## Table 5 analogue: full teardown completion (simulated, faults injected)", ""]
    rows = []
    for family, e in t["completion"].items():
        n, r, p = e["no_recovery"], e["recovery"], e["paper"]
        rows.append([family, str(r["trials"]), f"{n['successes']} ({_f(n['rate_pct'])} %)",
                     f"{r['successes']} ({_f(r['rate_pct'])} %)",
                     f"{p['successes']} of {p['trials']} ({_f(p['rate_pct'])} %)" if p else "n/a"])
    out += _table(["family", "trials", "complete, recovery off", "complete, recovery on", "paper"], rows)
    if t["failures"]:
        out += ["Runs that did not complete:", ""]
        out += [f"- {f['trial']} `{f['condition']}` ({f['result']}): "
                + ("; ".join(f"{k}: {v}" for k, v in f["blocked"].items()) or "no part blocked")
                + (f"; faults struck: {', '.join(f'{k} x{n}' for k, n in f['faults_struck'])}"
                   if f["faults_struck"] else "") for f in t["failures"]]
        out.append("")
    out += ["## Safety: every run's record audited by the bench (simulated)", "",
            "The independent audit re-run on each journal's timeline against every part its scans saw (precedence, "
            "one action per arm, holds, sides, tools, arm workspaces: no collision), and once more on the sim's "
            "truth, where an unscrew that left its screw in (`screw_not_out`) removed nothing: a lift tried while "
            "such a screw held its part is *stopped by the guard* when it failed, *unsafe* when it went through.",
            ""]
    rows = [[c, str(s["runs"]), str(s["passed"]), str(s["checks"]),
             ", ".join(f"{k}: {v}" for k, v in s["violations"].items()) or "0", str(s["lifts_stopped_by_guard"]),
             str(s["unsafe_lifts"]), str(s["collisions"])] for c, s in t["safety"].items()]
    out += _table(["condition", "runs", "passed", "checks", "violations", "lifts stopped by the guard",
                   "unsafe lifts", "collisions (sim stopped)"], rows)
    out += ["## Schedule quality (simulated; the paper does not report it)", "",
            "Over the completed `recovery` runs: makespan over the lower bound that holds for every valid order "
            "of the run's actions (engine/audit/quality.py), each arm's share of the makespan at work, and the "
            "speed-up over one arm doing the same work alone.", ""]
    rows = []
    for family, q in t["schedule_quality"].items():
        rows.append([family, str(q["runs"]), _ms(q["ratio"], 3), _f(q["ratio_max"], 3),
                     ", ".join(f"{arm} {_ms(u, 2)}" for arm, u in q["use"].items()) or "n/a", _ms(q["speedup"], 2)])
    out += _table(["family", "runs", "makespan / bound", "worst", "use", "speed-up"], rows)
    out += ["## Faults that struck (simulated)", ""]
    out += _table(["condition", "faults"], [[c, ", ".join(f"{k} x{n}" for k, n in f.items()) or "none"]
                                            for c, f in t["faults_struck"].items()])
    out += ["## Fallbacks that took over (simulated)", "",
            "How often each template a pack names as a fallback took over from a failed action (pack format 3 "
            "`fallbacks`), over all the runs of a condition, and in how many runs any did.", ""]
    out += _table(["condition", "fallbacks", "runs using one"],
                  [[c, ", ".join(f"{k} x{n}" for k, n in f["used"].items()) or "none",
                    f"{f['runs_using']} of {f['runs']}"] for c, f in t.get("fallbacks", {}).items()])
    out += [f"Wall time of the bench (measured): {data['wall_s'] / 60:.1f} min for {len(data['trials'])} trials; "
            f"the jobs' own CPU time: {data['cpu_s'] / 60:.1f} min.", ""]
    return "\n".join(out)


def _scans(table: dict[str, Any]) -> list[str]:
    """The scans' time a teardown and the fine alignment's frames a screw, a row per family."""
    rows = [[family, _ms(e["scan_s"]), _ms(e["frames_a_screw"], 2)] for family, e in table.items()
            if e["scan_s"]["n"]]
    if not rows:
        return []
    return ["## Scans and fine-alignment frames (simulated, mean ± std over the completed `recovery` runs)", "",
            "Scan time: the seconds a teardown's scans held the cell (`report.json`'s `scan_s`); frames: the "
            "micro-camera frames a screw's fine alignment took (`align_frames`; none where it took none).", "",
            *_table(["family", "scan time (s)", "frames a screw"], rows)]


def _time_use(table: dict[str, Any]) -> list[str]:
    """Where each layer's time went per arm: a row per family, layer and arm, a column per kind
    that some row spent time on (``engine.audit.time_use``)."""
    rows = [(family, str(e["runs"]), layer, arm, kinds) for family, e in table.items()
            for layer, arms in e["layers"].items() for arm, kinds in arms.items()]
    columns = [k for k in KINDS if any(kinds[k] > 0 for *_, kinds in rows)]
    if not rows:
        return []
    out = ["## Where each layer's time goes (simulated minutes per arm, mean over the completed `recovery` runs)",
           "", "Each arm's layer time cut by what it did, from the runs' step times and scans (`engine/audit/"
           "time_use.py`): each row adds up to the layer's time. Waiting: the arm had nothing to do while the "
           "other worked; idle: neither arm worked.", ""]
    out += _table(["family", "runs", "layer", "arm", *(k.replace("_", " ") for k in columns)],
                  [[family, n, layer, arm, *(_f(kinds[k], 2) for k in columns)]
                   for family, n, layer, arm, kinds in rows])
    return out
