"""Meaning validation of a device pack: the checks a schema cannot express.

The checks read the raw (already shape-checked) data defensively, so that a
pack with shape errors still gets its meaning errors reported in the same run:
only strings count as names, and a value of the wrong kind is skipped here
(the shape check reports it). Every check is linear, or close to it, in the
size of the pack.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection, Iterable, Iterator, Mapping
from typing import Any

from engine.errors import Problem
from engine.pack.model import MOTION_CAPABILITIES
from engine.pack.primitives import FORMAT_1_PRIMITIVES, FORMAT_3_PRIMITIVES
from engine.pack.yaml_source import Document, JsonPath
from engine.suggest import did_you_mean, is_name

_SELECTOR_FIELDS = ("label", "category", "layer")
MIN_DIRECTION = 1e-9  # the shortest direction vector taken: shorter ones divide by (nearly) zero
_UNORDERED = ("covers", "sequence")  # relations whose edges can never close a cycle on their own


def _map(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _name(value: Any) -> str | None:
    return value if isinstance(value, str) else None


def _names(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    return [v for v in _list(value) if isinstance(v, str)]


class TemplateInheritance:
    """The templates' ``extends`` links, followed once for all: resolving a template walks up
    only to the first ancestor already resolved, so even a very deep chain costs linear time."""

    def __init__(self, templates: Mapping[str, Any]):
        self.templates = templates
        self._resolved: dict[str, dict[str, Any]] = {}
        self._cyclic: set[str] = set()  # templates on a cycle, or whose chain runs into one

    def parent(self, name: str) -> str | None:
        """The declared template ``name`` extends, if any."""
        parent = _map(self.templates.get(name)).get("extends")
        return parent if isinstance(parent, str) and parent in self.templates else None

    def _resolve(self, name: str) -> None:
        path: list[str] = []
        on_path: set[str] = set()
        current: str | None = name
        while current is not None and current not in self._resolved and current not in self._cyclic:
            if current in on_path:
                break
            path.append(current)
            on_path.add(current)
            current = self.parent(current)
        if current is not None and (current in on_path or current in self._cyclic):
            self._cyclic.update(path)
            return
        base = self._resolved[current] if current is not None else {}
        for link in reversed(path):
            merged = dict(base)
            merged.update((k, v) for k, v in _map(self.templates[link]).items() if k != "extends")
            self._resolved[link] = base = merged

    def in_cycle(self, name: str) -> bool:
        """Whether following ``extends`` from ``name`` never ends."""
        if name not in self._resolved and name not in self._cyclic:
            self._resolve(name)
        return name in self._cyclic

    def resolved(self, name: str) -> dict[str, Any]:
        """The template's keys after following ``extends`` (a child's keys replace its parent's);
        a template whose chain never ends resolves to its own keys."""
        if self.in_cycle(name):
            return {k: v for k, v in _map(self.templates[name]).items() if k != "extends"}
        return self._resolved[name]

    def chain(self, name: str) -> list[str]:
        """``name``, its parent, grandparent, ...; ends with the first repeat if there is a cycle."""
        chain, seen = [name], {name}
        current = self.parent(name)
        while current is not None:
            chain.append(current)
            if current in seen:
                break
            seen.add(current)
            current = self.parent(current)
        return chain


class PackMeaning:
    """Collects the meaning problems of one pack document."""

    def __init__(self, document: Document, known_primitives: Iterable[str], *, reach: bool = True):
        self.doc = document
        self.reach = reach
        self.data = _map(document.data)
        self.known_primitives = frozenset(known_primitives)
        self.labels = _map(self.data.get("labels"))
        self.categories = _map(self.data.get("categories"))
        self.bins = _map(self.data.get("bins"))
        self.templates = _map(self.data.get("templates"))
        self.inheritance = TemplateInheritance(self.templates)
        self.layers = [layer for layer in _list(self.data.get("layers")) if isinstance(layer, dict)]
        self.layer_names = [name for name in (_name(layer.get("name")) for layer in self.layers) if name]
        self.rules = [rule for rule in _list(self.data.get("rules")) if isinstance(rule, dict)]
        self.problems: list[Problem] = []
        self._label_index = self._index_labels()
        self._ends = [(self.selected(_map(rule).get("before")), self.selected(_map(rule).get("after")))
                      for rule in self.rules]

    def error(self, path: JsonPath, message: str, *, key: bool = False) -> None:
        self.problems.append(self.doc.problem(path, message, key=key))

    def warn(self, path: JsonPath, message: str, *, key: bool = False) -> None:
        self.problems.append(self.doc.problem(path, message, key=key, severity="warning"))

    def run(self) -> list[Problem]:
        self.check_version_features()
        self.check_layers()
        self.check_labels()
        self.check_detector_classes()
        self.check_rules()
        self.check_rule_sides()
        self.check_hazards()
        self.check_templates()
        self.check_reorientations()
        self.check_windows()
        self.check_hold_motions()
        self.check_fallbacks()
        self.check_tie_breaks()
        self.check_rule_cycles()
        if self.reach and not any(p.severity == "error" for p in self.problems):
            self.check_reach()  # on a broken pack this would only echo the errors above
        return self.problems

    def require_declared(self, path: JsonPath, name: Any, declared: Collection[str], what: str) -> bool:
        """False (and an error at ``path`` suggesting a valid declared name) when ``name`` is not
        among the ``declared`` names; ``what`` (``layer``, ``template``) words the error."""
        if isinstance(name, str) and name not in declared:
            valid = [d for d in declared if isinstance(d, str) and is_name(d)]
            self.error(path, f"undeclared {what} '{name}'{did_you_mean(name, valid)}")
            return False
        return True

    def check_layers(self) -> None:
        seen: set[str] = set()
        for i, layer in enumerate(self.layers):
            name = _name(layer.get("name"))
            if name in seen:
                self.error(("layers", i, "name"), f"layer '{name}' is declared twice")
            if name:
                seen.add(name)

    def check_labels(self) -> None:
        layer_names = set(self.layer_names)
        for name, label in self.labels.items():
            label = _map(label)
            path = ("labels", name)
            self.require_declared((*path, "category"), label.get("category"), self.categories, "category")
            self.require_declared((*path, "layer"), label.get("layer"), layer_names, "layer")
            actions = label.get("actions")
            if isinstance(actions, list) and not actions:
                self.error((*path, "actions"), f"label '{name}' has no action: list the templates "
                                               "that remove it")
            for i, template in enumerate(_list(actions)):
                self.require_declared((*path, "actions", i), template, self.templates, "template")
            self.check_expected_count((*path, "expected_count"), label.get("expected_count"))

    def check_expected_count(self, path: JsonPath, expected: Any) -> None:
        """A range's ``min`` may not exceed its ``max``, in the default and in each device's count."""
        expected = _map(expected)
        for where, count in [(path, expected), *(((*path, "by_device", device), _map(c))
                                                 for device, c in _map(expected.get("by_device")).items())]:
            low, high = count.get("min"), count.get("max")
            if isinstance(low, int) and isinstance(high, int) and low > high:
                self.error((*where, "min"), f"expected_count's min ({low}) is above its max ({high}): give "
                           f"min <= max (e.g. {{min: {high}, max: {low}}})")

    def _index_labels(self) -> dict[str, dict[str, set[str]]]:
        """For each selector field, the labels under each value (labels by name, by category, ...)."""
        index: dict[str, dict[str, set[str]]] = {f: {} for f in _SELECTOR_FIELDS}
        for name, label in self.labels.items():
            label = _map(label)
            index["label"].setdefault(name, set()).add(name)
            for field in ("category", "layer"):
                value = _name(label.get(field))
                if value is not None:
                    index[field].setdefault(value, set()).add(name)
        return index

    def selected(self, selector: Any) -> frozenset[str] | None:
        """Labels a raw selector matches (every given field must match, and ``except`` must not);
        None for a selector of the wrong shape, which matches nothing here (the shape check
        reports it)."""
        if not isinstance(selector, dict):
            return None
        matched = self._selected_positive(selector)
        if matched is None or "except" not in selector:
            return matched
        excluded = self._selected_positive(selector["except"])
        return None if excluded is None else matched - excluded

    def _selected_positive(self, selector: Any) -> frozenset[str] | None:
        if not isinstance(selector, dict):
            return None
        matched: set[str] | None = None
        for field in _SELECTOR_FIELDS:
            value = selector.get(field)
            if value is None:
                continue
            if not (isinstance(value, str) or (isinstance(value, list) and value
                                               and all(isinstance(v, str) for v in value))):
                return None
            names = set().union(*(self._label_index[field].get(v, set()) for v in _names(value)))
            matched = names if matched is None else matched & names
        return frozenset(self.labels if matched is None else matched)

    def check_rules(self) -> None:
        seen: dict[str, int] = {}
        for i, rule in enumerate(self.rules):
            name = _name(rule.get("name"))
            if name is not None and name in seen:
                self.error(("rules", i, "name"), f"rule '{name}' is declared twice (first as rules[{seen[name]}])")
            if name is not None:
                seen.setdefault(name, i)
            for side, end in enumerate(("before", "after")):
                selector = _map(rule.get(end))
                ok = self.check_selector_names(("rules", i, end), selector)
                if ok and selector and self._ends[i][side] == frozenset():
                    left_out = " once 'except' takes its labels out" if "except" in selector else ""
                    self.error(("rules", i, end), f"selector matches no label{left_out}")
            self.check_rule_relation(i, rule)

    def check_selector_names(self, path: JsonPath, selector: dict[str, Any]) -> bool:
        """False (with an error at each) when a selector at ``path``, or its ``except``, names an
        undeclared label, category or layer."""
        declared = {"label": self.labels, "category": self.categories, "layer": set(self.layer_names)}
        ok = True
        parts: tuple[tuple[JsonPath, dict[str, Any]], ...] = (
            (path, selector), ((*path, "except"), _map(selector.get("except"))))
        for where, part in parts:
            for field, names in declared.items():
                value = part.get(field)
                for j, item in enumerate(_names(value)):
                    at = (*where, field) + ((j,) if isinstance(value, list) else ())
                    ok &= self.require_declared(at, item, names, field)
        return ok

    def check_hazards(self) -> None:
        """A hazard's selectors name declared labels and match one; it forbids known primitives and
        tools some template uses (a tool no template names could never be forbidden anywhere)."""
        hazards = [h for h in _list(self.data.get("hazards")) if isinstance(h, dict)]
        resolved = [self.inheritance.resolved(name) for name in self.templates if not self.inheritance.in_cycle(name)]
        tools = {tool for template in resolved for tool in (_name(template.get("tool")),
                                                             _name(_map(template.get("hold")).get("tool"))) if tool}
        seen: set[str] = set()
        for i, hazard in enumerate(hazards):
            name = _name(hazard.get("name"))
            if name in seen:
                self.error(("hazards", i, "name"), f"hazard '{name}' is declared twice")
            seen.add(name or "")
            for end in ("part", "until"):
                selector = hazard.get(end)
                if isinstance(selector, dict) and self.check_selector_names(("hazards", i, end), selector) \
                        and self.selected(selector) == frozenset():
                    self.error(("hazards", i, end), "selector matches no label")
            forbid = _map(hazard.get("forbid"))
            for j, primitive in enumerate(_names(forbid.get("primitives"))):
                if primitive not in self.known_primitives:
                    self.error(("hazards", i, "forbid", "primitives", j), f"no executor knows the step "
                               f"'{primitive}'{did_you_mean(primitive, self.known_primitives)}")
            listed = forbid.get("tools")
            for j, tool in enumerate(_names(listed)):
                if tool not in tools:
                    path = ("hazards", i, "forbid", "tools") + ((j,) if isinstance(listed, list) else ())
                    self.error(path, f"no template uses the tool '{tool}'{did_you_mean(tool, sorted(tools))} "
                               f"(tools the templates use: {', '.join(sorted(tools)) or 'none'})")

    def check_rule_relation(self, i: int, rule: dict[str, Any]) -> None:
        """A sequence orders parts among themselves; a safety rule guards against any part left."""
        relation = _map(rule.get("relation")).get("type")
        before, after = self._ends[i]
        if relation == "sequence" and before is not None and after is not None and before != after:
            self.error(("rules", i, "after"), "a 'sequence' rule orders parts among themselves, so "
                       f"'before' and 'after' must select the same labels; before selects "
                       f"{', '.join(sorted(before)) or 'none'}, after {', '.join(sorted(after)) or 'none'}")
        guarded = (before or frozenset()) & (after or frozenset())
        if rule.get("kind") == "safety" and guarded:
            names = ", ".join(sorted(guarded))
            self.error(("rules", i, "after"), f"safety rule '{rule.get('name')}' can never be met: no {names} "
                       f"part may be started while a {names} part is left, and that part is one itself; a label "
                       f"cannot guard its own parts (order them with a 'sequence' rule instead)")
        if rule.get("kind") == "safety" and isinstance(relation, str) and relation != "all":
            self.error(("rules", i, "relation", "type"), f"a 'safety' rule holds while any 'before' part "
                       f"is left anywhere in the device, so its relation is 'all', not '{relation}'")

    def check_rule_sides(self) -> None:
        """Parts of different sides are never in one part graph: an ordering rule whose ends never
        share a side would link nothing, and is refused; one that only partly does is warned of."""
        side_of = {name: side for layer in self.layers
                   if (name := _name(layer.get("name"))) and (side := _name(layer.get("side")))}
        label_side: dict[str, str] = {}
        for name, label in self.labels.items():
            side = side_of.get(_name(_map(label).get("layer")) or "")
            if side:
                label_side[name] = side
        for i, (before, after) in enumerate(self._ends):
            rule = self.rules[i]
            if rule.get("kind") == "safety" or not before or not after:
                continue
            sides_a = {label_side[a] for a in before if a in label_side}
            sides_b = {label_side[b] for b in after if b in label_side}
            if not sides_a or not sides_b:
                continue
            shared = sides_a & sides_b
            name = rule.get("name")
            if not shared:
                self.error(("rules", i), f"rule '{name}' puts parts on side {_sides(sides_a)} before parts on "
                           f"side {_sides(sides_b)}, but the device is taken apart one side at a time and "
                           f"parts of different sides are never in one graph, so it would link nothing; "
                           f"the layer order already decides which side goes first, and a 'safety' rule "
                           f"holds across a reorientation")
            elif len(sides_a | sides_b) > 1:
                never = sorted(f"{a} -> {b}" for a in before for b in after
                               if label_side.get(a) != label_side.get(b))
                if never:
                    self.warn(("rules", i), f"rule '{name}' links labels of different sides, which never "
                              f"meet in one graph, so these pairs get no edge: {', '.join(never[:6])}"
                              f"{' ...' if len(never) > 6 else ''}")

    def check_templates(self) -> None:
        for name, template in self.templates.items():
            template = _map(template)
            path = ("templates", name)
            parent = template.get("extends")
            declared = parent is not None and self.require_declared((*path, "extends"), parent, self.templates,
                                                                    "template")
            if declared and self.inheritance.in_cycle(name):
                chain = self.inheritance.chain(name)
                what = "itself" if chain[-1] == name else "a cycle"
                self.error((*path, "extends"), f"template '{name}' extends {what}: {' -> '.join(chain)}")
                continue
            resolved = self.inheritance.resolved(name)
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
            self.check_step_vectors(path, step)

    def check_step_vectors(self, path: JsonPath, step: dict[str, Any]) -> None:
        """Directions must have a length; an approach axis is a whole orientation by itself."""
        orientation = step.get("orientation")
        if isinstance(orientation, dict) and "approach" in orientation:
            angles = [k for k in ("roll", "pitch", "yaw") if k in orientation]
            if angles:
                self.error((*path, "orientation"), f"give the orientation as roll/pitch/yaw or as an "
                           f"approach axis, not both (approach with {', '.join(angles)})")
            fault = _direction_fault(orientation["approach"])
            if fault:
                self.error((*path, "orientation", "approach"), f"an approach axis needs a direction: {fault} "
                           "(e.g. [0, 0, -1]: straight down)")
        primitive = step.get("primitive")
        fault = _direction_fault(step.get("axis")) if primitive in ("pull", "cut") else None
        if fault:
            self.error((*path, "axis"), f"a {primitive} needs a direction: {fault} (e.g. [-1, 0, 0]: along the "
                       "part's -x)")

    def check_version_features(self) -> None:
        """A version 1 pack reads as version 2, a version 2 pack as version 3; the features new in a
        version need that version."""
        version = self.data.get("egrap_pack")
        if version in (1, 2):
            for path, feature in self.format_3_features():
                self.error(path, f"{feature} is new in pack format 3; set 'egrap_pack: 3' (a version {version} "
                           "pack means the same as version 3)", key=True)
        if version != 1:
            return
        for path, feature in self.format_2_features():
            self.error(path, f"{feature} is new in pack format 2; set 'egrap_pack: 2' (a version 1 pack "
                       "means the same as version 2)", key=path[-1] in ("except", "expected_count", "tool",
                                                                        "orientation", "detector_classes", "cell",
                                                                        "detector"))

    def format_3_features(self) -> Iterable[tuple[JsonPath, str]]:
        if "hazards" in self.data:
            yield ("hazards",), "'hazards'"
        for name, template in self.templates.items():
            for key in ("within", "fallbacks"):
                if key in _map(template):
                    yield ("templates", name, key), f"a template's '{key}'"
            for key in ("tool", "motion"):
                if key in _map(_map(template).get("hold")):
                    yield ("templates", name, "hold", key), f"a hold's '{key}'"
            for j, step in enumerate(_list(_map(template).get("steps"))):
                primitive = _map(step).get("primitive")
                if primitive in FORMAT_3_PRIMITIVES and primitive in self.known_primitives:
                    yield ("templates", name, "steps", j, "primitive"), f"the '{primitive}' step"
        for name, label in self.labels.items():
            if "fallbacks" in _map(label):
                yield ("labels", name, "fallbacks"), "a label's 'fallbacks'"

    def format_2_features(self) -> Iterable[tuple[JsonPath, str]]:
        for key in ("detector_classes", "cell", "detector"):
            if key in self.data:
                yield (key,), f"'{key}'"
        for name, label in self.labels.items():
            if "expected_count" in _map(label):
                yield ("labels", name, "expected_count"), "'expected_count'"
        for i, rule in enumerate(self.rules):
            if rule.get("kind") == "safety":
                yield ("rules", i, "kind"), "rule kind 'safety'"
            if _map(rule.get("relation")).get("type") == "sequence":
                yield ("rules", i, "relation", "type"), "relation 'sequence'"
            for end in ("before", "after"):
                if "except" in _map(rule.get(end)):
                    yield ("rules", i, end, "except"), "'except' in a selector"
        for name, template in self.templates.items():
            template = _map(template)
            if "tool" in template:
                yield ("templates", name, "tool"), "a template's 'tool'"
            for j, step in enumerate(_list(template.get("steps"))):
                step = _map(step)
                primitive = step.get("primitive")
                if isinstance(primitive, str) and primitive in self.known_primitives \
                        and primitive not in FORMAT_1_PRIMITIVES | FORMAT_3_PRIMITIVES:
                    yield ("templates", name, "steps", j, "primitive"), f"the '{primitive}' step"
                if "orientation" in step:
                    yield ("templates", name, "steps", j, "orientation"), "a step's 'orientation'"

    def check_detector_classes(self) -> None:
        for detector_class, label in _map(self.data.get("detector_classes")).items():
            path = ("detector_classes", detector_class)
            if self.require_declared(path, label, self.labels, "label") and isinstance(label, str) \
                    and detector_class in self.labels and detector_class != label:
                self.error(path, f"'{detector_class}' is a label of its own, so it cannot stand for "
                           f"'{label}'", key=True)

    def check_reorientations(self) -> None:
        sides = {side for side in (_name(layer.get("side")) for layer in self.layers) if side}
        given = set()
        for i, item in enumerate(_list(self.data.get("reorientations"))):
            item = _map(item)
            for end in ("from", "to"):
                self.require_declared(("reorientations", i, end), item.get(end), sides, "side")
            template = item.get("template")
            if self.require_declared(("reorientations", i, "template"), template, self.templates, "template") \
                    and isinstance(template, str) and not self.inheritance.in_cycle(template):
                self.check_reorientation_hold(i, template)
            given.add((_name(item.get("from")), _name(item.get("to"))))
        if any(None in pair for pair in given):
            return  # a reorientation of the wrong shape (reported by the schema) may be the one missing
        for i in range(1, len(self.layers)):
            before, after = self.layers[i - 1], self.layers[i]
            pair = (_name(before.get("side")), _name(after.get("side")))
            if None not in pair and pair[0] != pair[1] and pair not in given:
                self.error(("layers", i, "side"),
                           f"layers {before.get('name')} ({pair[0]}) and {after.get('name')} ({pair[1]}) "
                           f"need a reorientation from '{pair[0]}' to '{pair[1]}'")

    def check_reorientation_hold(self, index: int, template: str) -> None:
        """A reorientation is one arm turning the device; nothing schedules a second arm to hold."""
        if "hold" not in self.inheritance.resolved(template):
            return
        where = "has" if "hold" in _map(self.templates[template]) else "inherits"
        self.error(("reorientations", index, "template"),
                   f"template '{template}' {where} a 'hold', but a reorientation runs on one arm and "
                   "no second arm is scheduled to hold for it; use a template without 'hold' here")

    def check_hold_motions(self) -> None:
        """A hold's ``motion`` lifts the part on a vacuum seal: only a capability that seals a cup
        (``MOTION_CAPABILITIES``) can make it."""
        for name, template in self.templates.items():
            hold = _map(_map(template).get("hold"))
            capability = hold.get("capability")
            if "motion" in hold and isinstance(capability, str) and capability not in MOTION_CAPABILITIES:
                self.error(("templates", name, "hold", "motion"), f"template '{name}' has a hold with a 'motion' "
                           f"on capability '{capability}', which cannot lift a part (a motion seals a cup on it "
                           f"and lifts it); hold with {' or '.join(sorted(MOTION_CAPABILITIES))}, or drop the "
                           "'motion'", key=True)

    def check_windows(self) -> None:
        """Every ``within`` can be kept: its ``after`` is a template each chain that runs it runs
        earlier, the time the actions in between are given (``given_seconds``) fits in the window,
        it needs one arm (a hold would need two free at once) and no reorientation runs it."""
        for name in self.templates:
            resolved = {} if self.inheritance.in_cycle(name) else self.inheritance.resolved(name)
            window = _map(resolved.get("within"))
            after, seconds = window.get("after"), window.get("seconds")
            if not isinstance(after, str) or not isinstance(seconds, (int, float)):
                continue  # none, or of the wrong shape (the schema reports it)
            own = "within" in _map(self.templates[name])
            path: JsonPath = ("templates", name, "within") if own else ("templates", name)
            if not self.require_declared((*path, "after") if own else path, after, self.templates, "template"):
                continue
            if "hold" in resolved:
                self.error(path, f"template '{name}' has a 'hold' and a 'within': a held action needs two "
                                 "arms free together when its window closes, and the scheduler keeps one arm "
                                 "for a window; give the window to an action without a hold")
            for i, item in enumerate(_list(self.data.get("reorientations"))):
                if _map(item).get("template") == name:
                    self.error(("reorientations", i, "template"), f"template '{name}' has a 'within', but a "
                               "reorientation belongs to no part's chain; use a template without 'within'")
            for label, chain in self.label_chains():
                for end in (i for i, action in enumerate(chain) if action == name):
                    self.check_window(label, chain, end, after, float(seconds), path)

    def check_fallbacks(self) -> None:
        """Every fallback list, a template's or a label's for one of its templates, is sound
        (``check_fallback_list``), and no chain of fallbacks comes back to where it began; a
        reorientation's template has none (a turn is tried again by its retry policy alone); a
        label's list is for a template its parts run (an action of its chain, or a fallback of one)."""
        graph = {name: self.check_fallback_list(("templates", name, "fallbacks"), name, _map(raw).get("fallbacks"))
                 for name, raw in self.templates.items()}
        for i, item in enumerate(_list(self.data.get("reorientations"))):
            template = _name(_map(item).get("template"))
            if graph.get(template or ""):
                self.error(("reorientations", i, "template"), f"template '{template}' has 'fallbacks', but a "
                           "reorientation is tried again by its retry policy alone; use a template without them")
        self.check_fallback_cycles(graph, set(graph))
        for label, raw in self.labels.items():
            own = _map(_map(raw).get("fallbacks"))
            path: JsonPath = ("labels", label, "fallbacks")
            overrides = {template: self.check_fallback_list((*path, template), template, listed)
                         for template, listed in own.items()
                         if self.require_declared((*path, template), template, self.templates, "template")}
            if not overrides:
                continue
            chain = {a for a in _list(_map(raw).get("actions")) if isinstance(a, str) and a in self.templates}
            runs = _reachable({**graph, **overrides}, chain)
            for template in sorted(set(overrides) - runs):
                self.error((*path, template), f"label '{label}' never runs template '{template}' (its actions and "
                           f"their fallbacks: {', '.join(sorted(runs)) or 'none'}), so this list would never apply",
                           key=True)
            self.check_fallback_cycles({**graph, **overrides}, set(overrides), label)

    def check_fallback_list(self, path: JsonPath, owner: str, listed: Any) -> set[str]:
        """One list of fallbacks (at ``path``, for template ``owner``): each names a declared template
        other than ``owner``, for reasons no earlier entry takes; the declared templates it names."""
        taken: dict[str, int] = {}
        uses: set[str] = set()
        for i, fallback in enumerate(_list(listed)):
            use = _map(fallback).get("use")
            if self.require_declared((*path, i, "use"), use, self.templates, "template") and isinstance(use, str):
                uses.add(use)
                if use == owner:
                    self.error((*path, i, "use"), f"template '{owner}' falls back on itself; a try of the same "
                               "template again is its 'retry' (tries and offsets), a fallback names another template")
            for j, reason in enumerate(_names(_map(fallback).get("on"))):
                if reason in taken:
                    self.error((*path, i, "on", j), f"reason '{reason}' is taken by fallbacks[{taken[reason]}] "
                               f"already (the first fallback that lists a reason takes over), so this one never "
                               f"would; list '{reason}' in one fallback only")
                taken.setdefault(reason, i)
        return uses - {owner}

    def check_fallback_cycles(self, graph: dict[str, set[str]], through: set[str], label: str | None = None) -> None:
        """One error per cycle of ``graph`` (template -> the templates its fallbacks name) that runs
        through one of the templates ``through``, at the list of the first of them: ``label``'s for
        it where given, else the template's own."""
        for component in strongly_connected(graph):
            if len(component) > 1 and component & through:
                start = min(component & through)
                cycle = shortest_cycle(graph, start, component)
                where = ("labels", label, "fallbacks", start) if label else ("templates", start, "fallbacks")
                self.error(where, f"the fallbacks form a cycle, so a failing part would be tried for ever: "
                           f"{' -> '.join([*cycle, start])}; end the chain with a template that has no fallback "
                           "back into it")

    def check_window(self, label: str, chain: list[str], end: int, after: str, seconds: float,
                     path: JsonPath) -> None:
        """The window of the ``end``-th action of ``label``'s ``chain`` (``seconds`` from the end of an
        ``after`` action) opens earlier in the chain and can be met; errors at ``path``, the template's
        ``within`` (its ``seconds``) or the template itself where it inherits the window."""
        opening = next((i for i in range(end - 1, -1, -1) if chain[i] == after), None)
        if opening is not None:
            between = chain[opening + 1:end]
        else:  # a related part's: the rest of its chain after 'after', then this chain up to the windowed action
            related = [other for other in self.related_before(label) if after in other[1]]
            if not related:
                self.error(("labels", label, "actions", end), f"'{chain[end]}' must start within {seconds:g} s "
                           f"after '{after}', but label '{label}' runs no '{after}' before it and no precedence "
                           f"or access rule puts a label that runs '{after}' before it; list '{after}' earlier "
                           "in its actions or order such a label first")
                return
            between = min(([*other[len(other) - other[::-1].index(after):], *chain[:end]] for _, other in related),
                          key=lambda names: sum(map(self.given_seconds, names)))
        needed = sum(self.given_seconds(t) for t in between)
        if needed > seconds:
            self.error((*path, "seconds") if path[-1] == "within" else path,
                       f"the window of {seconds:g} s from '{after}' to '{chain[end]}' cannot be met on label "
                       f"'{label}': {', '.join(between)} in between take at least {needed:g} s (their dwells "
                       f"and rotation times); make the window at least {needed:g} s or run less in between")

    def related_before(self, label: str) -> list[tuple[str, list[str]]]:
        """The labels (with their chains) that a precedence or access rule puts before ``label``."""
        chains = dict(self.label_chains())
        before = {b for i, (b_set, a_set) in enumerate(self._ends) if self.rules[i].get("kind") != "safety"
                  and b_set is not None and a_set is not None and label in a_set for b in b_set}
        return [(name, chains[name]) for name in sorted(before) if name in chains and name != label]

    def label_chains(self) -> Iterator[tuple[str, list[str]]]:
        """Each label's name and its chain of action names (the names only)."""
        for label, raw in self.labels.items():
            yield label, [a for a in _list(_map(raw).get("actions")) if isinstance(a, str)]

    def given_seconds(self, template: str) -> float:
        """The time a template's steps are given outright (dwells, rotations by ``duration``): the
        least any executor takes for it, the moves on top."""
        if template not in self.templates or self.inheritance.in_cycle(template):
            return 0.0
        total = 0.0
        for step in _list(self.inheritance.resolved(template).get("steps")):
            step = _map(step)
            for key in ("dwell", "duration"):
                value = step.get(key)
                if isinstance(value, (int, float)) and not isinstance(value, bool) \
                        and (key == "dwell" or step.get("primitive") == "rotate"):
                    total += value
        return total

    def check_tie_breaks(self) -> None:
        keys = _list(self.data.get("tie_breaks"))
        if "short_move" in keys and keys[-1] != "short_move":
            self.error(("tie_breaks", keys.index("short_move")),
                       "'short_move' orders the parts that tie on every other key, so it must come last")

    def rule_graph(self) -> dict[Any, set[Any]]:
        """Labels and rules as nodes, each with its successors: label -> rule for its 'before'
        labels, rule -> label for its 'after' labels, so a rule over n and m labels costs n + m
        edges, not n * m."""
        graph: dict[Any, set[Any]] = {}
        for i, (before, after) in enumerate(self._ends):
            if before is None or after is None or self.rules[i].get("kind") == "safety":
                continue  # a safety rule makes no edges: it stops the run instead of waiting
            node = ("rule", i)
            graph[node] = {("label", b) for b in after}
            for label in [*before, *after]:
                graph.setdefault(("label", label), set())
            for a in before:
                graph[("label", a)].add(node)
        return graph

    def check_rule_cycles(self) -> None:
        """One located error per group of labels the rules order in a circle.

        A ``covers`` edge always points down (the covering part is higher), so a circle made of
        ``covers`` edges alone cannot happen among real parts; a circle through any other rule can.
        """
        graph = self.rule_graph()
        covers = {i for i, rule in enumerate(self.rules)
                  if _map(rule.get("relation")).get("type") in _UNORDERED}
        for component in strongly_connected(graph):
            ordering = sorted(i for kind, i in component if kind == "rule" and i not in covers)
            if len(component) < 2 or not ordering:
                continue
            cycle = shortest_cycle(graph, ("rule", ordering[0]), component)
            hops = [(cycle[k - 1][1], cycle[k + 1][1], cycle[k][1])
                    for k in range(len(cycle)) if cycle[k][0] == "rule"]
            start = min(range(len(hops)), key=lambda h: hops[h][2])
            hops = hops[start:] + hops[:start]
            chain = ", ".join(f"{a} -> {b} ({_map(self.rules[r]).get('name')})" for a, b, r in hops)
            self.error(("rules", hops[0][2]), f"the rules form a cycle, so no order exists: {chain}")

    def check_reach(self) -> None:
        in_rules: set[str] = set()
        for before, after in self._ends:
            in_rules.update(before or ())
            in_rules.update(after or ())
        if len(self.labels) > 1:
            for name in self.labels:
                if name not in in_rules:
                    self.error(("labels", name), f"label '{name}' is in no rule, so nothing orders "
                                                 "it against the other parts", key=True)
        used = {t for label in self.labels.values() for t in _names(_map(label).get("actions"))}
        used |= {n for r in _list(self.data.get("reorientations")) if (n := _name(_map(r).get("template")))}
        used |= {n for t in self.templates.values() if (n := _name(_map(t).get("extends")))}
        lists = [*(_map(t).get("fallbacks") for t in self.templates.values()),
                 *(listed for label in self.labels.values() for listed in _map(_map(label).get("fallbacks")).values())]
        used |= {use for listed in lists for f in _list(listed) if (use := _name(_map(f).get("use")))}
        for name in self.templates:
            if name not in used:
                self.warn(("templates", name), f"template '{name}' is used by no label or "
                                               "reorientation", key=True)


