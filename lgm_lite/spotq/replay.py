"""Prioritised experience replay, stored compactly (Good Robot, §III; Schaul et al. 2016).

Each transition keeps the observation at the network's resolution only
(56 x 56: colour as uint8, height in millimetres as uint16, about 12.5 kB),
the action, its progress reward, and once its trial has ended its SPOT trial
reward. Sampling is proportional to ``priority ** alpha``, the priority being
the last absolute error seen on the transition.

On disk the buffer is a folder of immutable chunk files, one per checkpoint,
plus the per-transition table, so a checkpoint writes only what is new. The
table changes between checkpoints (priorities, trial rewards), so each
checkpoint writes its own, ``table_TAG.npz``: a table written for a checkpoint
that was never committed (the run killed before its ``state.json``) cannot
replace the one the committed checkpoint reads (issue 27, point 1).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lgm_lite.provenance import atomic_write_bytes
from lgm_lite.spotq.network import DOWNSAMPLE

FIELDS = {
    "primitive": np.int8,  # 0 grasp, 1 place
    "rotation": np.int8,
    "row": np.int16,  # at the network's resolution
    "col": np.int16,
    "reward": np.float32,  # progress reward
    "trial_reward": np.float32,  # SPOT trial reward, valid once `complete`
    "complete": np.bool_,
    "trial": np.int32,
    "priority": np.float32,
}


def shrink_observation(color: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour (uint8) and height (uint16 mm) at the network's resolution."""
    h, w = depth.shape
    f = DOWNSAMPLE
    rgb = color.reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3)).round().astype(np.uint8)
    hgt = depth.reshape(h // f, f, w // f, f).max(axis=(1, 3))
    return rgb, np.clip(np.round(hgt * 1000.0), 0, 65535).astype(np.uint16)


def expand_observation(rgb: np.ndarray, height_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Back to full-size colour and depth arrays whose encoding equals the stored one."""
    f = DOWNSAMPLE
    color = np.repeat(np.repeat(rgb, f, axis=0), f, axis=1)
    depth = np.repeat(np.repeat(height_mm.astype(np.float32) / 1000.0, f, axis=0), f, axis=1)
    return color, depth


@dataclass
class Batch:
    index: np.ndarray
    rgb: np.ndarray
    height_mm: np.ndarray
    primitive: np.ndarray
    rotation: np.ndarray
    row: np.ndarray
    col: np.ndarray
    target: np.ndarray
    weight: np.ndarray


class ReplayBuffer:
    """An append-only prioritised replay of SPOT-Q transitions."""

    def __init__(self, alpha: float = 0.6, beta: float = 0.4) -> None:
        self.alpha = alpha
        self.beta = beta
        self.meta = {k: np.zeros(0, dtype=t) for k, t in FIELDS.items()}
        self.rgb: list[np.ndarray] = []
        self.height: list[np.ndarray] = []
        self.saved = 0
        """How many transitions are already in chunk files."""

    def __len__(self) -> int:
        return len(self.rgb)

    def add(self, rgb, height_mm, primitive: int, rotation: int, row: int, col: int, reward: float, trial: int) -> int:
        """Append a transition of the current trial; returns its index."""
        self.rgb.append(rgb)
        self.height.append(height_mm)
        top = float(self.meta["priority"].max()) if len(self) > 1 else 1.0
        values = {
            "primitive": primitive, "rotation": rotation, "row": row, "col": col, "reward": reward,
            "trial_reward": 0.0, "complete": False, "trial": trial, "priority": max(top, 1.0),
        }  # fmt: skip
        for key, value in values.items():
            self.meta[key] = np.append(self.meta[key], np.asarray(value, dtype=FIELDS[key]))
        return len(self) - 1

    def complete_trial(self, indices: list[int], trial_rewards: list[float]) -> None:
        """Store the trial rewards of a finished trial; its transitions become sampleable."""
        idx = np.asarray(indices, dtype=np.int64)
        self.meta["trial_reward"][idx] = trial_rewards
        self.meta["complete"][idx] = True

    def sample(self, count: int, rng: np.random.Generator) -> Batch | None:
        """Draw ``count`` finished transitions, proportionally to priority ** alpha."""
        ready = np.flatnonzero(self.meta["complete"])
        if len(ready) == 0:
            return None
        pri = self.meta["priority"][ready].astype(np.float64) ** self.alpha
        prob = pri / pri.sum()
        pick = rng.choice(len(ready), size=min(count, len(ready)), replace=False, p=prob)
        index = ready[pick]
        weight = (len(ready) * prob[pick]) ** (-self.beta)
        m = self.meta
        return Batch(
            index=index,
            rgb=np.stack([self.rgb[i] for i in index]),
            height_mm=np.stack([self.height[i] for i in index]),
            primitive=m["primitive"][index],
            rotation=m["rotation"][index],
            row=m["row"][index],
            col=m["col"][index],
            target=m["trial_reward"][index],
            weight=(weight / weight.max()).astype(np.float32),
        )

    def update_priorities(self, index: np.ndarray, errors: np.ndarray) -> None:
        self.meta["priority"][index] = np.abs(errors) + 1e-3

    # -- storage -------------------------------------------------------------------
    def save(self, folder: Path, tag: str | None = None) -> None:
        """Write the transitions not yet on disk as a new chunk, then the table of all transitions.

        The table goes to ``table_TAG.npz`` (``table.npz`` without a tag); :meth:`remove_stale` removes the
        other tags' once the checkpoint that names ``tag`` is committed.
        """
        folder.mkdir(parents=True, exist_ok=True)
        if len(self) > self.saved:
            chunk = folder / f"chunk_{self.saved:07d}_{len(self):07d}.npz"
            _write_npz(chunk, rgb=np.stack(self.rgb[self.saved :]), height=np.stack(self.height[self.saved :]))
            self.saved = len(self)
        _write_npz(folder / _table_name(tag), **self.meta)

    @classmethod
    def load(cls, folder: Path, size: int, alpha: float = 0.6, beta: float = 0.4,
             tag: str | None = None) -> ReplayBuffer:  # fmt: skip
        """Read the first ``size`` transitions of a buffer written by :meth:`save` with ``tag``.

        Anything beyond ``size`` (a save that was cut short before its checkpoint committed) is dropped.
        """
        buf = cls(alpha, beta)
        with np.load(folder / _table_name(tag)) as table:
            buf.meta = {k: table[k][:size].astype(t) for k, t in FIELDS.items()}
        n = size
        if len(buf.meta["priority"]) != n:
            raise ValueError(f"replay table in {folder} holds {len(buf.meta['priority'])} transitions, expected {n}")
        chunks = sorted(folder.glob("chunk_*.npz"))
        for chunk in chunks:
            start, end = (int(v) for v in chunk.stem.split("_")[1:3])
            if end > n:
                os.remove(chunk)
                continue
            with np.load(chunk) as data:
                if start != len(buf.rgb):
                    raise ValueError(f"replay chunk {chunk} starts at {start}, expected {len(buf.rgb)}")
                buf.rgb.extend(data["rgb"])
                buf.height.extend(data["height"])
        if len(buf.rgb) != n:
            raise ValueError(f"replay in {folder} has {len(buf.rgb)} observations for {n} transitions")
        buf.saved = n
        return buf

    @staticmethod
    def remove_stale(folder: Path, tag: str) -> None:
        """Remove the tables of checkpoints other than ``tag`` and temporary files of killed writes."""
        keep = _table_name(tag)
        for path in [*folder.glob("table*.npz"), *folder.glob(".*.tmp")]:
            if path.name != keep:
                path.unlink(missing_ok=True)


def _table_name(tag: str | None) -> str:
    return "table.npz" if tag is None else f"table_{tag}.npz"


def _write_npz(path: Path, **arrays: np.ndarray) -> None:
    out = io.BytesIO()
    np.savez_compressed(out, **arrays)
    atomic_write_bytes(path, out.getvalue())
