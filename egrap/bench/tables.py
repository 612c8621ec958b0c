"""The bench's tables from its trials' figures: the analogues of the paper's Tables 1, 3, 4 and 5,
the safety count and the schedule quality, as one JSON-ready dict and as Markdown. Every figure is
simulated; the paper's (real drives) stand beside them.
"""
from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

from egrap.bench import paper
from egrap.bench.detection import scored
from egrap.bench.spec import DETECTION, RUN_CONDITIONS, BenchSpec, fault_rates
from egrap.perception.metrics import score
from engine.audit.time_use import KINDS
from engine.pack.loader import load_pack

Result = dict[str, Any]


def _clean(x: float) -> float | None:
    return None if isinstance(x, float) and math.isnan(x) else round(x, 4)


def _mean_std(values: Sequence[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "mean": None, "std": None}
    return {"n": len(values), "mean": round(statistics.fmean(values), 4),
            "std": round(statistics.stdev(values), 4) if len(values) > 1 else 0.0}


def _share(part: int, whole: int) -> float | None:
    return round(100.0 * part / whole, 2) if whole else None


def trial_rows(spec: BenchSpec, results: Iterable[Result]) -> list[dict[str, Any]]:
    """One row per trial (family order, then index), each condition's figures under ``runs``."""
    rows: dict[tuple[int, int], dict[str, Any]] = {}
    for r in results:
        job = r["job"]
        key = (spec.families.index(job["family"]), job["index"])
        row = rows.setdefault(key, {"trial": job["trial"], "family": job["family"], "index": job["index"],
                                    "seed": job["seed"], "runs": {}, "wall_s": {}, "cpu_s": {}})
        figures = dict(r["figures"])
        if job["condition"] == DETECTION:
            images = figures.pop("images")
            m = score(scored(images), figures["classes"])
            figures = {"detector": figures["detector"], "oracle": figures["oracle"], "images": m.images,
                       "instances": m.instances, "precision": _clean(m.precision), "recall": _clean(m.recall),
                       "map50": _clean(m.map50), "localisation_px": _clean(m.localisation_px), "_images": images,
                       "_classes": figures["classes"]}
        row["runs"][job["condition"]] = figures
        row["wall_s"][job["condition"]] = round(r["wall_s"], 2)
        row["cpu_s"][job["condition"]] = round(r["cpu_s"], 2)
    order = [*RUN_CONDITIONS, DETECTION]
    for row in rows.values():
        row["runs"] = {c: row["runs"][c] for c in order if c in row["runs"]}
    return [rows[k] for k in sorted(rows)]


def _runs(rows: list[dict[str, Any]], family: str | None, condition: str) -> list[dict[str, Any]]:
    return [r["runs"][condition] for r in rows if (family is None or r["family"] == family) and condition in r["runs"]]


def detection_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for family in (*spec.families, None):
        runs = _runs(rows, family, DETECTION)
        if not runs:
            continue
        m = score([s for run in runs for s in scored(run["_images"])], runs[0]["_classes"])
        table[family or "all"] = {"detector": runs[0]["detector"], "oracle": runs[0]["oracle"], "images": m.images,
                                  "instances": m.instances, "precision": _clean(m.precision),
                                  "recall": _clean(m.recall), "map50": _clean(m.map50),
                                  "localisation_px": _clean(m.localisation_px),
                                  "paper": dict(zip(("precision", "recall", "map50", "localisation_px"),
                                                    paper.DETECTION[family], strict=True))
                                  if family in paper.DETECTION else None}
    return table


def layer_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    layers = [layer.name for layer in load_pack(spec.pack).layers]
    table: dict[str, Any] = {}
    for family in spec.families:
        done = [r for r in _runs(rows, family, "recovery") if r["complete"]]
        entry: dict[str, Any] = {layer: _mean_std([r["layers_s"][layer] / 60 for r in done if layer in r["layers_s"]])
                 for layer in layers}
        entry["total"] = _mean_std([r["makespan_s"] / 60 for r in done])
        entry["paper"] = paper.LAYER_MIN.get(family)
        table[family] = entry
    return table


def time_use_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Where each layer's time went per arm (``engine.audit.time_use``'s kinds), mean minutes over
    the completed ``recovery`` runs of each family: family -> layer -> arm -> kind -> minutes."""
    layers = [layer.name for layer in load_pack(spec.pack).layers]
    table: dict[str, Any] = {}
    for family in spec.families:
        done = [r["time_use_s"] for r in _runs(rows, family, "recovery") if r["complete"] and r.get("time_use_s")]
        entry: dict[str, Any] = {}
        for layer in layers:
            arms = dict.fromkeys(arm for use in done for arm in use.get(layer, {}))
            entry[layer] = {arm: {kind: round(sum(use[layer][arm].get(kind, 0.0) for use in done
                                                  if arm in use.get(layer, {})) / 60 / len(done), 3)
                                  for kind in KINDS} for arm in arms}
        table[family] = {"runs": len(done), "layers": {k: v for k, v in entry.items() if v}}
    return table


def scan_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per family, over the completed ``recovery`` runs: the seconds their scans held the cell and the
    micro-camera frames a screw's fine alignment took (mean and std over the runs; a run's frames a
    screw is its total over the screws it aligned)."""
    table: dict[str, Any] = {}
    for family in spec.families:
        done = [r for r in _runs(rows, family, "recovery") if r["complete"] and r.get("scan_s") is not None]
        frames = [sum(r["align_frames"].values()) / len(r["align_frames"]) for r in done if r.get("align_frames")]
        table[family] = {"scan_s": _mean_std([r["scan_s"] for r in done]), "frames_a_screw": _mean_std(frames)}
    return table


