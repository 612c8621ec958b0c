"""A pack's own rule tests (``device_packs/<pack>/tests/*.yaml``), run like a test runner."""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from engine.errors import EgrapError, InvalidInputError, Problem
from engine.pack.documents import PACK_TEST, load_checked
from engine.pack.model import Pack
from engine.pack.yaml_source import Document, JsonPath, format_path
from engine.scene.loader import instances_from_data, load_scene
from engine.scene.model import Scene
from engine.scene.sides import side_problem
from engine.suggest import did_you_mean


@dataclass(frozen=True)
class Failure:
    where: str
    expected: str
    got: str


@dataclass(frozen=True)
class TestResult:
    file: str
    name: str
    failures: tuple[Failure, ...]

    @property
    def passed(self) -> bool:
        return not self.failures


def discover(pack_dir: Path) -> list[Path]:
    return sorted((pack_dir / "tests").glob("*.yaml"))


def load_test_document(file: Path, display_name: str) -> Document:
    """A pack-test file whose version and shape are right, or InvalidInputError."""
    return load_checked(file, PACK_TEST, display_name=display_name)


def _edge(raw: Any) -> tuple[str, str, str | None]:
    if isinstance(raw, str):
        a, b = raw.split(" -> ")
        return a, b, None
    return raw["from"], raw["to"], raw.get("rule")


class _TestCase:
    """One test: its graph as events are applied, and the checks of each expectation."""

    def __init__(self, pack: Pack, document: Document, index: int, folder: Path):
        self.pack, self.doc, self.path = pack, document, ("tests", index)
        raw = document.data["tests"][index]
        self.raw = raw
        from engine.graph.part_graph import PartGraph

        self.failures: list[Failure] = []
        self.graph = PartGraph(pack)
        if "scene" in raw:
            file = folder / raw["scene"]
            if not file.is_file():
                missing = document.problem((*self.path, "scene"), f"no such scene file '{raw['scene']}'")
                raise InvalidInputError([missing])
            scene = load_scene(file, pack, display_name=raw["scene"])
            parts, self.start = scene.instances, scene.start
            self.side = raw.get("side", scene.side)
        else:
            parts, problems = instances_from_data(document, pack, (*self.path, "instances"))
            if problems:
                raise InvalidInputError(problems)
            self.start, self.side = (0.0, 0.0, 0.0), raw.get("side")
        wrong_side = None if self.side is None else side_problem(pack, self.side)
        if wrong_side:
            raise InvalidInputError([document.problem((*self.path, "side"), wrong_side)])
        self.graph.add(parts)

    def fail(self, path: JsonPath, expected: str, got: str) -> None:
        line, col = self.doc.locate(path)
        self.failures.append(Failure(f"{self.doc.file}:{line}:{col}: {format_path(path)}", expected, got))

    def run(self) -> tuple[Failure, ...]:
        """Check the expectations, then apply each event and check its own; an event without
        ``expect`` only has to apply."""
        self.check(self.raw.get("expect", {}), (*self.path, "expect"))
        for i, event in enumerate(self.raw.get("then", ())):
            path = (*self.path, "then", i)
            if not self.apply(event, path):
                break
            self.check(event.get("expect", {}), (*path, "expect"))
        return tuple(self.failures)

    def apply(self, event: dict[str, Any], path: JsonPath) -> bool:
        try:
            for key in ("remove", "drop"):
                if key in event:
                    self.graph.remove(event[key])
            for part_id in event.get("block", ()):
                self.graph.mark_blocked(part_id, "blocked by the test")
            if "add" in event:
                parts, problems = instances_from_data(self.doc, self.pack, (*path, "add"),
                                                      known_ids=[p.id for p in self.graph.instances()])
                if problems:
                    raise InvalidInputError(problems)
                self.graph.add(parts)
        except (EgrapError, KeyError) as exc:
            self.fail(path, "the event to apply", str(exc))
            return False
        return True

    def _has(self, a: str, b: str, rule: str | None) -> bool:
        g = self.graph.graph
        return g.has_edge(a, b) and (rule is None or rule in g[a][b]["rules"])

    def _edges_into(self, b: str) -> str:
        if b not in self.graph:
            return f"there is no part '{b}'"
        found = self.graph.predecessors(b)
        return "edges into {}: {}".format(b, ", ".join(f"{e.source} [{'/'.join(e.rules)}]" for e in found) or "none")

    def check(self, expect: dict[str, Any], path: JsonPath) -> None:
        for i, raw in enumerate(expect.get("edges", ())):
            a, b, rule = _edge(raw)
            if not self._has(a, b, rule):
                self.fail((*path, "edges", i), f"edge {a} -> {b}" + (f" by {rule}" if rule else ""),
                          self._edges_into(b))
        for i, raw in enumerate(expect.get("no_edges", ())):
            a, b, rule = _edge(raw)
            if self._has(a, b, rule):
                self.fail((*path, "no_edges", i), f"no edge {a} -> {b}", self._edges_into(b))
        if "edge_count" in expect and self.graph.graph.number_of_edges() != expect["edge_count"]:
            self.fail((*path, "edge_count"), f"{expect['edge_count']} edges",
                      f"{self.graph.graph.number_of_edges()} edges")
        if "ready" in expect and set(self.graph.ready) != set(expect["ready"]):
            self.fail((*path, "ready"), "ready: " + ", ".join(sorted(expect["ready"])),
                      "ready: " + ", ".join(sorted(self.graph.ready)))
        for i, part in enumerate(expect.get("not_ready", ())):
            if part in self.graph.ready:
                self.fail((*path, "not_ready", i), f"{part} not ready", f"{part} is ready")
        if {"order", "order_before", "actions"} & set(expect):
            self.check_plan(expect, path)

    def check_plan(self, expect: dict[str, Any], path: JsonPath) -> None:
        from engine.order.planner import plan_scene

        scene = Scene(tuple(sorted(self.graph.instances(), key=lambda p: p.id)), self.side, self.start)
        plan = plan_scene(self.pack, scene, blocked=self.graph.blocked)
        order = plan.order
        if "order" in expect and order != expect["order"]:
            self.fail((*path, "order"), "order: " + ", ".join(expect["order"]), "order: " + ", ".join(order))
        for i, (a, b) in enumerate(expect.get("order_before", ())):
            if a not in order or b not in order or order.index(a) > order.index(b):
                self.fail((*path, "order_before", i), f"{a} before {b}", "order: " + ", ".join(order))
        actions = {s.part: [a.template for a in s.actions] for s in plan.steps if s.part}
        for part, templates in expect.get("actions", {}).items():
            if actions.get(part) != list(templates):
                self.fail((*path, "actions", part), f"{part}: {' -> '.join(templates)}",
                          f"{part}: {' -> '.join(actions.get(part, [])) or 'no actions planned'}")


