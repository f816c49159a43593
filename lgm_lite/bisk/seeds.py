"""Several seeds of one cell of Tables 7 and 8: how they are told apart, grouped and averaged.

One training run is a noisy figure. On this CPU the same UNet cell with the same seed moved by 0.7
points of test block accuracy between a one-thread and a two-thread run, and a second seed of the
feasible-image UNet lost 8 points (Table 8). So a results file keeps every seed of a cell
(:func:`~lgm_lite.bisk.training.merge_cells`), and the tables report the mean over them.

Choosing a cell and reporting it are kept apart. A cell is chosen on the dev figures of its first
seed, the lowest, which is 0 for every cell of the grid, so that a cell run with more seeds neither
gains nor loses in the choice; the chosen cell's test figures are then the mean over all its seeds
(hyperparameters chosen on dev with one seed, then the chosen setting run again with others).
"""

from __future__ import annotations

from statistics import fmean


def cell_seed(cell: dict) -> int:
    """The seed a cell trained with; cells run before seeds were recorded all had the default, 0."""
    return int(cell.get("seed", 0))


def seed_groups(cells: list[dict]) -> list[list[dict]]:
    """The runs of each cell (one per seed, lowest first), cells in the order they first appear."""
    groups: dict[str, list[dict]] = {}
    for c in cells:
        groups.setdefault(c["name"], []).append(c)
    return [sorted(runs, key=cell_seed) for runs in groups.values()]


def seed_mean(runs: list[dict]) -> dict:
    """One cell over its seeds: the first seed's run (its dev figures choose the cell), with test block
    accuracy and IES replaced by their means over ``runs``, and the runs themselves under ``seed_runs``."""
    if not runs or len({r["name"] for r in runs}) != 1:
        raise ValueError(f"seed_mean needs the runs of one cell; got {sorted({r['name'] for r in runs})}")
    test = {key: fmean(r["test"][key] for r in runs) for key in ("block_accuracy", "ies")}
    return {**runs[0], "test": {**runs[0]["test"], **test}, "seed_runs": runs}


def seed_means(cells: list[dict]) -> list[dict]:
    """:func:`seed_mean` of every cell of a results file, in its order."""
    return [seed_mean(runs) for runs in seed_groups(cells)]
