"""Figure 3's transfer (lgm_lite/masker/transfer.py, issue 28): fine-tune, from scratch and zero-shot on a tiny
shifted-camera dataset, and the sweep that resumes."""

from __future__ import annotations

import json

import pytest

from lgm_lite.masker.transfer import Point, finetune, run_transfer, transfer_bar, transfer_cells, transfer_runs
from lgm_lite.provenance import REPO_ROOT
from lgm_lite.world.domain import LABEL

PRETRAINED = REPO_ROOT / "data" / "checkpoints" / "masker_transformer.safetensors"


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    """Tiny shifted-camera builds of both tasks, recorded by the oracle (10 pairs each)."""
    from lgm_lite.commands.build import build_dataset

    root = tmp_path_factory.mktemp("shifted")
    for task in ("rows", "stacks"):
        build_dataset(task, root / task, seed=5, source="oracle", pairs=10, progress=False, domain="shifted")
    return {task: root / task for task in ("rows", "stacks")}


def test_zero_shot_fine_tune_and_scratch(shifted, tmp_path):
    from lgm_lite.masker.model import read_masker_card

    zero = finetune(PRETRAINED, shifted, Point("zero-shot", 0.0, 0, 0), tmp_path / "zero")
    assert zero["domain"] == [LABEL] and zero["steps_run"] == 0 and set(zero["test"]) == {"rows", "stacks"}
    assert zero["train_pairs"] == {"rows": 0, "stacks": 0} and not (tmp_path / "zero.safetensors").exists()
    tuned = finetune(PRETRAINED, shifted, Point("finetune", 0.5, 1, 3), tmp_path / "tuned")
    assert tuned["steps_run"] == 3 and tuned["train_pairs"] == {"rows": 4, "stacks": 4}  # ceil(0.5 x 8 train)
    pretrained = read_masker_card(PRETRAINED)
    assert read_masker_card(tmp_path / "tuned")["vocabulary"] == pretrained["vocabulary"]  # each word keeps its row
    assert read_masker_card(tmp_path / "tuned")["init"]["copied"] > 0
    scratch = finetune(PRETRAINED, shifted, Point("scratch", 0.5, 1, 3), tmp_path / "scratch")
    assert "init" not in read_masker_card(tmp_path / "scratch") and scratch["mode"] == "scratch"
    assert tuned["pretrained_sim_test"] == pretrained["test"]
    with pytest.raises(ValueError, match="expected share 0 exactly for zero-shot"):
        finetune(PRETRAINED, shifted, Point("finetune", 0.0, 0, 3), tmp_path / "bad")


def test_the_sweep_stores_each_point_and_resumes(shifted, tmp_path):
    points = transfer_runs((0.0, 0.5), (0, 1), steps=2)
    assert [p.name for p in points] == ["zero-shot_0pct_seed0", "finetune_50pct_seed0", "scratch_50pct_seed0",
                                        "finetune_50pct_seed1", "scratch_50pct_seed1"]  # fmt: skip
    results, reused = run_transfer(PRETRAINED, shifted, points[:3], tmp_path / "sweep", jobs=1)
    assert reused == 0 and all((tmp_path / "sweep" / f"{p.name}.json").is_file() for p in points[:3])
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.transfer import point_checkpoint

    _, card = load_masker(point_checkpoint(tmp_path / "sweep", points[1]))  # the card is not the result file
    assert card["kind"] == "masker" and card["train_config"]["train_fraction"] == 0.5
    again, reused = run_transfer(PRETRAINED, shifted, points, tmp_path / "sweep", jobs=1)
    assert reused == 3 and again[:3] == json.loads(json.dumps(results))  # read back, not rerun
    (tmp_path / "sweep" / "scratch_50pct_seed1.json").write_text("{half a file")  # a torn file is run again
    _, reused = run_transfer(PRETRAINED, shifted, points, tmp_path / "sweep", jobs=1)
    assert reused == 4
    cells = transfer_cells(again)
    tuned = [c for c in cells if c["mode"] == "finetune" and c["test"] == "rows"]
    assert len(tuned) == 1 and tuned[0]["seeds"] == [0, 1] and tuned[0]["ies_std"] >= 0
    bar = transfer_bar(cells, {"rows": {"ies": 0.5}, "stacks": {"ies": 0.5}}, fraction=0.5)
    assert set(bar) == {"rows", "stacks"} and bar["rows"]["met"] == (bar["rows"]["gap"] <= 0.2)


