"""Sides of a device: which is up, which parts wait on the others, and which to turn to next."""
from __future__ import annotations

from collections.abc import Iterable

from engine.geometry import Vec3
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from engine.suggest import did_you_mean


def sides_in_order(pack: Pack) -> list[str]:
    """The sides in the order the pack's layers first use them."""
    seen: list[str] = []
    for layer in pack.layers:
        if layer.side not in seen:
            seen.append(layer.side)
    return seen


def side_problem(pack: Pack, side: str) -> str | None:
    """Why ``side`` is not a side of ``pack`` (None when it is): the one check of a named side."""
    sides = sides_in_order(pack)
    if side in sides:
        return None
    return (f"side '{side}' is not a side of pack '{pack.name}' (sides: {', '.join(sides)})"
            f"{did_you_mean(side, sides)}")


def starting_side(pack: Pack, side: str | None) -> str:
    """The side up at the start: the one given, else the pack's first."""
    return side or sides_in_order(pack)[0]


def split_by_side(pack: Pack, parts: Iterable[PartInstance]) -> dict[str, list[PartInstance]]:
    by_side: dict[str, list[PartInstance]] = {}
    for part in parts:
        by_side.setdefault(pack.side_of(part.label), []).append(part)
    return by_side


def next_side(pack: Pack, current: str, waiting: Iterable[str]) -> str | None:
    """The first side after ``current`` in layer order (wrapping round) that has parts waiting."""
    sides = sides_in_order(pack)
    waiting = set(waiting)
    start = sides.index(current)
    return next((s for s in sides[start + 1:] + sides[:start] if s in waiting), None)


def centroid(parts: Iterable[PartInstance], default: Vec3) -> Vec3:
    """Where the device is, taken as the centre of its parts (``default`` when there are none)."""
    parts = list(parts)
    if not parts:
        return default
    return tuple(sum(p.position[i] for p in parts) / len(parts) for i in range(3))  # type: ignore[return-value]
