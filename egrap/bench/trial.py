"""One job of a trial, as a worker runs it (in a process of the pool or a Ray task): a quiet teardown
into a scratch run folder, its figures read back from the folder, the folder's files handed back so
the bench can write them under its output folder (a Ray node need not share a disk with it).
"""
from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from egrap.bench.detection import detection_views
from egrap.bench.run_figures import quality_figures, run_figures
from egrap.bench.spec import DETECTION, Job
from egrap.teardown_progress import Progress
from egrap.teardown_run import run_in_folder
from engine.audit.quality import measure_quality
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack


def run_job(job: Job) -> dict[str, Any]:
    """The job's figures and files: ``{"job": ..., "figures": ..., "files": {name: bytes}, "wall_s": ...,
    "cpu_s": ...}`` (the worker's own CPU seconds for the job: what a loaded machine does not inflate)."""
    started, cpu = time.perf_counter(), time.process_time()
    if job.condition == DETECTION:
        import torch  # the detector's; on one thread, since the workers are the parallelism

        torch.set_num_threads(1)
        data = detection_views(job.pack, job.cell, job.family, job.seed, job.views, job.detector)
        figures: dict[str, Any] = {"detector": data["detector"], "oracle": data["oracle"],
                                   "classes": data["classes"], "images": data["images"]}
        files = {"detection.json": json.dumps(data, indent=1).encode("utf-8")}
    else:
        figures, files = _teardown(job)
    return {"job": _job_dict(job), "figures": figures, "files": files, "wall_s": time.perf_counter() - started,
            "cpu_s": time.process_time() - cpu}


def _teardown(job: Job) -> tuple[dict[str, Any], dict[str, bytes]]:
    pack, cell = load_pack(job.config["pack"]), load_cell(job.config["cell"])
    with tempfile.TemporaryDirectory(prefix="egrap-bench-") as scratch:
        folder = Path(scratch)
        # a scratch folder, gone after the trial: its journal has no crash to outlive, so no fsync; no frames kept
        record = run_in_folder(job.config, folder, Progress(echo=lambda line: None), drawings=False, durable=False,
                               frames=False)
        figures = run_figures(folder, pack, cell)
        run = record.result.run
        figures["quality"] = quality_figures(measure_quality(run.intervals, run.edges, cell, run.moves))
        files = {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
    return figures, files


def _job_dict(job: Job) -> dict[str, Any]:
    return {"family": job.family, "index": job.index, "seed": job.seed, "condition": job.condition,
            "trial": job.trial}
