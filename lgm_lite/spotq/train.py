"""Training SPOT-Q (Hundt et al. 2020) on the CPU, with checkpoints that survive ``kill -9``.

Each action: observe, compute Q maps for the current primitive at every
rotation, take the masked argmax (or explore with probability epsilon), act,
and score the result with the progress reward. Learning uses three kinds of
example, all with the Huber loss:

1. the action just taken, with the one-step target ``R + gamma * max_M Q(s')``
   (the mask M applied at ``s'``) or ``R`` at the end of a trial;
2. SPOT-Q's rule for masked actions: when the unmasked argmax falls where the
   common-sense mask forbids acting, that action gets a target of 0;
3. a prioritised replay sample of finished trials, whose target is the SPOT
   trial reward.

A trial ends on success, on a progress reversal or a toppled stack (SPOT's
situation removal), when a block falls off the table, or after
``max_trial_actions``; the scene is then reset with a new seed.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from lgm_lite.provenance import atomic_write_text, git_commit
from lgm_lite.spotq import rewards
from lgm_lite.spotq.masks import check_task
from lgm_lite.spotq.network import QNet, encode_observation, rotate_back, rotate_into_gripper_frame
from lgm_lite.spotq.policy import SpotQPolicy, small_mask
from lgm_lite.spotq.replay import ReplayBuffer, expand_observation, shrink_observation
from lgm_lite.world import tasks
from lgm_lite.world.scene import BlockWorld

ACTION_FIELDS = [
    "action", "trial", "trial_step", "primitive", "rotation", "row", "col", "explored", "epsilon",
    "q", "success", "progress", "reward", "loss", "end", "seconds",
]  # fmt: skip
TRIAL_FIELDS = ["trial", "first_action", "actions", "success", "max_progress", "end", "blocks", "seed"]


@dataclass
class TrainConfig:
    """Hyperparameters of a SPOT-Q run. Defaults are the shipped runs'."""

    task: str
    actions: int
    seed: int = 0
    blocks: list[int] = field(default_factory=lambda: [4])
    goal: int = 4
    width: int = 16
    lr: float = 3e-4
    weight_decay: float = 1e-5
    gamma: float = rewards.GAMMA
    epsilon_start: float = 0.5
    epsilon_end: float = 0.05
    epsilon_decay: float = 2000.0
    """Actions over which epsilon falls by a factor e (exponential decay)."""
    replay_batch: int = 2
    checkpoint_every: int = 250
    max_trial_actions: int = 30
    huber_delta: float = 1.0
    threads: int = 1
    place_anchor: str = "gripper"
    """What a place puts over its pixel (:class:`~lgm_lite.world.scene.BlockWorld`): the gripper or the held block."""

    def epsilon(self, action: int) -> float:
        span = self.epsilon_start - self.epsilon_end
        return self.epsilon_end + span * math.exp(-action / self.epsilon_decay)


@dataclass
class TrialState:
    """The trial in progress."""

    index: int = 0
    seed: int = 0
    blocks: int = 4
    first_action: int = 0
    transitions: list[int] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    progress: int = 0
    max_progress: int = 0


@dataclass
class _Examples:
    """A training batch being gathered: inputs, actions, targets and importance weights."""

    x: list[np.ndarray] = field(default_factory=list)
    primitive: list[int] = field(default_factory=list)
    rotation: list[int] = field(default_factory=list)
    row: list[int] = field(default_factory=list)
    col: list[int] = field(default_factory=list)
    target: list[float] = field(default_factory=list)
    weight: list[float] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.x)

    def add(self, x: np.ndarray, primitive: int, rotation: int, row: int, col: int, target: float, weight: float):
        for name, value in zip(
            ("x", "primitive", "rotation", "row", "col", "target", "weight"),
            (x, primitive, rotation, row, col, target, weight),
        ):
            getattr(self, name).append(value)

    def add_stored(self, replay: ReplayBuffer, idx: int, x: np.ndarray, target: float, weight: float) -> None:
        m = replay.meta
        self.add(x, int(m["primitive"][idx]), int(m["rotation"][idx]), int(m["row"][idx]), int(m["col"][idx]),
                 float(target), float(weight))  # fmt: skip


