"""Shared by the ``make_NN_*.py`` notebook generators: cells of ``("md" | "code", source)`` to a clean notebook."""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook


def build(cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    """A notebook of ``cells`` with no outputs, for a Python 3 kernel."""
    nb = new_notebook()
    nb.cells = [new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells]
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def write(cells: list[tuple[str, str]], out: Path) -> None:
    """Write the notebook of ``cells`` to ``out`` and say so."""
    nbformat.write(build(cells), out)
    print(f"wrote {out}")
