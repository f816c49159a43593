"""spotq train: runs that are safe to start, stop and resume (issue 27, point 1).

Exact resume (the same weights, logs byte for byte, counters and replay as the run uninterrupted), after a
lost session, after a checkpoint cut short before its state.json, and after real SIGKILLs of the command;
the refusals of the command line (one line, exit 2) and of the Trainer; resume's config checks; the card.
"""

import json
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lgm_lite.spotq import train as train_module
from lgm_lite.spotq.resume_check import check, compare_runs
from lgm_lite.spotq.train import RESUMABLE_FIELDS, TrainConfig, Trainer, TrainError, check_config
from tests import cli_helpers

TINY = TrainConfig(task="row", actions=24, seed=1, checkpoint_every=7, width=8, max_trial_actions=4)
"""Trials of at most 4 actions, so that the replay has finished trials to sample and priorities to update."""


def _state(run: Path) -> dict:
    return json.loads((run / "checkpoint" / "state.json").read_text())


def _steps_without_the_last_checkpoint(trainer: Trainer, actions: int) -> None:
    """What ``run()`` does up to ``actions``, but the process dies there: no checkpoint at the end."""
    while trainer.actions < actions:
        trainer.step()
        if trainer.actions % trainer.config.checkpoint_every == 0:
            trainer.save()
    trainer.world.close()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("spotq_resume") / "uninterrupted"
    trainer = Trainer(TINY, out, progress=False)
    trainer.run()
    trainer.world.close()
    return out


def _assert_same_run(a: Path, b: Path) -> None:
    files = compare_runs(a, b)
    assert all(files.values()), files
    assert b"\r" not in (b / "actions.csv").read_bytes() + (b / "trials.csv").read_bytes()


# -- exact resume ---------------------------------------------------------------------------------------------
def test_a_run_resumed_after_a_lost_session_is_the_uninterrupted_run(uninterrupted, tmp_path):
    out = tmp_path / "killed"
    _steps_without_the_last_checkpoint(Trainer(TINY, out, progress=False), 17)
    state = _state(out)
    assert state["actions"] == 14 and state["pending"] is not None  # a transition waits for its target
    assert len((out / "actions.csv").read_text().splitlines()) == 1 + 17  # rows past the checkpoint, to cut
    resumed = Trainer(TINY, out, resume=True, progress=False)
    assert resumed.actions == 14 and resumed.pending == tuple(state["pending"])
    resumed.run()
    resumed.world.close()
    _assert_same_run(uninterrupted, out)
    assert len((out / "times.csv").read_text().splitlines()) == 1 + TINY.actions  # wall times, one per action


def test_a_run_killed_before_its_first_checkpoint_resumes_from_checkpoint_0(uninterrupted, tmp_path):
    """Checkpoint 0 is committed before the first action; its scene is rebuilt from the trial's seed."""
    out = tmp_path / "killed"
    _steps_without_the_last_checkpoint(Trainer(TINY, out, progress=False), 5)
    assert _state(out)["actions"] == 0 and _state(out)["world"] is None
    resumed = Trainer(TINY, out, resume=True, progress=False)
    resumed.run()
    resumed.world.close()
    _assert_same_run(uninterrupted, out)


def test_a_checkpoint_cut_short_before_its_state_leaves_the_last_one_exact(uninterrupted, tmp_path, monkeypatch):
    """Killed after checkpoint 14's replay table, weights and optimiser but before its state.json: the run goes
    on from checkpoint 7 as it was, though table_0000014 holds newer priorities of transitions 0-6."""
    out = tmp_path / "killed"
    real = train_module.atomic_write_text

    class Killed(Exception):
        pass

    def write(path, text):
        if Path(path).name == "state.json" and json.loads(text)["actions"] == 14:
            raise Killed
        return real(path, text)

    monkeypatch.setattr(train_module, "atomic_write_text", write)
    with pytest.raises(Killed):
        Trainer(TINY, out, progress=False).run()
    monkeypatch.setattr(train_module, "atomic_write_text", real)

    replay = out / "checkpoint" / "replay"
    with np.load(replay / "table_0000007.npz") as old, np.load(replay / "table_0000014.npz") as new:
        assert not np.array_equal(old["priority"], new["priority"][:7])  # the newer table would be wrong at 7
    assert _state(out)["actions"] == 7 and (out / "checkpoint" / "model_0000014.safetensors").is_file()
    resumed = Trainer(TINY, out, resume=True, progress=False)
    assert not (replay / "table_0000014.npz").exists()  # what no committed checkpoint names is gone
    resumed.run()
    resumed.world.close()
    _assert_same_run(uninterrupted, out)


