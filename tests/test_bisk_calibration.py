"""The feasibility filter's calibrations (App. C.2, issue 30): each criterion of ``paper`` on hand-made states, the
caches kept apart by calibration, the calibration's grid search (deterministic, and it finds a rule that is there),
the authors' train subset (``load_bisk(..., feasible="paper-train")``, ``--subset``) and its one-line errors.

Only ``test_the_authors_subset_on_the_real_train_split`` reads the real data (it skips without it).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lgm_lite.bisk.calibration import (
    GRID,
    PAPER_SUBSET_FILE,
    agreement,
    cross_validate,
    feature_histograms,
    fit,
    kept_runs,
    paper_train_moves,
    prefix_cuts,
    read_paper_subset,
    rejudge,
)
from lgm_lite.bisk.dataset import load_bisk
from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.feasibility import (
    CALIBRATIONS,
    DEFAULT_CALIBRATION,
    PAPER_CONVENTION_STACKED_LIMIT,
    PAPER_CONVENTION_STACKED_LIMIT_TOP,
    PAPER_SETTLE_MOTION,
    PAPER_STACKED_LIMIT,
    PAPER_TOPPLE_DEGREES,
    MoveVerdict,
    StateVerdict,
    check_state,
    judge,
    stacked_blocks,
    tolerances,
    verdict_cache_path,
)
from lgm_lite.bisk.loader import BiskError, load_split
from lgm_lite.bisk.port import PORT_BLOCK_SIZE
from lgm_lite.world.scene import BlockWorld
from tests.cli_helpers import run_main
from tests.test_bisk import make_bisk_folder, unstable_config


@pytest.fixture(scope="module")
def world():
    with BlockWorld(seed=0, num_blocks=1) as w:
        yield w


@pytest.fixture
def bisk_folder(tmp_path, monkeypatch):
    return make_bisk_folder(tmp_path, monkeypatch, unstable_config("cfg.dev"))


def _cubes(*centres):
    """Cubes at ``(x, y, z)`` in block sides (z: the centre's height above the table), unrotated."""
    s = PORT_BLOCK_SIZE
    positions = np.array([[0.5 + x * s, y * s, z * s] for x, y, z in centres])
    return positions, np.tile([0.0, 0.0, 0.0, 1.0], (len(centres), 1))


# -- each criterion of the paper calibration on hand-made states -------------------------------------------------


@pytest.mark.parametrize(
    "centres, reason",
    [
        (((0, 0, 0.5), (1.0, 0, 0.5)), "feasible"),  # stable: side by side, touching
        (((0, 0, 0.5), (0, 0, 1.5), (3, 0, 0.5), (3, 0, 1.5)), "feasible"),  # two stacks of two: 2 blocks on others
        (((0, 0, 0.5), (0.5, 0, 0.5)), "interpenetrates"),  # overlapping: half inside each other
        (((0, 0, 0.5), (3, 0, 1.5)), "falls"),  # floating one side above the table
        (((0, 0, 0.5), (0.8, 0, 1.5)), "topples"),  # toppling: 80% overhang on a single block
        (((0, 0, 0.5), (0, 0, 1.5), (0, 0, 2.5), (0, 0, 3.5)), "stacked"),  # a tower of four: 3 blocks on others
    ],
)
def test_the_paper_criteria_on_hand_made_states(world, centres, reason):
    positions, orientations = _cubes(*centres)
    verdict = check_state(world, positions, orientations, [f"b{i}" for i in range(len(centres))], "paper")
    assert verdict.reason == reason, verdict
    assert verdict.stacked == stacked_blocks(positions)


def test_the_final_state_is_left_out_by_paper_only(world):
    positions, orientations = _cubes((0, 0, 0.5), (2, 0, 0.5))
    assert check_state(world, positions, orientations, ["a", "b"], "paper", final=True).reason == "final"
    assert check_state(world, positions, orientations, ["a", "b"], "lgm", final=True).reason == "feasible"


def test_the_paper_turn_is_stricter_than_lgm(world):
    """A block that tips by 5° while settling (on an 55% overhang it starts to turn) topples for paper, not lgm."""
    figures = {"penetration": 0.0, "drift": 0.01, "drop": 0.01, "rotation": 5.0, "motion": 0.1, "stacked": 0}
    assert judge(figures, {}, CALIBRATIONS["paper"]).reason == "topples"
    assert judge(figures, {}, CALIBRATIONS["lgm"]).reason == "feasible"


@pytest.mark.parametrize(
    "change, reason",
    [
        ({}, "feasible"),
        ({"motion": PAPER_SETTLE_MOTION + 0.01}, "unsettled"),  # the blocks together moved more than a side
        ({"stacked": PAPER_STACKED_LIMIT + 1}, "stacked"),
        ({"rotation": PAPER_TOPPLE_DEGREES + 0.1}, "topples"),
        ({"drop": 0.3}, "falls"),
        ({"drift": 0.3}, "drifts"),
        ({"penetration": 0.3}, "interpenetrates"),
    ],
)
def test_each_paper_threshold(change, reason):
    figures = {"penetration": 0.0, "drift": 0.0, "drop": 0.0, "rotation": 0.0, "motion": 0.0,
               "stacked": PAPER_STACKED_LIMIT, **change}  # fmt: skip
    assert judge(figures, {}, CALIBRATIONS["paper"]).reason == reason


def test_each_calibration_has_its_own_cache(bisk_folder):
    configs = load_split("dev", bisk_folder)
    paths = {c: verdict_cache_path("dev", configs, c) for c in CALIBRATIONS}
    assert len(set(paths.values())) == len(CALIBRATIONS)
    assert all(c in paths[c].name for c in CALIBRATIONS)
    assert tolerances("paper")["calibration"] == "paper" and tolerances("lgm")["topple_degrees"] == 20.0
    assert tolerances() == tolerances(DEFAULT_CALIBRATION) == tolerances("paper-support")  # the default
    with pytest.raises(ValueError, match="calibration 'strict' is unknown; expected one of lgm, paper"):
        tolerances("strict")


def test_paper_convention_sets_the_stack_limit_by_the_height_convention(world):
    """``paper-convention`` allows more stacked blocks where the configuration gives heights as centres than where it
    gives them as tops; ``paper`` has one limit for both."""
    figures = {"penetration": 0.0, "drift": 0.0, "drop": 0.0, "rotation": 0.0, "motion": 0.0,
               "stacked": PAPER_CONVENTION_STACKED_LIMIT_TOP + 1}  # fmt: skip
    rules = CALIBRATIONS["paper-convention"]
    assert judge({**figures, "top_convention": False}, {}, rules).reason == "feasible"
    assert judge({**figures, "top_convention": True}, {}, rules).reason == "stacked"
    assert judge({**figures, "stacked": PAPER_CONVENTION_STACKED_LIMIT + 1}, {}, rules).reason == "stacked"
    for top in (False, True):
        assert judge({**figures, "top_convention": top}, {}, CALIBRATIONS["paper"]).reason == "stacked"
    tower = _cubes((0, 0, 0.5), (0, 0, 1.5), (0, 0, 2.5), (0, 0, 3.5))  # 3 blocks on others, stable
    names = ["a", "b", "c", "d"]
    assert check_state(world, *tower, names, "paper-convention", top_convention=False).reason == "feasible"
    top = check_state(world, *tower, names, "paper-convention", top_convention=True)
    assert top.reason == "stacked" and top.top_convention is True
    assert tolerances("paper-convention")["stacked_limit_top_convention"] == PAPER_CONVENTION_STACKED_LIMIT_TOP


# -- the calibration's grid search ------------------------------------------------------------------------------


def _synthetic(stacked: list[list[int]]):
    """Moves between consecutive states of configurations whose states have the given stacked counts, every
    other figure zero; the 'authors' keep exactly the moves that never hold more than two stacked blocks and do not
    reach a final state."""
    moves, verdicts, paper = [], [], set()
    for c, counts in enumerate(stacked):
        states = [StateVerdict("feasible", 0.0, 0.0, 0.0, 0.0, -1, 0.0, n) for n in counts]
        verdicts.append(states)
        for s in range(len(counts) - 1):
            move = Move("train", f"cfg{c}", c, s, s, s + 1, (0,), ("move it",))
            moves.append(move)
            if max(counts[s], counts[s + 1]) <= 2 and s + 1 < len(counts) - 1:
                paper.add(move.key)
    return moves, verdicts, paper


def test_the_grid_search_finds_the_rule_and_is_deterministic():
    moves, verdicts, paper = _synthetic([[0, 0, 1, 2, 3, 4], [0, 1, 1, 2, 2], [0, 0, 0, 0], [0, 2, 3, 5, 6, 7]])
    first, second = fit(moves, verdicts, paper), fit(moves, verdicts, paper)
    assert first == second
    assert first["best"]["stacked_limit"] == 2 and first["best"]["exclude_final"] is True
    assert first["best_agreement"]["jaccard"] == 1.0
    assert first["profile"]["stacked_limit"][GRID["stacked_limit"].index(2)] == 1.0
    assert max(first["profile"]["stacked_limit"][GRID["stacked_limit"].index(3):]) < 1.0
    assert first["combinations"] == int(np.prod([len(v) for v in GRID.values()]))
    assert rejudge(verdicts, CALIBRATIONS["paper"]) == rejudge(verdicts, CALIBRATIONS["paper"])


def test_the_grid_judges_as_the_filter_does():
    """The grid's vectorised check (``_passing``) gives every state the verdict :func:`judge` gives it."""
    from lgm_lite.bisk.calibration import _passing, _state_table

    rng = np.random.default_rng(0)
    verdicts = [[StateVerdict("feasible", *rng.uniform(0, 0.4, 3), rng.uniform(0, 8), -1, rng.uniform(0, 2),
                              int(rng.integers(0, 5)), top, float(rng.uniform(-0.1, 0.5))) for _ in range(6)]
                for top in rng.integers(0, 2, 40).astype(bool).tolist()]  # fmt: skip
    for rules in CALIBRATIONS.values():
        expected = [v.feasible for states in rejudge(verdicts, rules) for v in states]
        assert _passing(_state_table(verdicts), rules).tolist() == expected
        assert 0 < sum(expected) < len(expected)


def test_cross_validation_prefers_a_limit_per_convention_where_the_labels_have_one():
    """Synthetic labels with a stack limit of 1 where heights are tops and 3 where they are centres: left one
    configuration out at a time, the grid with a limit per convention judges every held-out move as the labels do,
    the one-limit grid cannot; and the check is deterministic."""
    counts = [0, 1, 2, 3, 4, 0]
    moves, verdicts, paper = [], [], set()
    for c in range(8):
        top = c % 2 == 0
        verdicts.append([StateVerdict("feasible", 0.0, 0.0, 0.0, 0.0, -1, 0.0, n, top) for n in counts])
        for s in range(len(counts) - 1):
            move = Move("train", f"cfg{c}", c, s, s, s + 1, (0,), ("move it",))
            moves.append(move)
            if max(counts[s], counts[s + 1]) <= (1 if top else 3) and s + 1 < len(counts) - 1:
                paper.add(move.key)
    first = cross_validate(moves, verdicts, paper)
    assert first == cross_validate(moves, verdicts, paper)
    assert (first["configurations"], first["top_convention"]) == (8, 4)
    assert first["stack_limit_by_convention"]["agreement"]["jaccard"] == 1.0
    assert first["one_stack_limit"]["agreement"]["jaccard"] < 1.0
    assert first["one_stack_limit"]["combinations"] * len(GRID["stacked_limit_top"]) == (
        first["stack_limit_by_convention"]["combinations"])
    best = fit(moves, verdicts, paper)["best"]
    assert (best["stacked_limit"], best["stacked_limit_top"]) == (3, 1)


def test_agreement_and_histograms():
    a = agreement({("a", 0, 1), ("a", 1, 2)}, {("a", 1, 2), ("a", 2, 3)}, [("a", 0, 1), ("a", 1, 2), ("a", 2, 3)])
    assert (a["precision"], a["recall"], a["jaccard"]) == (0.5, 0.5, round(1 / 3, 4))
    moves, verdicts, paper = _synthetic([[0, 1, 3, 0]])
    judged = [MoveVerdict(m, verdicts[m.config][m.start], verdicts[m.config][m.finish]) for m in moves]
    stacked = feature_histograms(judged, paper)["stacked"]
    assert sum(stacked["paper_kept"]) == 1 and sum(stacked["paper_removed"]) == 2
    assert len(stacked["paper_kept"]) == len(stacked["edges"]) - 1


def test_the_stacked_counts_split_by_height_convention_and_draw():
    """Two configurations, one of each height convention: each convention's histogram holds its own moves only,
    binned as the whole-split one is, and the plot draws one line per convention and one dashed limit each."""
    from dataclasses import replace as with_

    from lgm_lite.bisk import plots
    from lgm_lite.bisk.calibration import stacked_by_convention

    moves, verdicts, paper = _synthetic([[0, 1, 3, 0], [0, 2, 2, 5, 1]])
    verdicts[0] = [with_(v, top_convention=True) for v in verdicts[0]]
    judged = [MoveVerdict(m, verdicts[m.config][m.start], verdicts[m.config][m.finish]) for m in moves]
    split = stacked_by_convention(judged, paper)
    whole = feature_histograms(judged, paper)["stacked"]
    assert split["edges"] == whole["edges"]
    tops, centres = split["tops"], split["centres"]
    assert (sum(tops["paper_kept"]), sum(tops["paper_removed"])) == (1, 2)
    assert (sum(centres["paper_kept"]), sum(centres["paper_removed"])) == (2, 2)
    assert [a + b for a, b in zip(tops["paper_kept"], centres["paper_kept"])] == whole["paper_kept"]
    figure = plots.show_stacked_by_convention(split, {"tops": 2, "centres": 4})
    ax = figure.axes[0]
    assert len(ax.lines) == 4, "a line per convention and a dashed limit for each"
    assert sorted(line.get_xdata()[0] for line in ax.lines if line.get_linestyle() == "--") == [2.5, 4.5]


# -- the authors' train subset ------------------------------------------------------------------------------------


def test_the_authors_subset_is_read_and_selected(bisk_folder):
    (bisk_folder / PAPER_SUBSET_FILE).write_text(
        json.dumps({"split": "train", "filename": "cfg.b", "start": 0, "finish": 2}) + "\n")
    assert read_paper_subset(bisk_folder) == {("cfg.b", 0, 2)}
    data = load_bisk("train", "state", feasible="paper-train", directory=bisk_folder, progress=False)
    assert [(m.filename, m.start, m.finish) for m in data.moves] == [("cfg.b", 0, 2)] and len(data) == 2
    everything = load_bisk("train", "state", directory=bisk_folder, progress=False)
    assert paper_train_moves(everything.moves, bisk_folder) == data.moves
    with pytest.raises(BiskError, match=r"feasible='paper-train' with split 'dev'.*expected split 'train'"):
        load_bisk("dev", "state", feasible="paper-train", directory=bisk_folder)


def test_the_authors_subset_errors_are_one_line(bisk_folder):
    with pytest.raises(BiskError, match=rf"{PAPER_SUBSET_FILE} is not in .*bisk; put it there") as missing:
        load_bisk("train", "state", feasible="paper-train", directory=bisk_folder)
    assert "\n" not in str(missing.value)
    (bisk_folder / PAPER_SUBSET_FILE).write_text('{"filename": "cfg.b", "start": 0}\n')
    with pytest.raises(BiskError, match=rf"{PAPER_SUBSET_FILE} line 1 is not a"):
        read_paper_subset(bisk_folder)
    expected = "expected True, False or one of paper, lgm, paper-convention, paper-support, paper-train"
    with pytest.raises(BiskError, match=rf"feasible='strict'; {expected}"):
        load_bisk("train", "state", feasible="strict", directory=bisk_folder)


def test_cli_subset_and_calibration(bisk_folder, tmp_path, capsys):
    from lgm_lite.cli import main

    out = tmp_path / "kept.jsonl"
    argv = ["bisk", "filter", "--out", str(out), "--dir", str(bisk_folder), "--no-progress", "--json"]
    assert main([*argv, "--subset", "paper-train"]) == 2  # no authors' file yet: one line, before any physics
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and PAPER_SUBSET_FILE in err[0] and not out.exists()
    grid = ["bisk", "grid", "--subset", "paper-train", "--dir", str(bisk_folder), "--out", str(tmp_path / "grid"),
            "--results", str(tmp_path / "t8.json")]  # fmt: skip
    code, _, err = run_main(grid, capsys)  # the same line before any cell trains
    assert code == 2 and len(err) == 1 and PAPER_SUBSET_FILE in err[0] and not (tmp_path / "grid").exists()
    (bisk_folder / PAPER_SUBSET_FILE).write_text(
        json.dumps({"split": "train", "filename": "cfg.b", "start": 0, "finish": 2}) + "\n")
    results = tmp_path / "calibration.json"
    assert main([*argv, "--subset", "paper-train", "--results", str(results)]) == 0
    printed = capsys.readouterr().out
    last = json.loads(printed.strip().splitlines()[-1])
    assert last["calibration"] == DEFAULT_CALIBRATION and "Jaccard" in printed
    report = last["paper_train"]
    assert report["agreement"]["paper_kept"] == 1 and set(report["fit"]["best"]) == set(GRID)
    assert set(report["replay"]["alone"]["best"]) == set(report["replay"]["grid"]) == {"departure", "rotation",
                                                                                      "stop_at_first"}  # fmt: skip
    assert report["stack_limit_ceiling"]["agreement"]["jaccard"] >= report["agreement"]["jaccard"]
    assert json.loads(results.read_text())["metrics"]["tolerances"]["calibration"] == DEFAULT_CALIBRATION
    code, _, err = run_main(["bisk", "filter", "--out", str(out), "--calibration", "strict"], capsys)
    assert code == 2 and len(err) == 1 and "invalid choice: 'strict'" in err[0]
    train = ["bisk", "train", "--model", "unet", "--k", "1", "--out", str(tmp_path / "cell"), "--dir", str(bisk_folder)]
    code, _, err = run_main([*train, "--calibration", "lgm"], capsys)
    assert code == 2 and len(err) == 1 and "--calibration lgm without --feasible" in err[0]
    code, _, err = run_main([*train, "--subset", "paper-train", "--calibration", "lgm"], capsys)
    assert code == 2 and len(err) == 1 and "expected --calibration paper" in err[0]


def test_a_paper_train_cell_is_named_apart():
    from lgm_lite.bisk.training import BiskRun

    run = BiskRun("unet", "static", "state", 1, True, True, "paper", "paper-train")
    assert run.name.endswith("_papertrain") and run.subset("train") == "paper-train" and run.subset("dev") == "paper"
    assert BiskRun("unet", "static", "state", 1, True, True, "paper", "paper").name == (
        "bisk_feasible_unet_static_state_k1_recon")  # the first calibrated set's cells carry no suffix
    assert BiskRun("unet", "static", "state", 1, True, True).name.endswith("_k1_recon_support"), "the default's do"
    assert BiskRun("unet", "static", "state", 1, True, False, "paper", "lgm").subset("train") is False
    with pytest.raises(ValueError, match="unknown feasible set 'strict'"):
        BiskRun("unet", "static", "state", 1, True, True, "paper", "strict")


@pytest.mark.bisk_data  # skips without the data, fails instead under LGM_REQUIRE_BISK=1 (tests/bisk_data.py)
def test_the_authors_subset_on_the_real_train_split():
    from lgm_lite.bisk.calibration import paper_subset_path

    if not paper_subset_path().is_file():
        pytest.skip(f"no {PAPER_SUBSET_FILE} beside the Bisk data (never committed; put the authors' train subset "
                    f"at {paper_subset_path()})")  # fmt: skip
    data = load_bisk("train", "state", feasible="paper-train", progress=False)
    assert len(read_paper_subset()) == 540 and len(data.moves) == 512  # 28 of the 540 move several blocks (App. C.1)


def _moves(config: int, count: int) -> list[Move]:
    return [Move("train", f"cfg{config}", config, s, s, s + 1, (0,), ("move it",)) for s in range(count)]


def test_kept_runs_tell_a_prefix_from_moves_kept_after_a_drop():
    a, b, c = _moves(0, 4), _moves(1, 3), _moves(2, 2)
    moves = a + b + c
    prefix = {m.key for m in a[:2]} | {m.key for m in b}  # cfg2: none kept, also a prefix
    gap = {a[0].key, a[2].key} | {m.key for m in b} | {c[1].key}  # kept after a drop in cfg0 and cfg2
    assert kept_runs(moves, prefix) == {"configurations": 3, "prefix": 3}
    assert kept_runs(moves, gap) == {"configurations": 3, "prefix": 1}
    assert prefix_cuts(moves, prefix, gap) == {"same": 2, "more_here": 0, "fewer_here": 1}  # counts, not places
