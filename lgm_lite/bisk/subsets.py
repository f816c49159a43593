"""The feasible subsets a Bisk cell can train on (§4.4, App. C; issue 30), and what each names.

Table 8 and Table 5 are on the physically feasible moves, and there are five such sets here: the filter's
calibrated criteria (``paper``, the default), its first tolerances fixed before any comparison (``lgm``), the
calibrated criteria with a stack limit for each of the data's height conventions (``paper-convention``), those with
the static support check as well (``paper-support``), and
the authors' own train subset with dev and test from the ``paper`` criteria (``paper-train``). A cell trained
on one of them carries the set's suffix in its name, and the cells of each set merge into their own results
file, so the same cell on two subsets keeps both rows and every table reads one subset. This module has no
heavy imports: the tables and the reproduction plan read it without torch.
"""

from __future__ import annotations

FEASIBLE_SETS = {"paper": "", "lgm": "_lgmfilter", "paper-convention": "_convention", "paper-support": "_support",
                 "paper-train": "_papertrain"}
"""The feasible subsets a cell can train on, with the suffix each gives the cell's name (none for the default)
and its results file's name (:func:`results_stem`)."""


def check_feasible_set(feasible_set: str) -> str:
    """``feasible_set`` itself, or a one-line ``ValueError`` naming it and the sets there are."""
    if feasible_set not in FEASIBLE_SETS:
        raise ValueError(f"unknown feasible set {feasible_set!r}; expected one of {', '.join(FEASIBLE_SETS)}")
    return feasible_set


def results_stem(feasible: bool, feasible_set: str = "paper") -> str:
    """The results file a grid's cells merge into: ``bisk_table7`` for the full data, and one Table 8 file per
    feasible subset: ``bisk_table8`` for ``paper``, ``bisk_table8_lgmfilter`` for ``lgm``,
    ``bisk_table8_convention`` for ``paper-convention``, ``bisk_table8_support`` for ``paper-support`` and
    ``bisk_table8_papertrain`` for ``paper-train``."""
    if not feasible:
        return "bisk_table7"
    return f"bisk_table8{FEASIBLE_SETS[check_feasible_set(feasible_set)]}"
