"""The safe loader: located values, refused hostile inputs, plain data only."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.errors import InvalidInputError
from engine.pack.loader import validate_pack_file
from engine.pack.yaml_source import format_path, load_document, parse_document


def _messages(excinfo: pytest.ExceptionInfo[InvalidInputError]) -> list[str]:
    return [p.format() for p in excinfo.value.problems]


def test_values_and_keys_are_located() -> None:
    doc = parse_document("a: 1\nb:\n  - {x: [1, 2]}\n", "f.yaml")
    assert doc.data == {"a": 1, "b": [{"x": [1, 2]}]}
    assert doc.locate(("b", 0, "x", 1)) == (3, 13)
    assert doc.locate(("b",), key=True) == (2, 1)
    assert doc.locate(("b", 0, "missing")) == (3, 5)  # falls back to the nearest ancestor


def test_merge_keys_and_aliases_expand_without_counting_as_duplicates() -> None:
    doc = parse_document("base: &b {speed: 0.1, dwell: 1}\nstep:\n  <<: *b\n  dwell: 2\n", "f.yaml")
    assert doc.data["step"] == {"speed": 0.1, "dwell": 2}


def test_yaml_11_booleans_stay_data_but_keys_stay_strings() -> None:
    doc = parse_document("on: yes\nnull: ~\n", "f.yaml")
    assert doc.data == {"on": True, "null": None}


def test_oversized_file_is_refused_before_reading(tmp_path: Path) -> None:
    big = tmp_path / "pack.yaml"
    big.write_bytes(b"# padding\n" * 500_000)
    with pytest.raises(InvalidInputError) as excinfo:
        load_document(big, display_name="pack.yaml")
    assert _messages(excinfo) == ["pack.yaml:1:1: $: file is 5.0 MB; the limit for this kind of file is 1 MB"]


def test_alias_bomb_is_refused() -> None:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document("\n".join(lines), "bomb.yaml")
    (message,) = _messages(excinfo)
    assert message.startswith("bomb.yaml:6:")
    assert message.endswith("$: the document expands to more than 200,000 values (an alias bomb?); "
                            "refusing to read it")


def test_deep_block_nesting_is_refused() -> None:
    text = "x:\n  " + "- " * 10_000 + "1\n"
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document(text, "deep.yaml")
    assert _messages(excinfo) == ["deep.yaml:2:129: $: nesting deeper than 64 levels; refusing to read further"]


def test_deep_flow_nesting_is_refused() -> None:
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document("[" * 10_000 + "]" * 10_000, "deep.yaml")
    (message,) = _messages(excinfo)
    assert "nesting" in message and message.startswith("deep.yaml:1:")


def test_python_tags_are_never_constructed(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document(f"x: !!python/object/apply:os.system ['touch {marker}']\n", "t.yaml")
    assert not marker.exists()
    assert _messages(excinfo) == ["t.yaml:1:4: x: tag '!!python/object/apply:os.system' is not "
                                  "allowed; files hold plain data only"]


def test_custom_tags_and_multiple_documents_are_refused() -> None:
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document("a: !thing 1\n", "t.yaml")
    assert "tag '!thing' is not allowed" in _messages(excinfo)[0]
    with pytest.raises(InvalidInputError) as excinfo:
        parse_document("a: 1\n---\nb: 2\n", "t.yaml")
    assert _messages(excinfo) == ["t.yaml:2:1: $: only one YAML document per file is allowed"]


def test_non_utf8_file_is_refused(tmp_path: Path) -> None:
    file = tmp_path / "p.yaml"
    file.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(InvalidInputError) as excinfo:
        load_document(file, display_name="p.yaml")
    assert _messages(excinfo) == ["p.yaml:1:1: $: not UTF-8 text (invalid start byte at byte 6)"]


def test_hostile_pack_files_are_reported_by_the_validator(tmp_path: Path) -> None:
    file = tmp_path / "pack.yaml"
    file.write_text("egrap_pack: 1\n" + "x" * 5_100_000)
    report = validate_pack_file(file)
    assert report.pack is None and "limit for this kind of file is 1 MB" in report.errors[0].message


@pytest.mark.parametrize("path, shown", [
    ((), ""), (("rules", 2, "relation"), "rules[2].relation"), (("labels", "a.b"), 'labels["a.b"]'),
])
def test_format_path(path: tuple, shown: str) -> None:
    assert format_path(path) == shown


def test_exponent_numbers_without_a_dot_are_numbers_as_in_json() -> None:
    doc = parse_document('a: [1e-05, 1E5, -2.5e3, .5e1, 1.5e+2]\nb: ["1e-05", \'1e5\', 1e5x, e5]\n', "f.yaml")
    assert doc.data == {"a": [1e-05, 100000.0, -2500.0, 5.0, 150.0], "b": ["1e-05", "1e5", "1e5x", "e5"]}
    with pytest.raises(InvalidInputError, match=r"f.yaml:1:5: a\[0\]: '1e999' is not a finite number"):
        parse_document("a: [1e999]\n", "f.yaml")


def test_characters_yaml_does_not_allow_are_located_not_crashed_on() -> None:
    with pytest.raises(InvalidInputError) as caught:
        parse_document("title: é\x07\nb: [x\x00]\n", "f.yaml")
    assert [p.format() for p in caught.value.problems] == [
        'f.yaml:1:9: $: character U+0007 is not allowed in a YAML file; remove it (in a double-quoted '
        'string write it as "\\x07")',
        'f.yaml:2:6: $: character U+0000 is not allowed in a YAML file; remove it (in a double-quoted '
        'string write it as "\\x00")']


@pytest.mark.parametrize("text, where", [
    ("labels:\n  " + "k" * 1100 + ":\n    x: 1\n", "2:3"),
    ("a: {b: 1, " + "k" * 1100 + ": 2}\n", "1:11"),
    ("- " + "k" * 1100 + ": 2\n", "1:3"),
    ('x:\n  - "' + "k" * 1100 + '": 2\n', "2:5"),
])
def test_a_key_over_yamls_1024_characters_is_called_too_long(text: str, where: str) -> None:
    with pytest.raises(InvalidInputError) as caught:
        parse_document(text, "f.yaml")
    assert [p.format() for p in caught.value.problems] == [
        f"f.yaml:{where}: $: this key is too long: 1,100 characters (YAML reads at most 1,024 as a key, "
        "and a name may have at most 64); use a shorter name"]