def _reachable(graph: Mapping[str, set[str]], start: Iterable[str]) -> set[str]:
    """``start`` and every node ``graph`` (node -> its successors) leads to from it."""
    seen, todo = set(start), list(start)
    while todo:
        for nxt in graph.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def _sides(sides: set[str]) -> str:
    return " or ".join(f"'{s}'" for s in sorted(sides))


def _direction_fault(vector: Any) -> str | None:
    """Why a vec3 gives no direction (none, or one too short to be turned into a unit vector), or None;
    a vector of the wrong shape is the shape check's to report."""
    if not (isinstance(vector, list) and len(vector) == 3 and all(isinstance(v, (int, float)) for v in vector)):
        return None
    if all(v == 0 for v in vector):
        return "[0, 0, 0] has none"
    length = math.hypot(*vector)
    if length < MIN_DIRECTION:
        return f"{vector} is too short to give one (length {length:.3g}, under {MIN_DIRECTION:g})"
    return None


def strongly_connected(graph: Mapping[Any, set[Any]]) -> list[set[Any]]:
    """The strongly connected components of ``graph`` (each node's successors): Tarjan's algorithm,
    with a stack of its own instead of recursion."""
    index: dict[Any, int] = {}
    low: dict[Any, int] = {}
    stack: list[Any] = []  # the nodes visited whose component is still open, and the same as a set
    open_: set[Any] = set()
    components: list[set[Any]] = []

    def visit(node: Any) -> Iterator[Any]:
        index[node] = low[node] = len(index)
        stack.append(node)
        open_.add(node)
        return iter(graph[node])

    for root in graph:
        if root in index:
            continue
        work = [(root, visit(root))]
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    work.append((nxt, visit(nxt)))
                    break
                if nxt in open_:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component: set[Any] = set()
                    while node not in component:
                        component.add(stack.pop())
                    open_.difference_update(component)
                    components.append(component)
    return components


def shortest_cycle(graph: Mapping[Any, set[Any]], start: Any, within: set[Any]) -> list[Any]:
    """The nodes of a shortest cycle through ``start`` inside one strongly connected ``within``
    (``start`` first, not repeated at the end); neighbours are tried in sorted order."""
    parents: dict[Any, Any] = {start: None}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        for nxt in sorted(graph[node]):
            if nxt == start:
                path = [node]
                while parents[path[-1]] is not None:
                    path.append(parents[path[-1]])
                return path[::-1]
            if nxt in within and nxt not in parents:
                parents[nxt] = node
                queue.append(nxt)
    raise ValueError(f"{start} is on no cycle")  # pragma: no cover - the caller passes an SCC member


def check_meaning(document: Document, known_primitives: Iterable[str], *,
                  reach: bool = True) -> list[Problem]:
    """Every meaning problem of a pack document; ``reach=False`` leaves out the check that every
    label and template is used (on a pack with shape errors it would only echo them)."""
    return PackMeaning(document, known_primitives, reach=reach).run()
