"""Several seeds of a Bisk cell: grouped, averaged, chosen on the first seed, and tabled with every seed's figure."""

from __future__ import annotations

import pytest

from lgm_lite.bisk.seeds import cell_seed, seed_groups, seed_mean, seed_means
from lgm_lite.bisk.subsets import results_stem
from lgm_lite.bisk.training import BiskRun
from lgm_lite.provenance import results_record, write_results

UNET_A = BiskRun("unet", "static", "image", 1, False, feasible=True)
UNET_B = BiskRun("unet", "static", "image", 1, True, feasible=True)
TFMR = BiskRun("transformer", "contextual", "image", 4, True, feasible=True)


def run(cell: BiskRun, seed: int | None, dev: float, test: float, ies: float = 1.5, steps: int = 10) -> dict:
    row = {**cell.__dict__, "name": cell.name, "dev_block_accuracy": dev, "dev_ies": 1.0, "steps": steps,
           "seconds": 60.0 * steps / 10, "threads": 2, "git_commit": "0" * 40,
           "test": {"block_accuracy": test, "ies": ies, "examples": 100}}  # fmt: skip
    return row if seed is None else {**row, "seed": seed}


def test_runs_are_grouped_by_cell_lowest_seed_first_and_averaged():
    runs = [run(TFMR, 1, 0.99, 0.94, ies=1.0), run(UNET_A, None, 0.9, 0.8), run(TFMR, 0, 0.95, 0.90, ies=2.0)]
    assert [cell_seed(r) for r in runs] == [1, 0, 0], "a run without a seed is seed 0"
    assert [[cell_seed(r) for r in g] for g in seed_groups(runs)] == [[0, 1], [0]]
    tfmr, unet = seed_means(runs)
    assert tfmr["test"]["block_accuracy"] == pytest.approx(0.92) and tfmr["test"]["ies"] == pytest.approx(1.5)
    assert tfmr["dev_block_accuracy"] == 0.95, "the first seed's dev figures choose the cell"
    assert tfmr["test"]["examples"] == 100 and len(tfmr["seed_runs"]) == 2
    assert unet["test"]["block_accuracy"] == 0.8 and unet["seed_runs"] == [runs[1]]
    with pytest.raises(ValueError, match="the runs of one cell"):
        seed_mean([runs[0], runs[1]])


def test_tables_choose_on_the_first_seed_and_show_the_mean_and_each_seed(tmp_path):
    from lgm_lite.tables import bisk_grid_table, bisk_table5, bisk_tfmr_vs_unet

    # UNet A's second seed is best on dev of all, yet the choice is on first seeds: B (0.96) over A (0.95)
    runs = [run(UNET_A, 0, 0.95, 0.97), run(UNET_A, 1, 0.99, 0.85), run(UNET_B, 0, 0.96, 0.90),
            run(TFMR, 0, 0.94, 0.90, steps=10), run(TFMR, 1, 0.93, 0.94, steps=12)]  # fmt: skip
    write_results(tmp_path / f"{results_stem(True)}.json", results_record({"cells": runs}, 0, 1.0, "t"))
    feasible_image = bisk_tfmr_vs_unet(tmp_path).splitlines()[5]
    assert "| 0.900 | 1.50 |" in feasible_image, "the UNet shown is B, chosen on its first seed"
    assert "| 0.920 (2 seeds: 0.900, 0.940) | 1.50 (2 seeds: 1.50, 1.50) |" in feasible_image
    assert feasible_image.endswith("| yes |"), "the TFMR's mean (0.920) beats the UNet's (0.900)"
    grid = bisk_grid_table(tmp_path, feasible=True)
    assert "| 0.910 (2 seeds: 0.970, 0.850) | 1.50 (2 seeds: 1.50, 1.50) | 10, 10 | 1.0, 1.0 | 2, 2 |" in grid
    assert "| 10, 12 | 1.0, 1.2 | 2, 2 |" in grid, "steps, minutes and threads of each seed"
    assert "* 3 of 20 cells run" in grid, "three cells, not one per run (five)"
    table5 = bisk_table5(tmp_path)
    assert "| 0.920 (2 seeds: 0.900, 0.940) |" in table5 and "choose a cell on its first seed's dev" in table5


