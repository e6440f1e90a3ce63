"""The test-problem modules import one way: problems -> instabilities -> problem (no cycle)."""

import ast
from pathlib import Path

import disph.ics

ICS = Path(disph.ics.__file__).parent


def _relative_imports(module: str) -> set[str]:
    tree = ast.parse((ICS / f"{module}.py").read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found.update([node.module] if node.module else [alias.name for alias in node.names])
    return found


def test_instabilities_does_not_import_problems():
    assert "problems" not in _relative_imports("instabilities")
    assert "problems" not in _relative_imports("problem")
    assert {"instabilities", "problem"} <= _relative_imports("problems")


def test_every_problem_is_registered_with_its_record_type():
    from disph.ics.instabilities import PROBLEMS as INSTABILITIES
    from disph.ics.problem import Problem
    from disph.ics.problems import PROBLEMS

    assert set(INSTABILITIES) <= set(PROBLEMS)
    assert isinstance(PROBLEMS["contact"](16), Problem)
