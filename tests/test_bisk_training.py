"""``bisk train|eval|grid`` on a tiny hand-written Bisk-format dataset: cells, errors, merged results."""

from __future__ import annotations

import json

import pytest

from lgm_lite.bisk.training import BiskRun, grid_runs, merge_cells
from lgm_lite.cli import main
from tests.test_bisk import make_bisk_folder, three_block_config


@pytest.fixture
def bisk_folder(tmp_path, monkeypatch):
    return make_bisk_folder(tmp_path, monkeypatch, three_block_config("cfg.dev"))  # a dev split with moves


def last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_grid_has_the_papers_twenty_cells_per_table():
    full, feasible = grid_runs(False), grid_runs(True)
    assert len(full) == len(feasible) == 20 and len({r.name for r in full + feasible}) == 40
    assert BiskRun("transformer", "static", "state", 2, True).shape() == {
        "image_size": 64, "in_channels": 21, "num_classes": 21, "patch": 2}  # fmt: skip
    assert "patch" not in BiskRun("unet", "static", "image", 1, False).shape()


def test_train_then_eval_a_state_cell(bisk_folder, tmp_path, capsys):
    import torch

    torch.set_flush_denormal(False)  # training turns it on: denormals made a Bisk TFMR step 1.7x slower
    out = tmp_path / "runs"
    argv = ["bisk", "train", "--model", "transformer", "--embed", "learned", "--input", "state", "--k", "4",
            "--out", str(out), "--steps", "2", "--threads", "1", "--dir", str(bisk_folder), "--json"]  # fmt: skip
    assert main(argv) == 0
    trained = last_json(capsys)
    assert trained["steps"] == 2 and 0.0 <= trained["block_accuracy"] <= 1.0
    assert (torch.tensor([1e-39]) * 1.0).item() == 0.0  # a denormal input reads as zero
    assert main(["bisk", "eval", "--checkpoint", trained["checkpoint"], "--split", "test", "--dir", str(bisk_folder),
                 "--json"]) == 0  # fmt: skip
    evaluated = last_json(capsys)
    assert evaluated["block_accuracy"] == pytest.approx(trained["block_accuracy"]) and evaluated["input"] == "state"


