"""``egrap bench``: the tables come from the trials' own records, a bench repeats exactly (any
worker count, the process pool or Ray), the recovery switch, the bench's safety check, refusals.

The benches here use the kinematic executor (no physics: a teardown in well under a second of
work) with faults high enough that recovery matters; the sim is exercised by two short jobs.
"""
from __future__ import annotations

import io
import json
import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from egrap.bench.pool import LOCAL_RAY_STARTS, start_local_ray
from egrap.bench.progress import BenchProgress
from egrap.bench.run import run_bench
from egrap.bench.run_figures import safety_check
from egrap.bench.spec import BenchSpec, Job, jobs, make_spec, trial_seed
from egrap.bench.tables import without_wall_times
from egrap.bench.trial import run_job
from egrap.cli import main
from engine.cell.loader import load_cell
from engine.loop.journal import read_journal
from engine.pack.loader import load_pack
from engine.scene.model import Scene
from engine.scene.sides import sides_in_order

FAULTS = ["failed_engagement=0.05", "lost_suction=0.05", "resistance_stop=0.05"]
PACK = load_pack("hdd_3_5")


def _spec() -> BenchSpec:
    return make_spec("hdd_3_5", ["seagate"], 2, 3, FAULTS, executor="kinematic")


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("bench") / "out"
    return out, run_bench(_spec(), out, workers=2)


def _runs(out: Path, condition: str) -> list[Path]:
    return sorted(p for p in (out / "runs").glob(f"*/{condition}") if p.is_dir())


def _layer_span(folder: Path, layer: str) -> float:
    """The layer's span read off timeline.json and the journal's scans alone."""
    seen = {}
    for line in (folder / "journal.jsonl").read_text().splitlines():
        record = json.loads(line)
        if record["kind"] == "seen":
            seen.update({p["id"]: p["label"] for p in record["parts"]})
    spans = [(i["start"], i["end"]) for i in json.loads((folder / "timeline.json").read_text())["intervals"]
             if i["part"] in seen and PACK.labels[seen[i["part"]]].layer == layer and i["role"] != "reorient"]
    return max(e for _, e in spans) - min(s for s, _ in spans)


@pytest.mark.slow
def test_the_tables_are_the_trials_own_figures(bench: tuple[Path, dict[str, Any]]) -> None:
    out, data = bench
    assert (out / "bench.md").read_text().startswith("# eGRAP bench (simulated)")
    assert json.loads((out / "bench.json").read_text()) == data
    reports = {p: json.loads((p / "report.json").read_text()) for p in _runs(out, "recovery")}
    assert len(reports) == 2
    done = [p for p, r in reports.items() if r["result"] == "complete" and r["audit"].startswith("passed")]
    table = data["tables"]["completion"]["seagate"]
    assert table["recovery"]["successes"] == len(done) and table["recovery"]["trials"] == 2
    no = [json.loads((p / "report.json").read_text()) for p in _runs(out, "no_recovery")]
    assert table["no_recovery"]["successes"] == sum(r["result"] == "complete" for r in no)
    l1 = data["tables"]["layer_times_min"]["seagate"]["L1"]
    assert l1["n"] == len(done) > 0
    assert l1["mean"] == pytest.approx(statistics.fmean(_layer_span(p, "L1") / 60 for p in done), abs=1e-3)
    assert "paper" in data["tables"]["layer_times_min"]["seagate"]
    scans = data["tables"]["scans"]["seagate"]  # the kinematic executor's oracle looks take no time, nor frames
    assert scans["scan_s"]["n"] == len(done) and scans["scan_s"]["mean"] == pytest.approx(
        statistics.fmean(reports[p]["scan_s"] for p in done), abs=1e-3)
    assert scans["frames_a_screw"]["n"] == 0


@pytest.mark.slow
def test_recovery_off_means_no_retry_and_no_rescan_recovery(bench: tuple[Path, dict[str, Any]]) -> None:
    out, data = bench
    completion = data["tables"]["completion"]["seagate"]
    assert completion["recovery"]["successes"] > completion["no_recovery"]["successes"]  # the switch matters
    for folder in _runs(out, "no_recovery"):
        state = read_journal(folder / "journal.jsonl")
        assert state.config["recovery"] is False
        assert all(i.attempt == 0 for i in state.intervals) and not state.recoveries
    blocked = [why for f in data["tables"]["failures"] if f["condition"] == "no_recovery"
               for why in f["blocked"].values()]
    assert blocked and all("on try 1 of" in why for why in blocked)
    for folder in _runs(out, "recovery"):
        assert read_journal(folder / "journal.jsonl").config["recovery"] is True


