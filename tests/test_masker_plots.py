"""The masker's figures: the data-efficiency curve on a made-up record, the training history, the metric
example, and the per-example metrics against evaluate_masker's means."""

from __future__ import annotations

import numpy as np
import pytest

from lgm_lite.masker import plots

SHARES = (0.05, 0.25, 1.0)
PAIRS = {0.05: {"rows": 19, "stacks": 30}, 0.25: {"rows": 92, "stacks": 150}, 1.0: {"rows": 368, "stacks": 598}}


def fake_record() -> dict:
    """A masker_efficiency.json-shaped record: TFMR ahead on block accuracy at 5%, UNet ahead on stacks IES."""
    cells = []
    for model in ("unet", "transformer"):
        for share in SHARES:
            for test in ("rows", "stacks"):
                acc = {"transformer": 0.6 + 0.4 * share, "unet": 0.3 + 0.7 * (share - 0.05) / 0.95}[model]
                ies = {"transformer": 1.5 - share, "unet": 1.2 - share if test == "stacks" else 2.0 - share}[model]
                cells.append({"model": model, "fraction": share, "test": test, "seeds": [0, 1, 2],
                              "pairs": PAIRS[share], "block_accuracy": acc, "block_accuracy_std": 0.05,
                              "ies": ies, "ies_std": 0.1, "block_accuracy_per_seed": [acc] * 3,
                              "ies_per_seed": [ies] * 3})  # fmt: skip
    return {"metrics": {"cells": cells}, "command": "python -m lgm_lite masker efficiency", "seed": 0}


def test_efficiency_figure_has_a_labelled_panel_per_metric_and_test_task():
    fig = plots.show_efficiency(fake_record())
    assert len(fig.axes) == 4
    for ax in fig.axes:
        assert ax.get_xscale() == "log"
        assert ax.get_xlabel() and ax.get_ylabel() and ax.get_title()
        assert len(ax.containers) == 2  # one errorbar per model
        assert {t.get_text().split(" (")[0] for t in ax.get_legend().get_texts()} == {"UNet", "TFMR"}
    titles = [ax.get_title() for ax in fig.axes]
    assert titles.count("stacks test split") == 2 and titles.count("rows test split") == 2
    assert any("30 pairs" in t.get_text() for t in fig.axes[0].get_xticklabels())


def test_efficiency_accepts_the_metrics_alone_and_refuses_a_record_without_cells():
    assert len(plots.show_efficiency(fake_record()["metrics"]).axes) == 4
    with pytest.raises(ValueError, match="no metrics\\['cells'\\]"):
        plots.show_efficiency({"metrics": {}})


def test_efficiency_reading_is_computed_from_the_cells():
    text = plots.efficiency_reading(fake_record())
    lines = text.splitlines()
    assert len(lines) == 4  # the smallest and the largest share, per test task
    assert lines[0].startswith("5% of the pairs (30 stacks pairs), stacks test")
    assert "block accuracy TFMR 0.62 ± 0.05 vs UNet 0.30 ± 0.05: TFMR better by 0.32, more than" in lines[0]
    assert "IES TFMR 1.45 ± 0.10 vs UNet 1.15 ± 0.10: UNet better by 0.30, more than" in lines[0]
    assert lines[2].startswith("100% of the pairs (598 stacks pairs)")
    assert "block accuracy TFMR 1.00 ± 0.05 vs UNet 1.00 ± 0.05: equal to two decimals" in lines[2]


def test_training_history_with_and_without_the_step_losses():
    history = [{"step": s, "block_accuracy": a, "ies": i,
                "per_task": {"rows": {"block_accuracy": a, "ies": i}, "stacks": {"block_accuracy": a, "ies": i}}}
               for s, a, i in ((50, 0.2, 2.5), (100, 0.5, 1.8), (150, 0.7, 1.2))]  # fmt: skip
    fig = plots.show_training_history(history)
    assert len(fig.axes) == 2 and all(ax.get_xlabel() == "training step" for ax in fig.axes)
    assert len(fig.axes[0].lines) == 3  # rows, stacks and their mean
    fig = plots.show_training_history(history, losses=list(np.linspace(3, 1, 150)))
    assert len(fig.axes) == 3 and fig.axes[0].lines[0].get_xdata()[-1] == 150


