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

Runs are safe to start, stop and resume (issue 27, point 1):

* **Exact resume.** A checkpoint holds everything the run's future depends on: weights, the optimiser's
  moments, the replay (observations, priorities, trial rewards), the counters, the trial in progress, the
  transition still waiting for its one-step target (``pending``), numpy's and torch's RNG states, the
  scene, and the byte length of each log. A scene part-way through a trial is saved as a snapshot, and
  right after writing it the run rebuilds its scene from that snapshot, exactly as a resumed run does
  (PyBullet's contact caches start afresh on a rebuild, so physics from a restored scene differs slightly
  from physics that went on); a scene before a trial's first action is rebuilt by both from the trial's
  seed. So a run killed with ``kill -9`` at any point and resumed gives the same weights, logs, counters
  and replay as the same run uninterrupted, bit for bit on one thread. A run's trajectory therefore
  depends on where its mid-trial checkpoints fall: a resume that changes ``checkpoint_every`` or extends
  ``actions`` goes on exactly, as the run that was given those values at that point would.
* **Crash-safe checkpoints.** Each checkpoint's files carry its action count as a tag (the replay's
  table, the weights, the optimiser) and replay chunks are immutable and named by their range;
  ``checkpoint/state.json`` is written last, as the commit point, and files of other tags are removed
  only after it. Killed anywhere in between, the folder still loads the previous checkpoint as it was.
  A fresh run commits checkpoint 0 before its first action, so it can be resumed from the start.
* **Logs.** ``actions.csv`` and ``trials.csv`` hold only what the run computes (LF line endings), so a
  resumed run's logs equal an uninterrupted run's byte for byte; wall times per action go to
  ``times.csv``. On resume each log is cut back to its length at the checkpoint.
* **Resume checks.** :func:`check_resume` refuses a config that differs from the run's in any field but
  :data:`RESUMABLE_FIELDS`, naming the first; :func:`check_config` refuses values no run can use.
"""

from __future__ import annotations

import csv
import datetime as _dt
import hashlib
import json
import math
import numbers
import os
import signal
import time
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import SafetensorError
from safetensors.torch import load_file, save
from tqdm import tqdm

from lgm_lite.cli_support import MAX_SEED  # one bound for every seed: the CLI's --seed and TrainConfig's
from lgm_lite.provenance import atomic_write_bytes, atomic_write_text, command_line, git_commit
from lgm_lite.run_folders import prepare_run_folder, shown
from lgm_lite.spotq import rewards
from lgm_lite.spotq.masks import check_task
from lgm_lite.spotq.network import QNet, encode_observation, rotate_back, rotate_into_gripper_frame
from lgm_lite.spotq.policy import SpotQPolicy, small_mask
from lgm_lite.spotq.replay import ReplayBuffer, expand_observation, shrink_observation
from lgm_lite.world import tasks
from lgm_lite.world.scene import BlockWorld

ACTION_FIELDS = [
    "action", "trial", "trial_step", "primitive", "rotation", "row", "col", "explored", "epsilon",
    "q", "success", "progress", "reward", "loss", "end",
]  # fmt: skip
TRIAL_FIELDS = ["trial", "first_action", "actions", "success", "max_progress", "end", "blocks", "seed"]
TIME_FIELDS = ["action", "seconds"]
"""``times.csv``: each action's wall time, kept apart so that the other logs are the same on every run."""
LOGS = {"actions.csv": ACTION_FIELDS, "trials.csv": TRIAL_FIELDS, "times.csv": TIME_FIELDS}

RUN_MARKER = "checkpoint/state.json"
"""The file a checkpoint writes last (its commit point): a run folder holds a run to resume when it exists."""
RUN_FILES = ("checkpoint", *LOGS)
"""What a run writes in its folder (``--force`` removes these, and nothing else)."""
STATE_FORMAT = 2
"""``state.json``'s format; 2 added what exact resume needs (``pending``, log lengths, sessions, tagged tables)."""
RESUMABLE_FIELDS = ("actions", "checkpoint_every", "threads")
"""TrainConfig fields a resume may change: how long the run goes on, how often it checkpoints, and how many
threads it uses (bit-for-bit equality holds for a fixed thread count). Every other field must match the run's."""
DIE_BEFORE_COMMIT = "LGM_SPOTQ_DIE_BEFORE_COMMIT"
"""Testing hook: when this environment variable holds an action count, the run sends itself SIGKILL while
writing that checkpoint, after the replay, weights and optimiser and before ``state.json`` (the worst moment)."""


