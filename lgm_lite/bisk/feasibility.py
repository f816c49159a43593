"""The physical-feasibility filter of the Bisk et al. data (§4.4, App. C.2).

"Physics in the environment were turned off while the structures were being
constructed and annotated, resulting in some physically infeasible
structures" (§4.4); the paper removes the moves whose states could not stand,
"typically due to unstable structures toppling or blocks being placed in
overlapping areas" (App. C.2). Here every state of a configuration is put into
the PyBullet world (:mod:`~lgm_lite.bisk.port`) and checked in two steps:

1. **Interpenetration**, before any physics: the deepest overlap between two
   blocks, or between a block and the table, must not exceed
   :data:`PENETRATION_TOLERANCE` of a block side.
2. **Stability**, after :data:`SETTLE_STEPS` steps of physics (1 s): no block
   may turn by more than :data:`TOPPLE_DEGREES` (it *topples*), sink by more
   than :data:`DRIFT_TOLERANCE` of a side (it *falls*: it floated or lost its
   support) or move sideways by more than that (it *drifts*).

A move is feasible when the states before and after it both are. The first
failing check names the state's reason (:data:`REASONS`). Each configuration
is simulated in a world of its own, and every state of it with freshly made
blocks, so a verdict depends only on its configuration, not on which others
were checked before (the quick run level checks a few).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.loader import Configuration
from lgm_lite.bisk.port import PORT_BLOCK_SIZE, data_digest, load_configuration
from lgm_lite.provenance import cache_dir

PENETRATION_TOLERANCE = 0.10
"""Largest overlap allowed between two blocks, or a block and the table, as a fraction of a side (2.8 mm)."""
DRIFT_TOLERANCE = 0.25
"""Largest movement of a block's centre while settling, as a fraction of a side (7 mm), down or sideways."""
TOPPLE_DEGREES = 20.0
"""Largest rotation of a block while settling."""
SETTLE_STEPS = 240
"""Physics steps (1/240 s each) a state gets to show that it stands."""
REASONS = ("feasible", "interpenetrates", "topples", "falls", "drifts")
FEASIBILITY_VERSION = 1
"""Bumped whenever the filter changes; part of the cache's key, with the tolerances."""


@dataclass(frozen=True)
class StateVerdict:
    """What the filter found for one state. Lengths are in block sides, the rotation in degrees."""

    reason: str
    penetration: float
    drift: float
    drop: float
    rotation: float
    block: int
    """The block that failed the check that failed (the deepest overlap's first block), or -1."""

    @property
    def feasible(self) -> bool:
        return self.reason == "feasible"


def _rotation_degrees(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """The angle of the rotation from each quaternion in ``q0`` to the one in ``q1``."""
    dot = np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0.0, 1.0)
    return np.degrees(2 * np.arccos(dot))


def world_block_size(world) -> float:
    """The edge of the world's first block (all are alike), read from its collision shape."""
    import pybullet as p

    shape = p.getCollisionShapeData(world.blocks[0].body_id, -1, physicsClientId=world.client)
    return float(shape[0][3][0]) if shape else PORT_BLOCK_SIZE


def deepest_overlap(world) -> tuple[float, int]:
    """The deepest interpenetration (m, >= 0) among the world's blocks and the table, and its first block."""
    import pybullet as p

    c = world.client
    bodies = [b.body_id for b in world.blocks]
    centres = np.array([s.position for s in world.block_states()]).reshape(-1, 3)
    reach = math.sqrt(3) * world_block_size(world)  # farther apart than a cube's diagonal: no contact possible
    depth, culprit = 0.0, -1
    for i, a in enumerate(bodies):
        near = [bodies[j] for j in range(i + 1, len(bodies)) if np.linalg.norm(centres[j] - centres[i]) < reach]
        for other in [*near, world.table_id]:
            for point in p.getClosestPoints(a, other, 0.0, physicsClientId=c):
                if -point[8] > depth:
                    depth, culprit = -point[8], i
    return depth, culprit


