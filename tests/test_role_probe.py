"""The MiniLM role probe (lgm_lite.bisk.role_probe): name matching, the probe on made-up features,
and ``bisk probe`` end to end on a tiny folder of the project's own records."""

from __future__ import annotations

import json
from types import SimpleNamespace

import torch

from lgm_lite.bisk.loader import BLOCK_NAMES
from lgm_lite.bisk.role_probe import first_named_accuracy, layer_accuracies, mentions, probe_commands
from lgm_lite.cli import main
from tests.test_bisk import make_bisk_folder, three_block_config, unstable_config


def test_mentions_find_whole_names_in_any_case_longest_first():
    found = mentions("Put Coca Cola left of HP, not the shape by bmw.")
    assert [BLOCK_NAMES[b] for _, _, b in found] == ["coca cola", "hp", "bmw"]  # "hp" inside "shape" is no name
    start, end, _ = found[0]
    assert "Put Coca Cola left of HP, not the shape by bmw."[start:end] == "Coca Cola"


def example(command: str, moved: int) -> SimpleNamespace:
    return SimpleNamespace(command=command, move=SimpleNamespace(moved_block=moved))


def test_probe_commands_keep_two_named_blocks_with_the_moved_one():
    bmw, adidas = BLOCK_NAMES.index("bmw"), BLOCK_NAMES.index("adidas")
    kept = probe_commands([example("stack bmw on adidas", bmw), example("move bmw up", bmw),
                           example("stack bmw on adidas", BLOCK_NAMES.index("shell")),
                           example("adidas under bmw please", bmw)])  # fmt: skip
    assert [c for c, _, _ in kept] == ["stack bmw on adidas", "adidas under bmw please"]
    assert first_named_accuracy(kept) == 0.5 and kept[1][1][0][2] == adidas


def test_the_probe_finds_the_layer_that_holds_the_role():
    gen = torch.Generator().manual_seed(0)

    def command() -> tuple[torch.Tensor, list[int], int]:
        feats = torch.randn(2, 3, 8, generator=gen)  # two mentions, layers 0-2, 8 dimensions
        feats[0, 1, 0] += 3.0  # layer 1 marks the moved mention; layers 0 and 2 are noise
        return feats, [5, 9], 5

    train, dev = [command() for _ in range(200)], [command() for _ in range(100)]
    accuracies = layer_accuracies(train, dev)
    assert len(accuracies) == 3 and accuracies[1] >= 0.95 and max(accuracies[0], accuracies[2]) < 0.75


def test_bisk_probe_writes_a_results_file_and_refuses_data_without_two_named_blocks(tmp_path, monkeypatch, capsys):
    folder = make_bisk_folder(tmp_path, monkeypatch, unstable_config("cfg.dev"))
    out = tmp_path / "probe.json"
    assert main(["bisk", "probe", "--dir", str(folder), "--results", str(out), "--json", "--no-progress"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    record = json.loads(out.read_text())
    assert record["metrics"] == printed and len(printed["dev_accuracy_by_layer"]) == 7
    assert printed["dev_commands"] == 3 and printed["train_commands"] == 3
    (tmp_path / "other").mkdir()
    other = make_bisk_folder(tmp_path / "other", monkeypatch, three_block_config("cfg.dev"))  # one block per command
    assert main(["bisk", "probe", "--dir", str(other), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no dev command names two or more blocks" in err[0]


def test_layer3_recipe_names_its_cells():
    from lgm_lite.bisk.training import RECIPES, BiskRun

    assert RECIPES["layer3"] == {"minilm_layer": 3}
    run = BiskRun("transformer", "contextual", "state", 4, False, recipe="layer3")
    assert run.name == "bisk_full_transformer_contextual_state_k4_norecon_layer3"
