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


@pytest.mark.parametrize("level", LEVELS)
def test_every_step_of_a_plan_has_its_own_name(level, tmp_path):
    """Names are what the graph's needs and ``OUT/reproduce.json`` go by: two grid calls alike but for their
    cells get ``_call2``, ... ."""
    names = [s.name for s in plan(level, tmp_path)]
    assert len(set(names)) == len(names)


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


REPO_DATA = Path(__file__).resolve().parents[1] / "data"
TIME_SLACK = 120.0
"""Seconds a cell's last dev evaluation may come after its time cap: the step that crossed it, then dev (for cells
recorded before the history gave ``trained_seconds``)."""
STEP_SLACK = 3.0
"""How many mean steps a cell's training may run past its time cap: the one step that crossed it, slower than the
mean at worst by this factor."""


def _over_the_cap(cell: dict, cap_seconds: float) -> tuple[bool, bool]:
    """Whether a cell ran (at most) the one step past its time cap, and whether the cap was reached: from when its
    last epoch's training ended (``trained_seconds``, exact) where the history has it, else from the end of its
    last dev evaluation with :data:`TIME_SLACK`."""
    last = cell["dev_history"][-1]
    reached = last["seconds"] >= cap_seconds  # the cap counts dev evaluations too
    if "trained_seconds" in last:
        step = last["trained_seconds"] / max(cell["steps"], 1)
        return last["trained_seconds"] <= cap_seconds + STEP_SLACK * step, reached
    return last["seconds"] <= cap_seconds + TIME_SLACK, reached


def _feasible_set(args) -> tuple[bool, str]:
    """A grid call's (feasible, subset), as ``bisk grid`` reads them."""
    from lgm_lite.bisk.cli import _feasible_set as read

    return read(args)


def _bisk_grid_calls(steps) -> list:
    """The parsed arguments of every ``bisk grid`` step, in plan order."""
    parser = build_parser()
    return [parser.parse_args(list(s.argv)) for s in steps if s.argv[:2] == ("bisk", "grid")]


def _cell_runs(calls) -> dict:
    """(cell name, seed) -> the grid call that trains it; each trained once."""
    from lgm_lite.bisk.training import grid_runs

    runs = {}
    for args in calls:
        feasible, subset = _feasible_set(args)
        valid = {r.name for recipe in args.recipe for r in grid_runs(feasible, recipe, subset)}
        assert args.only and set(args.only) <= valid, f"--only names a cell of no grid: {args.only}"
        for name in args.only:
            assert (name, args.seed) not in runs, f"{name} seed {args.seed} is trained twice"
            runs[(name, args.seed)] = args
    return runs


def test_the_full_plan_trains_every_shipped_bisk_cell_as_it_was_made(tmp_path):
    """Each cell of the shipped grid files (Table 7's, and Table 8's per feasible subset) is trained by one grid
    call of the plan, with its subset, recipe, seed, threads, and caps that would have stopped it where it
    stopped; and the plan trains no other cell."""
    from lgm_lite.bisk.seeds import cell_seed
    from lgm_lite.bisk.subsets import FEASIBLE_SETS, results_stem
    from lgm_lite.provenance import read_results

    calls = _bisk_grid_calls(plan("full", tmp_path))
    runs = _cell_runs(calls)
    shipped = set()
    files = [(False, "paper"), (True, "paper"), (True, "lgm"), (True, "paper-train"), (True, "paper-convention"),
             (True, "paper-support")]
    assert {results_stem(*f) for f in files} == {p.stem for p in (REPO_DATA / "results").glob("bisk_table[78]*")}
    for feasible, subset in files:
        stem = results_stem(feasible, subset)
        record = read_results(REPO_DATA / "results" / f"{stem}.json")
        for c in record["metrics"]["cells"]:
            key = (c["name"], cell_seed(c))
            what = f"{c['name']} seed {key[1]}"
            shipped.add(key)
            assert key in runs, f"{what} is shipped but not in the full plan"
            args = runs[key]
            got_feasible, got_subset = _feasible_set(args)
            assert got_feasible == feasible and args.results.endswith(f"{stem}.json"), what
            if feasible:  # a full-data cell has no subset to check (its record may name the default of its day)
                assert got_subset == subset and c.get("feasible_set", subset) == subset, what
            assert args.recipe == [c.get("recipe", "paper")], what
            assert args.threads == c.get("threads", 1), what  # cells recorded before threads had one (run_grid then)
            assert args.jobs == 1 or args.threads == 1, what  # two cells of two threads would not fit two cores
            # the caps: newer cells record them; for older ones, the caps must be the ones that stopped them
            assert c.get("max_steps", args.steps) == args.steps and c.get("minutes", args.minutes) == args.minutes
            within, reached = _over_the_cap(c, args.minutes * 60)
            assert c["steps"] <= args.steps and within, f"{what}: it trained on past its time cap"
            assert c["steps"] == args.steps or reached, f"{what}: neither cap stopped it"
        last = [a for a in calls if a.results.endswith(f"/{stem}.json")][-1]  # its command heads the record
        assert (last.seed, last.steps, last.jobs) == (record["seed"], record["metrics"]["steps"],
                                                      record["metrics"]["jobs"])  # fmt: skip
        # a record written before the calibration (the lgm file's) names its cells without the subset's suffix
        named = [n.removesuffix(FEASIBLE_SETS[subset]) if "--calibration" not in record["command"] else n
                 for n in last.only]  # fmt: skip
        assert f"--recipe {' '.join(last.recipe)}" in record["command"] and " ".join(named) in record["command"]
    assert set(runs) == shipped, f"the full plan trains cells that are not shipped: {sorted(set(runs) - shipped)}"


