"""Benchmark of the live part graph (engine.graph.part_graph.PartGraph) with the hdd_3_5 rule mix.

For synthetic scenes of 1,000, 10,000 and 100,000 instances it measures and prints:

1. the build: one ``PartGraph(pack).add(all_instances)`` call, in seconds;
2. action updates: remove one ready part (``graph.remove([id])``) and take the new ready set
   (the returned newly-ready ids and the live ``graph.ready`` view); median, p99 and max in
   microseconds over ``--updates`` updates (or every part, for a smaller scene);
3. for comparison, one recomputation of the ready set by re-scanning the whole graph;
4. the build's memory: the tracemalloc peak (Python heap, from a second, traced build) and the
   growth of the process's max RSS (``resource.getrusage``) during the timed build;
5. the short-move tour against id order for the lid screws of ``scenes/l1_lid.yaml``.

Each scene size runs in a fresh process, so the RSS figures do not carry over between sizes.
The figures are printed beside the design targets, which are informational. What is checked
(exit status 1 if not): right after the build the ready parts are exactly the screws nothing lies
on (the lid screws and the case-bottom screws of the layout), the live ``graph.ready`` view
equals a full re-scan after the build and after the updates, and when the updates cover the
whole scene the graph empties (no part is stuck).

Run from the repository root::

    .venv/bin/python benchmarks/bench_graph.py
    .venv/bin/python benchmarks/bench_graph.py --sizes 1000,10000 --updates 2000
    .venv/bin/python benchmarks/bench_graph.py --smoke   # a few seconds: --sizes 1000,10000 --updates 2000
"""
from __future__ import annotations

import argparse
import gc
import multiprocessing
import platform
import random
import resource
import statistics
import sys
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)
import networkx as nx

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish, nearest_rank
from egrap.scene_generators.synthetic_drive import PACK, SEED, plan_layout, synthetic_scene
from engine.graph.part_graph import PartGraph
from engine.order.tour import path_length, short_tour
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance

LID_SCENE = ROOT / "device_packs" / PACK / "scenes" / "l1_lid.yaml"

TARGET_UPDATE_US_AT_10K = 20.0
TARGET_BUILD_S_AT_100K = 2.0
TARGET_MEMORY_MIB_AT_100K = 1024.0
RESCAN_REPEATS = 11


@dataclass(frozen=True)
class SizeResult:
    """The figures measured for one scene size."""

    target: int
    instances: int
    edges: int
    initial_ready: int
    build_s: float
    rss_delta_mib: float
    traced_peak_mib: float
    updates: int
    median_us: float
    p99_us: float
    max_us: float
    rescan_us: float
    failures: tuple[str, ...]  # checks that did not hold


def _max_rss_mib() -> float:
    """This process's max resident set size so far (ru_maxrss is KiB on Linux, bytes on macOS)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024 * 1024) if sys.platform == "darwin" else rss / 1024


def rescan(graph: nx.DiGraph) -> list[str]:
    """The ready set the non-incremental way: every node nothing points to."""
    return [n for n in graph if graph.in_degree(n) == 0]


def time_rescan(graph: nx.DiGraph, repeats: int) -> float:
    """Median microseconds of one full re-scan for the ready set."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        rescan(graph)
        samples.append(time.perf_counter_ns() - start)
    return statistics.median(samples) / 1000


def graph_problems(when: str, graph: PartGraph) -> list[str]:
    """The live ready view against a full re-scan of the same graph."""
    live, scanned = set(graph.ready), set(rescan(graph.graph))
    if live == scanned:
        return []
    return [f"{when}: graph.ready differs from a re-scan "
            f"({len(live - scanned)} only in the view, {len(scanned - live)} only in the re-scan)"]


def screws_on_top(parts: list[PartInstance]) -> set[str]:
    """The parts the layout puts nothing on: the lid screws and the case-bottom screws."""
    return {p.id for p in parts if p.label in ("screw", "case_bottom_screw")}