def test_bad_cells_and_checkpoints_are_one_line_errors(bisk_folder, tmp_path, capsys):
    folder = str(bisk_folder)
    assert main(["bisk", "train", "--model", "unet", "--k", "4", "--out", str(tmp_path), "--dir", folder]) == 2
    assert "expected --k 1" in capsys.readouterr().err
    assert main(["bisk", "grid", "--only", "bisk_full_tfmr", "--dir", str(bisk_folder)]) == 2
    assert "unknown cell 'bisk_full_tfmr'" in capsys.readouterr().err
    assert main(["bisk", "grid", "--feasible", "--ship", "--dir", folder, "--out", str(tmp_path / "grid")]) == 2
    assert "--ship with --feasible" in capsys.readouterr().err and not (tmp_path / "grid").exists()
    assert main(["bisk", "eval", "--checkpoint", str(tmp_path / "none"), "--dir", str(bisk_folder)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_new_cells_replace_old_ones_in_grid_order():
    a, b = grid_runs(False)[0].name, grid_runs(False)[5].name
    merged = merge_cells([{"name": b, "v": 1}, {"name": a, "v": 1}], [{"name": b, "v": 2}])
    assert [(c["name"], c["v"]) for c in merged] == [(a, 1), (b, 2)]


def test_another_seed_of_a_cell_sits_beside_it_and_the_same_seed_replaces_it():
    a = grid_runs(False)[0].name
    merged = merge_cells([{"name": a, "v": 1}], [{"name": a, "seed": 1, "v": 2}])  # no seed recorded: seed 0
    assert [(c.get("seed", 0), c["v"]) for c in merged] == [(0, 1), (1, 2)]
    merged = merge_cells(merged, [{"name": a, "seed": 0, "v": 3}])
    assert [(c.get("seed", 0), c["v"]) for c in merged] == [(0, 3), (1, 2)]


def test_one_cell_at_a_time_trains_with_every_core(bisk_folder, tmp_path, monkeypatch):
    from lgm_lite.bisk import training as bisk_training
    from lgm_lite.provenance import usable_cores

    seen = []

    def fake_cell(run, out_dir, steps, minutes, seed, threads, configs, directory):
        seen.append(threads)
        return {"name": run.name, "threads": threads}

    monkeypatch.setattr(bisk_training, "run_cell", fake_cell)
    runs = grid_runs(False)[:2]
    bisk_training.run_grid(runs, str(tmp_path), steps=1, minutes=1.0, where=bisk_training.grid_backend(jobs=1),
                           directory=str(bisk_folder))  # fmt: skip
    assert seen == [usable_cores()] * 2


def test_tfmr_vs_unet_table_takes_each_models_best_cell_on_dev(tmp_path):
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.tables import bisk_tfmr_vs_unet

    def cell(model, embed, inp, dev, test, recon=True):
        run = BiskRun(model, embed, inp, 4 if model == "transformer" else 1, recon)
        return {**run.__dict__, "name": run.name, "dev_block_accuracy": dev, "dev_ies": 1.0,
                "test": {"block_accuracy": test, "ies": 1.5}}  # fmt: skip

    cells = [cell("unet", "static", "state", 0.90, 0.95), cell("unet", "static", "state", 0.80, 0.99, recon=False),
             cell("transformer", "contextual", "state", 0.92, 0.96), cell("transformer", "static", "image", 0.7, 0.8)]
    write_results(tmp_path / "bisk_table7.json", results_record({"cells": cells}, 0, 1.0, "test"))
    lines = bisk_tfmr_vs_unet(tmp_path).splitlines()
    state, image, feasible_state = lines[2], lines[3], lines[4]
    # the UNet's best on dev (0.90) is the one shown, not its better test figure (0.99)
    assert "| 0.950 |" in state and "| 0.960 |" in state and state.endswith("| yes |")
    assert "not yet run" in image and image.endswith("|  |")  # no UNet image cell: nothing to compare
    assert feasible_state.count("not yet run") == 2


def test_lgm_recipe_cells_are_named_ordered_and_tabled_beside_the_paper_cells(tmp_path):
    from lgm_lite.bisk.cli import RECIPE_NAMES
    from lgm_lite.bisk.training import RECIPES
    from lgm_lite.provenance import results_record, write_results
    from lgm_lite.tables import bisk_grid_table, bisk_tfmr_vs_unet

    assert tuple(RECIPES) == RECIPE_NAMES
    paper, lgm = grid_runs(False)[4], grid_runs(False, "lgm")[4]
    assert lgm.name == paper.name + "_lgm" and lgm.recipe == "lgm" and paper.recipe == "paper"
    with pytest.raises(ValueError, match="unknown recipe 'fast'"):
        BiskRun("unet", "static", "state", 1, True, recipe="fast")
    # a lgm cell sorts after every paper cell, and replaces none
    merged = merge_cells([{"name": lgm.name}], [{"name": paper.name}, {"name": grid_runs(True)[0].name}])
    assert [c["name"] for c in merged] == [paper.name, grid_runs(True)[0].name, lgm.name]

    def cell(run, test):
        return {**run.__dict__, "name": run.name, "dev_block_accuracy": test, "dev_ies": 1.0, "steps": 10,
                "seconds": 60.0, "git_commit": "0" * 40, "test": {"block_accuracy": test, "ies": 1.5}}  # fmt: skip

    old = cell(paper, 0.5)
    del old["recipe"]  # cells run before recipes existed are the paper's; before threads were recorded, one thread
    write_results(tmp_path / "bisk_table7.json",
                  results_record({"cells": [old, {**cell(lgm, 0.9), "threads": 2}]}, 0, 1.0, "t"))  # fmt: skip
    table = bisk_grid_table(tmp_path)
    assert "| 0.500 | 1.50 | 10 | 1.0 | 1 |" in table and "(lgm recipe)" in table
    assert "| 0.900 | 1.50 | 10 | 1.0 | 2 |" in table, "steps, minutes and threads per cell"
    assert "1 of 20 cells run, and 1 with the lgm recipe" in table
    assert "several seeds" not in table, "no note on seeds when every cell has one"
    assert "lgm recipe | 0.900 |" in bisk_tfmr_vs_unet(tmp_path), "the best on dev is the lgm cell, and says so"


def test_train_with_the_lgm_recipe_records_it_in_the_checkpoint(bisk_folder, tmp_path, capsys):
    from lgm_lite.masker.model import load_masker

    argv = ["bisk", "train", "--model", "unet", "--embed", "learned", "--k", "1", "--recipe", "lgm", "--out",
            str(tmp_path / "runs"), "--steps", "2", "--threads", "1", "--dir", str(bisk_folder), "--json",
            "--seed", "2"]  # fmt: skip
    assert main(argv) == 0
    trained = last_json(capsys)
    assert trained["checkpoint"].endswith("_lgm_seed2") and trained["seed"] == 2, "another seed, its own checkpoint"
    _, card = load_masker(trained["checkpoint"])
    assert card["bisk_run"]["recipe"] == "lgm" and card["train_config"]["seed"] == 2
    assert card["train_config"]["location_weight"] == 1.0 and card["train_config"]["cooldown"] == 0.3


@pytest.mark.parametrize("recipe, dropout, cooldown", [("layer3_cooldown", None, 0.3), ("layer3_dropout", 0.3, 0.0),
                                                       ("layer3_dropout_cooldown", 0.3, 0.3)])  # fmt: skip
def test_the_layer3_recipes_train_and_reload_with_their_settings(bisk_folder, tmp_path, capsys, recipe, dropout,
                                                                  cooldown):  # fmt: skip
    from lgm_lite.masker.model import load_masker

    argv = ["bisk", "train", "--model", "transformer", "--embed", "static", "--k", "4", "--recipe",
            recipe, "--out", str(tmp_path / "runs"), "--steps", "2", "--threads", "1", "--dir",
            str(bisk_folder), "--json"]  # fmt: skip
    assert main(argv) == 0
    trained = last_json(capsys)
    assert trained["checkpoint"].endswith(f"_{recipe}")
    masker, card = load_masker(trained["checkpoint"])
    assert card["train_config"]["dropout"] == dropout and card["bisk_run"]["recipe"] == recipe
    assert masker.net.config.dropout == masker.net.drop.p == (dropout or 0.1)
    assert card["train_config"]["cooldown"] == cooldown and card["train_config"]["minilm_layer"] == 3


def test_shipping_takes_the_best_cell_on_dev_or_leaves_the_shipped_one(tmp_path, capsys):
    from lgm_lite.bisk.cli import _ship_best

    def cell(name, inp, dev, on_disk=True):
        path = tmp_path / "runs" / name
        if on_disk:
            path.parent.mkdir(exist_ok=True)
            for suffix in (".safetensors", ".json"):
                path.with_name(name + suffix).write_text(name)
        return {"name": name, "model": "transformer", "input": inp, "dev_block_accuracy": dev, "dev_ies": 1.0,
                "checkpoint": str(path)}  # fmt: skip

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "bisk_tfmr_image.json").write_text("old")
    cells = [cell("state_a", "state", 0.90), cell("state_b", "state", 0.95),
             cell("image_gone", "image", 0.96, on_disk=False), cell("image_worse", "image", 0.80)]  # fmt: skip
    _ship_best(cells, shipped)
    assert (shipped / "bisk_tfmr_state.json").read_text() == "state_b"
    assert (shipped / "bisk_tfmr_image.json").read_text() == "old", "a lesser cell must not replace the shipped one"
    assert "not shipping bisk_tfmr_image: the best cell on dev, image_gone" in capsys.readouterr().err


def test_eval_keeps_a_feasible_checkpoints_own_subset_unless_told(bisk_folder, tmp_path, capsys):
    """A cell trained on the ``lgm`` subset is scored on ``lgm``'s feasible moves by ``bisk eval --feasible``, and on
    another calibration's only when ``--calibration`` names it."""
    argv = ["bisk", "train", "--model", "transformer", "--embed", "learned", "--input", "state", "--k", "4",
            "--feasible", "--calibration", "lgm", "--out", str(tmp_path / "runs"), "--steps", "1", "--threads", "1",
            "--dir", str(bisk_folder), "--json"]  # fmt: skip
    assert main(argv) == 0
    checkpoint = last_json(capsys)["checkpoint"]
    base = ["bisk", "eval", "--checkpoint", checkpoint, "--split", "dev", "--dir", str(bisk_folder), "--json"]
    assert main([*base, "--feasible"]) == 0 and last_json(capsys)["subset"] == "lgm"
    assert main([*base, "--feasible", "--calibration", "paper-convention"]) == 0
    assert last_json(capsys)["subset"] == "paper-convention"
    assert main([*base, "--calibration", "lgm"]) == 2
    assert "--calibration lgm without --feasible" in capsys.readouterr().err
