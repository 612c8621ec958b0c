"""Parts kept across frames: duplicates in a frame merged inside a spatial gate (averaged), then
class-consistent nearest-neighbour association with the tracks, a light exponential moving average
of each track's position, and appear / disappear events for the part graph. One small part read
under two labels (a clamp screw's head also taken for an actuator screw) is one part: the
better-evidenced label's.

Association is done on world positions (the lifted centroids), which is the image-space matching
of the paper once the camera moves between frames."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from egrap.perception.lifting import Lifted
from engine.protocols.perception import PartEvent, TrackedPart, TrackEvent

MIN_GATE = 0.004        # m: the smallest association / merge gate (screws 8 mm apart stay apart)
GATE_FRACTION = 0.3     # of a part's smaller extent: big parts get a wider gate
SMALL_PART = 0.012      # m: a part no larger than this either way (a screw head, a connector) fills its spot
SAME_SIZE = 2.0         # extents this alike (the larger over the smaller, either way) are of one size


@dataclass(frozen=True, slots=True)
class TrackSettings:
    ema: float = 0.4         # weight of a new observation in the smoothed position
    min_hits: int = 2        # observations before a track counts as a part
    max_missed: int = 3      # frames a part in view may go unseen before it disappears (it can come back)


@dataclass
class _Track:
    id: int
    label: str
    position: np.ndarray
    extent: np.ndarray
    confidence: float
    hits: int = 1
    missed: int = 0
    last_seen: float = 0.0
    announced: bool = False
    clipped: bool = False  # every view of it so far was cut off by the image's border
    lost: bool = False     # missed too often: not a part now; if it was one, a sighting in its gate brings it back


def gate(extent: Sequence[float] | np.ndarray) -> float:
    return max(MIN_GATE, GATE_FRACTION * float(min(extent)))


def merge_duplicates(found: Sequence[Lifted]) -> list[Lifted]:
    """Detections of one frame with the same label inside each other's gate, averaged into one."""
    out: list[list[Lifted]] = []
    for item in sorted(found, key=lambda d: -d.confidence):
        for group in out:
            head = group[0]
            if head.label == item.label and np.linalg.norm(head.position - item.position) <= gate(head.extent):
                group.append(item)
                break
        else:
            out.append([item])
    return [Lifted(g[0].label, max(d.confidence for d in g), np.mean([d.position for d in g], axis=0),
                   _pair(np.mean([d.extent for d in g], axis=0)), all(d.clipped for d in g)) for g in out]


@dataclass
class Tracker:
    settings: TrackSettings = field(default_factory=TrackSettings)
    tracks: list[_Track] = field(default_factory=list)
    _next: int = 1

    def update(self, found: Sequence[Lifted], time: float,
               in_view: Callable[[np.ndarray], bool] = lambda _: True) -> list[PartEvent]:
        """Fold one frame's lifted detections in; ``in_view`` says whether a point is in this frame
        (a part out of view is not missed)."""
        s = self.settings
        merged = merge_duplicates(found)
        pairs = sorted(((float(np.linalg.norm(t.position - d.position)), ti, di)
                        for ti, t in enumerate(self.tracks) for di, d in enumerate(merged) if t.label == d.label),
                       key=lambda p: p[0])
        used_t, used_d = set(), set()
        for distance, ti, di in pairs:
            track = self.tracks[ti]
            if ti in used_t or di in used_d or distance > gate(track.extent):
                continue
            used_t.add(ti)
            used_d.add(di)
            d = merged[di]
            if not d.clipped or track.clipped:  # a view that cuts the part off says less of its size and centre
                weight = 1.0 if track.clipped and not d.clipped else s.ema
                track.position = (1 - weight) * track.position + weight * d.position
                track.extent = (1 - weight) * track.extent + weight * np.asarray(d.extent)
                track.clipped = d.clipped
            track.confidence = max(track.confidence, d.confidence)
            track.hits, track.missed, track.last_seen = track.hits + 1, 0, time
        events = []
        for ti in used_t:  # a lost track seen again: the same part, back under its id with its evidence
            track = self.tracks[ti]
            if track.lost:
                track.lost = False
                events.append(PartEvent(TrackEvent.appeared, track.id, track.label, _vec(track.position), time))
        for di, d in enumerate(merged):
            if di not in used_d:
                self.tracks.append(_Track(self._next, d.label, d.position.copy(), np.asarray(d.extent, float),
                                          d.confidence, last_seen=time, clipped=d.clipped))
                self._next += 1
        for ti, track in enumerate(self.tracks):
            if track.lost:
                continue
            if ti not in used_t and track.last_seen != time and in_view(track.position):
                track.missed += 1
            if not track.announced and track.hits >= s.min_hits:
                track.announced = True
                events.append(PartEvent(TrackEvent.appeared, track.id, track.label, _vec(track.position), time))
            if track.missed > s.max_missed:
                track.lost = True
                if track.announced:
                    events.append(PartEvent(TrackEvent.disappeared, track.id, track.label, _vec(track.position),
                                            time))
        # a lost track that was never a part is dropped (a stray detection's sightings do not pile up)
        self.tracks = [t for t in self.tracks if t.announced or not t.lost]
        return events

    def parts(self) -> list[TrackedPart]:
        """The confirmed parts (seen at least ``min_hits`` times), less any a better-evidenced one
        under another label stands for (``_shadows``: one head read as two kinds of screw)."""
        confirmed = [t for t in self.tracks if t.hits >= self.settings.min_hits and not t.lost]
        return [TrackedPart(t.id, t.label, _vec(t.position), (float(t.extent[0]), float(t.extent[1])),
                            t.confidence, t.hits, t.last_seen)
                for t in confirmed if not any(_shadows(other, t) for other in confirmed)]


def _shadows(other: _Track, track: _Track) -> bool:
    """Whether ``other`` is the part ``track`` was taken for, under another label: both small parts
    (``SMALL_PART``) of one size (``SAME_SIZE``) inside each other's gate, where two such parts cannot
    both be, and ``other`` seen more often (or as often and more surely)."""
    if other.label == track.label:
        return False
    larger, smaller = np.maximum(other.extent, track.extent), np.minimum(other.extent, track.extent)
    alike = bool(np.all(larger <= SMALL_PART) and np.all(larger <= SAME_SIZE * smaller))
    near = float(np.linalg.norm(other.position - track.position)) <= gate(smaller)
    return alike and near and (other.hits, other.confidence) > (track.hits, track.confidence)


def _pair(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _vec(p: np.ndarray) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))
