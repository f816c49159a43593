"""SPOT-Q: rewards, masks, the network's shapes and rotations, checkpoints, resume and learning."""

import json
import math
import subprocess
import sys
import time
from dataclasses import asdict

import numpy as np
import pytest
import torch

from lgm_lite.checkpoints import write_checkpoint
from lgm_lite.spotq import rewards
from lgm_lite.spotq.checkpoint import CheckpointError, load_checkpoint, load_policy, save_checkpoint
from lgm_lite.spotq.masks import ROBOT_HEIGHT, action_mask, grasp_mask, place_mask
from lgm_lite.spotq.network import (
    NUM_ROTATIONS,
    QNet,
    encode_observation,
    rotate_back,
    rotate_into_gripper_frame,
    rotation_angles,
)
from lgm_lite.spotq.policy import Action, SpotQPolicy, exploration_region, small_mask
from lgm_lite.spotq.train import TrainConfig, Trainer, _Examples
from lgm_lite.world.errors import WorldError


# -- rewards -----------------------------------------------------------------------------
def test_base_and_progress_rewards():
    assert rewards.base_reward("grasp", True, 1, 1) == 1.0
    assert rewards.base_reward("grasp", False, 1, 1) == 0.0
    assert rewards.base_reward("grasp", True, 2, 1) == 0.0  # took a block off the stack: a reversal
    assert rewards.base_reward("place", True, 1, 2) == 1.0
    assert rewards.base_reward("place", True, 2, 2) == 0.0  # placed, but no progress
    assert rewards.progress_reward(1.0, 3) == 3.0
    with pytest.raises(ValueError, match="unknown primitive 'push'"):
        rewards.base_reward("push", True, 0, 0)


def test_trial_reward_propagates_back_through_successes_and_resets_at_failures():
    g = rewards.GAMMA
    # grasp ok (1), place ok (2), grasp fails (0), grasp ok (2), place ok (3)
    out = rewards.trial_rewards([1.0, 2.0, 0.0, 2.0, 3.0])
    assert out[4] == pytest.approx(3.0)
    assert out[3] == pytest.approx(2.0 + g * 3.0)
    assert out[2] == 0.0
    assert out[1] == pytest.approx(2.0)  # the chain was cut by the failure after it
    assert out[0] == pytest.approx(1.0 + g * 2.0)
    assert rewards.trial_rewards([]) == []


# -- masks ---------------------------------------------------------------------------------
def test_masks_follow_the_common_sense_rules():
    depth = np.zeros((224, 224), np.float32)
    depth[100:125, 100:125] = 0.05
    assert grasp_mask(depth).sum() == 625
    assert place_mask(depth, "stack").sum() == 625
    assert (place_mask(depth, "row") == ~place_mask(depth, "stack")).all()
    assert action_mask(depth, "grasp", "row").sum() == 625
    with pytest.raises(ValueError, match="unknown task 'tower'"):
        place_mask(depth, "tower")
    depth[0:20, 0:30] = ROBOT_HEIGHT + 0.01  # the gripper in view: not a block, and no room for a row either
    assert grasp_mask(depth).sum() == place_mask(depth, "stack").sum() == 625
    assert not place_mask(depth, "row")[0:20, 0:30].any()


# -- network ---------------------------------------------------------------------------------
def test_network_output_shapes():
    net = QNet(width=8)
    obs = torch.zeros(4, 56, 56)
    angles = torch.tensor(rotation_angles(), dtype=torch.float32)
    q = net.q_maps(obs, torch.arange(NUM_ROTATIONS), angles)
    assert q.shape == (NUM_ROTATIONS, 2, 56, 56)
    x = encode_observation(np.zeros((224, 224, 3), np.uint8), np.zeros((224, 224), np.float32))
    assert x.shape == (4, 56, 56) and x.dtype == np.float32


@pytest.mark.parametrize("k", range(NUM_ROTATIONS))
def test_rotation_brings_the_finger_direction_onto_the_image_columns(k):
    """A bar along world direction theta_k lies along the columns after rotation k, and rotates back."""
    n = 56
    angle = rotation_angles()[k]
    img = np.zeros((n, n), np.float32)
    for t in np.linspace(-18, 18, 200):
        col = n / 2 + t * math.cos(angle)
        row = n / 2 - t * math.sin(angle)  # image rows grow as world y falls
        img[int(row), int(col)] = 1.0
    x = torch.from_numpy(img)[None, None]
    a = torch.tensor([angle], dtype=torch.float32)
    rotated = rotate_into_gripper_frame(x, a)[0, 0].numpy()
    rows = rotated.sum(axis=1)
    cols = rotated.sum(axis=0)
    assert rows.max() > 5 * cols.max() * 0.5  # the mass sits in one band of rows: a horizontal bar
    assert (rows > 0.2 * rows.max()).sum() <= 6
    back = rotate_back(rotate_into_gripper_frame(x, a), a, n)[0, 0].numpy()
    overlap = (back > 0.3) & (img > 0)
    assert overlap.sum() > 0.6 * (img > 0).sum()


