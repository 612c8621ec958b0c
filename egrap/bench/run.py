"""A whole bench: its jobs run (pool or Ray), each job's files written under the output folder as
it finishes, then ``bench.json`` and ``bench.md``, each written whole."""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from egrap.bench.markdown import bench_markdown
from egrap.bench.pool import check_ray_address, require_ray, run_on_pool, run_on_ray
from egrap.bench.progress import BenchProgress
from egrap.bench.spec import BenchSpec, jobs
from egrap.bench.tables import bench_data
from egrap.output_paths import check_new_folder
from engine.atomic_file import write_bytes_atomic, write_text_atomic


def run_bench(spec: BenchSpec, out: Path, workers: int, ray: str | None = None,
              progress: BenchProgress | None = None) -> dict[str, Any]:
    """Run every job of ``spec`` and write the output folder: ``runs/<trial>/<condition>/`` (each
    teardown's run folder, or the detection pass's views), ``bench.json`` and ``bench.md``."""
    check_new_folder("--out", out)
    if ray is not None:
        require_ray()
        check_ray_address(ray)
    todo = jobs(spec)  # every config checked before anything runs
    out.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    started = time.perf_counter()
    bar = progress or BenchProgress(len(todo))

    def done(result: dict[str, Any]) -> None:
        folder = out / "runs" / result["job"]["trial"] / result["job"]["condition"]
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in result.pop("files").items():
            write_bytes_atomic(folder / name, data)
        results.append(result)
        bar.advance(f"{result['job']['trial']} {result['job']['condition']}")

    with bar:
        if ray is None:
            run_on_pool(todo, workers, done)
        else:
            run_on_ray(todo, ray, workers, done)
    data = bench_data(spec, results, time.perf_counter() - started)
    write_text_atomic(out / "bench.json", json.dumps(data, indent=2))
    write_text_atomic(out / "bench.md", bench_markdown(data))
    return data
