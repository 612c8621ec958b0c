"""Public functions of more than three parameters say what each parameter is: checked on the source."""
from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHECKED = ("engine", "executors/kinematic", "executors/registry.py", "executors/threaded.py")
MOST_UNDESCRIBED = 3  # parameters a function may take (self and cls not counted) before each must be described
Function = ast.FunctionDef | ast.AsyncFunctionDef


def _files() -> Iterator[Path]:
    for name in CHECKED:
        path = REPO / name
        yield from sorted(path.rglob("*.py")) if path.is_dir() else [path]


def _parameters(function: Function, method: bool) -> list[str]:
    args = function.args
    names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
    names += [a.arg for a in (args.vararg, args.kwarg) if a is not None]
    if method and names and names[0] in ("self", "cls"):
        names = names[1:]
    return names


def _public_functions(tree: ast.AST, where: str = "") -> Iterator[tuple[str, Function, bool]]:
    """Module-level functions and methods of classes (nested classes too) whose name, and whose
    classes' names, have no leading underscore; functions inside functions are not public."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            yield from _public_functions(node, f"{where}{node.name}.")
        elif isinstance(node, Function) and not node.name.startswith("_"):
            yield f"{where}{node.name}", node, isinstance(tree, ast.ClassDef)


def _undescribed(doc: str, names: list[str]) -> list[str]:
    """The ``names`` the docstring does not name as a whole word in a literal (``name``, or in one
    such as ``name=False``): a bare word would let ``a`` or ``at`` pass on any sentence."""
    literals = " ".join(re.findall(r"``(.+?)``", doc, flags=re.DOTALL))
    return [name for name in names if not re.search(rf"\b{re.escape(name)}\b", literals)]


def test_every_parameter_of_a_long_signature_is_described() -> None:
    missing = []
    for file in _files():
        for name, function, method in _public_functions(ast.parse(file.read_text())):
            names = _parameters(function, method)
            if len(names) > MOST_UNDESCRIBED:
                undescribed = _undescribed(ast.get_docstring(function) or "", names)
                if undescribed:
                    missing.append(f"{file.relative_to(REPO)}:{function.lineno} {name}: {', '.join(undescribed)}")
    assert not missing, "parameters not described in the docstring:\n" + "\n".join(missing)


def test_the_check_sees_the_functions_it_is_about() -> None:
    """The walk finds long signatures at all (a wrong folder name would pass the test above on nothing)."""
    found = [name for file in _files() for name, function, method in _public_functions(ast.parse(file.read_text()))
             if len(_parameters(function, method)) > MOST_UNDESCRIBED]
    assert "audit_run" in found and "Reservations.clear_start" in found and len(found) >= 25


def test_a_parameter_named_in_prose_only_is_reported() -> None:
    assert _undescribed("Seconds from a to ``b``; ``first=True``: the first.", ["a", "b", "first"]) == ["a"]
