"""Every teaching notebook 01-07 has at least two exercises, each followed by its check, and a solutions
notebook (notebooks/solutions/) that answers each one and asserts its check's verdict (nbmake runs it).

Read as plain JSON: an exercise is a code cell tagged ``exercise`` whose first line names it
(``# Exercise 4.1: ...``); the cell right after it is tagged ``check``. That each checker rejects wrong
answers is shown per module in ``tests/test_exercises_*.py``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
SOLUTIONS_DIR = NOTEBOOKS_DIR / "solutions"
TEACHING = [path for path in sorted(NOTEBOOKS_DIR.glob("0[1-7]_*.ipynb"))]
NAME = re.compile(r"^#\s*Exercise\s+(\d+\.\d+)\b")
MIN_EXERCISES = 2


def cells(path: Path) -> list[dict]:
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def tags(cell: dict) -> set[str]:
    return set(cell.get("metadata", {}).get("tags", []))


def source(cell: dict) -> str:
    text = cell.get("source", "")
    return "".join(text) if isinstance(text, list) else text


def exercises(notebook: list[dict], tag: str = "exercise") -> dict[str, int]:
    """Exercise name -> index of its cell, for the code cells tagged ``tag`` whose first line names them."""
    found = {}
    for k, cell in enumerate(notebook):
        if cell["cell_type"] == "code" and tag in tags(cell):
            match = NAME.match(source(cell).lstrip())
            assert match, f"cell {k} is tagged {tag!r} but does not start with '# Exercise N.M: ...'"
            found[match.group(1)] = k
    return found


def solutions_path(path: Path) -> Path:
    return SOLUTIONS_DIR / f"{path.stem}_solutions.ipynb"


def test_the_seven_teaching_notebooks_are_there():
    assert [p.name[:2] for p in TEACHING] == ["01", "02", "03", "04", "05", "06", "07"]


@pytest.mark.parametrize("path", TEACHING, ids=[p.name for p in TEACHING])
def test_each_notebook_has_exercises_each_followed_by_its_check(path):
    notebook = cells(path)
    found = exercises(notebook)
    assert len(found) >= MIN_EXERCISES, f"{path.name} has {len(found)} exercise(s); expected at least {MIN_EXERCISES}"
    number = path.name[:2].lstrip("0")
    for name, k in found.items():
        assert name.split(".")[0] == number, f"{path.name}: exercise {name} should be numbered {number}.N"
        assert "NotImplementedError" in source(notebook[k]), f"{path.name}: exercise {name} is not left open"
        after = notebook[k + 1] if k + 1 < len(notebook) else None
        assert after is not None and after["cell_type"] == "code" and "check" in tags(after), (
            f"{path.name}: exercise {name} (cell {k}) is not followed by a code cell tagged 'check'")
        hint = source(notebook[k - 1]) + source(notebook[k])
        assert "hint" in hint.lower(), f"{path.name}: exercise {name} gives no hint"


@pytest.mark.parametrize("path", TEACHING, ids=[p.name for p in TEACHING])
def test_each_exercise_has_a_worked_solution_whose_check_asserts(path):
    solved = solutions_path(path)
    assert solved.is_file(), f"{solved} is missing: expected the worked answers to {path.name}"
    notebook = cells(solved)
    answers = exercises(notebook, tag="solution")
    assert set(answers) == set(exercises(cells(path))), f"{solved.name} answers {sorted(answers)}"
    for name, k in answers.items():
        check = notebook[k + 1] if k + 1 < len(notebook) else None
        assert check is not None and "check" in tags(check), f"{solved.name}: answer {name} has no check after it"
        assert "assert " in source(check), f"{solved.name}: the check of {name} does not assert its verdict"
        assert "NotImplementedError" not in source(notebook[k]), f"{solved.name}: answer {name} is left open"