def time_updates(graph: PartGraph, count: int, rng: random.Random) -> list[int]:
    """Nanoseconds of each action update: remove a seeded-random ready part, take the new ready set.

    The candidate list mirrors ``graph.ready`` outside the timed region (swap-pop picks, newly
    ready ids appended in sorted order), so the selection itself costs nothing in the timings.
    """
    clock = time.perf_counter_ns
    candidates = sorted(graph.ready)
    samples: list[int] = []
    while len(samples) < count and candidates:
        k = rng.randrange(len(candidates))
        candidates[k], candidates[-1] = candidates[-1], candidates[k]
        part_id = candidates.pop()
        start = clock()
        newly = graph.remove([part_id])
        ready = graph.ready
        samples.append(clock() - start)
        candidates.extend(sorted(newly))
        if len(candidates) != len(ready):  # the engine changed the ready set some other way
            candidates = sorted(ready)
    return samples


def measure(target: int, updates: int) -> SizeResult:
    """Every figure for one scene size (meant to run in a fresh process)."""
    pack: Pack = load_pack(PACK)
    parts = synthetic_scene(target)
    gc.collect()

    rss_before = _max_rss_mib()
    start = time.perf_counter()
    graph = PartGraph(pack)
    graph.add(parts)
    build_s = time.perf_counter() - start
    rss_delta = _max_rss_mib() - rss_before

    edges = graph.graph.number_of_edges()
    initial_ready = len(graph.ready)
    failures = graph_problems(f"{target}: after the build", graph)
    if set(graph.ready) != screws_on_top(parts):
        failures.append(f"{target}: {initial_ready} parts ready after the build, not the "
                        f"{len(screws_on_top(parts))} screws the layout puts nothing on")
    rescan_us = time_rescan(graph.graph, RESCAN_REPEATS)
    gc.collect()
    samples = time_updates(graph, min(updates, len(parts)), random.Random(SEED))
    failures += graph_problems(f"{target}: after {len(samples)} updates", graph)
    if updates >= len(parts) and len(graph):
        failures.append(f"{target}: {len(graph)} part(s) left that no update could reach (stuck)")

    del graph
    gc.collect()
    tracemalloc.start()
    traced = PartGraph(pack)
    traced.add(parts)
    traced_peak = tracemalloc.get_traced_memory()[1] / (1024 * 1024)
    tracemalloc.stop()

    return SizeResult(
        target=target, instances=len(parts), edges=edges, initial_ready=initial_ready,
        build_s=build_s, rss_delta_mib=rss_delta, traced_peak_mib=traced_peak,
        updates=len(samples), median_us=statistics.median(samples) / 1000,
        p99_us=nearest_rank(samples, 0.99) / 1000, max_us=max(samples) / 1000, rescan_us=rescan_us,
        failures=tuple(failures),
    )


def lid_tour() -> tuple[float, float]:
    """Path lengths (m) over the l1_lid.yaml screws from the scene's start: short tour, id order."""
    scene = load_scene(LID_SCENE, load_pack(PACK))
    screws = sorted((p for p in scene.instances if p.label == "screw"), key=lambda p: p.id)
    points = [p.position for p in screws]
    return (path_length(scene.start, points, short_tour(scene.start, points)),
            path_length(scene.start, points, range(len(points))))