def l1_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    first = load_pack(spec.pack).layers[0].name
    table: dict[str, Any] = {}
    for family in spec.families:
        entry: dict[str, Any] = {}
        for name, condition in (("coarse_only", "coarse_only"), ("fine", "recovery")):
            runs = _runs(rows, family, condition)
            if not runs:
                continue
            screws = sum(r["l1_screws"] for r in runs)
            entry[name] = {"runs": len(runs), "screws": screws,
                           "first_try_pct": _share(sum(r["l1_first_try"] for r in runs), screws),
                           "in_run_pct": _share(sum(r["l1_cleared"] for r in runs), screws),
                           "time_min": _mean_std([r["layers_s"].get(first, 0.0) / 60 for r in runs])}
        coarse, fine = paper.L1_COARSE_FINE.get(family, (None, None))
        entry["paper"] = {"coarse_only": {"clearance_pct": coarse[0], "time_min": coarse[1]},
                          "fine": {"clearance_pct": fine[0], "time_min": fine[1]}} if coarse and fine else None
        table[family] = entry
    return table


def completion_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for family in (*spec.families, None):
        entry: dict[str, Any] = {}
        for condition in ("no_recovery", "recovery"):
            runs = _runs(rows, family, condition)
            ok = sum(r["complete"] for r in runs)
            entry[condition] = {"trials": len(runs), "successes": ok, "rate_pct": _share(ok, len(runs))}
        known = [paper.COMPLETION[f] for f in (spec.families if family is None else [family]) if f in paper.COMPLETION]
        trials, ok = sum(t for t, _ in known), sum(s for _, s in known)
        entry["paper"] = {"trials": trials, "successes": ok, "rate_pct": _share(ok, trials)} if known else None
        table[family or "overall"] = entry
    return table


