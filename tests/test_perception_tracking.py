"""From boxes to parts: depth lifting through K and the camera pose, duplicate merging, class-
consistent association with EMA smoothing, appear / disappear events."""
from __future__ import annotations

import numpy as np
import pytest

from egrap.perception.lifting import Lifted, lift, median_depth
from egrap.perception.tracking import Tracker, TrackSettings, merge_duplicates
from egrap.perception.truth_match import match_parts
from engine.protocols.perception import Detection, TrackedPart, TrackEvent
from engine.scene.model import PartInstance

K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def _looking_down(eye: tuple[float, float, float]) -> np.ndarray:
    """Camera-to-world for a camera at ``eye`` looking straight down (image x = world x, image y = -y)."""
    pose = np.eye(4)
    pose[:3, :3] = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]])
    pose[:3, 3] = eye
    return pose


def test_lift_back_projects_the_box_centre_at_its_depth() -> None:
    depth = np.full((480, 640), 0.3, np.float32)
    pose = _looking_down((0.1, 0.2, 0.3))  # the table z = 0 is 0.3 m below
    box = (319.5 + 50 - 5, 239.5 - 100 - 5, 319.5 + 50 + 5, 239.5 - 100 + 5)
    found = lift(Detection("screw", 0.9, box), depth, K, pose)
    assert found is not None
    assert found.position == pytest.approx((0.1 + 0.03, 0.2 + 0.06, 0.0), abs=1e-7)  # float32 depth
    assert found.extent == pytest.approx((0.006, 0.006))


def test_a_large_parts_centre_is_its_whole_top_face_not_its_box() -> None:
    """A 40 mm plate 10 mm above the table, its box 3 mm off: the plate's centre from the depth; with
    a block lying over half the plate, what shows of the face is a piece, and the box's centre stays."""
    pose = _looking_down((0.0, 0.0, 0.3))
    depth = np.full((480, 640), 0.3, np.float32)
    half = round(0.02 * 500 / 0.29)  # px: the plate's half side at its depth
    depth[239 - half:240 + half, 319 - half:320 + half] = 0.29
    shift = 0.003 * 500 / 0.29  # px: 3 mm along the image's x
    box = (319.5 - half + shift, 239.5 - half, 319.5 + half + shift, 239.5 + half)
    found = lift(Detection("lid", 0.9, box), depth, K, pose)
    assert found is not None
    assert found.position[:2] == pytest.approx((0.0, 0.0), abs=0.0005) and found.position[2] == pytest.approx(0.01)
    depth[239 - half:240 + half, 320:320 + half] = 0.28  # a block over the plate's +x half
    covered = lift(Detection("lid", 0.9, box), depth, K, pose)
    assert covered is not None and covered.position[0] == pytest.approx(0.003, abs=0.0005)


def test_median_depth_widens_past_drop_outs_and_gives_up() -> None:
    depth = np.full((100, 100), 0.5, np.float32)
    depth[44:57, 44:57] = 0.0  # no returns over the neighbourhoods of 3 and 6 px
    depth[50, 50] = 9.0        # one outlier inside does not count
    assert median_depth(depth, 50, 50) == pytest.approx(0.5)
    depth[:, :] = 0.0
    assert median_depth(depth, 50, 50) is None
    assert lift(Detection("lid", 0.5, (40, 40, 60, 60)), depth, K, np.eye(4)) is None


def _at(label: str, x: float, y: float, size: float = 0.006, confidence: float = 0.9) -> Lifted:
    return Lifted(label, confidence, np.array([x, y, 0.02]), (size, size))


def test_duplicates_inside_the_gate_are_averaged_per_class() -> None:
    merged = merge_duplicates([_at("screw", 0.0, 0.0), _at("screw", 0.002, 0.0, confidence=0.95),
                               _at("screw", 0.010, 0.0), _at("lid", 0.001, 0.0, 0.1)])
    screws = sorted((m for m in merged if m.label == "screw"), key=lambda m: m.position[0])
    assert [round(float(m.position[0]), 4) for m in screws] == [0.001, 0.010]
    assert screws[0].confidence == 0.95
    assert [m.label for m in merged].count("lid") == 1


def test_one_head_read_under_two_labels_is_one_part_the_better_evidenced() -> None:
    """A clamp screw's head taken for an actuator screw in two views of three is one part, the clamp
    screw; a different small part 8 mm away, and a screw on a lid, are parts of their own."""
    tracker = Tracker(TrackSettings(min_hits=2))
    for t, phantom in ((1.0, True), (2.0, True), (3.0, False)):
        seen = [_at("platter_holder_screw", 0.0, 0.0, 0.0045), _at("screw", 0.0, 0.03), _at("lid", 0.0, 0.03, 0.1),
                _at("actuator_screw", 0.008, 0.0, 0.006)]
        tracker.update(seen + ([_at("actuator_screw", 0.0005, 0.0, 0.005, confidence=0.4)] if phantom else []), t)
    parts = sorted((p.label, round(p.position[0], 4)) for p in tracker.parts())
    assert parts == [("actuator_screw", 0.008), ("lid", 0.0), ("platter_holder_screw", 0.0), ("screw", 0.0)]
    assert len([t for t in tracker.tracks if t.hits >= 2]) == 5  # the misreading kept as a track, not as a part