class Trainer:
    """One SPOT-Q training run in ``out_dir``: CSV logs, periodic checkpoints, resume."""

    def __init__(self, config: TrainConfig, out_dir: str | Path, resume: bool = False, progress: bool = True) -> None:
        check_task(config.task)
        self.config = config
        self.out = Path(out_dir)
        self.show_progress = progress
        torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)  # before the network is built: the seed fixes its initial weights
        self.net = QNet(width=config.width)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        self.policy = SpotQPolicy(self.net, config.task, place_anchor=config.place_anchor)
        self.replay = ReplayBuffer()
        self.rng = np.random.default_rng(config.seed)
        self.actions = 0
        self.trial = TrialState()
        self.trials_done = 0
        self.pending: tuple[int, float] | None = None
        self.wall_seconds = 0.0
        """Training wall time, summed over resumed sessions."""
        self.git_commit = git_commit()
        """The commit the run started from (kept across resumes)."""
        self.world = BlockWorld(seed=0, num_blocks=1)  # the policy's act() passes the place anchor
        if resume and (self.out / "checkpoint" / "state.json").is_file():
            self._load()
        else:
            if resume:
                print(f"no checkpoint in {self.out}; starting afresh", flush=True)
            self._fresh_logs()
            self._new_trial()

    # -- trials ----------------------------------------------------------------------
    def _new_trial(self) -> None:
        seed = int(self.rng.integers(2**31 - 1))
        blocks = int(self.rng.choice(self.config.blocks))
        self.trial = TrialState(index=self.trials_done, seed=seed, blocks=blocks, first_action=self.actions)
        self.world.reset(seed, blocks)
        self.trial.progress = self.trial.max_progress = tasks.progress(self.config.task, self.world.block_states())

    def _end_reason(self, before: int, after: int, primitive: str) -> str:
        cfg = self.config
        states = self.world.block_states()
        if after >= cfg.goal:
            return "success"
        if tasks.off_table(states):
            return "off_table"
        if cfg.task == "stack" and tasks.stack_toppled(before, after, primitive):
            return "toppled"
        if tasks.progress_reversed(before, after):
            return "reversal"
        if len(self.trial.transitions) >= cfg.max_trial_actions:
            return "action_limit"
        return ""

    def _finish_trial(self, reason: str) -> None:
        t = self.trial
        self.replay.complete_trial(t.transitions, rewards.trial_rewards(t.rewards, self.config.gamma))
        row = {
            "trial": t.index, "first_action": t.first_action, "actions": len(t.transitions),
            "success": int(reason == "success"), "max_progress": t.max_progress, "end": reason,
            "blocks": t.blocks, "seed": t.seed,
        }  # fmt: skip
        self._append_csv("trials.csv", TRIAL_FIELDS, row)
        self.trials_done += 1
        self._new_trial()

    # -- learning --------------------------------------------------------------------
    def _fit(self, batch: _Examples) -> np.ndarray:
        """One gradient step on a batch of (input, action, target) examples; returns the errors."""
        xb = torch.from_numpy(np.stack(batch.x))
        angles = self.policy.angles[torch.as_tensor(batch.rotation, dtype=torch.long)]
        q = rotate_back(self.net(rotate_into_gripper_frame(xb, angles)), angles, xb.shape[-1])
        b = torch.arange(len(xb))
        prim = torch.as_tensor(batch.primitive, dtype=torch.long)
        pred = q[b, prim, torch.as_tensor(batch.row, dtype=torch.long), torch.as_tensor(batch.col, dtype=torch.long)]
        tgt = torch.as_tensor(batch.target, dtype=torch.float32)
        weight = torch.as_tensor(batch.weight, dtype=torch.float32)
        loss = (F.huber_loss(pred, tgt, reduction="none", delta=self.config.huber_delta) * weight).sum()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        return (pred - tgt).detach().numpy()

    def _learn(self, x_now: np.ndarray, q_now: np.ndarray, depth_now: np.ndarray, primitive_now: str) -> float:
        """Train on the pending transition, the masked-argmax rule and a replay sample; returns the loss sum."""
        batch = _Examples()
        if self.pending is not None:
            idx, target = self.pending
            batch.add_stored(self.replay, idx, self._encoded(idx), target, 1.0)
        k, r, c = self.policy.unmasked_argmax(q_now, primitive_now)
        if not small_mask(depth_now, primitive_now, self.config.task)[r, c]:
            batch.add(x_now, int(primitive_now == "place"), k, r, c, 0.0, 1.0)
        sample = self.replay.sample(self.config.replay_batch, self.rng)
        first_replay = len(batch)
        if sample is not None:
            for j, idx in enumerate(sample.index):
                batch.add_stored(self.replay, int(idx), self._encoded(int(idx)), sample.target[j], sample.weight[j])
        if not len(batch):
            return 0.0
        errors = self._fit(batch)
        if sample is not None:
            self.replay.update_priorities(sample.index, errors[first_replay:])
        if self.pending is not None:
            self.replay.update_priorities(np.array([self.pending[0]]), errors[:1])
        return float(np.abs(errors).sum())

    def _encoded(self, idx: int) -> np.ndarray:
        color, depth = expand_observation(self.replay.rgb[idx], self.replay.height[idx])
        return encode_observation(color, depth)

    # -- the loop ------------------------------------------------------------------------
    def step(self) -> dict:
        """Take one action and learn from it; returns its log row."""
        cfg = self.config
        clock = time.perf_counter()
        obs = self.world.observe()
        x = encode_observation(obs.color, obs.depth)
        primitive = "place" if self.world.held is not None else "grasp"
        q = self.policy.q_maps(x)
        if self.pending is not None:
            idx, reward = self.pending
            mask = small_mask(obs.depth, primitive, cfg.task)
            best = float(q[:, 0 if primitive == "grasp" else 1][:, mask].max()) if mask.any() else 0.0
            self.pending = (idx, reward + cfg.gamma * best)
        loss = self._learn(x, q, obs.depth, primitive)
        self.pending = None
        epsilon = cfg.epsilon(self.actions)
        action = self.policy.choose(q, obs.depth, primitive, epsilon, self.rng)
        result = self.policy.act(self.world, action)
        before = self.trial.progress
        after = tasks.progress(cfg.task, self.world.block_states())
        reward = rewards.progress_reward(rewards.base_reward(primitive, result.success, before, after), after)
        rgb, hgt = shrink_observation(obs.color, obs.depth)
        idx = self.replay.add(rgb, hgt, int(primitive == "place"), action.rotation, action.row, action.col, reward,
                              self.trial.index)  # fmt: skip
        self.trial.transitions.append(idx)
        self.trial.rewards.append(reward)
        self.trial.progress = after
        self.trial.max_progress = max(self.trial.max_progress, after)
        reason = self._end_reason(before, after, primitive)
        log = {
            "action": self.actions, "trial": self.trial.index, "trial_step": len(self.trial.transitions) - 1,
            "primitive": primitive, "rotation": action.rotation, "row": action.row, "col": action.col,
            "explored": int(action.explored), "epsilon": round(epsilon, 4), "q": round(action.q_value, 4),
            "success": int(result.success), "progress": after, "reward": reward, "loss": round(loss, 5),
            "end": reason, "seconds": round(time.perf_counter() - clock, 4),
        }  # fmt: skip
        self._append_csv("actions.csv", ACTION_FIELDS, log)
        self.actions += 1
        if reason:
            if self.world.held is not None:
                self.world.reset(self.trial.seed, self.trial.blocks)  # drop what is held with the scene
            self._fit_terminal(idx, reward)
            self._finish_trial(reason)
        else:
            self.pending = (idx, reward)
        return log

    def _fit_terminal(self, idx: int, reward: float) -> None:
        batch = _Examples()
        batch.add_stored(self.replay, idx, self._encoded(idx), reward, 1.0)
        self.replay.update_priorities(np.array([idx]), self._fit(batch))

    def run(self) -> None:
        """Train until ``config.actions`` actions, checkpointing every ``checkpoint_every``."""
        cfg = self.config
        bar = tqdm(total=cfg.actions, initial=self.actions, desc=f"spotq {cfg.task}", unit="action",
                   disable=not self.show_progress)  # fmt: skip
        clock = time.perf_counter()
        while self.actions < cfg.actions:
            self.step()
            self.wall_seconds += time.perf_counter() - clock
            clock = time.perf_counter()
            bar.update(1)
            if self.actions % cfg.checkpoint_every == 0 or self.actions == cfg.actions:
                self.save()
                bar.set_postfix(trials=self.trials_done, eps=round(cfg.epsilon(self.actions), 3))
        bar.close()

    # -- logs and checkpoints -----------------------------------------------------------
    def _fresh_logs(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        for name, fields in (("actions.csv", ACTION_FIELDS), ("trials.csv", TRIAL_FIELDS)):
            atomic_write_text(self.out / name, ",".join(fields) + "\n")

    def _append_csv(self, name: str, fields: list[str], row: dict) -> None:
        with open(self.out / name, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=fields).writerow(row)

    def _truncate_logs(self) -> None:
        """Drop log rows written after the checkpoint being resumed from."""
        for name, key, limit in (("actions.csv", "action", self.actions), ("trials.csv", "trial", self.trials_done)):
            path = self.out / name
            with open(path, newline="") as fh:
                rows = list(csv.reader(fh))
            header, body = rows[0], rows[1:]
            col = header.index(key)
            kept = [r for r in body if r and int(r[col]) < limit]
            atomic_write_text(path, "\n".join(",".join(r) for r in [header, *kept]) + "\n")

    def save(self) -> None:
        """Write a checkpoint: replay chunk and table, weights, optimiser, then ``state.json`` last."""
        folder = self.out / "checkpoint"
        self.replay.save(folder / "replay")
        tag = f"{self.actions:07d}"
        weights = {k: v.contiguous() for k, v in self.net.state_dict().items()}
        save_file(weights, str(folder / f"model_{tag}.safetensors"))
        save_file(_optimizer_tensors(self.optimizer), str(folder / f"optimizer_{tag}.safetensors"))
        state = {
            "config": asdict(self.config),
            "actions": self.actions,
            "trials_done": self.trials_done,
            "trial": asdict(self.trial),
            "world": self.world.snapshot(),
            "replay_size": len(self.replay),
            "rng": self.rng.bit_generator.state,
            "tag": tag,
            "wall_seconds": self.wall_seconds,
            "git_commit": self.git_commit,
        }
        atomic_write_text(folder / "state.json", json.dumps(state))
        for old in folder.glob("*_*.safetensors"):
            if not old.stem.endswith(tag):
                old.unlink()

    def _load(self) -> None:
        folder = self.out / "checkpoint"
        state = json.loads((folder / "state.json").read_text())
        tag = state["tag"]
        self.net.load_state_dict(load_file(str(folder / f"model_{tag}.safetensors")))
        _load_optimizer_tensors(self.optimizer, load_file(str(folder / f"optimizer_{tag}.safetensors")))
        self.replay = ReplayBuffer.load(folder / "replay", size=state["replay_size"])
        self.actions = state["actions"]
        self.trials_done = state["trials_done"]
        self.wall_seconds = state.get("wall_seconds", 0.0)
        self.git_commit = state.get("git_commit", self.git_commit)
        self.trial = TrialState(**state["trial"])
        self.rng.bit_generator.state = state["rng"]
        self.world.restore(state["world"])
        self._truncate_logs()


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    out = {}
    for pid, st in optimizer.state_dict()["state"].items():
        for key, value in st.items():
            out[f"{pid}.{key}"] = torch.as_tensor(value).clone().contiguous()
    return out


def _load_optimizer_tensors(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor]) -> None:
    sd = optimizer.state_dict()
    state: dict[int, dict] = {}
    for name, value in tensors.items():
        pid, key = name.split(".", 1)
        state.setdefault(int(pid), {})[key] = value
    sd["state"] = state
    optimizer.load_state_dict(sd)


def training_summary(out_dir: str | Path) -> dict:
    """A compact record of a run's trials (for the committed log and the training curve)."""
    with open(Path(out_dir) / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    with open(Path(out_dir) / "actions.csv", newline="") as fh:
        actions = list(csv.DictReader(fh))
    return {
        "trials": len(rows),
        "actions": len(actions),
        "trial_first_action": [int(r["first_action"]) for r in rows],
        "trial_actions": [int(r["actions"]) for r in rows],
        "trial_success": [int(r["success"]) for r in rows],
        "trial_blocks": [int(r["blocks"]) for r in rows],
        "trial_end": [r["end"] for r in rows],
        "grasp_success": [int(a["success"]) for a in actions if a["primitive"] == "grasp"][-1000:],
    }