def test_the_train_subsets_table_sets_each_authors_train_cell_beside_the_same_cell(tmp_path):
    from lgm_lite.tables import bisk_train_subsets

    assert bisk_train_subsets(tmp_path).startswith("(not yet run: no bisk_table8_papertrain.json")
    authors = BiskRun("transformer", "contextual", "image", 4, True, True, "layer3_cooldown", "paper-train")
    alone = BiskRun("unet", "static", "image", 1, True, True, "paper", "paper-train")
    same = BiskRun("transformer", "contextual", "image", 4, True, True, "layer3_cooldown", "paper")
    other_recipe = BiskRun("transformer", "contextual", "image", 4, True, True, "paper", "paper")
    write_results(tmp_path / "bisk_table8.json", results_record(
        {"cells": [run(same, 0, 0.95, 0.94, steps=20), run(same, 1, 0.96, 0.92, steps=22),
                   run(other_recipe, 0, 0.9, 0.5)]}, 0, 1.0, "t"))  # fmt: skip
    write_results(tmp_path / "bisk_table8_papertrain.json", results_record(
        {"cells": [run(authors, 0, 0.9, 0.88, ies=1.7, steps=30), run(alone, 0, 0.8, 0.7)]}, 0, 1.0, "t"))
    table = bisk_train_subsets(tmp_path).splitlines()
    assert table[2].startswith("| TFMR | BERT → MiniLM contextual | yes | image | 4 | layer3_cooldown |")
    assert "| 0.930 (2 seeds: 0.940, 0.920) | 1.50 (2 seeds: 1.50, 1.50) | 0.880 | 1.70 | 20, 22; 30 |" in table[2]
    assert "| not yet run |  | 0.700 | 1.50 | -; 10 |" in table[3], "no cell of the same recipe on paper"
    assert len([line for line in table if line.startswith("| ")]) == 3, "the header and one row per cell"


@pytest.mark.parametrize("subset, suffix", [("paper-convention", "convention"), ("paper-support", "support")])
def test_the_experiment_tables_set_each_cell_beside_its_twin_on_the_paper_subset(tmp_path, subset, suffix):
    from lgm_lite.tables import bisk_convention_subset, bisk_support_subset

    table_of = {"paper-convention": bisk_convention_subset, "paper-support": bisk_support_subset}[subset]
    assert table_of(tmp_path).startswith(f"(not yet run: no bisk_table8_{suffix}.json")
    assert f"--feasible --calibration {subset}" in table_of(tmp_path)
    ours = BiskRun("transformer", "contextual", "image", 4, True, True, "layer3_cooldown", subset)
    same = BiskRun("transformer", "contextual", "image", 4, True, True, "layer3_cooldown", "paper")
    assert ours.name.endswith(f"_layer3_cooldown_{suffix}")
    write_results(tmp_path / "bisk_table8.json", results_record({"cells": [run(same, 0, 0.95, 0.94)]}, 0, 1.0, "t"))
    write_results(tmp_path / f"bisk_table8_{suffix}.json", results_record(
        {"cells": [run(ours, 0, 0.9, 0.91, ies=1.2, steps=30), run(ours, 1, 0.9, 0.93, ies=1.4, steps=32)]},
        0, 1.0, "t"))  # fmt: skip
    table = table_of(tmp_path).splitlines()
    assert f"block acc. (`{subset}`)" in table[0]
    row = "| 0.940 | 1.50 | 0.920 (2 seeds: 0.910, 0.930) | 1.30 (2 seeds: 1.20, 1.40) | 10; 30, 32 |"
    assert table[2].endswith(row)
    assert any("different test sets" in line for line in table)