def test_the_command_lines(shifted, tmp_path, capsys):
    from tests.cli_helpers import run_main

    root = shifted["rows"].parent
    code, out, err = run_main(["masker", "finetune", "--data", str(root), "--fraction", "0.2", "--steps", "2",
                               "--out", str(tmp_path / "ft"), "--json", "--no-progress"], capsys)  # fmt: skip
    assert code == 0, err
    assert json.loads(out.strip().splitlines()[-1])["mode"] == "finetune"
    code, _, err = run_main(["masker", "finetune", "--data", str(root), "--fraction", "0", "--scratch", "--out",
                             str(tmp_path / "x")], capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "trains on nothing" in err[0]
    code, _, err = run_main(["masker", "finetune", "--data", str(root), "--fraction", "0.2", "--scratch", "--ship",
                             "--out", str(tmp_path / "x")], capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "--ship with a scratch run" in err[0]
    code, _, err = run_main(["masker", "finetune", "--data", str(root), "--fraction", "1.5", "--out",
                             str(tmp_path / "x")], capsys)  # fmt: skip
    assert code == 2 and "1.5" in err[-1]
    results = tmp_path / "transfer.json"
    code, out, err = run_main(["masker", "transfer", "--data", str(root), "--out", str(tmp_path / "sweep"),
                               "--fractions", "0", "0.3", "--seeds", "0", "--steps", "2", "--jobs", "1",
                               "--results", str(results), "--json", "--no-progress"], capsys)  # fmt: skip
    assert code == 0, err
    record = json.loads(results.read_text())
    assert record["metrics"]["domain"] == LABEL and len(record["metrics"]["points"]) == 3
    assert set(record["metrics"]["bar_30pct"]) == {"rows", "stacks"} and record["git_commit"]
    twin = record["metrics"]["pretrained_twin_test"]
    assert set(twin) == {"rows", "stacks"} and all(0 <= t["block_accuracy"] <= 1 for t in twin.values())
    assert {"twin_ies", "twin_gap", "twin_met"} <= set(record["metrics"]["bar_30pct"]["rows"])


def test_finetune_ship_writes_the_shifted_masker_with_its_figures_in_the_card(shifted, tmp_path, capsys,
                                                                             monkeypatch):  # fmt: skip
    from lgm_lite import provenance
    from lgm_lite.masker.model import load_masker
    from tests.cli_helpers import run_main

    monkeypatch.setattr(provenance, "CHECKPOINTS_DIR", tmp_path / "checkpoints")
    code, out, err = run_main(["masker", "finetune", "--data", str(shifted["rows"].parent), "--fraction", "0.5",
                               "--steps", "2", "--out", str(tmp_path / "ft"), "--ship", "--json", "--no-progress"],
                              capsys)  # fmt: skip
    assert code == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    _, card = load_masker(tmp_path / "checkpoints" / "masker_transformer_shifted.safetensors")
    assert result["shipped"].endswith("masker_transformer_shifted.safetensors")
    assert card["domain"] == [LABEL] and card["command"]  # the process's command line
    assert card["test"]["rows"]["ies"] == result["test"]["rows"]["ies"]


def test_the_clean_twin_keeps_the_labels_and_changes_only_the_camera(shifted):
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.transfer import clean_twin

    split = load_split(shifted["stacks"], "test", augment=False)
    twin = clean_twin(shifted["stacks"])
    assert twin.base_size == split.base_size and twin.meta["domain"] == "sim" and twin.meta["twin_of"] == LABEL
    for key in ("command", "grasp_mask", "place_mask", "place_pixel", "poses"):
        assert (twin.examples[key] == split.examples[key]).all(), key
    assert not (twin.examples["color"] == split.examples["color"]).all()  # the camera differs
    assert (clean_twin(shifted["stacks"]).examples["depth"] == twin.examples["depth"]).all()  # deterministic
    from lgm_lite.world.geometry import BLOCK_SIZE, Workspace

    for row in range(twin.base_size):
        # the twin's heights put the grasped block where its recorded pose says: its top at its centre + half a side
        pose = split.examples["poses"][row][int(split.examples["grasped"][row])]
        pixel = Workspace().world_to_pixel(pose[0], pose[1])
        assert abs(float(twin.examples["depth"][row][pixel]) - (pose[2] + BLOCK_SIZE / 2)) < 0.006, row


def test_a_point_is_reused_only_under_the_same_recipe(tmp_path, monkeypatch):
    from lgm_lite.masker import transfer

    point = Point("finetune", 0.5, 0, 2)
    stored = {"mode": "finetune", "fraction": 0.5, "seed": 0, "steps": 2, "pretrained": str(PRETRAINED)}
    (tmp_path / f"{point.name}.json").write_text(json.dumps({**stored, "recipe": transfer.RECIPE}))
    assert transfer.finished(tmp_path, point, PRETRAINED) is not None
    monkeypatch.setattr(transfer, "RECIPE", {**transfer.RECIPE, "warmup": 50})
    assert transfer.finished(tmp_path, point, PRETRAINED) is None  # another recipe: run again
    (tmp_path / f"{point.name}.json").write_text(json.dumps(stored))  # stored before recipes were recorded
    assert transfer.finished(tmp_path, point, PRETRAINED) is None
    monkeypatch.setattr(transfer, "RECIPE", dict(transfer.LEGACY_RECIPE))
    assert transfer.finished(tmp_path, point, PRETRAINED) is not None


def test_a_fine_tune_keeps_the_checkpoints_minilm_layer_and_language(shifted, tmp_path):
    from lgm_lite.masker.model import read_masker_card

    language = REPO_ROOT / "data" / "checkpoints" / "masker_transformer_language.safetensors"
    finetune(language, shifted, Point("finetune", 0.5, 0, 2), tmp_path / "lang")
    card, start = read_masker_card(tmp_path / "lang"), read_masker_card(language)
    assert card["minilm_layer"] == start["minilm_layer"] == 3 and card["language"] == start["language"] == "mixed"