def test_metric_example_marks_the_block_under_the_argmax():
    ids = np.full((224, 224), -1)
    ids[50:75, 50:75], ids[150:175, 100:125] = 2, 5
    grasp = np.zeros((224, 224))
    grasp[60, 60], grasp[10, 10] = 0.5, 0.9  # the brighter spot is on the table
    place = np.zeros((224, 224))
    place[100, 140] = 1.0
    fig = plots.show_metric_example(np.zeros((224, 224, 3)), ids, grasp, place, (130, 100), "stack a on b")
    marker = [line for line in fig.axes[0].lines if line.get_marker() == "+"][0]
    assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (60.5, 60.5)
    assert [ax.child_axes for ax in fig.axes[:2]] and all(ax.child_axes for ax in fig.axes[:2])  # colour bars


def test_relative_bias_and_predictions_have_colour_bars():
    import torch

    from lgm_lite.masker.transformer import CPU_CONFIG, TransformerMasker

    fig = plots.show_relative_bias(TransformerMasker(CPU_CONFIG), "place", 0)
    assert fig.axes[-1].child_axes and fig.axes[0].get_xlabel().startswith("column offset")
    outputs = {k: torch.randn(2, 2, 112, 112) for k in ("grasp_mask", "place_mask")}
    targets = [{"grasp_mask": np.eye(224), "place_mask": np.eye(224)[::-1]} for _ in range(2)]
    fig = plots.show_predictions(np.zeros((2, 224, 224, 3), dtype=np.uint8), ["a", "b"], outputs, targets)
    assert all(fig.axes[3 * i + 2].child_axes for i in range(2))


def test_example_metrics_average_to_evaluate_masker():
    import torch

    from lgm_lite.commands.build import QUICK_PAIRS, ensure_dataset
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.embeddings import Vocabulary
    from lgm_lite.masker.model import Masker
    from lgm_lite.masker.train import evaluate_masker

    torch.manual_seed(0)
    folder = ensure_dataset("rows", pairs=QUICK_PAIRS["rows"], source="oracle", progress=False)
    test = load_split(folder, "test", augment=False)
    masker = Masker("transformer", "learned", Vocabulary.from_commands([test[i]["command"] for i in range(len(test))]))
    rows = plots.example_metrics(masker, test)
    summary = evaluate_masker(masker, test)
    assert len(rows) == summary["examples"] == len(test)
    assert np.mean([r["correct"] for r in rows]) == pytest.approx(summary["block_accuracy"])
    assert np.mean([r["ies"] for r in rows]) == pytest.approx(summary["ies"])
    fig = plots.show_examples(masker, test, [rows[0]["index"]], [f"IES {rows[0]['ies']:.2f}"])
    assert fig.axes[0].get_title().startswith("IES")


def test_patch_floor_is_the_mean_distance_to_the_patch_centre():
    class Places:  # two examples at 224 x 224, on a 14 x 14 grid of 16-pixel patches
        pixels = [(8, 8), (0, 0)]  # a patch centre (7.5, 7.5) is 0.5 px away per axis; a corner 7.5 px

        def __len__(self):
            return len(self.pixels)

        def __getitem__(self, i):
            return {"input": np.zeros((4, 224, 224)), "place_pixel": np.asarray(self.pixels[i])}

    want = np.mean([np.hypot(0.5, 0.5), np.hypot(7.5, 7.5)]) / 25
    assert plots.patch_floor(Places(), 14) == pytest.approx(want)
    with pytest.raises(ValueError, match="does not tile"):
        plots.patch_floor(Places(), 15)
