"""Meaning validation of a device pack: the checks a schema cannot express.

The checks read the raw (already shape-checked) data defensively, so that a
pack with shape errors still gets its meaning errors reported in the same run.
"""
from __future__ import annotations

from typing import Any, Iterable

import networkx as nx

from engine.errors import Problem
from engine.suggest import did_you_mean
from engine.yaml_source import Document, JsonPath

SUPPORTED_VERSIONS = (1,)
VERSION_KEY = "egrap_pack"


def _map(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _names(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    return [v for v in _list(value) if isinstance(v, str)]


def check_version(document: Document, key: str = VERSION_KEY,
                  supported: tuple[int, ...] = SUPPORTED_VERSIONS) -> list[Problem]:
    """The version key must come first and name a supported version."""
    data = document.data
    wanted = ", ".join(str(v) for v in supported)
    if not isinstance(data, dict):
        return [document.problem((), f"expected a mapping starting with '{key}: {supported[-1]}'")]
    if key not in data:
        return [document.problem((), f"missing version key '{key}' (supported: {wanted})")]
    problems = []
    if next(iter(data)) != key:
        problems.append(document.problem((key,), f"the version key '{key}' must be the first key",
                                         key=True))
    if data[key] not in supported:
        problems.append(document.problem((key,), f"unsupported version {data[key]!r}; this eGRAP "
                                         f"reads version {wanted}"))
    return problems


def has_supported_version(document: Document, key: str = VERSION_KEY,
                          supported: tuple[int, ...] = SUPPORTED_VERSIONS) -> bool:
    """Whether the rest of the file can be read as this version (the schema depends on it)."""
    return isinstance(document.data, dict) and document.data.get(key) in supported


def extends_chain(templates: dict[str, Any], name: str) -> list[Any]:
    """``name``, its parent, grandparent, ...; ends with the first repeat if there is a cycle."""
    chain: list[Any] = []
    current: Any = name
    while isinstance(current, str) and current in templates and current not in chain:
        chain.append(current)
        current = _map(templates[current]).get("extends")
    return chain + [current] if current in chain else chain


def resolved_template(templates: dict[str, Any], name: str) -> dict[str, Any]:
    """A raw template's keys after following ``extends`` (a child's keys replace its parent's)."""
    merged: dict[str, Any] = {}
    for link in reversed(extends_chain(templates, name)):
        merged.update({k: v for k, v in _map(templates[link]).items() if k != "extends"})
    return merged


class PackMeaning:
    """Collects the meaning problems of one pack document."""

    def __init__(self, document: Document, known_primitives: Iterable[str]):
        self.doc = document
        self.data = _map(document.data)
        self.known_primitives = frozenset(known_primitives)
        self.labels = _map(self.data.get("labels"))
        self.categories = _map(self.data.get("categories"))
        self.bins = _map(self.data.get("bins"))
        self.templates = _map(self.data.get("templates"))
        self.layers = [layer for layer in _list(self.data.get("layers")) if isinstance(layer, dict)]
        self.layer_names = [layer.get("name") for layer in self.layers]
        self.rules = [rule for rule in _list(self.data.get("rules")) if isinstance(rule, dict)]
        self.problems: list[Problem] = []

    def error(self, path: JsonPath, message: str, *, key: bool = False) -> None:
        self.problems.append(self.doc.problem(path, message, key=key))

    def warn(self, path: JsonPath, message: str, *, key: bool = False) -> None:
        self.problems.append(self.doc.problem(path, message, key=key, severity="warning"))

    def run(self) -> list[Problem]:
        self.check_layers()
        self.check_labels()
        self.check_rules()
        self.check_templates()
        self.check_reorientations()
        self.check_tie_breaks()
        self.check_rule_cycles()
        if not any(p.severity == "error" for p in self.problems):
            self.check_reach()  # on a broken pack this would only echo the errors above
        return self.problems

    def require_declared(self, path: JsonPath, name: Any, declared: Iterable[str], what: str) -> bool:
        declared = list(declared)
        if isinstance(name, str) and name not in declared:
            self.error(path, f"undeclared {what} '{name}'{did_you_mean(name, declared)}")
            return False
        return True

    def check_layers(self) -> None:
        seen: set[str] = set()
        for i, name in enumerate(self.layer_names):
            if name in seen:
                self.error(("layers", i, "name"), f"layer '{name}' is declared twice")
            seen.add(name)

    def check_labels(self) -> None:
        for name, label in self.labels.items():
            label = _map(label)
            path = ("labels", name)
            self.require_declared((*path, "category"), label.get("category"), self.categories, "category")
            self.require_declared((*path, "layer"), label.get("layer"), self.layer_names, "layer")
            actions = label.get("actions")
            if isinstance(actions, list) and not actions:
                self.error((*path, "actions"), f"label '{name}' has no action: list the templates "
                                               "that remove it")
            for i, template in enumerate(_list(actions)):
                self.require_declared((*path, "actions", i), template, self.templates, "template")

    def selected_labels(self, selector: dict[str, Any]) -> list[str]:
        """Labels a raw selector matches (every given field must match)."""
        labels, categories, layers = (_names(selector.get(k)) for k in ("label", "category", "layer"))
        return [name for name, label in self.labels.items()
                if (not labels or name in labels)
                and (not categories or _map(label).get("category") in categories)
                and (not layers or _map(label).get("layer") in layers)]

    def check_rules(self) -> None:
        seen: dict[str, int] = {}
        declared = {"label": list(self.labels), "category": list(self.categories), "layer": self.layer_names}
        for i, rule in enumerate(self.rules):
            name = rule.get("name")
            if name in seen:
                self.error(("rules", i, "name"), f"rule '{name}' is declared twice (first as rules[{seen[name]}])")
            seen.setdefault(name, i)
            for end in ("before", "after"):
                selector = _map(rule.get(end))
                ok = True
                for field, names in declared.items():
                    value = selector.get(field)
                    for j, item in enumerate(_names(value)):
                        path = ("rules", i, end, field) + ((j,) if isinstance(value, list) else ())
                        ok &= self.require_declared(path, item, names, field)
                if ok and selector and not self.selected_labels(selector):
                    self.error(("rules", i, end), "selector matches no label")

    def check_templates(self) -> None:
        for name, template in self.templates.items():
            template = _map(template)
            path = ("templates", name)
            parent = template.get("extends")
            if parent is not None and self.require_declared((*path, "extends"), parent, self.templates, "template"):
                chain = extends_chain(self.templates, name)
                if len(chain) != len(set(chain)):
                    what = "itself" if chain[-1] == name else "a cycle"
                    self.error((*path, "extends"), f"template '{name}' extends {what}: {' -> '.join(chain)}")
                    continue
            resolved = resolved_template(self.templates, name)
            for required in ("capability", "steps"):
                if required not in resolved:
                    self.error(path, f"missing required key '{required}' (neither here nor in a "
                                     "template it extends)")
            self.check_steps(name, template)
            retry = _map(resolved.get("retry"))
            tries, offsets = retry.get("tries"), _list(retry.get("offsets"))
            if isinstance(tries, int) and tries > 1 and len(offsets) < tries - 1:
                retry_path = (*path, "retry") if "retry" in template else path
                self.error((*retry_path, "offsets") if "retry" in template else retry_path,
                           f"retry allows {tries} tries but gives {len(offsets)} pose offset"
                           f"{'s' if len(offsets) != 1 else ''}; give one for each retry ({tries - 1})")

    def check_steps(self, name: str, template: dict[str, Any]) -> None:
        for i, step in enumerate(_list(template.get("steps"))):
            step = _map(step)
            path = ("templates", name, "steps", i)
            primitive = step.get("primitive")
            if isinstance(primitive, str) and primitive not in self.known_primitives:
                self.error((*path, "primitive"), f"no executor knows the step '{primitive}'"
                           f"{did_you_mean(primitive, self.known_primitives)} (known: "
                           f"{', '.join(sorted(self.known_primitives))})")
            if "bin" in step:
                self.require_declared((*path, "bin"), step["bin"], self.bins, "bin")

    def check_reorientations(self) -> None:
        sides = [layer.get("side") for layer in self.layers]
        given = {}
        for i, item in enumerate(_list(self.data.get("reorientations"))):
            item = _map(item)
            for end in ("from", "to"):
                self.require_declared(("reorientations", i, end), item.get(end),
                                      [s for s in sides if isinstance(s, str)], "side")
            self.require_declared(("reorientations", i, "template"), item.get("template"),
                                  self.templates, "template")
            given[(item.get("from"), item.get("to"))] = i
        for i in range(1, len(self.layers)):
            before, after = self.layers[i - 1], self.layers[i]
            pair = (before.get("side"), after.get("side"))
            if pair[0] != pair[1] and pair not in given:
                self.error(("layers", i, "side"),
                           f"layers {before.get('name')} ({pair[0]}) and {after.get('name')} ({pair[1]}) "
                           f"need a reorientation from '{pair[0]}' to '{pair[1]}'")

    def check_tie_breaks(self) -> None:
        keys = _list(self.data.get("tie_breaks"))
        if "short_move" in keys and keys[-1] != "short_move":
            self.error(("tie_breaks", keys.index("short_move")),
                       "'short_move' orders the parts that tie on every other key, so it must come last")

    def class_graph(self) -> nx.MultiDiGraph:
        graph = nx.MultiDiGraph()
        for i, rule in enumerate(self.rules):
            relation = _map(rule.get("relation")).get("type")
            for a in self.selected_labels(_map(rule.get("before"))):
                for b in self.selected_labels(_map(rule.get("after"))):
                    if a != b or relation != "covers":  # only 'covers' orders parts of one class
                        graph.add_edge(a, b, rule=rule.get("name"), index=i)
        return graph

    def check_rule_cycles(self) -> None:
        graph = self.class_graph()
        reported: set[frozenset[str]] = set()
        for cycle in nx.simple_cycles(nx.DiGraph(graph)):
            if frozenset(cycle) in reported:
                continue
            reported.add(frozenset(cycle))
            hops = [(a, b, min(graph.get_edge_data(a, b).values(), key=lambda d: d["index"]))
                    for a, b in zip(cycle, cycle[1:] + cycle[:1])]
            start = min(range(len(hops)), key=lambda i: hops[i][2]["index"])
            hops = hops[start:] + hops[:start]
            chain = ", ".join(f"{a} -> {b} ({data['rule']})" for a, b, data in hops)
            self.error(("rules", hops[0][2]["index"]), f"the rules form a cycle, so no order exists: {chain}")

    def check_reach(self) -> None:
        in_rules = set()
        for rule in self.rules:
            in_rules.update(self.selected_labels(_map(rule.get("before"))))
            in_rules.update(self.selected_labels(_map(rule.get("after"))))
        if len(self.labels) > 1:
            for name in self.labels:
                if name not in in_rules:
                    self.error(("labels", name), f"label '{name}' is in no rule, so nothing orders "
                                                 "it against the other parts", key=True)
        used = {t for label in self.labels.values() for t in _names(_map(label).get("actions"))}
        used |= {_map(r).get("template") for r in _list(self.data.get("reorientations"))}
        used |= {_map(t).get("extends") for t in self.templates.values()}
        for name in self.templates:
            if name not in used:
                self.warn(("templates", name), f"template '{name}' is used by no label or "
                                               "reorientation", key=True)


def check_meaning(document: Document, known_primitives: Iterable[str]) -> list[Problem]:
    """Every meaning problem of a pack document."""
    return PackMeaning(document, known_primitives).run()
