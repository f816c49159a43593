"""The Bisk et al. data (§4.4, App. C): loader, examples, grids, port, feasibility filter, dataset, CLI.

Every test writes its own small records in the v2 schema; only
``test_real_data_counts`` reads the published files (``LGM_BISK_DIR`` or the cache; it skips without them).
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from lgm_lite.bisk import loader
from lgm_lite.bisk.dataset import STATE_CHANNELS, gather, load_bisk
from lgm_lite.bisk.examples import MOVE_TOLERANCE, examples_of, usable_moves
from lgm_lite.bisk.feasibility import check_configuration, check_state
from lgm_lite.bisk.grid import EMPTY, footprint, move_masks, state_grid
from lgm_lite.bisk.loader import BiskError, bisk_dir, download, load_split, read_file
from lgm_lite.bisk.port import (
    BLOCK_COLORS,
    PORT_BLOCK_SIZE,
    ground_level,
    render_cache_path,
    render_split,
    state_poses,
    world_quaternions,
)
from lgm_lite.world.scene import BlockWorld

SIDE = 0.1524
H = SIDE / 2  # the centre height of a block on the table


def record(filename: str, states: list, notes: list, side: float = SIDE) -> dict:
    """One configuration in the v2 schema, identity rotations."""
    return {
        "shape_params": ["blue"],
        "decoration": "logo",
        "filename": filename,
        "side_length": side,
        "states": states,
        "rotations": [[[0.0, 0.0, 0.0, 1.0]] * len(s) for s in states],
        "images": [f"{filename}_{i:02d}.png" for i in range(len(states))],
        "notes": [{"start": a, "finish": b, "type": "A0", "users": ["u"] * len(t), "notes": t} for a, b, t in notes],
    }


def write_gz(path: Path, records: list, raw_lines: list[str] | None = None) -> Path:
    lines = [json.dumps(r) for r in records] + (raw_lines or [])
    with gzip.open(path, "wt", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def three_block_config(name: str = "cfg.a") -> dict:
    """Three blocks; move 0 moves block 0, move 1 moves blocks 1 and 2, move 2 moves nothing."""
    s0 = [[-0.5, H, 0.0], [0.0, H, 0.0], [0.5, H, 0.0]]
    s1 = [[-0.5, H, 0.5], [0.0, H, 0.0], [0.5, H, 0.0]]
    s2 = [[-0.5, H, 0.5], [0.0, H, -0.5], [0.5, H, -0.5]]
    notes = [
        (0, 1, ["move adidas up", "adidas goes north"]),
        (1, 2, ["move bmw and burger king down"]),
        (2, 2, ["do nothing"]),
    ]
    return record(name, [s0, s1, s2], notes)


def unstable_config(name: str = "cfg.b") -> dict:
    """Two blocks: a feasible state, then block 1 inside block 0 (interpenetrating), then a stable stack."""
    s0 = [[0.0, H, 0.0], [0.6, H, 0.0]]
    s1 = [[0.0, H, 0.0], [0.05, H, 0.0]]
    s2 = [[0.0, H, 0.0], [0.0, 3 * H, 0.0]]
    notes = [(0, 1, ["put bmw into adidas"]), (0, 2, ["stack bmw on adidas", "bmw on top of adidas"])]
    return record(name, [s0, s1, s2], notes)


def make_bisk_folder(tmp_path: Path, monkeypatch, dev: dict) -> Path:
    """Three tiny split files (train: a stable and an unstable configuration, ``dev``, a stable test), and a
    fresh cache with ``LGM_BISK_DIR`` unset."""
    folder = tmp_path / "bisk"
    folder.mkdir()
    write_gz(folder / "trainset_v2.json.gz", [three_block_config(), unstable_config()])
    write_gz(folder / "devset_v2.json.gz", [dev])
    write_gz(folder / "testset_v2.json.gz", [three_block_config("cfg.test")])
    monkeypatch.setenv("LGM_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LGM_BISK_DIR", raising=False)
    return folder


@pytest.fixture
def bisk_folder(tmp_path, monkeypatch):
    return make_bisk_folder(tmp_path, monkeypatch, unstable_config("cfg.dev"))


@pytest.fixture(scope="module")
def world():
    with BlockWorld(seed=0, num_blocks=1) as w:
        yield w


# -- the loader ------------------------------------------------------------------


def test_loads_configurations_and_notes(bisk_folder):
    configs = load_split("train", bisk_folder)
    assert [c.filename for c in configs] == ["cfg.a", "cfg.b"]
    a = configs[0]
    assert a.states.shape == (3, 3, 3) and a.rotations.shape == (3, 3, 4) and a.side_length == SIDE
    assert a.notes[0].instructions == ("move adidas up", "adidas goes north") and a.notes[1].start == 1
    assert a.line == 1 and configs[1].line == 2 and a.split == "train"


def test_the_environment_variable_names_the_folder(bisk_folder, monkeypatch):
    monkeypatch.setenv("LGM_BISK_DIR", str(bisk_folder))
    assert bisk_dir() == bisk_folder
    assert len(load_split("dev")) == 1


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda r: r.pop("states"), "'states'"),
        (lambda r: r.update(side_length="wide"), "'side_length'"),
        (lambda r: r["notes"][1].update(finish=7), "'notes[1].finish'"),
        (lambda r: r["notes"][0].update(notes=[]), "'notes[0].notes'"),
        (lambda r: r["states"][1].append([0.0, 0.0]), "'states'"),
        (lambda r: r["rotations"].pop(), "'rotations'"),
    ],
)
def test_malformed_records_name_the_file_line_and_key(tmp_path, change, key):
    bad = three_block_config("bad")
    change(bad)
    path = write_gz(tmp_path / "trainset_v2.json.gz", [three_block_config(), bad])
    with pytest.raises(BiskError) as info:
        read_file(path)
    message = str(info.value)
    assert "trainset_v2.json.gz line 2" in message and key in message and "expected" in message
    assert "\n" not in message


def test_a_line_that_is_not_json_is_named(tmp_path):
    path = write_gz(tmp_path / "devset_v2.json.gz", [three_block_config()], raw_lines=['{"filename": '])
    with pytest.raises(BiskError, match=r"devset_v2.json.gz line 2: not JSON"):
        read_file(path)


def test_missing_data_offline_says_where_to_put_the_files(tmp_path, monkeypatch):
    monkeypatch.setenv("LGM_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LGM_BISK_DIR", raising=False)

    def offline(*args, **kwargs):
        raise OSError("network is unreachable")

    monkeypatch.setattr(loader, "download", offline)
    with pytest.raises(BiskError) as info:
        bisk_dir()
    message = str(info.value)
    for needle in ("could not be downloaded", "trainset_v2.json.gz", "LGM_BISK_DIR", str(tmp_path / "cache")):
        assert needle in message
    monkeypatch.setenv("LGM_BISK_DIR", str(tmp_path / "empty"))
    with pytest.raises(BiskError, match=r"LGM_BISK_DIR=.*empty.* lacks trainset_v2.json.gz"):
        bisk_dir()


def test_download_checks_the_sums(bisk_folder, tmp_path):
    sums = {name: hashlib.sha256((bisk_folder / name).read_bytes()).hexdigest() for name in loader.FILES.values()}
    got = download(tmp_path / "fetched", base_url=bisk_folder.as_uri(), sums=sums)
    assert sorted(os.listdir(got)) == sorted(loader.FILES.values())
    wrong = {**sums, "devset_v2.json.gz": "0" * 64}
    with pytest.raises(BiskError, match="expected 0000"):
        download(tmp_path / "other", base_url=bisk_folder.as_uri(), sums=wrong)
    assert not (tmp_path / "other" / "devset_v2.json.gz").exists()


# -- moves, examples and grids -------------------------------------------------------


def test_moves_of_several_blocks_or_none_are_skipped_and_counted(bisk_folder):
    moves, counts = usable_moves(load_split("train", bisk_folder)[:1])
    assert [(m.start, m.finish, m.moved_block) for m in moves] == [(0, 1, 0)]
    assert (counts.moves, counts.kept_moves, counts.several_moves, counts.none_moves) == (3, 1, 1, 1)
    assert (counts.utterances, counts.kept_utterances, counts.several_utterances) == (4, 2, 1)
    assert [e.command for e in examples_of(moves)] == ["move adidas up", "adidas goes north"]
    assert MOVE_TOLERANCE * SIDE < 0.01  # jitter below a hundredth of a unit is not a move


def test_grid_puts_4x4_cells_per_block_and_the_topmost_wins():
    grid = state_grid(np.array([[0.0, H, 0.0], [SIDE, H, 0.0], [0.0, 3 * H, 0.0]]), SIDE)
    assert grid.shape == (64, 64) and grid.dtype == np.int16
    assert (grid == 2).sum() == 16 and (grid == 0).sum() == 0  # block 2 sits on block 0 and hides it
    rows, cols = np.nonzero(grid == 2)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (30, 33, 30, 33)
    rows, cols = np.nonzero(grid == 1)  # one side to the right: 4 columns further
    assert (rows.min(), cols.min(), cols.max()) == (30, 34, 37)
    assert (grid == EMPTY).sum() == 64 * 64 - 32
    up = state_grid(np.array([[0.0, H, SIDE]]), SIDE)  # z grows away: up in the grid
    assert np.nonzero(up == 0)[0].min() == 26


def test_masks_are_the_moved_block_before_and_after():
    before = np.array([[0.0, H, 0.0], [0.5, H, 0.0]])
    after = np.array([[0.0, H, 0.0], [0.0, 3 * H, 0.0]])
    grasp, place = move_masks(before, after, 1, SIDE)
    assert grasp.sum() == 16 and place.sum() == 16
    assert np.array_equal(place, footprint(before[0], SIDE))
    hidden = np.array([[0.0, 3 * H, 0.0], [0.0, H, 0.0]])  # block 1 under block 0: its footprint instead
    grasp, _ = move_masks(hidden, after, 1, SIDE)
    assert grasp.sum() == 16


# -- the port ------------------------------------------------------------------------


def test_quaternions_follow_the_axis_swap():
    angle = 0.7
    q = np.array([0.3 * np.sin(angle / 2), 0.9 * np.sin(angle / 2), 0.3 * np.sin(angle / 2), np.cos(angle / 2)])
    q[:3] /= np.linalg.norm(q[:3]) / np.sin(angle / 2)
    swap = np.array([[1, 0, 0], [0, 0, 1], [0, 1, 0]], dtype=float)
    board = np.array(p.getMatrixFromQuaternion(q.tolist())).reshape(3, 3)
    world = np.array(p.getMatrixFromQuaternion(world_quaternions(q).tolist())).reshape(3, 3)
    assert np.allclose(world, swap @ board @ swap, atol=1e-9)


def test_the_ground_follows_each_configuration_s_convention(bisk_folder):
    config = load_split("train", bisk_folder)[0]
    assert ground_level(config) == 0.0
    poses = state_poses(config, 0)
    assert np.allclose(poses.positions[:, 2], PORT_BLOCK_SIZE / 2)
    assert np.isclose(poses.positions[2, 0] - poses.positions[1, 0], 0.5 * 0.448 / (16 * SIDE))
    top = record("clean.x", [[[0.0, SIDE, 0.0]]], [])  # the clean.* files: y = side on the table
    top_config = read_file(write_gz(bisk_folder.parent / "top.json.gz", [top]))[0]
    assert np.isclose(state_poses(top_config, 0).positions[0, 2], PORT_BLOCK_SIZE / 2)
    colours = np.array(BLOCK_COLORS)
    gaps = np.linalg.norm(colours[:, None] - colours[None], axis=-1) + np.eye(len(colours))
    assert len(colours) == 20 and gaps.min() > 0.15


def test_renders_are_cached_deterministically(bisk_folder, tmp_path, monkeypatch):
    configs = load_split("train", bisk_folder)[:1]
    renders = render_split("train", configs=configs, progress=False)
    assert renders.color.shape == (3, 224, 224, 3) and renders.ids.dtype == np.int8
    path = render_cache_path("train", configs)
    first = path.read_bytes()
    assert set(np.unique(renders.ids[0])) == {-1, 0, 1, 2}
    assert (renders.ids[0] == 0).sum() == 14 * 14
    assert np.allclose(renders.depth[0][renders.ids[0] == 1], PORT_BLOCK_SIZE, atol=1e-3)
    monkeypatch.setenv("LGM_CACHE", str(tmp_path / "again"))
    render_split("train", configs=configs, progress=False)
    assert render_cache_path("train", configs).read_bytes() == first


# -- the feasibility filter -------------------------------------------------------------


def _cubes(*centres):
    s = PORT_BLOCK_SIZE
    return np.array([[0.5 + x * s, y * s, z * s] for x, y, z in centres]), np.tile(
        [0.0, 0.0, 0.0, 1.0], (len(centres), 1)
    )


@pytest.mark.parametrize(
    "centres, reason",
    [
        (((0, 0, 0.5), (1.0, 0, 0.5)), "feasible"),  # side by side, touching
        (((0, 0, 0.5), (0, 0, 1.5)), "feasible"),  # a stack of two
        (((0, 0, 0.5), (0.5, 0, 0.5)), "interpenetrates"),  # half inside each other
        (((0, 0, 0.5), (0, 0, 0.45)), "interpenetrates"),
        (((0, 0, 0.5), (3, 0, 1.5)), "falls"),  # floating one side above the table
        (((0, 0, 0.5), (0.8, 0, 1.5)), "topples"),  # 80% overhang on a single block
    ],
)
def test_the_filter_on_hand_made_states(world, centres, reason):
    positions, orientations = _cubes(*centres)
    verdict = check_state(world, positions, orientations, ["a", "b"], calibration="lgm")
    assert verdict.reason == reason, verdict
    assert verdict.feasible == (reason == "feasible")


def test_filter_is_deterministic_and_judges_moves_by_both_states(bisk_folder):
    config = load_split("dev", bisk_folder)[0]
    first, second = check_configuration(config, "lgm"), check_configuration(config, "lgm")
    assert first == second
    assert [v.reason for v in first] == ["feasible", "interpenetrates", "feasible"]
    feasible = load_bisk("dev", "state", feasible="lgm", directory=bisk_folder, progress=False)
    assert [(m.start, m.finish) for m in feasible.moves] == [(0, 2)] and len(feasible) == 2
    # the calibrated ones leave out the final state (state 2), so no move of this configuration is left
    for calibration in ("paper", "paper-convention", "paper-support"):
        assert [v.reason for v in check_configuration(config, calibration)] == ["feasible", "interpenetrates", "final"]
    assert load_bisk("dev", "state", feasible=True, directory=bisk_folder, progress=False).moves == []  # the default


# -- the dataset ------------------------------------------------------------------------------


def test_state_samples(bisk_folder):
    data = load_bisk("train", "state", directory=bisk_folder, progress=False)
    assert len(data) == 2 + 3  # cfg.a: one usable move, 2 instructions; cfg.b: 1 + 2
    sample = data[0]
    assert sample["command"] == "move adidas up" and sample["moved_block"] == 0
    assert sample["input"].shape == (STATE_CHANNELS, 64, 64) and str(sample["input"].dtype) == "torch.float32"
    assert float(sample["input"].sum()) == 64 * 64  # one-hot
    assert float(sample["grasp_mask"].sum()) == 16 and float(sample["place_mask"].sum()) == 16
    assert str(sample["grasp_state"].dtype) == "torch.int64" and int(sample["grasp_state"].max()) == 3
    assert sample["grasp_pixel"].tolist() == [32, 18] and sample["place_pixel"].tolist() == [18, 18]
    assert sample["block_pixels"] == 4
    stacked = data.stacked()
    batch = gather(stacked, [4, 1])
    for key in ("input", "grasp_mask", "place_state", "place_pixel"):
        assert (batch[key][0] == data[4][key]).all() and (batch[key][1] == data[1][key]).all()
    assert batch["command"] == [data[4]["command"], data[1]["command"]]


def test_image_samples(bisk_folder):
    data = load_bisk("test", "image", directory=bisk_folder, progress=False)
    sample = data[1]
    assert sample["input"].shape == (4, 224, 224) and sample["block_pixels"] == 14
    assert float(sample["grasp_mask"].sum()) == 196 and float(sample["place_mask"].sum()) == 196
    row, col = sample["grasp_pixel"].tolist()
    assert sample["grasp_mask"][row, col] == 1 and sample["grasp_state"][row, col] == 1
    assert data.stacked(input_side=112)["input"].shape == (1, 4, 112, 112)
    with pytest.raises(BiskError, match="input 'pixels' is unknown"):
        load_bisk("test", "pixels", directory=bisk_folder)


# -- the command line and Table 6 ---------------------------------------------------------------


def test_cli_filter_and_stats(bisk_folder, tmp_path, capsys):
    from lgm_lite.bisk.report import table6_markdown
    from lgm_lite.cli import main

    out = tmp_path / "kept.jsonl"
    assert main(["bisk", "filter", "--out", str(out), "--json", "--dir", str(bisk_folder), "--no-progress",
                 "--calibration", "lgm"]) == 0  # fmt: skip
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (last["dev"]["kept"], last["dev"]["total"]) == (1, 2) and last["train"]["total"] == 3
    kept = [json.loads(line) for line in out.read_text().splitlines()]
    assert {"filename": "cfg.dev", "start": 0, "finish": 2} in kept and all(len(k) == 3 for k in kept)
    results = tmp_path / "results" / "bisk_table6.json"
    assert main(["bisk", "stats", "--json", "--dir", str(bisk_folder), "--results", str(results),
                 "--calibration", "lgm"]) == 0  # fmt: skip
    stats = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert stats["table6"]["all"]["utterances"] == 4 + 3 + 3 + 4
    assert stats["table6"]["single_block"]["utterances"] == 2 + 3 + 3 + 2
    assert stats["table6"]["feasible"]["configs"] == 4
    markdown = table6_markdown(results.parent)
    assert "12,975" in markdown and "7,398" in markdown and "| dev | 2 | 1 | 50.00% | 43.93% |" in markdown
    assert main(["bisk", "stats", "--dir", str(tmp_path / "nowhere")]) == 2
    assert "lacks trainset_v2.json.gz" in capsys.readouterr().err


@pytest.mark.bisk_data  # skips without the data, fails instead under LGM_REQUIRE_BISK=1 (tests/bisk_data.py)
def test_real_data_counts():
    folder = bisk_dir()
    assert all(loader.verify(folder).values())
    configs = loader.load_all(folder)
    assert {k: len(v) for k, v in configs.items()} == {"train": 70, "dev": 10, "test": 20}
    utterances = sum(len(n.instructions) for cs in configs.values() for c in cs for n in c.notes)
    assert utterances == 12975