# -- checkpoints ---------------------------------------------------------------------------------
def test_checkpoint_round_trip_and_clear_errors(tmp_path):
    net = QNet(width=8)
    path = save_checkpoint(net, tmp_path / "p.safetensors", {"task": "stack"})
    loaded, card = load_checkpoint(path, task="stack")
    for a, b in zip(net.state_dict().values(), loaded.state_dict().values()):
        assert torch.equal(a, b)
    assert card["config"]["width"] == 8
    with pytest.raises(CheckpointError, match="trained for task 'stack'; expected 'row'"):
        load_checkpoint(path, task="row")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.safetensors")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(path)
    other = save_checkpoint(QNet(width=8), tmp_path / "o.safetensors", {"task": "stack"})
    card = json.loads(other.with_suffix(".json").read_text())
    card["config"]["width"] = 12  # the card lives in the file: a lying one is written there (tests/test_cards.py)
    write_checkpoint(QNet(width=8).state_dict(), other, card)
    with pytest.raises(CheckpointError, match="has shape"):
        load_checkpoint(other)
    card["kind"] = "masker"
    write_checkpoint(QNet(width=8).state_dict(), other, card)
    with pytest.raises(CheckpointError, match="expected a 'spotq' one"):
        load_checkpoint(other)


def test_a_policy_places_with_the_anchor_it_was_trained_with(tmp_path):
    old = save_checkpoint(QNet(width=8), tmp_path / "old.safetensors", {"task": "row"})
    policy, _ = load_policy(old, task="row")
    assert policy.place_anchor == "gripper", "cards without the choice predate it: the gripper anchor"
    card = {"task": "row", "train_config": asdict(TrainConfig(task="row", actions=1, place_anchor="block"))}
    new = save_checkpoint(QNet(width=8), tmp_path / "new.safetensors", card)
    policy, _ = load_policy(new, task="row")
    assert policy.place_anchor == "block"
    calls = []

    class FakeWorld:
        def place(self, pixel, angle, anchor=None):
            calls.append(("place", pixel, anchor))

        def grasp(self, pixel, angle):
            calls.append(("grasp", pixel, None))

    policy.act(FakeWorld(), Action("place", 0, 3, 4, 0.0, 0.0, False))
    policy.act(FakeWorld(), Action("grasp", 0, 1, 1, 0.0, 0.0, False))
    assert calls == [("place", (14, 18), "block"), ("grasp", (6, 6), None)]
    with pytest.raises(WorldError, match="unknown place anchor 'tcp'"):
        SpotQPolicy(QNet(width=8), "row", place_anchor="tcp")


# -- training ---------------------------------------------------------------------------------------
def _replay_error(trainer: Trainer, net: QNet) -> float:
    """Mean |Q(s, a) - SPOT trial reward| over the replay's finished transitions."""
    m = trainer.replay.meta
    ready = np.flatnonzero(m["complete"])
    policy = SpotQPolicy(net, "stack")
    errors = []
    for i in ready:
        q = policy.q_maps(trainer._encoded(int(i)))
        errors.append(abs(q[m["rotation"][i], m["primitive"][i], m["row"][i], m["col"][i]] - m["trial_reward"][i]))
    return float(np.mean(errors))


def test_quick_training_moves_q_toward_the_rewards(tmp_path):
    """A quick run fills the replay; the trainer's own updates on it pull Q towards the SPOT trial rewards."""
    cfg = TrainConfig(task="stack", actions=150, seed=1, checkpoint_every=150, width=8, lr=1e-3)
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    trainer.run()
    assert trainer.replay.meta["complete"].sum() > 100
    assert trainer.replay.meta["trial_reward"].max() > 1.0  # some trials made progress
    before = _replay_error(trainer, trainer.net)
    rng = np.random.default_rng(0)
    for _ in range(250):
        sample = trainer.replay.sample(8, rng)
        batch = _Examples()
        for j, idx in enumerate(sample.index):
            batch.add_stored(trainer.replay, int(idx), trainer._encoded(int(idx)), sample.target[j], 1.0)
        trainer._fit(batch)
    after = _replay_error(trainer, trainer.net)
    # 250 updates cut the error by about a quarter; how much exactly depends on the CPU's float kernels (0.76 of
    # it on an AMD EPYC, below 0.75 on an Intel Xeon), so the bar leaves room: without learning it stays near 1
    assert after < 0.85 * before, (before, after)


