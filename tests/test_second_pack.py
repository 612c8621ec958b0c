"""The second shipped pack (laptop_14) and its cell: validated, tested, planned and scheduled."""
from __future__ import annotations

import json
import re

import pytest

from tests.conftest import egrap

CELL = "device_packs/cells/laptop_cell.yaml"


def test_the_laptop_pack_validates_against_its_cell() -> None:
    result = egrap("validate", "laptop_14", "--cell", CELL)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "device_packs/laptop_14/pack.yaml: valid (pack 'laptop_14': 17 labels, 15 rules, 15 templates, " \
           "3 layers, checked against cell 'laptop_cell')" in result.stdout
    assert result.stdout.count(": valid") == 11 and "warning" not in result.stdout  # pack, cell, scenes, tests, model


def test_its_rule_tests_pass() -> None:
    result = egrap("test", "laptop_14")
    assert result.returncode == 0, result.stdout
    assert result.stdout.strip().endswith("8 passed, 0 failed")


@pytest.mark.slow
def test_a_full_teardown_schedules_completely_and_never_beats_its_lower_bound() -> None:
    """The quality target (within 1.10 of the bound) is a benchmark's figure
    (benchmarks/bench_second_pack.py); here the run is whole, audited and the bound a bound."""
    result = egrap("plan", "--pack", "laptop_14", "--scene", "full_teardown", "--cell", CELL, "--schedule")
    assert result.returncode == 0, result.stdout + result.stderr
    found = re.search(r"makespan / bound\s+([\d.]+)", result.stdout)
    assert found is not None, result.stdout
    ratio = float(found.group(1))
    assert ratio >= 1.0
    assert "outcome                   all 33 parts removed" in result.stdout


def test_a_laptop_delivered_keyboard_up_is_stopped_by_the_safety_rule() -> None:
    result = egrap("plan", "--pack", "laptop_14", "--scene", "upside_down", "--cell", CELL, "--schedule")
    assert "blocked  safety:battery_disconnected_before_boards: safety rule 'battery_disconnected_before_boards': " \
           "keyboard_board/take_part would touch keyboard_board" in result.stdout


def test_a_hidden_screw_shows_in_the_plan_as_seven_of_eight() -> None:
    result = egrap("plan", "--pack", "laptop_14", "--scene", "hidden_screw", "--cell", CELL)
    assert "  7 of 8 bottom_cover_screw found (fewer than a full device has: look again before what they hold " \
           "is lifted)" in result.stdout
    assert "battery_screw" not in result.stdout  # the internals are not in view yet: no count for them


def test_a_schedule_with_a_hidden_screw_never_lifts_the_cover_and_says_why() -> None:
    """The schedule of a known scene has no scan to look for the eighth screw: the seven found come
    out, the cover is blocked with the reason (never pried, so the audit passes), the run exits 1."""
    result = egrap("plan", "--pack", "laptop_14", "--scene", "hidden_screw", "--cell", CELL, "--schedule", "--json")
    assert result.returncode == 1, result.stderr
    schedule = json.loads(result.stdout)["schedule"]
    assert schedule["blocked"] == {"bottom_cover": "expected 8 bottom_cover_screw, saw 7: not started (a schedule "
                                                   "of a known scene has no scan to look for the rest)"}
    assert not schedule["complete"] and schedule["audit"].startswith("passed")
    shown = egrap("plan", "--pack", "laptop_14", "--scene", "hidden_screw", "--cell", CELL, "--schedule")
    assert "outcome                   7 parts removed; the run stopped with work left:" in shown.stdout


def test_a_plan_on_a_cell_without_the_packs_bins_says_which_it_has() -> None:
    result = egrap("plan", "--pack", "laptop_14", "--scene", "l1_base_cover", "--cell", "paper_testbed")
    assert "(bin 'covers': no pose in the cell)" not in result.stdout  # paper_testbed has covers
    assert "bin 'batteries' has no pose in the cell (its bins: boards, chassis, components, covers, screws)" \
        in result.stdout