def _scene_ids(pack: Pack, document: Document, index: int, folder: Path) -> set[str] | None:
    """The ids a test starts with; None when its scene cannot be built (reported elsewhere)."""
    raw = document.data["tests"][index]
    try:
        if "scene" in raw:
            if not (folder / raw["scene"]).is_file():
                return None
            return {p.id for p in load_scene(folder / raw["scene"], pack, display_name=raw["scene"]).instances}
    except InvalidInputError:
        return None
    parts, problems = instances_from_data(document, pack, ("tests", index, "instances"))
    return None if problems else {p.id for p in parts}


def _expected_ids(expect: dict[str, Any], path: JsonPath) -> Iterator[tuple[JsonPath, str]]:
    """Every part id an expectation names, with where it is named."""
    for field in ("edges", "no_edges"):
        for i, raw in enumerate(expect.get(field, ())):
            a, b, _ = _edge(raw)
            yield from (((*path, field, i), a), ((*path, field, i), b))
    for field in ("ready", "not_ready", "order"):
        for i, part in enumerate(expect.get(field, ())):
            yield (*path, field, i), part
    for i, pair in enumerate(expect.get("order_before", ())):
        for j, part in enumerate(pair):
            yield (*path, "order_before", i, j), part
    for part in expect.get("actions", {}):
        yield (*path, "actions", part), part


def check_test_ids(pack: Pack, document: Document, folder: Path) -> list[Problem]:
    """An id that a test names but its scene (and the parts its events add) never has is refused
    as "unknown id"; so is an event that removes, drops or blocks a part no longer there."""
    problems: list[Problem] = []
    turns = {f"device:{r.from_side}->{r.to_side}" for r in pack.reorientations}  # order entries

    def expect_known(expect: dict[str, Any], path: JsonPath, seen: set[str]) -> None:
        for where, part in _expected_ids(expect, path):
            if part not in seen and part not in turns:
                problems.append(document.problem(where, f"unknown id '{part}': the test's scene has no "
                                                        f"such part{did_you_mean(part, seen)}"))

    for index, raw in enumerate(document.data["tests"]):
        present = _scene_ids(pack, document, index, folder)
        if present is None:
            continue
        seen = set(present)
        path: JsonPath = ("tests", index)
        expect_known(raw.get("expect", {}), (*path, "expect"), seen)
        for j, event in enumerate(raw.get("then", ())):
            event_path = (*path, "then", j)
            for key in ("remove", "drop", "block"):
                for k, part in enumerate(event.get(key, ())):
                    if part not in present:
                        why = ("was removed by an earlier event" if part in seen else
                               f"the test's scene has no such part{did_you_mean(part, present)}")
                        problems.append(document.problem((*event_path, key, k), f"unknown id '{part}': {why}"))
            present -= set(event.get("remove", ())) | set(event.get("drop", ()))
            if "add" in event:
                added, failed = instances_from_data(document, pack, (*event_path, "add"), known_ids=present)
                if failed:
                    break  # the ids after a broken 'add' cannot be known; its problems are reported
                present |= {p.id for p in added}
                seen |= present
            expect_known(event.get("expect", {}), (*event_path, "expect"), seen)
    return problems


def run_test_file(pack: Pack, file: Path, display_name: str) -> list[TestResult]:
    """Every test of one file; a malformed file raises InvalidInputError with located problems,
    a test whose scene cannot be built fails with those problems."""
    document = load_test_document(file, display_name)
    results = []
    for i, raw in enumerate(document.data["tests"]):
        try:
            failures = _TestCase(pack, document, i, file.parent).run()
        except InvalidInputError as exc:
            failures = tuple(Failure(p.format(), "a scene the engine can build", p.message) for p in exc.problems)
        results.append(TestResult(display_name, raw["name"], failures))
    return results


def run_pack_tests(pack: Pack, files: Iterable[tuple[Path, str]]) -> list[TestResult]:
    return [result for file, shown in files for result in run_test_file(pack, file, shown)]