@pytest.mark.slow
def test_a_bench_repeats_exactly_whatever_the_worker_count(bench: tuple[Path, dict[str, Any]],
                                                           tmp_path: Path) -> None:
    _, data = bench
    again = run_bench(_spec(), tmp_path / "again", workers=1)
    assert without_wall_times(again) == without_wall_times(data)
    seeds = [t["seed"] for t in data["trials"]]
    assert seeds == [trial_seed(3, "seagate", 0), trial_seed(3, "seagate", 1)] and len(set(seeds)) == 2


@pytest.mark.slow
def test_ray_local_gives_the_process_pools_results(bench: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    pytest.importorskip("ray")
    _, data = bench
    on_ray = run_bench(_spec(), tmp_path / "ray", workers=2, ray="local")
    assert without_wall_times(on_ray) == without_wall_times(data)
    assert (tmp_path / "ray" / "runs" / data["trials"][0]["trial"] / "recovery" / "journal.jsonl").is_file()


class _SlowRay:
    """Stands in for the ray module: its first ``timeouts`` starts time out as Ray's node does on a
    loaded machine, or each start fails with ``error``."""

    def __init__(self, timeouts: int, error: str = "The current node timed out during startup."):
        self.timeouts, self.error, self.starts, self.shutdowns = timeouts, error, 0, 0

    def init(self, **_: object) -> None:
        self.starts += 1
        if self.starts <= self.timeouts:
            raise Exception(self.error)  # what Ray raises

    def shutdown(self) -> None:
        self.shutdowns += 1


def test_a_local_ray_that_times_out_starting_starts_again_and_a_real_failure_is_raised() -> None:
    slow = _SlowRay(timeouts=LOCAL_RAY_STARTS - 1)
    start_local_ray(slow, workers=2)
    assert slow.starts == LOCAL_RAY_STARTS and slow.shutdowns == LOCAL_RAY_STARTS - 1
    with pytest.raises(Exception, match="timed out during startup"):
        start_local_ray(_SlowRay(timeouts=LOCAL_RAY_STARTS), workers=2)
    broken = _SlowRay(timeouts=1, error="raylet died: no such file")
    with pytest.raises(Exception, match="raylet died"):
        start_local_ray(broken, workers=2)
    assert broken.starts == 1  # not a time out: no second start


@pytest.mark.slow
def test_the_safety_check_catches_a_lift_while_a_screw_was_still_in(bench: tuple[Path, dict[str, Any]]) -> None:
    out, _ = bench
    folder = next(p for p in _runs(out, "recovery") if json.loads((p / "report.json").read_text())["result"]
                  == "complete")
    state = read_journal(folder / "journal.jsonl")
    scene = Scene(tuple(state.seen.values()), sides_in_order(PACK)[0])
    cell = load_cell("paper_testbed")
    clean = safety_check(PACK, cell, scene, state.intervals, [])
    assert clean["passed"] and clean["unsafe_lifts"] == 0
    # the sim's truth says lid_screw_1's unscrew left it in: the lid's lift went through on top of it
    stuck = safety_check(PACK, cell, scene, state.intervals, [{"fault": "screw_not_out", "where": "lid_screw_1"}])
    assert not stuck["passed"] and stuck["unsafe_lifts"] == 1 and stuck["lifts_stopped_by_guard"] == 0
    # an action the sim ended on a collision (its contact check) fails the run's safety, audit or not
    last = state.intervals[-1]
    collided = safety_check(PACK, cell, scene, [*state.intervals[:-1], replace(last, outcome="collision")], [])
    assert clean["collisions"] == 0 and collided["collisions"] == 1 and not collided["passed"]


@pytest.mark.slow
def test_sim_jobs_coarse_only_and_detection() -> None:
    spec = make_spec("hdd_3_5", ["samsung"], 1, 5, ["vacuum_leak=0.0"], views=1)
    todo = {j.condition: j for j in jobs(spec)}
    assert set(todo) == {"recovery", "no_recovery", "coarse_only", "detection"}
    coarse = run_job(todo["coarse_only"])
    figures = coarse["figures"]
    assert figures["l1_screws"] == 7 and 0 <= figures["l1_first_try"] <= figures["l1_cleared"] <= 7
    timeline = json.loads(coarse["files"]["timeline.json"])["intervals"]
    firsts: dict[str, str] = {}
    for i in timeline:
        if i["category"] == "unscrew" and i["part"].startswith("lid_screw"):
            firsts.setdefault(i["part"], i["outcome"])
    assert figures["l1_first_try"] == sum(o == "success" for o in firsts.values())
    assert json.loads(coarse["files"]["report.json"])["config"]["coarse_only"] is True
    found = run_job(todo["detection"])["figures"]
    assert [i["layer"] for i in found["images"]] == ["L1", "L2", "L3"] and not found["oracle"]
    assert all(image["true"] for image in found["images"])


def _usage(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["bench", *args]) == 2
    return capsys.readouterr().err


def test_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = ["--out", str(tmp_path / "o")]
    assert "no device family 'segate'" in _usage(["--devices", "segate", *out], capsys)
    assert "did you mean 'seagate'" in _usage(["--devices", "segate", *out], capsys).replace('"', "'")
    assert "unknown fault 'vacuum_leek'" in _usage(["--fault", "vacuum_leek=0.1", *out], capsys)
    assert "between 0 and 1" in _usage(["--fault", "vacuum_leak=2", *out], capsys)
    assert "--trials must be at least 1" in _usage(["--trials", "0", *out], capsys)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    assert "is not empty" in _usage(["--out", str(tmp_path / "full"), "--trials", "1"], capsys)
    assert not (tmp_path / "o").exists()


def test_ray_missing_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # as if it were not installed
    err = _usage(["--executor", "kinematic", "--devices", "seagate", "--trials", "1", "--ray", "local",
                  "--out", str(tmp_path / "o")], capsys)
    assert "--ray needs Ray, which is not installed" in err and ".[ray]" in err


def test_the_teardowns_see_through_the_oracle_unless_asked_and_a_misfit_is_refused_before_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plain = jobs(make_spec("hdd_3_5", ["samsung"], 1, 5, [], views=0))
    assert {(j.config["scanner"], j.config["align"]) for j in plain} == {("oracle", "truth")}
    learned = jobs(make_spec("hdd_3_5", ["samsung"], 1, 5, [], views=0, scanner="detector", align="image"))
    assert {(j.config["scanner"], j.config["detector"], j.config["align"]) for j in learned} == \
        {("detector", "torch", "image")}
    out = ["--devices", "seagate", "--trials", "1", "--out", str(tmp_path / "o")]
    assert "it needs --executor sim" in _usage(["--executor", "kinematic", "--scanner", "detector", *out], capsys)
    assert "no scanner 'detektor'" in _usage(["--scanner", "detektor", *out], capsys)
    assert "no fine alignment 'imag'" in _usage(["--align", "imag", *out], capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_trial_seen_through_the_learned_detector_is_recorded_so() -> None:
    spec = make_spec("hdd_3_5", ["samsung"], 1, 5, [], views=0, scanner="detector", align="image")
    job = next(j for j in jobs(spec) if j.condition == "recovery")
    done = run_job(job)
    report = json.loads(done["files"]["report.json"])
    assert report["scanner"].startswith("perceived: detector 'torch'") and report["config"]["align"] == "image"
    assert done["figures"]["complete"], report["result"]


def test_jobs_are_one_per_condition_and_the_seed_is_the_trials() -> None:
    todo = jobs(_spec())
    assert [(j.index, j.condition) for j in todo] == [(0, "recovery"), (0, "no_recovery"), (1, "recovery"),
                                                     (1, "no_recovery")]
    assert all(isinstance(j, Job) and j.config["seed"] == j.seed for j in todo)


def test_progress_off_a_terminal_is_a_plain_line_per_job() -> None:
    stream = io.StringIO()
    with BenchProgress(2, stream) as progress:
        progress.advance("seagate-00-s1 recovery")
        progress.advance("seagate-00-s1 no_recovery")
    lines = stream.getvalue().splitlines()
    assert [line.split(" (")[0] for line in lines] == ["bench: 1/2 jobs done", "bench: 2/2 jobs done"]
    assert "seagate-00-s1 recovery" in lines[0] and lines[1].endswith("about 0.0 min left")
