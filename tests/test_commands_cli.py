"""``commands build|stats`` through :func:`lgm_lite.commands.cli.add_parser`, and the choice of source."""

from __future__ import annotations

import json

import pytest
import torch

from lgm_lite import provenance
from lgm_lite.cli_support import _Parser
from lgm_lite.commands.cli import add_parser
from lgm_lite.commands.recording import RecordingError, checkpoint_path, default_source, record_pairs, resolve_source


def parser():
    """A fresh ``python -m lgm_lite`` parser with only the commands stage, as lgm_lite/cli.py will wire it."""
    root = _Parser(prog="python -m lgm_lite")
    add_parser(root.add_subparsers(dest="stage", required=True, parser_class=_Parser))
    return root


def run(capsys, *argv):
    """Parse and run ``argv``; returns (exit status, stdout, stderr lines without tqdm or pybullet noise)."""
    try:
        args = parser().parse_args(list(argv))
        status = args.func(args)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip() and "pybullet" not in line and "pair/s" not in line]
    return status, out, lines


def test_build_then_stats_json(tmp_path, capsys):
    out = tmp_path / "rows"
    status, stdout, _ = run(capsys, "commands", "build", "--task", "rows", "--out", str(out), "--seed", "2",
                            "--source", "oracle", "--pairs", "10", "--json", "--no-progress")  # fmt: skip
    assert status == 0
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["splits"]["train"] == {"base": 8, "augmented": 120}
    status, stdout, _ = run(capsys, "commands", "stats", str(out), "--json")
    assert status == 0
    stats = json.loads(stdout.strip().splitlines()[-1])
    assert stats["splits"]["dev"] == {"base": 1, "augmented": 1} and stats["splits"]["test"]["base"] == 1
    assert sum(stats["colour_pairs"].values()) == 10
    assert {"move", "next", "to", "the", "block"} <= set(stats["vocabulary"])
    assert stats["label_check"]["label_accuracy"] >= 0.99
    assert set(stats["folds"]) == {"0", "1", "2", "3"}
    status, stdout, _ = run(capsys, "commands", "stats", str(out))
    assert status == 0 and "train" in stdout and "label check" in stdout
    assert run(capsys, "commands", "stats", "--data", str(out)) == (status, stdout, [])  # --data, as elsewhere


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--task", "towers", "--seed", "0"], "invalid choice: 'towers'"),
        (["--task", "rows", "--seed", "0", "--source", "magic"], "invalid choice: 'magic'"),
        (["--task", "rows", "--seed", "-3"], "is not a usable seed; expected a whole number from 0 to"),
        (["--task", "rows", "--seed", "0", "--pairs", "0"], "expected a whole number >= 1"),
    ],
)
def test_bad_build_arguments_exit_2_with_one_line(tmp_path, capsys, argv, needle):
    status, _, lines = run(capsys, "commands", "build", "--out", str(tmp_path / "x"), *argv)
    assert status == 2 and len(lines) == 1 and needle in lines[0]


def test_build_refuses_a_non_empty_folder_without_force(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    args = ["commands", "build", "--task", "rows", "--out", str(tmp_path), "--seed", "0", "--source", "oracle"]
    status, _, lines = run(capsys, *args, "--pairs", "3", "--no-progress")
    assert status == 2 and len(lines) == 1 and "not empty" in lines[0] and "--force" in lines[0]
    status, _, _ = run(capsys, *args, "--pairs", "3", "--no-progress", "--force")
    assert status == 0 and (tmp_path / "train.npz").is_file() and (tmp_path / "notes.txt").is_file()


def test_stats_of_a_folder_without_a_dataset_is_one_line(tmp_path, capsys):
    status, _, lines = run(capsys, "commands", "stats", str(tmp_path))
    assert status == 2 and len(lines) == 1 and "no split files" in lines[0]
    status, _, lines = run(capsys, "commands", "stats", "--data", str(tmp_path))
    assert status == 2 and len(lines) == 1 and "no split files" in lines[0]
    status, _, lines = run(capsys, "commands", "stats")
    assert status == 2 and len(lines) == 1 and "no dataset folder; expected --data DIR" in lines[0]
    status, _, lines = run(capsys, "commands", "stats", str(tmp_path), "--data", str(tmp_path / "other"))
    assert status == 2 and len(lines) == 1 and "two dataset folders" in lines[0]


# -- spotq or oracle -------------------------------------------------------------------------------
@pytest.fixture
def checkpoints(tmp_path, monkeypatch):
    monkeypatch.setattr(provenance, "CHECKPOINTS_DIR", tmp_path / "checkpoints")
    return tmp_path / "checkpoints"


def test_spotq_without_a_checkpoint_names_the_missing_file(checkpoints, tmp_path, capsys):
    assert default_source("stacks") == "oracle" and default_source("rows") == "oracle"
    with pytest.raises(RecordingError, match="spotq_row.safetensors, which does not exist"):
        resolve_source("rows", "spotq")
    status, _, lines = run(capsys, "commands", "build", "--task", "stacks", "--out", str(tmp_path / "o"),
                           "--seed", "0", "--source", "spotq")  # fmt: skip
    assert status == 2 and len(lines) == 1 and str(checkpoints / "spotq_stack.safetensors") in lines[0]


def test_a_shipped_checkpoint_becomes_the_default_source_and_is_recorded(checkpoints):
    from lgm_lite.spotq.checkpoint import save_checkpoint
    from lgm_lite.spotq.network import QNet

    torch.manual_seed(0)
    save_checkpoint(QNet(width=2), checkpoints / "spotq_stack", {"task": "stack", "command": "a test", "seed": 0})
    assert checkpoint_path("stacks").is_file()
    assert default_source("stacks") == "spotq" and default_source("rows") == "oracle"
    pairs, info = record_pairs("stacks", 1, seed=0, progress=False)
    assert info["source"] == "spotq" and info["trained_by"] == "a test" and len(info["sha256"]) == 64
    assert len(pairs) == 1 and pairs[0].command.startswith("stack the ")