def test_spotq_train_killed_with_sigkill_and_resumed_matches_the_uninterrupted_run(tmp_path):
    """The real thing, small: the command killed at two random points and once inside a checkpoint write
    (between its replay and its state.json), resumed with --resume after each."""
    report = check(actions=24, kills=3, seed=0, task="row", checkpoint_every=7, commit_kills=1, work=tmp_path,
                   log=lambda text: None)  # fmt: skip
    assert report["how"].count("commit") == 1 and len(report["kills"]) == 3, report
    assert report["identical"] and all(report["files"].values()), report
    assert set(report["files"]) >= {"actions.csv", "trials.csv", "model tensors", "optimizer tensors", "replay"}


def test_the_checks_compare_catches_a_different_run(uninterrupted, tmp_path):
    other = tmp_path / "other"
    trainer = Trainer(replace(TINY, seed=2), other, progress=False)
    trainer.run()
    trainer.world.close()
    files = compare_runs(uninterrupted, other)
    assert not files["model tensors"] and not files["actions.csv"]


# -- the Trainer's own checks ------------------------------------------------------------------------------------
def test_trainer_resume_refuses_another_config_and_a_missing_checkpoint(uninterrupted, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(uninterrupted, out)
    with pytest.raises(TrainError, match=r"^lr=0\.01 does not match the run's lr=0\.0003 in .*only actions"):
        Trainer(replace(TINY, lr=0.01), out, resume=True, progress=False)
    with pytest.raises(TrainError, match="fewer than the 24"):
        Trainer(replace(TINY, actions=10), out, resume=True, progress=False)
    with pytest.raises(TrainError, match="holds no checkpoint"):
        Trainer(TINY, tmp_path / "empty", resume=True, progress=False)
    trainer = Trainer(replace(TINY, actions=26, checkpoint_every=3), out, resume=True, progress=False)
    assert trainer.actions == 24 and set(RESUMABLE_FIELDS) >= {"actions", "checkpoint_every"}
    trainer.world.close()


@pytest.mark.parametrize("field, value", [("lr", float("nan")), ("lr", -1.0), ("seed", 2**64), ("blocks", []),
                                          ("blocks", [0]), ("task", "towers"), ("place_anchor", "hand")])  # fmt: skip
def test_check_config_refuses_values_no_run_can_use(field, value):
    with pytest.raises(TrainError) as excinfo:
        check_config(replace(TINY, **{field: value}))
    assert "\n" not in str(excinfo.value) and (field in str(excinfo.value) or "task" in str(excinfo.value))


# -- the command line --------------------------------------------------------------------------------------------
def run_main(capsys, *argv):
    """``main(argv)`` in this process (:func:`tests.cli_helpers.run_main`): status, stdout, stderr lines."""
    return cli_helpers.run_main(list(argv), capsys)


BASE = ("spotq", "train", "--task", "row", "--no-progress")
TRAINED = ("--actions", "3", "--checkpoint-every", "2", "--lr", "1e-3", "--blocks", "4")


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> Path:
    """A 3-action run of ``spotq train`` with ``--lr 1e-3``, to copy."""
    from lgm_lite.cli import main

    out = tmp_path_factory.mktemp("spotq_cli") / "run"
    assert main([*BASE, *TRAINED, "--out", str(out)]) == 0
    return out


@pytest.fixture
def run(cli_run, tmp_path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(cli_run, out)
    return out


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_an_existing_run_is_refused_without_resume_or_force(capsys, run):
    before = _snapshot(run)
    status, _, err = run_main(capsys, *BASE, *TRAINED, "--out", str(run))
    assert status == 2 and err == [f"error: run folder {run} already holds a run; expected --resume to continue it "
                                   "or --force to start afresh"]  # fmt: skip
    assert _snapshot(run) == before


def test_force_starts_afresh_and_leaves_other_files(capsys, run):
    (run / "notes.txt").write_text("mine")
    status, _, _ = run_main(capsys, *BASE, "--actions", "2", "--out", str(run), "--force")
    assert status == 0 and (run / "notes.txt").read_text() == "mine"
    state = _state(run)
    assert state["actions"] == 2 and state["config"]["lr"] == 3e-4 and len(state["sessions"]) == 1
    assert len((run / "actions.csv").read_text().splitlines()) == 1 + 2


@pytest.mark.parametrize("argv, needle", [
    (("--lr", "nan"), "argument --lr: 'nan' is not a finite number; expected a learning rate > 0, e.g. 3e-4"),
    (("--lr", "-1"), "argument --lr: '-1' is out of range; expected a learning rate > 0"),
    (("--lr", "inf"), "argument --lr: 'inf' is not a finite number"),
    (("--lr", "x" * 500), "characters)"),
    (("--seed", "99999999999999999999999"), "argument --seed: '99999999999999999999999' is not a usable seed; "
                                            "expected a whole number from 0 to 9223372036854775807"),
    (("--seed", "-1"), "argument --seed: '-1' is not a usable seed"),
    (("--blocks", "0"), "argument --blocks: '0' is not a list of block counts"),
    (("--blocks", "4,x"), "argument --blocks: '4,x' is not a list of block counts"),
    (("--blocks", ","), "is not a list of block counts"),
    (("--blocks", "9"), "expected e.g. 4 or 4,8 (1 to 8)"),
    (("--checkpoint-every", "0"), "argument --checkpoint-every: 0 is too small"),
])  # fmt: skip
def test_bad_arguments_are_one_line_before_any_work(capsys, tmp_path, argv, needle):
    out = tmp_path / "run"
    status, _, err = run_main(capsys, *BASE, "--actions", "3", "--out", str(out), *argv)
    assert status == 2 and len(err) == 1 and needle in err[0], err
    assert len(err[0]) < 250 and not out.exists()


def test_run_folder_refusals_are_one_line(capsys, tmp_path, run):
    file = tmp_path / "file.txt"
    file.write_text("keep")
    (stray := tmp_path / "stray").mkdir()
    (stray / "x.txt").write_text("")
    cases = [
        (("--out", str(file)), f"error: run folder {file} is a file; expected a folder"),
        (("--out", str(file), "--resume"), "is a file"),
        (("--out", str(tmp_path / "none"), "--resume"), "does not exist, so there is nothing to resume"),
        (("--out", str(stray), "--resume"), "holds no checkpoint (checkpoint/state.json)"),
        (("--out", str(run), "--resume", "--force"), "--resume and --force were both given"),
        (("--out", str(tmp_path / "new"), "--export", str(tmp_path)), "is a folder; expected a checkpoint path"),
        (("--out", str(tmp_path / "new"), "--export", str(file / "policy")), "is a file; expected a path inside"),
    ]
    for argv, needle in cases:
        status, _, err = run_main(capsys, *BASE, "--actions", "3", *argv)
        assert status == 2 and len(err) == 1 and needle in err[0], (argv, err)
    assert file.read_text() == "keep" and not (tmp_path / "new").exists() and (run / "checkpoint").is_dir()


@pytest.mark.parametrize("option, message", [
    (("--seed", "3"), "--seed 3 does not match the run's seed 0 in {run}; expected the same seed to resume it"),
    (("--task", "stack"), "--task stack does not match the run's task row in {run}"),
    (("--lr", "3e-4"), "--lr 0.0003 does not match the run's lr 0.001 in {run}"),
    (("--blocks", "4,8"), "--blocks 4,8 does not match the run's blocks 4 in {run}"),
    (("--replay-batch", "4"), "--replay-batch 4 does not match the run's replay_batch 2 in {run}"),
    (("--place-anchor", "block"), "--place-anchor block does not match the run's place_anchor gripper in {run}"),
])  # fmt: skip
def test_resume_refuses_an_option_that_differs_from_the_runs(capsys, run, option, message):
    before = _snapshot(run)
    status, _, err = run_main(capsys, *BASE, "--actions", "5", "--out", str(run), "--resume", *option)
    assert status == 2 and len(err) == 1 and err[0].startswith("error: " + message.format(run=run)), err
    assert _snapshot(run) == before  # refused before anything was touched


def test_resume_keeps_the_runs_config_and_takes_what_may_change(capsys, run):
    """A plain --resume of a run trained with --lr 1e-3 goes on with 1e-3; --actions and --checkpoint-every
    change; an option given with the run's own value is fine."""
    status, _, _ = run_main(capsys, *BASE, "--actions", "5", "--checkpoint-every", "4", "--seed", "0",
                            "--out", str(run), "--resume")  # fmt: skip
    assert status == 0
    state = _state(run)
    assert state["config"]["lr"] == 1e-3 and state["config"]["checkpoint_every"] == 4
    assert state["actions"] == state["config"]["actions"] == 5 and len(state["sessions"]) == 2
    rows = (run / "actions.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(5))


def test_resume_refuses_fewer_actions_than_done_and_a_bad_state(capsys, run):
    status, _, err = run_main(capsys, *BASE, "--actions", "2", "--out", str(run), "--resume")
    assert status == 2 and err == [f"error: --actions 2 is fewer than the 3 actions the run in {run} has taken; "
                                   "expected at least 3"]  # fmt: skip
    state_file = run / "checkpoint" / "state.json"
    state = json.loads(state_file.read_text())
    for broken, needle in ((b"{not json", "cannot be read"), (b"[1]", "is not a SPOT-Q run state"),
                           (json.dumps({**state, "format": 1}).encode(), "has state format 1; expected 2"),
                           (json.dumps({**state, "config": {**state["config"], "lr": "x"}}).encode(), "lr='x'"),
                           (json.dumps({**state, "config": {**state["config"], "colour": 1}}).encode(), "'colour'"),
                           (json.dumps({**state, "tag": "9999999"}).encode(), "cannot be loaded")):  # fmt: skip
        state_file.write_bytes(broken)
        status, _, err = run_main(capsys, *BASE, "--actions", "4", "--out", str(run), "--resume")
        assert status == 2 and len(err) == 1 and needle in err[0], (broken[:40], err)


def test_the_card_records_the_training_command_and_its_resumes(capsys, tmp_path, monkeypatch):
    from lgm_lite import provenance
    from lgm_lite.spotq.checkpoint import load_checkpoint

    monkeypatch.setattr(provenance, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(provenance, "CHECKPOINTS_DIR", tmp_path)  # exported among the shipped checkpoints
    out, export = tmp_path / "run", tmp_path / "policy"
    main_py = str(Path(train_module.__file__).parents[1] / "__main__.py")
    start = [*BASE, "--actions", "2", "--checkpoint-every", "2", "--seed", "5", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", [main_py, *start])
    assert run_main(capsys, *start)[0] == 0
    resume = [*BASE, "--actions", "3", "--out", str(out), "--resume", "--export", str(export)]
    monkeypatch.setattr(sys, "argv", [main_py, *resume])
    assert run_main(capsys, *resume)[0] == 0
    _, card = load_checkpoint(export, task="row")
    assert card["command"] == "python -m lgm_lite " + " ".join(start)  # the training command, not the export's
    assert [r["command"] for r in card["resumed"]] == ["python -m lgm_lite " + " ".join(resume)]
    assert card["seed"] == 5 and card["train_config"]["actions"] == 3 and card["wall_seconds"] > 0
    assert card["git_commit"] == card["resumed"][0]["git_commit"] == _state(out)["sessions"][0]["git_commit"]
    record = json.loads((tmp_path / "results" / "policy_train.json").read_text())
    assert record["command"] == card["command"] and record["metrics"]["actions"] == 3