class TrainError(ValueError):
    """A training config no run can use, or a run folder that cannot be resumed as asked: one line."""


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
    domain: str = "sim"
    """The camera the run learns through: ``"sim"``, the training renderer, or ``"shifted"``, the simulated
    second camera of :mod:`lgm_lite.world.domain` (issue 28's fine-tune: Good Robot's sim-to-real step)."""
    init_from: str | None = None
    """A SPOT-Q checkpoint whose weights start the run (a fine-tune), or None for freshly seeded weights."""
    init_sha256: str | None = None
    """The sha256 of ``init_from``'s weights file, recorded at the run's start (so a resume starts from them)."""

    def epsilon(self, action: int) -> float:
        span = self.epsilon_start - self.epsilon_end
        return self.epsilon_end + span * math.exp(-action / self.epsilon_decay)


def _is_int(value: Any, low: int, high: int | None = None) -> bool:
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= low
    return ok and (high is None or value <= high)


def _is_number(value: Any, low: float, high: float = math.inf, above: bool = False) -> bool:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        return False
    return (value > low if above else value >= low) and value <= high


_CHECKS: dict[str, tuple[Any, str]] = {
    "actions": (lambda v: _is_int(v, 1), "a whole number >= 1"),
    "seed": (lambda v: _is_int(v, 0, MAX_SEED), f"a whole number from 0 to {MAX_SEED} (2**63 - 1)"),
    "blocks": (lambda v: isinstance(v, list) and len(v) > 0 and all(_is_int(b, 1, 8) for b in v),
               "a non-empty list of block counts from 1 to 8"),
    "goal": (lambda v: _is_int(v, 1), "a whole number >= 1"),
    "width": (lambda v: _is_int(v, 1, 256), "a whole number from 1 to 256"),
    "lr": (lambda v: _is_number(v, 0, above=True), "a finite number > 0"),
    "weight_decay": (lambda v: _is_number(v, 0), "a finite number >= 0"),
    "gamma": (lambda v: _is_number(v, 0, 1), "a number from 0 to 1"),
    "epsilon_start": (lambda v: _is_number(v, 0, 1), "a number from 0 to 1"),
    "epsilon_end": (lambda v: _is_number(v, 0, 1), "a number from 0 to 1"),
    "epsilon_decay": (lambda v: _is_number(v, 0, above=True), "a finite number > 0"),
    "replay_batch": (lambda v: _is_int(v, 0), "a whole number >= 0"),
    "checkpoint_every": (lambda v: _is_int(v, 1), "a whole number >= 1"),
    "max_trial_actions": (lambda v: _is_int(v, 1), "a whole number >= 1"),
    "huber_delta": (lambda v: _is_number(v, 0, above=True), "a finite number > 0"),
    "threads": (lambda v: _is_int(v, 1), "a whole number >= 1"),
    "place_anchor": (lambda v: v in ("gripper", "block"), "'gripper' or 'block'"),
    "domain": (lambda v: v in ("sim", "shifted"), "'sim' or 'shifted'"),
    "init_from": (lambda v: v is None or (isinstance(v, str) and 0 < len(v) <= 4096), "None or a checkpoint path"),
}  # fmt: skip


def check_config(config: TrainConfig) -> TrainConfig:
    """``config`` if every field holds a value a run can use, else a :class:`TrainError` naming the first."""
    try:
        check_task(config.task)
    except ValueError as exc:
        raise TrainError(str(exc)) from None
    for name, (ok, expected) in _CHECKS.items():
        value = getattr(config, name)
        if not ok(value):
            raise TrainError(f"TrainConfig {name}={shown(repr(value))} is not usable; expected {expected}")
    return config


