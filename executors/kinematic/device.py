"""The kinematic executor's device: the parts as ground truth, which are gone, which were undone in
place, and what still holds.

A part is gone once an action that carries it to a bin succeeds (from that action's end on), and
with it the captive screws and connectors mounted on it (they belong to it; any other part on it
stays in the device). A fastener may instead be undone where it is: a screw loosened by
a ``rotate`` (state ``loosened``), a connector pulled or pried off its socket (state ``unplugged``);
it stays in the device, seen by a scan in that state, and holds nothing from then on.

A glued part (a device model's ``adhesive``) is held by its glue as well, until the glue lets go
(``sim.adhesive``: cut while soft from a recent heat, or its pull tabs pulled); the executor tells
its joint of each heat, cut and pull on the part.

What holds a part comes from one of two places:

- a device model's relations (``Fastening.of_model``): a screw holds its host and the part it
  threads into, a mated connector its host and the part it mates with (never the chassis), a
  captive screw stays in its host (carrying it to a bin meets resistance while the host is there);
- without them (a scene, which has no relations), geometry: a part whose label is of a fastener
  category holds a part while it lies on the same side, inside the part's footprint and at or
  above it.

Both are decided apart from the pack's rules.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from engine.errors import EgrapError
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from engine.spatial import GridIndex
from sim.adhesive import Adhesive, GlueJoint

if TYPE_CHECKING:  # a model's relations are read from it; the device needs nothing else of the sim
    from sim.model import DeviceModel

_EPS = 1e-9
LOOSENED, UNPLUGGED = "loosened", "unplugged"
# the primitive that undoes a fastener in place, and the state it leaves
_UNDONE_BY = {LOOSENED: ("rotate",), UNPLUGGED: ("pull", "pry")}


@dataclass(frozen=True)
class Fastening:
    """What holds what in one device: ``holds`` (a fastener -> the parts it holds while fastened),
    ``hosts`` (a captive screw or a connector -> the part it is mounted on and leaves with),
    ``captive`` (screws that stay in their host once loosened), ``undone`` (a fastener -> the state it
    is left in once undone), ``glue`` (a glued part -> its adhesive)."""

    holds: Mapping[str, tuple[str, ...]]
    hosts: Mapping[str, str]
    captive: frozenset[str]
    undone: Mapping[str, str]
    glue: Mapping[str, Adhesive] = field(default_factory=dict)

    @classmethod
    def of_model(cls, model: DeviceModel) -> Fastening:
        """The relations a device model states (``DeviceModel.held_by``, hosts, captive screws)."""
        parts = model.parts.values()
        holds = {p.id: model.held_by(p.id) for p in parts if model.held_by(p.id)}
        undone = {p.id: LOOSENED if p.is_screw else UNPLUGGED for p in parts
                  if p.is_screw or p.connector is not None}
        return cls(holds, {p.id: p.host for p in parts if p.host is not None and (p.captive or p.connector)},
                   frozenset(p.id for p in parts if p.captive), undone, model.glued())


class KinematicDevice:
    """Every part physically in the device, on every side, when each left it and what state each
    was left in."""

    def __init__(self, pack: Pack, parts: Iterable[PartInstance], fastener_categories: frozenset[str],
                 fastening: Fastening | None = None):
        undeclared = sorted(fastener_categories - set(pack.categories))
        if undeclared:
            raise EgrapError(
                f"executor 'kinematic' takes parts of categor{'ies' if len(undeclared) > 1 else 'y'} "
                f"{', '.join(undeclared)} as fasteners, but pack '{pack.name}' declares no such category "
                f"(categories: {', '.join(pack.categories)}); set KinematicSettings.fastener_categories "
                f"to the pack's fastener categories (empty for a device held by none)")
        self.parts: dict[str, PartInstance] = {}
        self.side: dict[str, str] = {}
        self.gone_at: dict[str, float] = {}
        self.undone_at: dict[str, tuple[str, float]] = {}  # part -> (state, since when)
        self.fastening = fastening
        self.glue = {p: GlueJoint(a) for p, a in fastening.glue.items()} if fastening else {}
        self._fasteners: dict[str, GridIndex] = {}  # side -> fastener positions (geometry only)
        self._undone: dict[str, str] = {}  # fastener -> the state it is left in once undone
        fastener_labels = {name for name, label in pack.labels.items() if label.category in fastener_categories}
        for part in parts:
            if part.id in self.parts:
                continue  # seen again (a reveal of a part the scene already has)
            self.parts[part.id] = part
            side = self.side[part.id] = pack.side_of(part.label)
            if fastening is None and part.label in fastener_labels:
                x, y = part.xy
                self._fasteners.setdefault(side, GridIndex()).insert(part.id, (x, y, x, y))
                self._undone[part.id] = LOOSENED
        if fastening is not None:
            strangers = sorted((set(fastening.hosts) | set(fastening.glue)) - set(self.parts))
            if strangers:
                raise EgrapError(f"executor 'kinematic': the device's relations name part(s) "
                                 f"{', '.join(strangers[:5])} that are not among the parts it was given")
            self._undone = dict(fastening.undone)

    def require(self, part_id: str, action: str, at: float) -> PartInstance:
        """The part an action works on; an action on a part that is not (or no longer) there is a
        fault of whoever sent it, never a silent success."""
        part = self.parts.get(part_id)
        if part is None:
            raise EgrapError(f"executor 'kinematic': {action} works on '{part_id}', which is not in the "
                             f"device it was given (load_device)")
        gone = self.gone_at.get(part_id)
        if gone is not None and gone < at - _EPS:  # at the instant it left, a holding arm may let go
            raise EgrapError(f"executor 'kinematic': {action} at {at:.2f} s works on '{part_id}', which "
                             f"left the device at {gone:.2f} s")
        return part

    def fastened(self, part_id: str, at: float) -> bool:
        """Whether the part is still in the device at ``at`` and not undone in place by then."""
        undone = self.undone_at.get(part_id)
        return not self.gone_by(part_id, at) and (undone is None or undone[1] > at + _EPS)

    def holding(self, part: PartInstance, at: float) -> list[str]:
        """What still holds ``part`` at time ``at``: the fasteners in place that hold it down and, for
        a captive screw, the host it stays in."""
        if self.fastening is None:
            return self._holding_by_geometry(part, at)
        fastening = self.fastening
        found = [f for f, held in fastening.holds.items()
                 if part.id in held and f != part.id and self.fastened(f, at)]
        host = fastening.hosts.get(part.id)
        if part.id in fastening.captive and host is not None and not self.gone_by(host, at):
            found.append(host)
        return sorted(found)

    def _holding_by_geometry(self, part: PartInstance, at: float) -> list[str]:
        grid = self._fasteners.get(self.side[part.id])
        if grid is None:
            return []
        return sorted(f for f in grid.overlapping(part.footprint.bbox)
                      if f != part.id and self.fastened(f, at)
                      and self.parts[f].position[2] >= part.position[2] - _EPS
                      and part.footprint.distance_outside(self.parts[f].xy) <= _EPS)

    def undo(self, part_id: str, primitives: Iterable[str], at: float) -> str | None:
        """A fastener an action undid in place (its steps ran ``primitives``) takes the state that
        leaves from ``at`` on and holds nothing more; the state, or None for a part it does not undo."""
        state = self._undone.get(part_id)
        if state is None or part_id in self.undone_at or not set(_UNDONE_BY[state]) & set(primitives):
            return None
        self.undone_at[part_id] = (state, at)
        return state

    def state_at(self, part_id: str, at: float) -> str | None:
        """The state a part was left in (``loosened``, ``unplugged``) by ``at``; None: as it came."""
        undone = self.undone_at.get(part_id)
        return undone[0] if undone is not None and undone[1] <= at + _EPS else None

    def gone_by(self, part_id: str, at: float) -> bool:
        """Whether the part has left the device by time ``at``."""
        gone = self.gone_at.get(part_id)
        return gone is not None and gone <= at + _EPS

    def remove(self, part_id: str, at: float) -> None:
        """The part leaves at ``at``, with the captive screws and connectors still mounted on it."""
        self.gone_at[part_id] = at
        hosts = self.fastening.hosts if self.fastening else {}
        for child in [p for p, host in hosts.items() if host == part_id and p not in self.gone_at]:
            self.remove(child, at)

    def settle(self, part_id: str, at: float) -> None:
        """A part whose removal a journal records, rebuilt: a captive screw or a connector was undone
        in place; any other part left the device."""
        captive = self.fastening is not None and part_id in self.fastening.captive
        if self._undone.get(part_id) == UNPLUGGED or captive:
            self.undone_at.setdefault(part_id, (self._undone[part_id], at))
        else:
            self.remove(part_id, at)