def test_a_cell_that_trained_on_past_its_time_cap_is_caught():
    """The cap check of the test above, on made-up histories: one step past the cap passes, ten do not; a cell
    stopped by neither cap is named; an old history (no ``trained_seconds``) gets :data:`TIME_SLACK`."""
    def cell(trained: float | None, seconds: float, steps: int = 100) -> dict:
        entry = {"seconds": seconds} if trained is None else {"trained_seconds": trained, "seconds": seconds}
        return {"steps": steps, "dev_history": [entry]}

    assert _over_the_cap(cell(601.0, 900.0), 600) == (True, True)  # one 6-s step past, then a long dev
    assert _over_the_cap(cell(660.0, 700.0), 600) == (False, True)  # ten steps past
    assert _over_the_cap(cell(300.0, 310.0), 600) == (True, False)  # neither cap: the step cap must have
    assert _over_the_cap(cell(None, 700.0), 600) == (True, True)
    assert _over_the_cap(cell(None, 800.0), 600) == (False, True)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("inp", ["state", "image"])
def test_the_plan_ships_each_bisk_tfmr_from_the_cell_it_came_from(inp, level, tmp_path):
    """One grid call ships ``bisk_tfmr_{inp}``: the card's cell, seed, step cap, minutes and threads (at the
    quick level, the same cell); no call ships the best on dev, which could be another cell."""
    from lgm_lite.bisk.training import BiskRun, grid_runs
    from lgm_lite.provenance import read_results

    card = json.loads((REPO_DATA / "checkpoints" / f"bisk_tfmr_{inp}.json").read_text())
    run, config = BiskRun(**card["bisk_run"]), card["train_config"]
    calls = _bisk_grid_calls(plan(level, tmp_path))
    assert not any(a.ship for a in calls)
    cells = {r.name: r for recipe in {r for a in calls for r in a.recipe} for r in grid_runs(False, recipe)}
    ships = [a for a in calls if a.ship_cell and cells[a.ship_cell].input == inp]
    assert len(ships) == 1, f"{len(ships)} calls ship bisk_tfmr_{inp}"
    args = ships[0]
    assert args.ship_cell == run.name and args.ship_cell in args.only and not args.feasible
    assert (args.recipe, args.seed) == ([run.recipe], config["seed"])
    if level == "full":
        assert (args.steps, args.minutes, args.threads) == (config["max_steps"], config["minutes"], config["threads"])
    # and the card is that cell's best checkpoint in the shipped results file
    cells7 = read_results(REPO_DATA / "results" / "bisk_table7.json")["metrics"]["cells"]
    cell = next(c for c in cells7 if c["name"] == run.name and c.get("seed", 0) == config["seed"])
    assert (cell["best_step"], cell["git_commit"]) == (card["step"], card["git_commit"])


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


@pytest.mark.parametrize("flags, stem", [(["--feasible"], "bisk_table8_support"),
                                         (["--feasible", "--calibration", "paper"], "bisk_table8"),
                                         (["--feasible", "--calibration", "lgm"], "bisk_table8_lgmfilter"),
                                         (["--feasible", "--calibration", "paper-convention"],
                                          "bisk_table8_convention"),
                                         (["--feasible", "--calibration", "paper-support"], "bisk_table8_support"),
                                         (["--subset", "paper-train"], "bisk_table8_papertrain"),
                                         ([], "bisk_table7")])  # fmt: skip
def test_grid_cells_merge_into_the_results_file_of_their_subset(flags, stem, tmp_path, monkeypatch, capsys):
    """Issue 30: each feasible subset keeps its own Table 8 file, so that the same cell on two subsets keeps both
    rows; the default path follows the subset, and a cell's name carries the subset's suffix."""
    from dataclasses import asdict

    from lgm_lite import provenance
    from lgm_lite.bisk import calibration, training
    from lgm_lite.bisk.cli import _feasible_set
    from lgm_lite.bisk.subsets import FEASIBLE_SETS, results_stem

    def fake_cell(run, out_dir, steps, minutes, seed, threads, configs, directory):
        return {**asdict(run), "name": run.name, "seed": seed, "threads": threads, "steps": steps,
                "dev_block_accuracy": 0.5, "dev_ies": 1.0, "test": {"block_accuracy": 0.5, "ies": 1.0}}

    monkeypatch.setattr(training, "run_cell", fake_cell)
    monkeypatch.setattr(provenance, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(calibration, "read_paper_subset", lambda directory=None: set())
    args = build_parser().parse_args(["bisk", "grid", *flags])
    feasible, subset = _feasible_set(args)
    name = next(r.name for r in training.grid_runs(feasible, "paper", subset) if r.model == "unet")
    assert name.endswith(FEASIBLE_SETS[subset] if feasible else "_recon") and results_stem(feasible, subset) == stem
    assert main(["bisk", "grid", *flags, "--only", name, "--steps", "2", "--out", str(tmp_path / "runs"),
                 "--jobs", "1", "--json"]) == 0, capsys.readouterr().err  # fmt: skip
    assert [p.name for p in tmp_path.glob("*.json")] == [f"{stem}.json"]
    cells = provenance.read_results(tmp_path / f"{stem}.json")["metrics"]["cells"]
    assert [(c["name"], c["feasible_set"]) for c in cells] == [(name, subset)]
    with pytest.raises(ValueError, match="unknown feasible set .nope.; expected one of paper, lgm, paper-convention"):
        results_stem(True, "nope")
