"""The names of results files that more than one module spells (docs/design.md, "Files").

The plan of :mod:`lgm_lite.reproduce` writes these files and :mod:`lgm_lite.tables` reads them, so the
names live here, below both: the runner does not import the table renderer. Each function gives the
name without ``.json``; ``data/results/NAME.json`` is the file.
"""

from __future__ import annotations


def row_start_record(start: str, seed: int | str) -> str:
    """The results name of a row-start run's row-sides record (its training record adds ``_train``).

    Seed 0 is ``masker_row_start_{start}``; another seed S adds ``_seed{S}`` (``"*"`` gives the glob of them).
    """
    return f"masker_row_start_{start}" + ("" if seed == 0 else f"_seed{seed}")


def language_masker_record(model: str, language: str) -> str:
    """The results file of ``masker eval --language`` for the shipped ``model``."""
    return f"language_masker_{model}_{language}"


def language_guide_record(task: str, model: str, language: str) -> str:
    """The results file of guided trials in ``language`` (templates: Table 2's own file)."""
    return f"table2_{task}_{model}" if language == "template" else f"language_guide_{task}_{model}_{language}"