def failures(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every teardown that did not complete: the trial, the condition, why, the faults that struck."""
    out = []
    for row in rows:
        for condition, run in row["runs"].items():
            if condition in ("recovery", "no_recovery") and not run["complete"]:
                out.append({"trial": row["trial"], "condition": condition, "result": run["result"],
                            "blocked": run["blocked"], "faults_struck": run["faults_struck"]})
    return out


def safety_table(rows: list[dict[str, Any]]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for condition in RUN_CONDITIONS:
        runs = _runs(rows, None, condition)
        if not runs:
            continue
        violations: Counter[str] = Counter()
        for r in runs:
            violations.update(r["safety"]["violations"])
        table[condition] = {"runs": len(runs), "passed": sum(r["safety"]["passed"] for r in runs),
                            "checks": sum(r["safety"]["checks"] for r in runs), "violations": dict(violations),
                            "lifts_stopped_by_guard": sum(r["safety"]["lifts_stopped_by_guard"] for r in runs),
                            "unsafe_lifts": sum(r["safety"]["unsafe_lifts"] for r in runs),
                            "collisions": sum(r["safety"]["collisions"] for r in runs)}
    return table


def quality_table(spec: BenchSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    table: dict[str, Any] = {}
    for family in spec.families:
        done = [r["quality"] for r in _runs(rows, family, "recovery") if r["complete"]]
        arms = sorted({arm for q in done for arm in q["use"]})
        table[family] = {"runs": len(done), "ratio": _mean_std([q["ratio"] for q in done]),
                         "ratio_max": max((q["ratio"] for q in done), default=None),
                         "use": {arm: _mean_std([q["use"][arm] for q in done]) for arm in arms},
                         "speedup": _mean_std([q["speedup"] for q in done])}
    return table


def faults_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    table: dict[str, dict[str, int]] = {}
    for condition in RUN_CONDITIONS:
        counts: Counter[str] = Counter()
        for r in _runs(rows, None, condition):
            counts.update(dict(r["faults_struck"]))
        if _runs(rows, None, condition):
            table[condition] = dict(sorted(counts.items()))
    return table


def fallbacks_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per condition with runs: how often each fallback took over over all its runs (template -> times)
    and in how many runs any did (a run from before fallbacks has none on record)."""
    table: dict[str, dict[str, Any]] = {}
    for condition in RUN_CONDITIONS:
        runs = _runs(rows, None, condition)
        counts: Counter[str] = Counter()
        for r in runs:
            counts.update(r.get("fallbacks", {}))
        if runs:
            table[condition] = {"used": dict(sorted(counts.items())), "runs": len(runs),
                                "runs_using": sum(1 for r in runs if r.get("fallbacks"))}
    return table


def bench_data(spec: BenchSpec, results: Iterable[Result], wall_s: float) -> dict[str, Any]:
    """The whole bench as one JSON-ready dict (per-trial figures without the detection images)."""
    rows = trial_rows(spec, results)
    scanners = sorted({run["scanner"] for row in rows for c, run in row["runs"].items() if c != DETECTION})
    aligned = [run["fine_alignment"] for row in rows for c, run in row["runs"].items()
               if c not in (DETECTION, "coarse_only")]
    tables = {"detection": detection_table(spec, rows), "layer_times_min": layer_table(spec, rows),
              "time_use_min": time_use_table(spec, rows), "scans": scan_table(spec, rows),
              "l1_coarse_vs_fine": l1_table(spec, rows), "completion": completion_table(spec, rows),
              "failures": failures(rows), "safety": safety_table(rows), "schedule_quality": quality_table(spec, rows),
              "faults_struck": faults_table(rows), "fallbacks": fallbacks_table(rows)}
    for row in rows:
        detection = row["runs"].get(DETECTION)
        if detection:
            detection.pop("_images")
            detection.pop("_classes")
    return {"simulated": True, "spec": spec.as_dict(), "fault_rates": fault_rates(spec),
            "run_scanner": "; ".join(scanners), "run_alignment": "; ".join(sorted({a for a in aligned if a})) or "none",
            "tables": tables, "trials": rows, "wall_s": round(wall_s, 1),
            "cpu_s": round(sum(sum(row["cpu_s"].values()) for row in rows), 1)}


def without_wall_times(data: Any) -> Any:
    """``data`` less every ``wall_s`` and ``cpu_s`` entry (measured, not simulated): what two benches
    of the same seeds must agree on."""
    if isinstance(data, dict):
        return {k: without_wall_times(v) for k, v in data.items() if k not in ("wall_s", "cpu_s")}
    if isinstance(data, list):
        return [without_wall_times(v) for v in data]
    return data