def test_tracks_associate_smooth_appear_and_disappear() -> None:
    tracker = Tracker(TrackSettings(ema=0.5, min_hits=2, max_missed=1))
    assert tracker.update([_at("screw", 0.0, 0.0), _at("lid", 0.0, 0.0, 0.1)], 1.0) == []
    events = tracker.update([_at("screw", 0.002, 0.0), _at("lid", 0.0, 0.001, 0.1)], 2.0)
    assert sorted((e.kind, e.label) for e in events) == [(TrackEvent.appeared, "lid"), (TrackEvent.appeared, "screw")]
    screw = next(p for p in tracker.parts() if p.label == "screw")
    assert screw.position[0] == pytest.approx(0.001) and screw.hits == 2
    tracker.update([_at("screw", 0.0, 0.0), _at("screw", 0.05, 0.0)], 3.0)  # a new screw, far away
    assert len(tracker.parts()) == 2  # the new one is not confirmed yet
    out_of_view = tracker.update([], 4.0, in_view=lambda p: False)
    assert out_of_view == [] and len(tracker.tracks) == 3
    gone = tracker.update([], 5.0)
    gone += tracker.update([], 6.0)
    assert sorted((e.kind, e.label) for e in gone) == [(TrackEvent.disappeared, "lid"),
                                                       (TrackEvent.disappeared, "screw")]
    assert tracker.parts() == []


def test_scan_scoring_matches_one_to_one() -> None:
    truth = [PartInstance.make("a", "screw", (0.0, 0.0, 0.0)), PartInstance.make("b", "screw", (0.008, 0.0, 0.0)),
             PartInstance.make("c", "lid", (0.0, 0.0, 0.0))]
    seen = [TrackedPart(1, "screw", (0.001, 0.0, 0.0), (0.006, 0.006), 0.9, 3, 1.0),
            TrackedPart(2, "lid", (0.05, 0.0, 0.0), (0.1, 0.1), 0.9, 3, 1.0)]
    matched = match_parts(seen, truth)
    assert matched.error == {"a": pytest.approx(0.001)}  # one perceived screw stands for one true screw
    assert matched.missed == ["b", "c"] and matched.spurious == 1  # the lid is 5 cm off


def test_a_part_lost_and_seen_again_comes_back_under_its_id() -> None:
    """A weak class the detector misses in a row of views: the track is lost (not a part now), and a
    later sighting inside its gate brings it back with its evidence, not as a new, unconfirmed track;
    two later sightings farther apart than the gate (one each side of the screw) both join it."""
    tracker = Tracker(TrackSettings(ema=0.4, min_hits=2, max_missed=3))
    for t in (1.0, 2.0, 3.0):
        tracker.update([_at("screw", 0.0, 0.0)], t)
    lost = [e for t in (4.0, 5.0, 6.0, 7.0) for e in tracker.update([], t)]
    assert [(e.kind, e.track) for e in lost] == [(TrackEvent.disappeared, 1)]
    assert tracker.parts() == []
    tracker.update([], 8.0, in_view=lambda p: False)  # nothing comes back on its own
    assert tracker.parts() == []
    back = tracker.update([_at("screw", 0.0028, 0.0)], 9.0)
    assert [(e.kind, e.track) for e in back] == [(TrackEvent.appeared, 1)]
    tracker.update([_at("screw", -0.0018, 0.0005)], 10.0)  # 4.6 mm from the sighting before
    (screw,) = tracker.parts()
    assert screw.track == 1 and screw.hits == 5 and abs(screw.position[0]) < 0.001
    far = tracker.update([_at("screw", 0.007, 0.0)], 11.0)  # the next screw along: a track of its own
    assert far == [] and len(tracker.tracks) == 2
    for t in (12.0, 13.0, 14.0, 15.0):  # seen once, then missed: a stray detection, dropped for good
        tracker.update([_at("screw", 0.0, 0.0)], t)
    assert [t.id for t in tracker.tracks] == [1]
    tracker.update([_at("screw", 0.007, 0.0)], 16.0)  # seen there again: a new track, one sighting
    assert [(t.id, t.hits) for t in tracker.tracks] == [(1, 9), (3, 1)]