def print_table(results: list[SizeResult]) -> None:
    """The figures for every size, one row each."""
    header = (f"{'target':>7} {'instances':>9} {'edges':>8} {'ready0':>6} {'build s':>8} "
              f"{'heap MiB':>8} {'RSS+ MiB':>8} {'updates':>7} {'med us':>7} {'p99 us':>7} "
              f"{'max us':>9} {'rescan us':>10}")
    print(header)
    print("-" * len(header))
    for r in results:
        print(f"{r.target:>7} {r.instances:>9} {r.edges:>8} {r.initial_ready:>6} {r.build_s:>8.3f} "
              f"{r.traced_peak_mib:>8.1f} {r.rss_delta_mib:>8.1f} {r.updates:>7} {r.median_us:>7.1f} "
              f"{r.p99_us:>7.1f} {r.max_us:>9.1f} {r.rescan_us:>10.1f}")
    print()
    print("ready0    parts ready right after the build")
    print("build s   one PartGraph(pack).add(all instances) call, wall clock")
    print("heap MiB  tracemalloc peak of the Python heap during a second, traced build")
    print("RSS+ MiB  growth of the process max RSS (getrusage ru_maxrss) during the timed build")
    print("med/p99/max us  per update: graph.remove([ready id]) plus taking graph.ready")
    print(f"rescan us one [n for n in g if g.in_degree(n) == 0] over the full graph "
          f"(median of {RESCAN_REPEATS})")


def print_targets(results: list[SizeResult]) -> None:
    """The design targets beside the measured figures (informational)."""
    by_size = {r.target: r for r in results}
    print("\nTargets (informational)")
    if 10_000 in by_size:
        r = by_size[10_000]
        print(f"  update median at 10,000   target <= {TARGET_UPDATE_US_AT_10K:.0f} us   "
              f"measured {r.median_us:.1f} us (p99 {r.p99_us:.1f} us); "
              f"one re-scan {r.rescan_us:.1f} us = {r.rescan_us / r.median_us:.0f}x the median update")
    if 100_000 in by_size:
        r = by_size[100_000]
        print(f"  build at 100,000          target <= {TARGET_BUILD_S_AT_100K:.0f} s     "
              f"measured {r.build_s:.2f} s")
        print(f"  memory at 100,000         target <= {TARGET_MEMORY_MIB_AT_100K:.0f} MiB "
              f"measured heap peak {r.traced_peak_mib:.0f} MiB, max RSS growth {r.rss_delta_mib:.0f} MiB")
    if not {10_000, 100_000} & by_size.keys():
        print("  (the targets are set at 10,000 and 100,000 instances)")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="1000,10000,100000",
                        help="comma-separated scene sizes in instances (default: %(default)s)")
    parser.add_argument("--updates", type=int, default=5000,
                        help="action updates timed per size, capped at the scene size (default: %(default)s)")
    parser.add_argument("--smoke", action="store_true", help=f"{SMOKE_HELP} (--sizes 1000,10000 --updates 2000)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.sizes, args.updates = "1000,10000", 2000
    try:
        args.sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--sizes must be comma-separated integers, not '{args.sizes}'")
    if not args.sizes or min(args.sizes) < 50:
        parser.error("--sizes needs at least one size, each of 50 instances or more")
    if args.updates < 1:
        parser.error("--updates must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    wall = time.perf_counter()
    print(f"eGRAP part-graph benchmark: pack {PACK}, seed {SEED}, Python {platform.python_version()}, "
          f"networkx {nx.__version__}, {platform.machine()} {platform.system()}")
    for size in args.sizes:
        layout = plan_layout(size)
        print(f"  {size:>7}: {layout.modules} modules ({layout.columns}x{layout.rows} grid, "
              f"{layout.area[0]:.2f} x {layout.area[1]:.2f} m), {layout.pcbs} pcbs, "
              f"{layout.lid_screws} lid screws, lid, case")
    print()
    results = []
    context = multiprocessing.get_context("spawn")
    for size in args.sizes:  # one fresh process per size, so memory figures stay separate
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            results.append(pool.submit(measure, size, args.updates).result())
    print_table(results)
    print_targets(results)

    short, by_id = lid_tour()
    print(f"\nLid screw tour ({LID_SCENE.relative_to(ROOT)}, from the scene start)")
    print(f"  short_tour {short:.4f} m   id order {by_id:.4f} m   ratio {short / by_id:.3f}")
    print(f"\nTotal wall time {time.perf_counter() - wall:.1f} s")
    return finish([f for r in results for f in r.failures])


if __name__ == "__main__":
    sys.exit(main())