def test_kill_and_resume_keeps_counters_and_replay(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "lgm_lite", "spotq", "train", "--task", "row", "--actions", "1000", "--out", str(out),
           "--checkpoint-every", "20", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = out / "checkpoint" / "state.json"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if state.exists() and json.loads(state.read_text())["actions"] >= 40:
                break
            time.sleep(0.1)
    finally:
        proc.kill()  # SIGKILL: no chance to clean up
        proc.wait()
    saved = json.loads(state.read_text())
    assert saved["actions"] >= 40 and saved["actions"] % 20 == 0
    resumed = Trainer(TrainConfig(task="row", actions=saved["actions"] + 10, checkpoint_every=20), out, resume=True,
                      progress=False)  # fmt: skip
    assert resumed.actions == saved["actions"]
    assert len(resumed.replay) == saved["replay_size"] == saved["actions"]
    assert resumed.trials_done == saved["trials_done"]
    resumed.run()
    rows = (out / "actions.csv").read_text().strip().splitlines()[1:]
    numbers = [int(r.split(",")[0]) for r in rows]
    assert numbers == list(range(saved["actions"] + 10))  # no lost or duplicated rows


def test_training_is_reproducible_for_a_seed(tmp_path):
    logs = []
    for name in ("a", "b"):
        cfg = TrainConfig(task="row", actions=30, seed=3, checkpoint_every=30, width=8)
        Trainer(cfg, tmp_path / name, progress=False).run()
        rows = (tmp_path / name / "actions.csv").read_text().splitlines()
        logs.append([",".join(r.split(",")[:-1]) for r in rows])  # every column but the wall time
    assert logs[0] == logs[1]


def test_row_exploration_draws_places_from_the_band_beside_blocks():
    depth = np.zeros((224, 224), np.float32)
    depth[100:125, 100:125] = 0.05  # one 5 cm block, centre near pixel (112, 112)
    mask = small_mask(depth, "place", "row")
    region = exploration_region(depth, mask, "place", "row")
    rows, cols = np.nonzero(region)
    assert len(rows) > 0
    centre_m = np.hypot(rows * 4 + 2 - 112, cols * 4 + 2 - 112) * 0.002
    assert centre_m.min() >= 0.055 and centre_m.max() <= 0.085
    assert not (region & ~mask).any()  # never on the block itself
    assert (exploration_region(depth, mask, "place", "stack") == mask).all()
    assert (exploration_region(depth, mask, "grasp", "row") == mask).all()


# -- the test protocol ------------------------------------------------------------------------------
class _FixedPolicy(SpotQPolicy):
    """Q peaks at one cell for both primitives: it grasps a block there and sets it back down on the spot."""

    def __init__(self, cell: tuple[int, int]) -> None:
        super().__init__(QNet(width=8), "row")
        self.cell = cell

    def q_maps(self, obs):
        q = np.zeros((NUM_ROTATIONS, 2, 56, 56), dtype=np.float32)
        q[0, :, self.cell[0], self.cell[1]] = 1.0
        return q


def _chosen_cells(policy: SpotQPolicy, break_loops: bool) -> list[tuple[str, int, int]]:
    from lgm_lite.spotq.evaluate import run_trial
    from lgm_lite.world.scene import BlockWorld

    cells = []
    original = policy.choose

    def spy(*args, **kwargs):
        action = original(*args, **kwargs)
        cells.append((action.primitive, action.row, action.col))
        return action

    policy.choose = spy
    with BlockWorld(seed=0, num_blocks=4) as world:
        world.reset(0, 4)
        r, c = world.block_pixel(world.colors[0])
        policy.cell = (r // 4, c // 4)
        outcome = run_trial(policy, world, 0, 4, 4, 6, break_loops=break_loops)
    assert outcome.actions == 6
    return cells


def test_plain_greedy_loops_and_the_revisit_memory_breaks_the_loop():
    plain = _chosen_cells(_FixedPolicy((0, 0)), break_loops=False)
    assert len(set(plain)) == 2, f"plain greedy repeats one grasp and one place: {plain}"
    broken = _chosen_cells(_FixedPolicy((0, 0)), break_loops=True)
    assert broken[:2] == plain[:2] and len(set(broken)) > 2, f"the memory moves off the repeated cells: {broken}"
