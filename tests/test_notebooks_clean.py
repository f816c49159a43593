"""Notebooks are committed clean: no code-cell outputs and no execution counts.

Each notebook is read as plain JSON, so this needs no Jupyter machinery.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))


def test_notebooks_are_present():
    assert NOTEBOOKS_DIR.is_dir(), f"{NOTEBOOKS_DIR} is missing"
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOKS_DIR}: notebook 01 is required"
    assert any(nb.name.startswith("01") for nb in NOTEBOOKS), (
        f"notebook 01 is missing from {NOTEBOOKS_DIR} (found {[nb.name for nb in NOTEBOOKS]})"
    )


def dirty_cells(notebook: dict) -> list[str]:
    problems = []
    for k, cell in enumerate(notebook.get("cells", [])):
        if cell.get("cell_type") != "code":
            continue
        if cell.get("outputs"):
            problems.append(f"cell {k} has {len(cell['outputs'])} output(s)")
        if cell.get("execution_count") is not None:
            problems.append(f"cell {k} has execution_count {cell['execution_count']}")
    return problems


# With no notebooks, one case still runs and fails, rather than pytest skipping an empty parametrisation.
CASES = [pytest.param(path, id=path.name) for path in NOTEBOOKS] or [pytest.param(None, id="no-notebooks")]


@pytest.mark.parametrize("path", CASES)
def test_notebook_has_no_outputs_or_execution_counts(path):
    if path is None:
        pytest.fail(f"no notebooks in {NOTEBOOKS_DIR} to check: notebook 01 is required")
    notebook = json.loads(path.read_text(encoding="utf-8"))
    assert isinstance(notebook.get("cells"), list), f"{path.name} is not a notebook (no cell list)"
    problems = dirty_cells(notebook)
    assert not problems, f"{path.name} is not clean: " + "; ".join(problems)


def test_the_check_catches_outputs_and_counts():
    clean = {"cells": [{"cell_type": "code", "outputs": [], "execution_count": None, "source": "1"}]}
    run = {"cells": [{"cell_type": "code", "outputs": [{"output_type": "stream"}], "execution_count": 3}]}
    markdown = {"cells": [{"cell_type": "markdown", "source": "# hi"}]}
    assert dirty_cells(clean) == [] and dirty_cells(markdown) == []
    assert dirty_cells(run) == ["cell 0 has 1 output(s)", "cell 0 has execution_count 3"]
