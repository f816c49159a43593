"""The feasible subsets a Bisk cell can train on (§4.4, App. C; issue 30), and what each names.

Table 8 and Table 5 are on the physically feasible moves, and there are five such sets here: the filter's
calibrated criteria (``paper``), its first tolerances fixed before any comparison (``lgm``), the calibrated criteria
with a stack limit for each of the data's height conventions (``paper-convention``), those with the static support
check as well (``paper-support``, the default: :data:`DEFAULT_FEASIBLE_SET`), and the authors' own train subset
with dev and test from the ``paper`` criteria (``paper-train``). A cell trained
on one of them carries the set's suffix in its name, and the cells of each set merge into their own results
file, so the same cell on two subsets keeps both rows and every table reads one subset. This module has no
heavy imports: the tables and the reproduction plan read it without torch.
"""

from __future__ import annotations

FEASIBLE_SETS = {"paper": "", "lgm": "_lgmfilter", "paper-convention": "_convention", "paper-support": "_support",
                 "paper-train": "_papertrain"}
"""The feasible subsets a cell can train on, with the suffix each gives the cell's name (none for ``paper``, the
first calibrated set and the default until issue 30's support check) and its results file's name
(:func:`results_stem`)."""

DEFAULT_FEASIBLE_SET = "paper-support"
"""The subset that ``--feasible``, ``load_bisk(..., feasible=True)``, Table 6's feasible rows and Tables 5 and 8 mean
unless told otherwise (:data:`lgm_lite.bisk.feasibility.DEFAULT_CALIBRATION`). Issue 30's pick: of the calibrations
fitted on train, the one whose train agreement with the authors' subset reaches the bar, and whose stack limit per
height convention is the part of the fit that carries to configurations it did not see (the leave-one-configuration-out
test of :func:`lgm_lite.bisk.calibration.cross_validate`; ``docs/bisk.md``, "Which calibration is the default")."""


def check_feasible_set(feasible_set: str) -> str:
    """``feasible_set`` itself, or a one-line ``ValueError`` naming it and the sets there are."""
    if feasible_set not in FEASIBLE_SETS:
        raise ValueError(f"unknown feasible set {feasible_set!r}; expected one of {', '.join(FEASIBLE_SETS)}")
    return feasible_set


def results_stem(feasible: bool, feasible_set: str = DEFAULT_FEASIBLE_SET) -> str:
    """The results file a grid's cells merge into: ``bisk_table7`` for the full data, and one Table 8 file per
    feasible subset: ``bisk_table8`` for ``paper``, ``bisk_table8_lgmfilter`` for ``lgm``,
    ``bisk_table8_convention`` for ``paper-convention``, ``bisk_table8_support`` for ``paper-support`` and
    ``bisk_table8_papertrain`` for ``paper-train``."""
    if not feasible:
        return "bisk_table7"
    return f"bisk_table8{FEASIBLE_SETS[check_feasible_set(feasible_set)]}"