def start_from(net: QNet, config: TrainConfig) -> TrainConfig:
    """Load ``config.init_from``'s weights into ``net`` (a fine-tune's start); returns the config with the file's
    sha256. A checkpoint for another task or width is one line of :class:`TrainError`."""
    from lgm_lite.spotq.checkpoint import CheckpointError, load_checkpoint

    try:
        start, card = load_checkpoint(config.init_from, task=config.task)
    except CheckpointError as exc:
        raise TrainError(f"--from {shown(config.init_from)}: {exc}") from None
    if card["config"].get("width") != config.width:
        raise TrainError(f"--from {shown(config.init_from)} has width {card['config'].get('width')}; expected "
                         f"{config.width}, the run's")  # fmt: skip
    net.load_state_dict(start.state_dict())
    digest = hashlib.sha256(Path(config.init_from).with_suffix(".safetensors").read_bytes()).hexdigest()
    return replace(config, init_sha256=digest)


def config_mismatch(run: dict, given: dict, free: tuple[str, ...] = RESUMABLE_FIELDS) -> tuple[str, Any, Any] | None:
    """The first TrainConfig field (in declaration order) whose value in ``given`` differs from the run's,
    as ``(field, run's value, given value)``; fields in ``free`` and fields ``given`` leaves out are skipped."""
    for f in fields(TrainConfig):
        if f.name in free or f.name not in given:
            continue
        ours = run[f.name] if f.name in run else _default(f)  # a run recorded before the field was added
        if given[f.name] != ours:
            return f.name, ours, given[f.name]
    return None


def _default(f) -> Any:
    if f.default is not MISSING:
        return f.default
    return None if f.default_factory is MISSING else f.default_factory()


def read_run_state(out_dir: str | Path) -> dict:
    """The committed ``state.json`` of the run in ``out_dir``, checked to be one exact resume can continue.

    Raises :class:`TrainError` for a folder without a checkpoint, an unreadable state, or one written before
    :data:`STATE_FORMAT` (which lacks what exact resume needs).
    """
    out = Path(out_dir)
    path = out / RUN_MARKER
    if not path.is_file():
        raise TrainError(f"run folder {shown(out)} holds no checkpoint ({RUN_MARKER}); expected a run started by "
                         "spotq train, or no --resume to start one")  # fmt: skip
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TrainError(f"checkpoint {shown(path)} cannot be read ({type(exc).__name__}); expected the JSON "
                         "state spotq train writes") from None  # fmt: skip
    if not isinstance(state, dict) or not isinstance(state.get("config"), dict):
        raise TrainError(f"checkpoint {shown(path)} is not a SPOT-Q run state; expected the JSON object spotq "
                         "train writes")  # fmt: skip
    if state.get("format") != STATE_FORMAT:
        raise TrainError(f"checkpoint {shown(path)} has state format {state.get('format', 1)}; expected "
                         f"{STATE_FORMAT} (written since exact resume): --force starts the run afresh")  # fmt: skip
    return state


def run_config(state: dict, out_dir: str | Path) -> TrainConfig:
    """The TrainConfig a run state records, checked."""
    known = {f.name for f in fields(TrainConfig)}
    extra = sorted(set(state["config"]) - known)
    if extra:
        raise TrainError(f"run in {shown(out_dir)} records an unknown config field {extra[0]!r}; expected "
                         "those of TrainConfig")  # fmt: skip
    try:
        config = TrainConfig(**state["config"])
    except TypeError:
        raise TrainError(f"run in {shown(out_dir)} records a config without task or actions; expected a whole "
                         "TrainConfig") from None  # fmt: skip
    return check_config(config)


def check_resume(state: dict, config: TrainConfig, out_dir: str | Path) -> None:
    """Refuse to continue the run of ``state`` with ``config`` unless they differ only in :data:`RESUMABLE_FIELDS`
    and ``config.actions`` is at least the actions the run has taken; one :class:`TrainError` line."""
    mismatch = config_mismatch(state["config"], asdict(config))
    if mismatch is not None:
        name, ours, given = mismatch
        raise TrainError(f"{name}={shown(repr(given))} does not match the run's {name}={shown(repr(ours))} in "
                         f"{shown(out_dir)}; expected the same {name} to resume it (only "
                         f"{', '.join(RESUMABLE_FIELDS)} may change)")  # fmt: skip
    if config.actions < state["actions"]:
        raise TrainError(f"actions={config.actions} is fewer than the {state['actions']} the run in "
                         f"{shown(out_dir)} has taken; expected at least {state['actions']}")  # fmt: skip


