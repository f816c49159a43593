"""Notebook 08's figures (lgm_lite/figures.py): each draws from the shipped results, and the provenance block
names no machine path."""

from __future__ import annotations

import json
import re

import pytest
from matplotlib.figure import Figure

from lgm_lite import figures
from lgm_lite.provenance import RESULTS_DIR

DRAWN = ["spotq_figure", "table1_figure", "table2_figure", "table3_figure", "table4_figure", "table5_figure",
         "table6_figure", "grid_figure"]  # fmt: skip


@pytest.mark.parametrize("name", DRAWN)
def test_each_figure_draws_from_the_shipped_results(name):
    shown = getattr(figures, name)()
    assert isinstance(shown.figure, Figure) and shown.figure.axes
    assert shown.reading and re.search(r"\d", shown.reading), "a reading states computed figures"
    for ax in shown.figure.axes:
        if ax.get_visible() and ax.has_data():
            assert ax.get_ylabel(), f"{name}: an axis without a label"


@pytest.mark.parametrize("subset", ["paper-support", "paper", "lgm"])
def test_table8_is_drawn_on_each_shipped_subset(subset):
    shown = figures.grid_figure(feasible=True, feasible_set=subset)
    assert isinstance(shown.figure, Figure) and shown.reading.startswith(f"Table 8 ({subset} subset)")
    table5 = figures.table5_figure(feasible_set=subset)
    assert isinstance(table5.figure, Figure) and f"({subset} subset)" in table5.figure.axes[0].get_title()


def test_the_optional_figures_skip_with_a_note_or_draw():
    for shown in (figures.ablation_figure(), figures.efficiency_figure()):
        assert shown.figure is None or isinstance(shown.figure, Figure)
        assert shown.reading


def test_an_optional_figure_without_its_results_says_so(tmp_path):
    assert figures.ablation_figure(tmp_path).figure is None
    assert "no data/results/ablation_*.json yet" in figures.ablation_figure(tmp_path).reading
    assert "no data/results/masker_efficiency.json yet" in figures.efficiency_figure(tmp_path).reading


def test_the_efficiency_reading_compares_the_models_at_both_ends():
    cells = [{"model": m, "fraction": f, "test": t, "block_accuracy": a, "block_accuracy_std": 0.01}
             for m, a in (("transformer", 0.9), ("unet", 0.8)) for f in (0.05, 1.0) for t in ("stacks", "rows")]
    reading = figures._efficiency_reading(cells)
    assert "5% of the pairs, stacks: TFMR 0.900 ± 0.010, UNet 0.800" in reading and "100% of the pairs" in reading


def test_the_provenance_block_names_no_machine_path():
    block = figures.provenance_html()
    assert block.startswith("<details>") and block.endswith("</details>")
    assert "/tmp" not in block and not re.search(r"(?<![\w.>])/(?:home|root|work|tmp|usr|Users)\b", block)
    assert not re.search(r"\s/[\w.-]+/", block), "an absolute path in the provenance"
    rows = figures.provenance_rows()
    assert {r["file"] for r in rows} >= {"masker_table1.json", "bisk_table7.json", "bisk_table6.json"}
    for r in rows:  # one short commit per file
        assert re.fullmatch(r"[0-9a-f]{12}(-dirty)?", r["commit"]), r
        assert block.count(f"<td>{r['file']}</td>") == 1


def test_scrub_command_replaces_absolute_paths_by_the_option_name():
    command = "python -m lgm_lite bisk grid --out /tmp/e14/full --data /work/x --results data/results/a.json /abs"
    assert figures.scrub_command(command) == ("python -m lgm_lite bisk grid --out OUT --data DATA "
                                              "--results data/results/a.json PATH")  # fmt: skip
    assert figures.scrub_command("x --checkpoint=/tmp/a/b") == "x --checkpoint=PATH"


def test_wilson_interval_contains_the_share_and_stays_in_range():
    low, high = figures.wilson(95, 100)
    assert 0.88 < low < 0.95 < high < 0.99
    assert figures.wilson(100, 100)[1] == 1.0 and figures.wilson(0, 100)[0] == 0.0
    with pytest.raises(ValueError, match="expected 0 <= successes"):
        figures.wilson(5, 3)


def test_a_missing_results_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="masker_table1.json is missing"):
        figures.table1_figure(tmp_path)
    assert json.loads((RESULTS_DIR / "masker_table1.json").read_text())["metrics"]