def check_state(world, positions: np.ndarray, orientations: np.ndarray, names: Sequence[str]) -> StateVerdict:
    """The verdict for one state, given its poses in ``world`` (fresh blocks are made for it)."""
    from lgm_lite.bisk.port import block_rgba

    world.place_blocks(positions, orientations, list(names), block_rgba(len(names)), PORT_BLOCK_SIZE)
    side = PORT_BLOCK_SIZE
    depth, culprit = deepest_overlap(world)
    world.step_physics(SETTLE_STEPS)
    states = world.block_states()
    final = np.array([s.position for s in states])
    final_q = np.array([s.orientation for s in states])
    moved = final - positions
    sideways = np.hypot(moved[:, 0], moved[:, 1]) / side
    drop = -moved[:, 2] / side
    rotation = _rotation_degrees(np.asarray(orientations), final_q)
    figures = {
        "penetration": round(depth / side, 4),
        "drift": round(float(sideways.max(initial=0)), 4),
        "drop": round(float(drop.max(initial=0)), 4),
        "rotation": round(float(rotation.max(initial=0)), 3),
    }
    checks = (
        ("interpenetrates", depth / side > PENETRATION_TOLERANCE, culprit),
        ("topples", rotation.max(initial=0) > TOPPLE_DEGREES, int(np.argmax(rotation)) if len(rotation) else -1),
        ("falls", drop.max(initial=0) > DRIFT_TOLERANCE, int(np.argmax(drop)) if len(drop) else -1),
        ("drifts", sideways.max(initial=0) > DRIFT_TOLERANCE, int(np.argmax(sideways)) if len(sideways) else -1),
    )
    for reason, failed, block in checks:
        if failed:
            return StateVerdict(reason=reason, block=block, **figures)
    return StateVerdict(reason="feasible", block=-1, **figures)


def check_configuration(config: Configuration) -> list[StateVerdict]:
    """The verdict for every state of one configuration, in a world of its own."""
    from lgm_lite.bisk.port import state_poses
    from lgm_lite.world.scene import BlockWorld

    with BlockWorld(seed=0, num_blocks=1) as world:
        load_configuration(world, config)
        names = [b.color for b in world.blocks]
        verdicts = []
        for s in range(len(config.states)):
            poses = state_poses(config, s, world.workspace)
            verdicts.append(check_state(world, poses.positions, poses.orientations, names))
    return verdicts


def simulate_state(config: Configuration, state: int):
    """One state rendered as annotated and again after the filter's physics: ``(verdict, given, settled)``.

    For pictures; it runs in a world of its own, so a borderline verdict may
    differ from the one :func:`check_configuration` gives in sequence.
    """
    from lgm_lite.bisk.port import block_rgba, state_poses
    from lgm_lite.world.scene import BlockWorld

    with BlockWorld(seed=0, num_blocks=1) as world:
        poses = state_poses(config, state, world.workspace)
        names = [f"block{i}" for i in range(config.num_blocks)]
        world.place_blocks(poses.positions, poses.orientations, names, block_rgba(len(names)), PORT_BLOCK_SIZE)
        given = world.observe()
        verdict = check_state(world, poses.positions, poses.orientations, names)
        return verdict, given, world.observe()


def tolerances() -> dict:
    """The filter's constants, as recorded in its cache and results."""
    return {
        "penetration_tolerance_sides": PENETRATION_TOLERANCE,
        "drift_tolerance_sides": DRIFT_TOLERANCE,
        "topple_degrees": TOPPLE_DEGREES,
        "settle_steps": SETTLE_STEPS,
        "block_size_m": PORT_BLOCK_SIZE,
        "version": FEASIBILITY_VERSION,
    }


def verdict_cache_path(split: str, configs: Sequence[Configuration]) -> Path:
    """``<cache>/bisk/feasibility/{split}_{data digest}_{tolerance digest}.json``."""
    key = hashlib.sha256(json.dumps(tolerances(), sort_keys=True).encode()).hexdigest()[:8]
    return cache_dir() / "bisk" / "feasibility" / f"{split}_{data_digest(configs)}_{key}.json"


