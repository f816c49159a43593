"""The template-command dataset (§4.1, §4.3): templates, flips, targets, splits, storage, loader, labels, CLI."""

from __future__ import annotations

import json
import math
from itertools import combinations

import numpy as np
import pytest
import torch

from lgm_lite.commands import augment, splits
from lgm_lite.commands.build import PAPER_PAIRS, BuildError, build_dataset, dataset_stats
from lgm_lite.commands.dataset import load_split, split_names, split_path
from lgm_lite.commands.directions import FLIPS, VARIANTS, flip_direction_words
from lgm_lite.commands.labels import check_labels, check_sample
from lgm_lite.commands.storage import DatasetError, read_split
from lgm_lite.commands.targets import block_corners, color_class, convex_hull, footprint, polygon_mask
from lgm_lite.commands.templates import (
    TASKS,
    CommandError,
    make_command,
    pair_key,
    parse_command,
    template_vocabulary,
    vocabulary,
)
from lgm_lite.world import BlockWorld
from lgm_lite.world.colors import COLOR_NAMES
from lgm_lite.world.geometry import Workspace

PAIRS = 16


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A tiny dataset per task, built once for the module."""
    root = tmp_path_factory.mktemp("commands")
    return {task: _build(root / task, task) for task in TASKS}


def _build(out, task, seed=5, pairs=PAIRS):
    build_dataset(task, out, seed=seed, source="oracle", pairs=pairs, progress=False)
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


# -- templates ---------------------------------------------------------------------------------
def test_templates_are_the_papers_and_parse_back():
    assert make_command("stacks", "red", "blue") == "stack the red block on the blue block"
    assert make_command("rows", "red", "blue") == "move the red block next to the blue block"
    for task in TASKS:
        for a, b in combinations(COLOR_NAMES, 2):
            assert parse_command(task, make_command(task, a, b)) == (a, b)
            assert parse_command(task, make_command(task, b, a)) == (b, a)


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: make_command("stacks", "red", "pink"), "unknown colour 'pink'"),
        (lambda: make_command("stacks", "red", "red"), "'red' twice"),
        (lambda: make_command("towers", "red", "blue"), "unknown task 'towers'"),
        (lambda: parse_command("rows", "stack the red block on the blue block"), "is not a rows command"),
    ],
)
def test_template_errors_name_the_value(call, needle):
    with pytest.raises(CommandError, match=needle):
        call()


def test_vocabulary_is_the_templates_words_and_colours():
    commands = [make_command("rows", a, b) for a, b in combinations(COLOR_NAMES, 2)]
    assert vocabulary(commands) == template_vocabulary("rows")
    assert set(template_vocabulary("stacks")) == {"stack", "the", "block", "on", *COLOR_NAMES}
    assert pair_key("blue", "red") == pair_key("red", "blue") == "red+blue"


# -- direction words -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "flip, expected",
    [
        ("identity", "Put the red block to the left of the blue block, near the top edge"),
        ("horizontal", "Put the red block to the right of the blue block, near the top edge"),
        ("vertical", "Put the red block to the left of the blue block, near the bottom edge"),
        ("diagonal", "Put the red block above the blue block, near the left edge"),
        ("antidiagonal", "Put the red block below the blue block, near the right edge"),
    ],
)
def test_direction_words_follow_each_flip(flip, expected):
    command = "Put the red block to the left of the blue block, near the top edge"
    assert flip_direction_words(command, flip) == expected


@pytest.mark.parametrize("flip", VARIANTS)
def test_direction_flips_are_involutions_and_spare_world_vertical_words(flip):
    command = "Slide the leftmost block west, below the BMW block, then put it on top of the stack"
    assert flip_direction_words(flip_direction_words(command, flip), flip) == command
    assert "on top of the stack" in flip_direction_words(command, flip)
    for task in TASKS:  # the templates have no direction words
        assert flip_direction_words(make_command(task, "red", "blue"), flip) == make_command(task, "red", "blue")


def test_direction_words_match_whole_words_and_keep_case():
    flipped = flip_direction_words("Left of the Lefty block, leftover", "horizontal")
    assert flipped == "Right of the Lefty block, leftover"
    assert flip_direction_words("Above it", "vertical") == "Below it"
    with pytest.raises(ValueError, match="unknown flip 'sideways'"):
        flip_direction_words("left", "sideways")


# -- the flips of pixels, angles and world points agree -----------------------------------------
@pytest.mark.parametrize("flip", VARIANTS)
def test_flip_pixel_angle_and_point_agree_with_flip_array(flip):
    ws = Workspace()
    rng = np.random.default_rng(0)
    for _ in range(20):
        pixel = tuple(int(v) for v in rng.integers(0, 224, size=2))
        image = np.zeros((224, 224), dtype=bool)
        image[pixel] = True
        flipped = augment.flip_array(image, flip)
        assert tuple(int(v) for v in np.argwhere(flipped)[0]) == augment.flip_pixel(pixel, flip)
        x, y = ws.pixel_to_world(*pixel)
        fx, fy = ws.pixel_to_world(*augment.flip_pixel(pixel, flip))
        assert np.allclose(augment.flip_xy(x, y, flip, (ws.center_x, ws.center_y)), (fx, fy))
        # a gripper direction maps like the difference of two flipped points
        theta = float(rng.uniform(-math.pi, math.pi))
        tip = augment.flip_xy(x + math.cos(theta) * 0.01, y + math.sin(theta) * 0.01, flip)
        base = augment.flip_xy(x, y, flip)
        turned = augment.flip_angle(theta, flip)
        direction = np.subtract(tip, base) / 0.01
        assert abs(direction[0] * math.sin(turned) - direction[1] * math.cos(turned)) < 1e-9
        assert 0.0 <= turned < math.pi


# -- targets -------------------------------------------------------------------------------------
def test_footprints_match_the_rendered_blocks():
    with BlockWorld(seed=11, num_blocks=8) as world:
        obs = world.observe()
        for i, state in enumerate(world.block_states()):
            mask = footprint([*state.position, *state.orientation])
            assert iou(mask, obs.ids == i) > 0.97, i


def test_convex_hull_of_a_cube_from_above_is_its_square():
    hull = convex_hull(block_corners([0.5005, 0.0005, 0.025, 0, 0, 0, 1])[:, :2])  # edges between pixel centres
    assert len(hull) == 4
    assert polygon_mask(hull).sum() == 625  # 25 x 25 pixels at 2 mm


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("flip", VARIANTS)
def test_flipped_targets_cover_the_flipped_blocks_and_commands_name_them(built, task, flip):
    dataset = load_split(built[task], "train", augment=False)
    ws = Workspace()
    for row in range(dataset.base_size):
        ex = {k: v[row] for k, v in dataset.examples.items()}
        t = dataset.targets(row, flip)
        # the flipped grasp mask is the footprint of the flipped block
        corners = block_corners(ex["poses"][int(ex["grasped"])])
        flipped = np.array([augment.flip_xy(x, y, flip, (ws.center_x, ws.center_y)) for x, y in corners[:, :2]])
        assert iou(t["grasp_mask"], polygon_mask(convex_hull(flipped))) > 0.97
        # the command still names the blocks the flipped masks lie over, as the camera saw them
        a, b = parse_command(task, t["command"])
        assert a == str(ex["colors"][int(ex["grasped"])]) and b == str(ex["colors"][int(ex["target"])])
        assert (t["grasp_state"][t["grasp_mask"]] == color_class(a)).mean() > 0.8
        if task == "stacks":
            assert (t["grasp_state"][t["place_mask"]] == color_class(b)).mean() > 0.8
        assert t["grasp_mask"][tuple(t["grasp_pixel"])], "the grasp pixel lies on the grasped block"
        assert t["place_mask"][tuple(t["place_pixel"])]
        assert check_sample(task, t) == {"grasp": True, "place": True}


# -- the label check -------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_label_check_passes_the_bar_and_catches_wrong_labels(built, task):
    dataset = load_split(built[task], "train")
    result = check_labels(dataset)
    assert result["samples_checked"] == dataset.base_size * len(VARIANTS)
    assert result["label_accuracy"] >= 0.99, result["failures"]
    assert result["pose_check_accuracy"] >= 0.99
    # swap the two colours of every command: the check must now fail nearly everywhere
    swapped = dict(dataset.examples)
    swapped["command"] = np.array([make_command(task, *parse_command(task, str(c))[::-1]) for c in swapped["command"]])
    wrong = check_labels(type(dataset)(swapped, dataset.meta))
    assert wrong["grasp_label_accuracy"] <= 0.05 and wrong["pose_check_accuracy"] <= 0.05
    assert wrong["place_label_accuracy"] <= 0.25


# -- splits ------------------------------------------------------------------------------------------
def test_main_split_sizes_are_the_papers():
    rows, stacks = splits.main_split_sizes(PAPER_PAIRS["rows"]), splits.main_split_sizes(PAPER_PAIRS["stacks"])
    assert rows == {"train": 368, "dev": 46, "test": 46}
    assert stacks == {"train": 598, "dev": 74, "test": 76}
    assert rows["train"] * augment.TRAIN_MULTIPLIER == 5520 and stacks["train"] * augment.TRAIN_MULTIPLIER == 8970
    parts = splits.main_splits(748, seed=3)
    assert sorted(np.concatenate(list(parts.values())).tolist()) == list(range(748))


def test_compositional_folds_are_disjoint_and_hold_out_a_quarter_of_pairs():
    rng = np.random.default_rng(1)
    keys = [pair_key(*rng.choice(COLOR_NAMES, size=2, replace=False)) for _ in range(748)]
    folds = splits.compositional_folds(keys, seed=2)
    assert len(folds) == splits.NUM_FOLDS
    held_colours = [c for f in folds for c in f.heldout_colors]
    assert all(held_colours.count(c) == 2 for c in COLOR_NAMES), "each colour is held out in two folds"
    for fold in folds:
        assert len(fold.heldout_pairs) == 6 and fold.seen_pairs == 28
        heldout = set(fold.heldout_pairs)
        for design in (fold.unseen, fold.random):
            ids = np.concatenate([design[p] for p in splits.MAIN_SPLITS])
            assert sorted(ids.tolist()) == list(range(748)), "train, dev and test partition the examples"
        assert not any(keys[u] in heldout for u in fold.unseen["train"]), "no training example names a held-out pair"
        assert not any(keys[u] in heldout for u in fold.unseen["dev"])
        assert all(keys[u] in heldout for u in fold.unseen["test"]) and len(fold.unseen["test"]) > 0
        assert {p: len(v) for p, v in fold.random.items()} == {p: len(v) for p, v in fold.unseen.items()}
        assert any(keys[u] in heldout for u in fold.random["train"]), "the random control sees every pair"


@pytest.mark.parametrize("task", TASKS)
def test_fold_files_keep_heldout_pairs_out_of_training(built, task):
    stats = dataset_stats(built[task], check=False)
    for index, fold in stats["folds"].items():
        heldout = set(fold["heldout_pairs"])
        parts = {p: load_split(built[task], f"unseen{index}_{p}", augment=False) for p in splits.MAIN_SPLITS}
        keys = {p: [pair_key(*parse_command(task, str(c))) for c in d.examples["command"]] for p, d in parts.items()}
        assert not heldout & set(keys["train"]) and not heldout & set(keys["dev"])
        assert set(keys["test"]) <= heldout
        uids = [set(d.examples["uid"].tolist()) for d in parts.values()]
        assert not (uids[0] & uids[1] or uids[0] & uids[2] or uids[1] & uids[2])
        assert sum(map(len, uids)) == PAIRS


# -- the loader -----------------------------------------------------------------------------------------
def test_loader_gives_commands_inputs_and_targets(built):
    train = load_split(built["stacks"], "train")
    base = train.examples["uid"].shape[0]
    assert len(train) == base * 15 and train.per_example == 15
    sample = train[0]
    assert isinstance(sample["command"], str) and sample["command"].startswith("stack the ")
    assert sample["input"].shape == (4, 224, 224) and sample["input"].dtype == torch.float32
    assert float(sample["input"].min()) >= 0.0 and float(sample["input"].max()) <= 1.0
    for key in ("grasp_mask", "place_mask"):
        assert sample[key].shape == (224, 224) and set(sample[key].unique().tolist()) == {0.0, 1.0}
    for key in ("grasp_state", "place_state"):
        assert sample[key].dtype == torch.int64 and int(sample[key].max()) <= len(COLOR_NAMES)
    batch = next(iter(torch.utils.data.DataLoader(train, batch_size=4)))
    assert batch["input"].shape == (4, 4, 224, 224) and len(batch["command"]) == 4
    # sample order: variant slowest, noise copy fastest
    assert [train.locate(i) for i in (0, 1, 2, 3, 14, 15)] == [
        (0, "identity", 0), (0, "identity", 1), (0, "identity", 2), (0, "horizontal", 0), (0, "antidiagonal", 2),
        (1, "identity", 0),
    ]  # fmt: skip
    for split, per in (("dev", 1), ("test", 1), ("unseen0_train", 5), ("random0_test", 1)):
        assert load_split(built["stacks"], split).per_example == per
    assert len(load_split(built["stacks"], "train", augment=False)) == base


def test_noise_is_gaussian_seeded_and_only_on_noisy_copies(built):
    train = load_split(built["rows"], "train")
    clean, first, second = (train[i]["input"] for i in (0, 1, 2))
    assert torch.equal(clean, torch.from_numpy(train.inputs(0)))
    noise = (first - clean).numpy()
    assert abs(noise.mean()) < 0.005 and abs(noise.std() - augment.NOISE_SIGMA) < 0.003
    assert not torch.equal(first, second)
    again = load_split(built["rows"], "train")
    assert torch.equal(again[1]["input"], first), "the same seed draws the same noise on every load"
    assert not torch.equal(load_split(built["rows"], "train", seed=99)[1]["input"], first)
    for key in ("grasp_mask", "place_mask", "grasp_state"):
        assert torch.equal(train[0][key], train[1][key]), "noise touches only the inputs"


def test_loader_refuses_truncated_and_foreign_files(built, tmp_path):
    good = split_path(built["rows"], "dev").read_bytes()
    (tmp_path / "truncated.npz").write_bytes(good[: len(good) // 2])
    np.savez_compressed(tmp_path / "foreign.npz", images=np.zeros(3))
    np.savez(tmp_path / "other.npz", format=np.array("somebody.else"), schema_version=np.array(1), meta=np.array("{}"))
    cases = {"truncated": "truncated or corrupt", "foreign": "lacks format", "other": "format is 'somebody.else'"}
    for name, needle in cases.items():
        with pytest.raises(DatasetError, match=needle) as info:
            load_split(tmp_path, name)
        assert str(tmp_path / f"{name}.npz") in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(DatasetError, match="does not exist"):
        load_split(tmp_path, "missing")


def test_loader_refuses_another_schema_version(built, tmp_path, monkeypatch):
    from lgm_lite.commands import storage

    arrays, meta = read_split(split_path(built["rows"], "dev"))
    monkeypatch.setattr(storage, "SCHEMA_VERSION", 99)
    storage.write_split(tmp_path / "dev.npz", arrays, meta)
    monkeypatch.undo()
    with pytest.raises(DatasetError, match="schema version 99"):
        load_split(tmp_path, "dev")


# -- building --------------------------------------------------------------------------------------------
def test_same_seed_gives_identical_bytes(built, tmp_path):
    again = _build(tmp_path / "again", "rows")
    names = split_names(built["rows"])
    assert names == split_names(again) and len(names) == 3 + 2 * 3 * splits.NUM_FOLDS
    for name in names:
        assert split_path(again, name).read_bytes() == split_path(built["rows"], name).read_bytes(), name
    manifest = json.loads((again / "build.json").read_text())
    assert set(manifest) >= {"metrics", "command", "seed", "git_commit", "wall_seconds", "files"}


@pytest.mark.parametrize("task, source", [("stacks", "oracle"), ("rows", "spotq")])
def test_recording_in_two_processes_gives_the_same_files(built, tmp_path, task, source):
    """Episodes in worker processes, merged in episode order, are the episodes one process records."""
    folders = {}
    for jobs in (1, 2):
        folders[jobs] = tmp_path / f"jobs{jobs}"
        build_dataset(task, folders[jobs], seed=5, source=source, pairs=6, progress=False, jobs=jobs)
    names = split_names(folders[1])
    assert names == split_names(folders[2])
    for name in names:
        assert split_path(folders[2], name).read_bytes() == split_path(folders[1], name).read_bytes(), name
    one, two = (json.loads((folders[j] / "build.json").read_text()) for j in (1, 2))
    assert one["files"] == two["files"]


def test_a_build_refuses_a_bad_process_count(tmp_path):
    with pytest.raises(BuildError, match=r"jobs=0; expected a positive number of processes"):
        build_dataset("rows", tmp_path / "r", seed=0, source="oracle", pairs=2, progress=False, jobs=0)


def test_metadata_records_source_seed_schema_and_command(built):
    _, meta = read_split(split_path(built["stacks"], "train"))
    assert meta["source"]["source"] == "oracle" and meta["seed"] == 5 and meta["schema_version"] == 1
    assert meta["source"]["scene"] == {"blocks": 8, "goal": 4}
    command = "python -m lgm_lite commands build --task stacks --out DIR --seed 5 --source oracle"
    assert meta["command"] == f"{command} --pairs {PAIRS}"
    assert meta["augmentation"] == {"flips": list(FLIPS), "noise_copies": 2, "noise_sigma": 0.05}


def test_build_refuses_bad_input(built, tmp_path):
    with pytest.raises(BuildError, match="not empty.*--force"):
        build_dataset("rows", built["rows"], seed=5, source="oracle", pairs=2, progress=False)
    with pytest.raises(CommandError, match="unknown task 'towers'"):
        build_dataset("towers", tmp_path / "t", seed=0, progress=False)
    with pytest.raises(ValueError, match="unknown source 'magic'"):
        build_dataset("rows", tmp_path / "m", seed=0, source="magic", progress=False)
    assert not (tmp_path / "t").exists() and not (tmp_path / "m").exists()
