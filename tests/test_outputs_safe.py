"""Nothing is lost: verbs refuse to write over what they did not make, and bad data is refused before any work.

Each case here came from a review that fed every verb bad paths and bad records: a checkpoint or a kept-moves
file written over, another command's results replaced, a split file with impossible values, an empty split, a
configuration no run can use.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from cli_helpers import run_main

from lgm_lite.run_folders import RunFolderError, check_checkpoint_path


def _checkpoint(folder, stem="model"):
    (folder / f"{stem}.safetensors").write_bytes(b"weights")
    (folder / f"{stem}.json").write_text("{}")
    return folder / stem


def test_a_checkpoint_path_refuses_an_earlier_checkpoint_a_folder_and_a_foreign_suffix(tmp_path):
    old = _checkpoint(tmp_path)
    with pytest.raises(RunFolderError, match="already holds a checkpoint; expected a new path, or --force"):
        check_checkpoint_path(old, force=False)
    assert check_checkpoint_path(old, force=True) == old.with_suffix(".safetensors")
    assert check_checkpoint_path(old, force=False, may_replace=True) == old.with_suffix(".safetensors")
    with pytest.raises(RunFolderError, match="is a folder; expected a checkpoint path in it"):
        check_checkpoint_path(tmp_path, force=True)
    with pytest.raises(RunFolderError, match="ends in '.v2'; expected a checkpoint path ending in .safetensors"):
        check_checkpoint_path(tmp_path / "model.v2", force=True)  # it would have written model.safetensors
    assert check_checkpoint_path(tmp_path / "fresh.safetensors", force=False).name == "fresh.safetensors"


@pytest.mark.parametrize("verb", [["masker", "train", "--model", "unet", "--train-on", "rows"], ["reader", "train"]])
def test_training_verbs_keep_an_earlier_checkpoint_unless_forced(verb, tmp_path, capsys):
    old = _checkpoint(tmp_path)
    code, _, err = run_main([*verb, "--out", str(old)], capsys)
    assert code == 2 and len(err) == 1 and "already holds a checkpoint" in err[0], err
    assert (tmp_path / "model.safetensors").read_bytes() == b"weights"  # untouched


def test_spotq_export_keeps_a_policy_unless_forced_or_resumed(tmp_path):
    from lgm_lite.spotq.cli import _check_export

    old = _checkpoint(tmp_path, "policy")
    with pytest.raises(RunFolderError, match="--export .*already holds a checkpoint"):
        _check_export(str(old))
    _check_export(str(old), force=True)
    _check_export(str(old), resume=True)  # the run exports again over its own earlier export


def test_bisk_filter_out_keeps_a_file_that_is_not_its_own(tmp_path):
    from lgm_lite.bisk.cli import _check_kept_out

    mine = tmp_path / "kept.jsonl"
    mine.write_text(json.dumps({"filename": "a", "start": 0, "finish": 1}) + "\n")
    _check_kept_out(str(mine), force=False)  # an earlier kept-moves file: replaced
    other = tmp_path / "notes.txt"
    other.write_text("my notes\n")
    with pytest.raises(RunFolderError, match="not a kept-moves file; expected a new path, or --force"):
        _check_kept_out(str(other), force=False)
    _check_kept_out(str(other), force=True)
    with pytest.raises(RunFolderError, match="is a folder"):
        _check_kept_out(str(tmp_path), force=True)


def test_a_results_record_is_replaced_only_by_the_command_that_wrote_it(tmp_path, monkeypatch):
    from lgm_lite import provenance
    from lgm_lite.provenance import ResultsPathError, check_results_path, results_record

    path = tmp_path / "t6.json"
    path.write_text(json.dumps(results_record({}, 0, 1.0, command="python -m lgm_lite bisk table6 --json")))
    monkeypatch.setattr(provenance, "command_line", lambda: "python -m lgm_lite world bench --results t6.json")
    with pytest.raises(ResultsPathError, match="holds the results of `bisk table6`, another command's"):
        check_results_path(path)
    monkeypatch.setattr(provenance, "command_line", lambda: "python -m lgm_lite bisk table6 --seed 1")
    assert check_results_path(path) == path  # a re-run replaces its own record
    monkeypatch.setattr(provenance, "command_line", lambda: "pytest -q")
    assert check_results_path(path) == path  # not a command line of the package: as before


def _examples(n: int = 2, blocks: int = 4, size: int = 224) -> dict[str, np.ndarray]:
    """Arrays of a valid examples file of ``n`` made-up examples."""
    from lgm_lite.commands.storage import EXAMPLE_FIELDS

    image = (n, size, size)
    shapes = {"colors": (n, blocks), "color": (*image, 3), "depth": image, "ids": image, "ids_after": image,
              "grasp_pixel": (n, 2), "place_pixel": (n, 2), "poses": (n, blocks, 7), "poses_after": (n, blocks, 7),
              "grasp_mask": image, "place_mask": image}  # fmt: skip
    arrays = {name: np.zeros(shapes.get(name, (n,)), dtype) for name, dtype in EXAMPLE_FIELDS.items()}
    arrays["colors"][:] = ["red", "blue", "green", "yellow"][:blocks]
    arrays["target"][:] = 1
    return arrays


@pytest.mark.parametrize("change, needle", [
    (lambda a: a["colors"].__setitem__((0, 0), "pink"), "names the colour 'pink'"),
    (lambda a: a["target"].__setitem__(1, 9), "example 1 has target 9; expected 0 to 3"),
    (lambda a: a["grasp_pixel"].__setitem__((0, 1), -7), "grasp_pixel [0, -7]; expected pixels 0 to 223"),
    (lambda a: a["depth"].__setitem__((0, 5, 5), np.nan), "'depth' holds NaN or infinite values"),
    (lambda a: a.__setitem__("place_mask", a["place_mask"][:, :100, :100]), "'place_mask' has shape (2, 100, 100)"),
    (lambda a: a.__setitem__("grasp_angle", a["grasp_angle"].astype(np.float32)), "has dtype float32, not float64"),
])  # fmt: skip
def test_a_split_file_with_impossible_values_is_refused_naming_them(change, needle, tmp_path):
    from lgm_lite.commands.storage import DatasetError, examples_problem, read_split, write_split

    arrays = _examples()
    assert examples_problem(arrays) is None
    write_split(tmp_path / "good.npz", arrays, {"kind": "examples"})
    assert len(read_split(tmp_path / "good.npz")[0]["uid"]) == 2
    change(arrays)
    write_split(tmp_path / "bad.npz", arrays, {"kind": "examples"})
    with pytest.raises(DatasetError, match="bad.npz: .*" + re.escape(needle)):
        read_split(tmp_path / "bad.npz")


def test_an_empty_split_is_refused_before_training():
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.train import not_empty

    class Empty:
        split = "dev"

        def __len__(self) -> int:
            return 0

    with pytest.raises(DatasetError, match="the 'dev' split of data/x holds no example; expected at least one"):
        not_empty(Empty(), "data/x")


@pytest.mark.parametrize("field, value", [("batch", 0), ("batch", -3), ("epochs", -1), ("train_fraction", 2.0),
                                          ("minutes", float("nan")), ("threads", 1.5), ("dropout", 1.2)])  # fmt: skip
def test_a_masker_config_no_run_can_use_is_one_line(field, value):
    from lgm_lite.masker.train import MaskerConfig

    with pytest.raises(ValueError, match=f"MaskerConfig {field}={value!r}; expected"):
        MaskerConfig(**{field: value})


def test_the_default_pretrained_masker_is_found_from_any_folder(tmp_path, monkeypatch):
    from pathlib import Path

    from lgm_lite.masker.transfer_cli import PRETRAINED, _pretrained

    monkeypatch.chdir(tmp_path)
    assert Path(_pretrained(PRETRAINED)).is_file()
    assert _pretrained("mine.safetensors") == "mine.safetensors"  # what a user names is left as named


def test_an_unwritable_output_is_refused_before_the_work(tmp_path, monkeypatch):
    from lgm_lite import run_folders
    from lgm_lite.run_folders import check_output_path

    def refuse(*_args, **_kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("tempfile.mkstemp", refuse)  # a read-only folder, as root sees one
    with pytest.raises(RunFolderError, match="cannot use --out .* \\(Permission denied\\); expected a file path"):
        check_output_path(tmp_path / "new" / "model")
    monkeypatch.undo()
    assert check_output_path(tmp_path / "new" / "model") == tmp_path / "new" / "model"
    assert not list(tmp_path.iterdir()) and run_folders  # the probe leaves nothing behind


def test_checkpoint_paths_weights_and_batches_that_cannot_be_right_are_one_line(tmp_path):
    import torch

    from lgm_lite.masker.embeddings import Vocabulary
    from lgm_lite.masker.model import Masker, MaskerError, load_masker, save_masker

    for bad, needle in ((123, "is not a path"), (None, "is not a path"), ("", "is not a path"),
                        (tmp_path / "m.bogus", "ends in '.bogus'")):  # fmt: skip
        with pytest.raises(MaskerError, match=needle):
            load_masker(bad)
    masker = Masker("unet", "learned", Vocabulary.from_commands(["stack red on blue"]))
    path = save_masker(masker, tmp_path / "m", {})
    from safetensors.torch import load_file

    from lgm_lite.checkpoints import write_checkpoint

    state = load_file(path)
    name = sorted(k for k, v in state.items() if v.is_floating_point())[0]
    write_checkpoint({**state, name: state[name].double()}, tmp_path / "cast", {**masker.card()})
    with pytest.raises(MaskerError, match=f"tensor '?{name}'? has dtype float64; expected float32"):
        load_masker(tmp_path / "cast")
    images = torch.zeros(2, 4, 224, 224)
    for args, needle in (((images.numpy(), ["a", "b"]), "images are ndarray"),
                         ((images.double(), ["a", "b"]), "images are a torch.float64 tensor"),
                         ((images, "stack red on blue"), "commands are str"),
                         ((images, ["only one"]), "2 images and 1 commands"),
                         ((images, [1, 2]), "2 images and 2 commands \\(int\\)")):  # fmt: skip
        with pytest.raises(MaskerError, match=needle):
            masker.logits(*args)


@pytest.mark.parametrize("args, needle", [
    (["spotq", "eval", "--task", "stack", "--checkpoint", "data/checkpoints/spotq_stack", "--blocks", "2"],
     "--blocks 2 is fewer than the 4 blocks the goal needs"),
    (["world", "bench", "--blocks", "1", "--trials", "1"], "--blocks 1 gives the oracle nothing to build"),
    (["masker", "eval", "--checkpoint", "data/checkpoints/bisk_tfmr_state"], "is a masker of the Bisk data"),
    (["guide", "--task", "rows", "--command", "stack the red block on the blue block", "--no-progress"],
     "--task rows with commands that ask for stacks"),
    (["guide", "--task", "rows", "--trials", "1", "--model", "rl-only", "--masker", "m"],
     "--masker with --model rl-only, which reads no masker"),
    (["guide", "run", "--language", "heldout", "stack the red block on the blue block"],
     "--language is an option of the trials"),
])  # fmt: skip
def test_options_that_cannot_work_together_are_one_line_before_any_work(args, needle, capsys, monkeypatch):
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[1])  # the shipped checkpoints by their repository paths
    code, _, err = run_main(args, capsys)
    assert code == 2 and len(err) == 1 and needle in err[0], err


def test_json_lines_hold_no_nan(capsys):
    from lgm_lite.cli_support import _emit_json

    _emit_json({"mean": float("nan"), "cells": [{"x": float("inf")}, 1.5]})
    assert json.loads(capsys.readouterr().out) == {"mean": None, "cells": [{"x": None}, 1.5]}


def test_figure_3_refuses_data_from_the_training_camera(tmp_path):
    from lgm_lite.commands.build import MANIFEST
    from lgm_lite.commands.storage import DatasetError
    from lgm_lite.masker.transfer_cli import _check_shifted
    from lgm_lite.world.domain import LABEL

    (tmp_path / MANIFEST).write_text(json.dumps({"metrics": {"task": "rows", "domain": "sim"}}))
    with pytest.raises(DatasetError, match="recorded by the 'sim' camera; expected a build of `commands build "
                                           "--domain shifted`"):  # fmt: skip
        _check_shifted(tmp_path, "rows")
    (tmp_path / MANIFEST).write_text(json.dumps({"metrics": {"task": "rows", "domain": LABEL}}))
    _check_shifted(tmp_path, "rows")


@pytest.mark.skipif(not __import__("os").path.isdir("/proc/self"), reason="needs Linux's /proc, a folder no one writes")
def test_a_results_file_in_a_folder_no_one_can_write_is_not_blamed_on_another_run():
    from lgm_lite.provenance import ResultsPathError, claim_results

    with pytest.raises(ResultsPathError, match="cannot be locked: its folder '/proc' cannot be written"):
        claim_results("/proc/lgm_results.json")


def test_a_checkpoint_is_never_written_under_a_name_it_was_not_given(tmp_path):
    import torch

    from lgm_lite.checkpoints import write_checkpoint
    from lgm_lite.masker.train import MaskerConfig, train_masker

    with pytest.raises(ValueError, match="ends in '.v2'"):
        write_checkpoint({"w": torch.zeros(1)}, tmp_path / "m.v2", {"kind": "probe"})
    with pytest.raises(ValueError, match="ends in '.5'"):  # refused before any data is read or any step taken
        train_masker(tmp_path / "no data", tmp_path / "lr0.5", MaskerConfig(max_steps=1, threads=1))
    assert not list(tmp_path.iterdir())


def test_a_move_of_the_authors_file_that_train_cannot_hold_is_named():
    from types import SimpleNamespace

    from lgm_lite.bisk.calibration import check_paper_keys
    from lgm_lite.bisk.loader import BiskError

    configs = [SimpleNamespace(filename="Ang.Boat", states=[0] * 5)]
    check_paper_keys({("Ang.Boat", 0, 1), ("Ang.Boat", 3, 4)}, configs)
    with pytest.raises(BiskError, match="names configuration 'Nope', which the train split lacks"):
        check_paper_keys({("Nope", 0, 1)}, configs)
    with pytest.raises(BiskError, match="names the move 50 -> 51 of 'Ang.Boat', which has 5 states"):
        check_paper_keys({("Ang.Boat", 50, 51)}, configs)
