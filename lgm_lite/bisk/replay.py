"""A sequential replay of the Bisk configurations: a test of how the authors' subset might cut (§4.4, App. C.2).

The filter of :mod:`lgm_lite.bisk.feasibility` judges every annotated state on
its own, with the blocks put exactly where the annotation says. The authors'
train subset keeps each configuration's first moves and drops the rest from
some move on (``calibration.kept_runs``), which is what a *replay* would give:
build the structure move by move with physics on, and stop at the first state
that no longer looks like its annotation. This module runs that replay, so the
calibration can measure whether it explains where the authors' runs end.

Replay of one configuration (:func:`replay_configuration`): state 0 is put as
annotated and settled; each later state starts from the previous *settled*
state, with only the blocks that the annotation moves (by more than
:data:`~lgm_lite.bisk.examples.MOVE_TOLERANCE` of a side, or turned by more
than :data:`TURN_TOLERANCE`) put at their annotated poses, and settles for
:data:`~lgm_lite.bisk.feasibility.SETTLE_STEPS` steps. Its figures
(:class:`ReplayState`) say how far the settled replay departs from the
annotation: small settling shifts add up along the sequence, and a structure
that falls stays fallen.

:func:`replay_search` scores the replay against the authors' subset over a small
grid of departure tolerances (:data:`DEPARTURE_GRID`), alone and on top of the
``paper`` criteria.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lgm_lite.bisk.examples import MOVE_TOLERANCE, Move
from lgm_lite.bisk.loader import Configuration
from lgm_lite.bisk.port import PORT_BLOCK_SIZE, data_digest, load_configuration
from lgm_lite.provenance import cache_dir

REPLAY_VERSION = 2
"""Bumped whenever the replay changes; part of its cache's key."""
DEPARTURE_GRID: dict[str, tuple] = {
    "departure": (0.05, 0.1, 0.15, 0.25, 0.5, 1.0, 2.0, None),
    "rotation": (3.0, 5.0, 20.0, None),
    "stop_at_first": (True, False),
}
"""The replay's search: a state passes when no block of the settled replay is farther than ``departure`` sides from
its annotated centre and none is turned more than ``rotation`` degrees from its annotated pose (None: that check
off); with ``stop_at_first``, every state after the first failing one fails too (the structure is not rebuilt)."""


@dataclass(frozen=True)
class ReplayState:
    """How one settled replay state departs from its annotation: lengths in block sides, the angle in degrees."""

    departure: float
    """The largest distance of a block's settled centre from its annotated one."""
    total_departure: float
    """The same distances summed over the blocks."""
    rotation: float
    """The largest turn of a block away from its annotated orientation."""


TURN_TOLERANCE = 1.0
"""Degrees: a block whose annotated orientation changes by more than this between two states is moved too."""


def _moved(before, after, side: float) -> np.ndarray:
    """Which blocks the annotation moves between two states (:class:`~lgm_lite.bisk.port.Poses`): centres farther
    apart than MOVE_TOLERANCE sides, or turned by more than TURN_TOLERANCE."""
    from lgm_lite.bisk.feasibility import _rotation_degrees

    shifted = np.linalg.norm(after.positions - before.positions, axis=1) > MOVE_TOLERANCE * side
    return shifted | (_rotation_degrees(before.orientations, after.orientations) > TURN_TOLERANCE)


def replay_configuration(config: Configuration, steps: int | None = None) -> list[ReplayState]:
    """Replay one configuration's states in sequence, in a world of its own (see the module's docstring)."""
    from lgm_lite.bisk.feasibility import SETTLE_STEPS, _rotation_degrees
    from lgm_lite.bisk.port import block_rgba, state_poses
    from lgm_lite.world.scene import BlockWorld

    steps = SETTLE_STEPS if steps is None else steps
    side = PORT_BLOCK_SIZE
    out: list[ReplayState] = []
    with BlockWorld(seed=0, num_blocks=1) as world:
        load_configuration(world, config)
        names = [b.color for b in world.blocks]
        colours = block_rgba(len(names))
        annotated = [state_poses(config, s, world.workspace) for s in range(len(config.states))]
        positions = orientations = None
        for s, poses in enumerate(annotated):
            if positions is None:
                positions, orientations = poses.positions.copy(), poses.orientations.copy()
            else:
                moved = _moved(annotated[s - 1], poses, side)
                positions[moved], orientations[moved] = poses.positions[moved], poses.orientations[moved]
            world.place_blocks(positions, orientations, names, colours, side)
            world.step_physics(steps)
            settled = world.block_states()
            positions = np.array([b.position for b in settled], float)
            orientations = np.array([b.orientation for b in settled], float)
            distance = np.linalg.norm(positions - poses.positions, axis=1) / side
            turn = _rotation_degrees(poses.orientations, orientations)
            out.append(ReplayState(round(float(distance.max(initial=0)), 4), round(float(distance.sum()), 4),
                                   round(float(turn.max(initial=0)), 3)))  # fmt: skip
    return out