def state_verdicts(
    split: str, configs: Sequence[Configuration], progress: bool = True, use_cache: bool = True
) -> list[list[StateVerdict]]:
    """The verdict of every state of every configuration (``[config][state]``), from the cache or simulated once."""
    from tqdm.auto import tqdm

    from lgm_lite.provenance import atomic_write_text

    path = verdict_cache_path(split, configs)
    if use_cache and path.is_file():
        stored = json.loads(path.read_text())
        return [[StateVerdict(**v) for v in states] for states in stored["verdicts"]]
    bar = tqdm(configs, desc=f"filter {split}", unit="config", disable=not progress, file=sys.stderr)
    verdicts = [check_configuration(config) for config in bar]
    if use_cache:
        payload = {"split": split, "tolerances": tolerances(), "verdicts": [[asdict(v) for v in s] for s in verdicts]}
        atomic_write_text(path, json.dumps(payload) + "\n")
    return verdicts


@dataclass(frozen=True)
class MoveVerdict:
    """A move's verdict: feasible when both of its states are; else the reason of the first that is not."""

    move: Move
    before: StateVerdict
    after: StateVerdict

    @property
    def feasible(self) -> bool:
        return self.before.feasible and self.after.feasible

    @property
    def reason(self) -> str:
        if not self.before.feasible:
            return f"before {self.before.reason}"
        if not self.after.feasible:
            return f"after {self.after.reason}"
        return "feasible"


def move_verdicts(moves: Sequence[Move], verdicts: list[list[StateVerdict]]) -> list[MoveVerdict]:
    """Each move with the verdicts of its two states."""
    return [MoveVerdict(m, verdicts[m.config][m.start], verdicts[m.config][m.finish]) for m in moves]


def reason_counts(judged: Sequence[MoveVerdict]) -> dict[str, int]:
    """How many moves each state reason removed (a move counts under its first failing state)."""
    counts = dict.fromkeys(REASONS, 0)
    for v in judged:
        counts[v.reason.split()[-1]] += 1
    return counts


def rotation_between(q0: Sequence[float], q1: Sequence[float]) -> float:
    """Degrees of rotation between two quaternions (for tests and plots)."""
    return float(_rotation_degrees(np.asarray(q0, float), np.asarray(q1, float)))


@dataclass
class SplitFilter:
    """The filter's outcome for one split: every usable move judged, and what the skip of App. C.1 removed."""

    split: str
    configs: list[Configuration]
    counts: object
    judged: list[MoveVerdict]

    @property
    def kept(self) -> list[Move]:
        return [v.move for v in self.judged if v.feasible]

    def summary(self) -> dict:
        """Kept and total usable moves and utterances, the reasons, and the App. C.1 counts."""
        kept = self.kept
        return {
            "kept": len(kept),
            "total": len(self.judged),
            "kept_utterances": sum(len(m.instructions) for m in kept),
            "total_utterances": sum(len(v.move.instructions) for v in self.judged),
            "removed_fraction": round(1 - len(kept) / max(len(self.judged), 1), 4),
            "reasons": reason_counts(self.judged),
            "moves": self.counts.summary(),
        }


def filter_split(split: str, configs: Sequence[Configuration], progress: bool = True) -> SplitFilter:
    """Judge every usable move of a split (states simulated once per configuration, then cached)."""
    from lgm_lite.bisk.examples import usable_moves

    moves, counts = usable_moves(configs)
    verdicts = state_verdicts(split, configs, progress=progress)
    return SplitFilter(split, list(configs), counts, move_verdicts(moves, verdicts))


__all__ = [
    "DRIFT_TOLERANCE",
    "PENETRATION_TOLERANCE",
    "REASONS",
    "SETTLE_STEPS",
    "TOPPLE_DEGREES",
    "MoveVerdict",
    "StateVerdict",
    "check_configuration",
    "check_state",
    "simulate_state",
    "move_verdicts",
    "reason_counts",
    "SplitFilter",
    "filter_split",
    "state_verdicts",
    "tolerances",
]
