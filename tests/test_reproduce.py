"""``reproduce``: the plan is made of valid stage commands, and a run writes into its own folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lgm_lite.cli import build_parser, main
from lgm_lite.reproduce import LEVELS, STAGES, ReproduceError, Step, plan, run_plan, select


@pytest.mark.parametrize("level", LEVELS)
def test_every_step_of_the_plan_is_a_valid_command(level, tmp_path):
    steps = plan(level, tmp_path)
    parser = build_parser()
    for step in steps:
        args = parser.parse_args(list(step.argv))  # argparse exits on a bad argument
        assert args.func is not None
    assert [s.stage for s in steps] == sorted((s.stage for s in steps), key=STAGES.index)
    assert {s.stage for s in steps} == set(STAGES)
    written = [a for s in steps for a in s.argv if a.startswith(str(tmp_path))]
    assert written and all(a.startswith(str(tmp_path)) for a in written)


def test_the_full_plan_uses_the_shipped_sizes(tmp_path):
    full = {s.name: s for s in plan("full", tmp_path)}
    assert "10000" in full["spotq_row_train"].argv and "5000" in full["spotq_stack_train"].argv
    assert full["table2_rows_transformer"].argv[full["table2_rows_transformer"].argv.index("--trials") + 1] == "100"
    assert sum(s.minutes for s in full.values()) > 60 > sum(s.minutes for s in plan("quick", tmp_path))


def test_unknown_levels_and_stages_are_named():
    with pytest.raises(ReproduceError, match="'medium'"):
        plan("medium", "out")
    with pytest.raises(ReproduceError, match="'masks'.*expected some of world"):
        select(plan("quick", "out"), ["masks"])
    assert {s.stage for s in select(plan("quick", "out"), ["guide", "world"])} == {"guide", "world"}


def test_a_run_writes_its_results_into_its_own_folder_and_stops_at_a_failure(tmp_path):
    out = tmp_path / "repro"
    results = out / "results" / "world_bench.json"
    ok = Step("world", "bench", ("world", "bench", "--trials", "1", "--blocks", "2", "--json", "--no-progress",
                                 "--results", str(results)), 0.1)  # fmt: skip
    bad = Step("spotq", "bad", ("spotq", "eval", "--task", "row", "--checkpoint", str(tmp_path / "missing")), 0.1)
    never = Step("tables", "tables", ("tables",), 0.1)
    summary = run_plan([ok, bad, never], out, log=lambda _: None)
    assert not summary["ok"] and [s["returncode"] for s in summary["steps"]] == [0, 2]
    assert json.loads(results.read_text())["metrics"]["trials"] == 1
    runs = json.loads((out / "reproduce.json").read_text())["runs"]
    assert len(runs) == 1 and runs[0]["steps"][1]["name"] == "bad"
    run_plan([ok], out, log=lambda _: None)
    runs = json.loads((out / "reproduce.json").read_text())["runs"]
    assert [len(r["steps"]) for r in runs] == [2, 1], "a second call adds to the record"
    (out / "reproduce.json").write_text("{not json")
    with pytest.raises(ReproduceError, match="is not a reproduce record"):
        run_plan([never], out, log=lambda _: None)


def test_dry_run_prints_the_plan_and_runs_nothing(tmp_path, capsys):
    assert main(["reproduce", "--dry-run", "--out", str(tmp_path), "--only", "spotq"]) == 0
    out = capsys.readouterr().out
    assert "spotq train --task row" in out and "min in all (6 steps, quick level)" in out and "--plain-greedy" in out
    assert not any(tmp_path.iterdir())
    assert main(["reproduce", "--only", "nope"]) == 2


def test_grid_ships_the_named_cell_with_the_threads_asked_for(tmp_path, monkeypatch, capsys):
    from dataclasses import asdict

    from lgm_lite import provenance
    from lgm_lite.bisk import training

    seen = []

    def fake_cell(run, out_dir, steps, minutes, seed, threads, configs, directory):
        seen.append(threads)
        path = Path(out_dir) / (run.name + (f"_seed{seed}" if seed else ""))
        path.parent.mkdir(parents=True, exist_ok=True)
        for suffix in (".safetensors", ".json"):
            Path(f"{path}{suffix}").write_text(f"{run.name} seed {seed}")
        dev = 0.9 if run.reconstruction else 0.5  # the recon cell is the better on dev
        return {**asdict(run), "name": run.name, "seed": seed, "threads": threads, "checkpoint": str(path),
                "steps": steps, "dev_block_accuracy": dev, "dev_ies": 1.0, "test": {"block_accuracy": dev, "ies": 1.0}}

    monkeypatch.setattr(training, "run_cell", fake_cell)
    monkeypatch.setattr(provenance, "CHECKPOINTS_DIR", tmp_path / "checkpoints")
    (tmp_path / "checkpoints").mkdir()
    recon, norecon = (f"bisk_full_transformer_contextual_state_k4_{r}_layer3" for r in ("recon", "norecon"))
    base = ["bisk", "grid", "--recipe", "layer3", "--seed", "1", "--steps", "3", "--out", str(tmp_path / "runs"),
            "--results", str(tmp_path / "t7.json"), "--json"]  # fmt: skip
    assert main([*base, "--only", recon, norecon, "--jobs", "1", "--threads", "1", "--ship-cell", norecon]) == 0
    assert seen == [1, 1]
    shipped = tmp_path / "checkpoints" / "bisk_tfmr_state.json"
    assert shipped.read_text() == f"{norecon} seed 1", "the named cell, not the best on dev"
    capsys.readouterr()
    for extra, error in (([recon, "--ship-cell", "bisk_full_unet_static_state_k1_recon"], "is not a TFMR cell"),
                         ([recon, "--ship-cell", norecon], "is not a TFMR cell this call runs"),
                         ([recon, "--ship", "--ship-cell", recon], "--ship with --ship-cell"),
                         ([recon.replace("full", "feasible"), "--feasible", "--ship-cell", recon], "with --feasible")):
        assert main([*base, "--only", *extra]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and error in lines[0], lines
    assert seen == [1, 1], "a refused call trains nothing"