def replay_cache_path(split: str, configs: Sequence[Configuration]) -> Path:
    """``<cache>/bisk/feasibility/replay_{split}_{data digest}_{settings digest}.json``."""
    from lgm_lite.bisk.feasibility import SETTLE_STEPS

    settings = {"version": REPLAY_VERSION, "settle_steps": SETTLE_STEPS, "block_size_m": PORT_BLOCK_SIZE,
                "move_tolerance": MOVE_TOLERANCE, "turn_tolerance": TURN_TOLERANCE}  # fmt: skip
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    return cache_dir() / "bisk" / "feasibility" / f"replay_{split}_{data_digest(configs)}_{key}.json"


def replay_split(split: str, configs: Sequence[Configuration], progress: bool = True,
                 use_cache: bool = True) -> list[list[ReplayState]]:  # fmt: skip
    """Every configuration's replay (``[config][state]``), from its cache or simulated once."""
    from tqdm.auto import tqdm

    from lgm_lite.provenance import atomic_write_text

    path = replay_cache_path(split, configs)
    if use_cache and path.is_file():
        return [[ReplayState(**s) for s in states] for states in json.loads(path.read_text())["replay"]]
    bar = tqdm(configs, desc=f"replay {split}", unit="config", disable=not progress, file=sys.stderr)
    replay = [replay_configuration(config) for config in bar]
    if use_cache:
        payload = {"split": split, "replay": [[asdict(s) for s in states] for states in replay]}
        atomic_write_text(path, json.dumps(payload) + "\n")
    return replay


def passing_states(replay: list[list[ReplayState]], departure: float | None, rotation: float | None,
                   stop_at_first: bool, exclude_final: bool = True) -> list[list[bool]]:  # fmt: skip
    """Which replayed states pass the tolerances (None: that check off); ``stop_at_first`` fails every state after
    a configuration's first failing one, and ``exclude_final`` its last state (as the ``paper`` criteria do)."""
    out = []
    for states in replay:
        alive, flags = True, []
        for s, state in enumerate(states):
            ok = departure is None or state.departure <= departure
            ok = ok and (rotation is None or state.rotation <= rotation)
            ok = ok and not (exclude_final and s == len(states) - 1)
            alive = alive and ok
            flags.append(alive if stop_at_first else ok)
        out.append(flags)
    return out


def replay_search(moves: Sequence[Move], replay: list[list[ReplayState]], feasible: list[list[bool]],
                  paper: set, usable: Sequence) -> dict:  # fmt: skip
    """The grid of :data:`DEPARTURE_GRID` against the authors' subset: the best tolerances of the replay alone, and
    of the replay on top of the filter's verdicts ``feasible`` (``[config][state]``, e.g. the ``paper`` criteria),
    each with its agreement (:func:`lgm_lite.bisk.calibration.agreement`); ties go to the loosest, last in order."""
    from lgm_lite.bisk.calibration import agreement

    names = list(DEPARTURE_GRID)
    best: dict[str, tuple] = {}
    for index, values in enumerate(itertools.product(*(DEPARTURE_GRID[n] for n in names))):
        passed = passing_states(replay, *values)
        for mode, also in (("alone", None), ("with_criteria", feasible)):
            kept = (m.key for m in moves
                    if all(passed[m.config][s] and (also is None or also[m.config][s]) for s in (m.start, m.finish)))
            result = agreement(kept, paper, usable)
            rank = (result["jaccard"], result["kept"], index)
            if mode not in best or rank > best[mode][0]:
                best[mode] = (rank, dict(zip(names, values)), result)
    return {"grid": {n: list(v) for n, v in DEPARTURE_GRID.items()},
            **{mode: {"best": b[1], "agreement": b[2]} for mode, b in best.items()}}  # fmt: skip


__all__ = [
    "DEPARTURE_GRID",
    "REPLAY_VERSION",
    "TURN_TOLERANCE",
    "ReplayState",
    "passing_states",
    "replay_cache_path",
    "replay_configuration",
    "replay_search",
    "replay_split",
]