def session(command: str | None = None) -> dict:
    """One start or resume of a run: its command, the code's commit and when it began (for the card)."""
    return {"command": command or command_line(), "git_commit": git_commit(),
            "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}  # fmt: skip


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
    """One SPOT-Q training run in ``out_dir``: CSV logs, periodic checkpoints, exact resume.

    ``resume=False`` starts a new run, removing the run files of any run already there (:data:`RUN_FILES`;
    the command line refuses such a folder unless ``--force``, :func:`lgm_lite.run_folders.prepare_run_folder`).
    ``resume=True`` continues the run from its last checkpoint; ``config`` must match the run's but for
    :data:`RESUMABLE_FIELDS` (:func:`check_resume`). ``command`` is what started this session, recorded in
    the run state for the exported card (default: this process's command line).
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, resume: bool = False, progress: bool = True,
                 command: str | None = None) -> None:  # fmt: skip
        check_config(config)
        self.config = config
        self.out = Path(out_dir)
        self.show_progress = progress
        state = None
        if resume:
            state = read_run_state(self.out)
            check_resume(state, config, self.out)
        torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)  # before the network is built: the seed fixes its initial weights
        self.net = QNet(width=config.width)
        if config.init_from is not None and state is None:
            self.config = config = start_from(self.net, config)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        self.policy = SpotQPolicy(self.net, config.task, place_anchor=config.place_anchor)
        self.replay = ReplayBuffer()
        self.rng = np.random.default_rng(config.seed)
        self.actions = 0
        self.trial = TrialState()
        self.trials_done = 0
        self.pending: tuple[int, float] | None = None
        """The last transition, waiting for the next observation to complete its one-step target."""
        self.wall_seconds = 0.0
        """Training wall time, summed over resumed sessions."""
        self.sessions: list[dict] = []
        """The run's start and each resume (:func:`session`), oldest first."""
        self.world = BlockWorld(seed=0, num_blocks=1, domain=config.domain)  # act() passes the place anchor
        if state is not None:
            self._load(state)
            self.sessions.append(session(command))
        else:
            prepare_run_folder(self.out, resume=False, force=True, marker=RUN_MARKER, owned=RUN_FILES)
            self.sessions = [session(command)]
            self._fresh_logs()
            self._new_trial()
            self.save()  # checkpoint 0: from here on a killed run can be resumed

    @property
    def git_commit(self) -> str:
        """The commit the run started from (kept across resumes)."""
        return self.sessions[0]["git_commit"]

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
            "end": reason,
        }  # fmt: skip
        self._append_csv("actions.csv", ACTION_FIELDS, log)
        self._append_csv("times.csv", TIME_FIELDS, {"action": self.actions,
                                                    "seconds": round(time.perf_counter() - clock, 4)})  # fmt: skip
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
        for name, columns in LOGS.items():
            atomic_write_text(self.out / name, ",".join(columns) + "\n")

    def _append_csv(self, name: str, columns: list[str], row: dict) -> None:
        with open(self.out / name, "a", newline="") as fh:  # LF, as the header: csv's default is CRLF
            csv.DictWriter(fh, fieldnames=columns, lineterminator="\n").writerow(row)

    def _log_sizes(self) -> dict[str, int]:
        return {name: (self.out / name).stat().st_size for name in LOGS}

    def _truncate_logs(self, sizes: dict[str, int]) -> None:
        """Cut each log back to its length at the checkpoint being resumed from (rows written after it go)."""
        for name, size in sizes.items():
            path = self.out / name
            have = path.stat().st_size if path.is_file() else -1
            if have < size:
                raise TrainError(f"log {shown(path)} holds {max(have, 0)} bytes, fewer than the {size} of its "
                                 "checkpoint; expected the run folder as spotq train left it")  # fmt: skip
            if have > size:
                os.truncate(path, size)

    def save(self) -> None:
        """Write a checkpoint, ``state.json`` last as its commit point, then go on from the saved scene.

        The files before ``state.json`` all carry this checkpoint's tag (replay chunks are immutable and named
        by their range), so a kill anywhere in between leaves the previous checkpoint loadable as it was.
        """
        folder = self.out / "checkpoint"
        tag = f"{self.actions:07d}"
        self.replay.save(folder / "replay", tag)
        weights = {k: v.contiguous() for k, v in self.net.state_dict().items()}
        atomic_write_bytes(folder / f"model_{tag}.safetensors", save(weights))
        extra = {**_optimizer_tensors(self.optimizer), "rng.torch": torch.get_rng_state()}
        atomic_write_bytes(folder / f"optimizer_{tag}.safetensors", save(extra))
        # a trial's scene before its first action is what reset() builds from the trial's seed, and a resumed
        # run rebuilds it so; a scene part-way through a trial is saved, and restored (see the module's docstring)
        world = json.loads(json.dumps(self.world.snapshot())) if self.trial.transitions else None
        state = {
            "format": STATE_FORMAT,
            "config": asdict(self.config),
            "actions": self.actions,
            "trials_done": self.trials_done,
            "trial": asdict(self.trial),
            "pending": None if self.pending is None else [int(self.pending[0]), float(self.pending[1])],
            "world": world,
            "replay_size": len(self.replay),
            "rng": self.rng.bit_generator.state,
            "tag": tag,
            "logs": self._log_sizes(),
            "wall_seconds": self.wall_seconds,
            "sessions": self.sessions,
        }
        if os.environ.get(DIE_BEFORE_COMMIT) == str(self.actions):
            os.kill(os.getpid(), signal.SIGKILL)
        atomic_write_text(folder / "state.json", json.dumps(state))
        if world is not None:
            self.world.restore(world)  # as a resumed run does: the same scene, rebuilt, with fresh contact caches
        _remove_stale(folder, tag)

    def _load(self, state: dict) -> None:
        """Take up the committed checkpoint ``state`` (from :func:`read_run_state`); a :class:`TrainError` if its
        files are missing or do not fit."""
        folder = self.out / "checkpoint"
        try:
            tag = state["tag"]
            self.net.load_state_dict(load_file(str(folder / f"model_{tag}.safetensors")))
            tensors = load_file(str(folder / f"optimizer_{tag}.safetensors"))
            torch_rng = tensors.pop("rng.torch")
            _load_optimizer_tensors(self.optimizer, tensors)
            torch.set_rng_state(torch_rng)
            self.replay = ReplayBuffer.load(folder / "replay", size=state["replay_size"], tag=tag)
            self.actions = int(state["actions"])
            self.trials_done = int(state["trials_done"])
            self.wall_seconds = float(state["wall_seconds"])
            self.sessions = list(state["sessions"])
            self.trial = TrialState(**state["trial"])
            pending = state["pending"]
            self.pending = None if pending is None else (int(pending[0]), float(pending[1]))
            self.rng.bit_generator.state = state["rng"]
            if state["world"] is None:  # the trial had not begun: its scene is the trial seed's
                self.world.reset(self.trial.seed, self.trial.blocks)
            else:
                self.world.restore(state["world"])
            self._truncate_logs(state["logs"])
        except TrainError:
            raise
        except (OSError, KeyError, TypeError, ValueError, RuntimeError, IndexError, SafetensorError) as exc:
            detail = shown(str(exc).splitlines()[0] if str(exc) else "", 60)
            raise TrainError(f"checkpoint in {shown(folder)} cannot be loaded ({type(exc).__name__}: {detail}); "
                             "expected the files spotq train wrote") from None  # fmt: skip
        _remove_stale(folder, tag)


def _remove_stale(folder: Path, tag: str) -> None:
    """Remove what belongs to no committed checkpoint: files of other tags, and temporary files of killed writes."""
    for old in folder.glob("*_*.safetensors"):
        if not old.stem.endswith(f"_{tag}"):
            old.unlink(missing_ok=True)
    for tmp in folder.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    ReplayBuffer.remove_stale(folder / "replay", tag)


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
