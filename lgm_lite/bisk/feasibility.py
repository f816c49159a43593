"""The physical-feasibility filter of the Bisk et al. data (§4.4, App. C.2).

"Physics in the environment were turned off while the structures were being
constructed and annotated, resulting in some physically infeasible
structures" (§4.4); the paper removes the moves whose states could not stand,
"typically due to unstable structures toppling or blocks being placed in
overlapping areas" (App. C.2). Here every state of a configuration is put into
the PyBullet world (:mod:`~lgm_lite.bisk.port`) and checked in steps:

1. **Interpenetration**, before any physics: the deepest overlap between two
   blocks, or between a block and the table, must not exceed a fraction of a
   block side (:attr:`Criteria.penetration`).
2. **Stability**, after :data:`SETTLE_STEPS` steps of physics (1 s): no block
   may turn by more than :attr:`Criteria.topple_degrees` (it *topples*), sink
   by more than :attr:`Criteria.drift` of a side (it *falls*: it floated or
   lost its support) or move sideways by more than that (it *drifts*); and,
   where the criteria say so, the blocks together may not move by more than
   :attr:`Criteria.settle_motion` sides (the structure is *unsettled*).
3. **Structure**, where the criteria say so: no more than
   :attr:`Criteria.stacked_limit` blocks may rest on other blocks (*stacked*;
   :attr:`Criteria.stacked_limit_top` in the configurations whose heights are
   given as block tops, nearly all ``clean.*`` ones, where it is set), and a
   configuration's final state is left out (*final*).
4. **Statics**, where the criteria say so, from the annotated poses alone
   (:mod:`lgm_lite.bisk.support`): the load each stacked block carries must
   stand at least :attr:`Criteria.support_margin` of a side inside its support
   polygon (else it *overhangs*).

A move is feasible when the states before and after it both are. The first
failing check names the state's reason (:data:`REASONS`). Each configuration
is simulated in a world of its own, and every state of it with freshly made
blocks, so a verdict depends only on its configuration, not on which others
were checked before (the quick run level checks a few).

**Calibrations** (:data:`CALIBRATIONS`). ``lgm`` is the filter as first built,
its tolerances fixed from the paper's words before any comparison; it removes
far fewer moves than the paper does. ``paper`` has criteria and tolerances
fitted on the *train* split only, against the authors' own train subset
(:mod:`lgm_lite.bisk.calibration`); dev and test were not looked at.
``paper-convention`` is ``paper`` with a stack limit of its own for each of the
data's two height conventions, fitted the same way, and ``paper-support``
(:data:`DEFAULT_CALIBRATION`) is ``paper-convention`` with the static support
check as well. Each calibration's verdicts are cached apart.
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
from lgm_lite.bisk.subsets import DEFAULT_FEASIBLE_SET
from lgm_lite.bisk.support import NOT_STACKED, support_figures
from lgm_lite.provenance import cache_dir

PENETRATION_TOLERANCE = 0.10
"""``lgm``: largest overlap allowed between two blocks, or a block and the table, as a fraction of a side (2.8 mm)."""
DRIFT_TOLERANCE = 0.25
"""Every calibration: largest movement of a block's centre while settling, as a fraction of a side (7 mm), down or
sideways (``paper`` keeps it as set for ``lgm``: it is not part of the calibration's search)."""
TOPPLE_DEGREES = 20.0
"""``lgm``: largest rotation of a block while settling."""
SETTLE_STEPS = 240
"""Physics steps (1/240 s each) a state gets to show that it stands (every calibration)."""

PAPER_PENETRATION = 0.25
"""``paper``: largest overlap allowed, as a fraction of a side (7 mm): "blocks being placed in overlapping areas"
(App. C.2) means a block a quarter of a side or more inside another. Fitted on train: every value of the grid from
0.15 up gives the same agreement with the authors' subset, and the search takes the loosest of equals."""
PAPER_TOPPLE_DEGREES = 3.0
"""``paper``: largest rotation of any block while settling (degrees). A block that tips by more than 3° has started
to topple: it is no longer face down on its support. Fitted on train (:data:`lgm_lite.bisk.calibration.GRID`)."""
PAPER_SETTLE_MOTION = 1.0
"""``paper``: largest summed movement of all blocks while settling, in block sides (centre displacement, sideways plus
vertical, added over the blocks). A structure whose blocks together shift by a block side did not stand as drawn,
even when no single block moved far. Fitted on train."""
PAPER_STACKED_LIMIT = 2
"""``paper``: most blocks that may rest on other blocks (centre more than one side above the table). The authors'
subset drops states with taller or wider stacked structures far more often than their physics alone would say
here: in their simulator the unstable structures of App. C.2 begin at three stacked blocks. Fitted on train."""
PAPER_EXCLUDE_FINAL = True
"""``paper``: a configuration's final state (its finished shape) is left out. Not physics: the authors' train subset
keeps no move into the last state of any of the 70 train configurations, flat ones included, so the calibration
copies that (train only; the cause in their pipeline is not stated in the paper)."""

PAPER_CONVENTION_STACKED_LIMIT = 4
"""``paper-convention``: most blocks that may rest on others in a configuration whose heights are given as block
*centres* (most ``Ang.*`` ones and the ``Bottom.*`` family, :func:`lgm_lite.bisk.port.ground_level`). Fitted on train
together with :data:`PAPER_CONVENTION_STACKED_LIMIT_TOP`: the authors' subset keeps these configurations' moves
up to about four stacked blocks, twice as many as in the others."""
PAPER_CONVENTION_STACKED_LIMIT_TOP = 2
"""``paper-convention``: most blocks that may rest on others in a configuration whose heights are given as block
*tops* (nearly all ``clean.*`` ones and a few others), the same as ``paper``'s single limit. A reading, not a
finding: a simulator that took these heights for centres, without the half-side correction of
:mod:`lgm_lite.bisk.port`, starts every such state half a side in the air, and a structure that drops onto the table
comes apart sooner than one set down."""

PAPER_SUPPORT_MARGIN = 0.05
"""``paper-support``: how far inside its support polygon (in sides, 1.4 mm) the load of every block resting on others
must stand (:func:`lgm_lite.bisk.support.support_figures`). A load within a twentieth of a side of its support's edge
is a structure about to tip: statically it stands, but barely, and the authors drop such states. Fitted on train with
the rest of :data:`lgm_lite.bisk.calibration.GRID`: 0.05, 0.1 and 0.15 tie and the search takes the loosest of
equals; 0 (the load stands at all) gives the same train agreement as no check, since the settling checks already
catch the states whose load stands outside its support."""

REASONS = ("feasible", "interpenetrates", "topples", "falls", "drifts", "unsettled", "overhangs", "stacked", "final")
FEASIBILITY_VERSION = 5
"""Bumped whenever the filter changes; part of the cache's key, with the calibration and its criteria."""


@dataclass(frozen=True)
class Criteria:
    """One calibration of the filter: its checks and tolerances (lengths in block sides, angles in degrees).

    ``settle_motion``, ``stacked_limit`` and ``support_margin`` are off when None; ``stacked_limit_top``, when set,
    replaces ``stacked_limit`` in the configurations whose heights are given as block tops (None: the same limit for
    every configuration); ``exclude_final`` leaves out a configuration's final state (:data:`PAPER_EXCLUDE_FINAL`).
    """

    name: str
    penetration: float
    drift: float
    topple_degrees: float
    settle_motion: float | None = None
    stacked_limit: int | None = None
    exclude_final: bool = False
    settle_steps: int = SETTLE_STEPS
    stacked_limit_top: int | None = None
    support_margin: float | None = None

    def stack_limit(self, top_convention: bool) -> float:
        """The stack limit of a state (``inf`` when off), by its configuration's height convention."""
        limit = self.stacked_limit_top if top_convention and self.stacked_limit_top is not None else self.stacked_limit
        return math.inf if limit is None else limit


CALIBRATIONS: dict[str, Criteria] = {
    "lgm": Criteria("lgm", PENETRATION_TOLERANCE, DRIFT_TOLERANCE, TOPPLE_DEGREES),
    "paper": Criteria("paper", PAPER_PENETRATION, DRIFT_TOLERANCE, PAPER_TOPPLE_DEGREES, PAPER_SETTLE_MOTION,
                      PAPER_STACKED_LIMIT, PAPER_EXCLUDE_FINAL),  # fmt: skip
    "paper-convention": Criteria("paper-convention", PAPER_PENETRATION, DRIFT_TOLERANCE, PAPER_TOPPLE_DEGREES,
                                 PAPER_SETTLE_MOTION, PAPER_CONVENTION_STACKED_LIMIT, PAPER_EXCLUDE_FINAL,
                                 stacked_limit_top=PAPER_CONVENTION_STACKED_LIMIT_TOP),  # fmt: skip
    "paper-support": Criteria("paper-support", PAPER_PENETRATION, DRIFT_TOLERANCE, PAPER_TOPPLE_DEGREES,
                              PAPER_SETTLE_MOTION, PAPER_CONVENTION_STACKED_LIMIT, PAPER_EXCLUDE_FINAL,
                              stacked_limit_top=PAPER_CONVENTION_STACKED_LIMIT_TOP,
                              support_margin=PAPER_SUPPORT_MARGIN),  # fmt: skip
}
"""``lgm``: the tolerances fixed before any comparison; ``paper``: calibrated on train against the authors' subset;
``paper-convention``: ``paper`` with one stack limit for each height convention, calibrated the same way;
``paper-support``: ``paper-convention`` with the static support check (:data:`PAPER_SUPPORT_MARGIN`)."""
DEFAULT_CALIBRATION = DEFAULT_FEASIBLE_SET
"""The calibration every use of the filter gets unless told otherwise (``--feasible``, Table 6, ``load_bisk``):
``paper-support`` (:data:`lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`, which says why)."""


def criteria(calibration: str | Criteria = DEFAULT_CALIBRATION) -> Criteria:
    """The :class:`Criteria` of a calibration by name; a one-line ``ValueError`` for an unknown one."""
    if isinstance(calibration, Criteria):
        return calibration
    if calibration not in CALIBRATIONS:
        raise ValueError(f"calibration {calibration!r} is unknown; expected one of {', '.join(CALIBRATIONS)}")
    return CALIBRATIONS[calibration]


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
    motion: float = 0.0
    """The blocks' summed movement while settling (sideways plus vertical), in sides."""
    stacked: int = 0
    """How many blocks rest on others as given (centre more than one side above the table)."""
    top_convention: bool = False
    """Whether the state's configuration gives heights as block tops (:func:`lgm_lite.bisk.port.ground_level`)."""
    support: float = NOT_STACKED
    """The support margin of the state as annotated (:func:`lgm_lite.bisk.support.support_figures`), in sides: how
    far inside its support polygon the worst-placed stacked load stands (negative: outside; 0.5 when nothing is
    stacked or every load stands centred on a whole face)."""
    contacts: int = 0
    """How many block-on-block supports the state has as annotated (a block on two others counts two)."""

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


STACK_HEIGHT = 1.0
"""A block *rests on others* when its centre is more than this many sides above the table (a block on the table has
its centre half a side up): the count of :attr:`Criteria.stacked_limit`."""


def stacked_blocks(positions: np.ndarray, side: float = PORT_BLOCK_SIZE) -> int:
    """How many blocks of a state rest on other blocks (centre above :data:`STACK_HEIGHT` sides; world z up)."""
    return int(np.sum(np.asarray(positions, float).reshape(-1, 3)[:, 2] > STACK_HEIGHT * side))


def state_figures(world, positions: np.ndarray, orientations: np.ndarray, names: Sequence[str],
                  steps: int = SETTLE_STEPS) -> tuple[dict, dict]:  # fmt: skip
    """Put a state into ``world`` (fresh blocks), measure it, let it settle; its figures and each figure's block.

    The figures (:class:`StateVerdict`'s fields, in sides and degrees) depend on the physics only, not on any
    tolerance, so one simulation serves every calibration with the same ``steps``.
    """
    from lgm_lite.bisk.port import block_rgba

    world.place_blocks(positions, orientations, list(names), block_rgba(len(names)), PORT_BLOCK_SIZE)
    side = PORT_BLOCK_SIZE
    support, contacts = support_figures(positions, orientations, side)
    depth, culprit = deepest_overlap(world)
    world.step_physics(steps)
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
        "motion": round(float(np.sum(sideways + np.abs(moved[:, 2]) / side)), 4),
        "stacked": stacked_blocks(positions, side),
        "support": support,
        "contacts": contacts,
    }

    def worst(values: np.ndarray) -> int:
        return int(np.argmax(values)) if len(values) else -1

    blocks = {"penetration": culprit, "rotation": worst(rotation), "drop": worst(drop), "drift": worst(sideways),
              "motion": worst(sideways + np.abs(moved[:, 2]) / side), "stacked": -1, "support": -1}  # fmt: skip
    return figures, blocks


def judge(figures: dict, blocks: dict, rules: Criteria, final: bool = False) -> StateVerdict:
    """The verdict of a state's figures under ``rules``: the first check that fails names the reason."""
    motion_limit = math.inf if rules.settle_motion is None else rules.settle_motion
    support_limit = -math.inf if rules.support_margin is None else rules.support_margin
    stacked_limit = rules.stack_limit(bool(figures.get("top_convention", False)))
    checks = (
        ("interpenetrates", figures["penetration"] > rules.penetration, "penetration"),
        ("topples", figures["rotation"] > rules.topple_degrees, "rotation"),
        ("falls", figures["drop"] > rules.drift, "drop"),
        ("drifts", figures["drift"] > rules.drift, "drift"),
        ("unsettled", figures.get("motion", 0.0) > motion_limit, "motion"),
        ("overhangs", figures.get("support", NOT_STACKED) < support_limit, "support"),
        ("stacked", figures.get("stacked", 0) > stacked_limit, "stacked"),
        ("final", final and rules.exclude_final, "stacked"),
    )
    for reason, failed, figure in checks:
        if failed:
            return StateVerdict(reason=reason, block=blocks.get(figure, -1) if reason != "final" else -1, **figures)
    return StateVerdict(reason="feasible", block=-1, **figures)


def check_state(world, positions: np.ndarray, orientations: np.ndarray, names: Sequence[str],
                calibration: str | Criteria = DEFAULT_CALIBRATION, final: bool = False,
                top_convention: bool = False) -> StateVerdict:  # fmt: skip
    """The verdict for one state, given its poses in ``world`` (fresh blocks are made for it); ``final`` when it
    is its configuration's last state, ``top_convention`` when its configuration gives heights as block tops."""
    rules = criteria(calibration)
    figures, blocks = state_figures(world, positions, orientations, names, rules.settle_steps)
    return judge({**figures, "top_convention": top_convention}, blocks, rules, final)


def check_configuration(config: Configuration, calibration: str | Criteria = DEFAULT_CALIBRATION) -> list[StateVerdict]:
    """The verdict for every state of one configuration, in a world of its own."""
    from lgm_lite.bisk.port import ground_level, state_poses
    from lgm_lite.world.scene import BlockWorld

    top = ground_level(config) > 0
    with BlockWorld(seed=0, num_blocks=1) as world:
        load_configuration(world, config)
        names = [b.color for b in world.blocks]
        verdicts = []
        last = len(config.states) - 1
        for s in range(len(config.states)):
            poses = state_poses(config, s, world.workspace)
            verdicts.append(check_state(world, poses.positions, poses.orientations, names, calibration, s == last, top))
    return verdicts


def simulate_state(config: Configuration, state: int, calibration: str | Criteria = DEFAULT_CALIBRATION):
    """One state rendered as annotated and again after the filter's physics: ``(verdict, given, settled)``.

    For pictures; it runs in a world of its own, so a borderline verdict may
    differ from the one :func:`check_configuration` gives in sequence.
    """
    from lgm_lite.bisk.port import block_rgba, ground_level, state_poses
    from lgm_lite.world.scene import BlockWorld

    with BlockWorld(seed=0, num_blocks=1) as world:
        poses = state_poses(config, state, world.workspace)
        names = [f"block{i}" for i in range(config.num_blocks)]
        world.place_blocks(poses.positions, poses.orientations, names, block_rgba(len(names)), PORT_BLOCK_SIZE)
        given = world.observe()
        final = state == len(config.states) - 1
        verdict = check_state(world, poses.positions, poses.orientations, names, calibration, final,
                              ground_level(config) > 0)
        return verdict, given, world.observe()


def tolerances(calibration: str | Criteria = DEFAULT_CALIBRATION) -> dict:
    """A calibration's constants, as recorded in its cache and results."""
    rules = criteria(calibration)
    return {
        "calibration": rules.name,
        "penetration_tolerance_sides": rules.penetration,
        "drift_tolerance_sides": rules.drift,
        "topple_degrees": rules.topple_degrees,
        "settle_motion_sides": rules.settle_motion,
        "stacked_limit": rules.stacked_limit,
        "stacked_limit_top_convention": rules.stacked_limit_top,
        "support_margin_sides": rules.support_margin,
        "exclude_final_state": rules.exclude_final,
        "settle_steps": rules.settle_steps,
        "block_size_m": PORT_BLOCK_SIZE,
        "version": FEASIBILITY_VERSION,
    }


def verdict_cache_path(split: str, configs: Sequence[Configuration],
                       calibration: str | Criteria = DEFAULT_CALIBRATION) -> Path:  # fmt: skip
    """``<cache>/bisk/feasibility/{split}_{data digest}_{calibration}_{criteria digest}.json``: one file per
    calibration, so that the verdicts of two calibrations never mix."""
    settings = tolerances(calibration)
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:8]
    name = f"{split}_{data_digest(configs)}_{settings['calibration']}_{key}.json"
    return cache_dir() / "bisk" / "feasibility" / name


def state_verdicts(
    split: str,
    configs: Sequence[Configuration],
    progress: bool = True,
    use_cache: bool = True,
    calibration: str | Criteria = DEFAULT_CALIBRATION,
) -> list[list[StateVerdict]]:
    """The verdict of every state of every configuration (``[config][state]``), from the calibration's cache or
    simulated once."""
    from tqdm.auto import tqdm

    from lgm_lite.provenance import atomic_write_text

    rules = criteria(calibration)
    path = verdict_cache_path(split, configs, rules)
    if use_cache and path.is_file():
        stored = json.loads(path.read_text())
        return [[StateVerdict(**v) for v in states] for states in stored["verdicts"]]
    bar = tqdm(configs, desc=f"filter {split} ({rules.name})", unit="config", disable=not progress, file=sys.stderr)
    verdicts = [check_configuration(config, rules) for config in bar]
    if use_cache:
        stored = [[asdict(v) for v in s] for s in verdicts]
        payload = {"split": split, "tolerances": tolerances(rules), "verdicts": stored}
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
    calibration: str = DEFAULT_CALIBRATION

    @property
    def kept(self) -> list[Move]:
        return [v.move for v in self.judged if v.feasible]

    def summary(self) -> dict:
        """Kept and total usable moves and utterances, the reasons, and the App. C.1 counts."""
        kept = self.kept
        return {
            "calibration": self.calibration,
            "kept": len(kept),
            "total": len(self.judged),
            "kept_utterances": sum(len(m.instructions) for m in kept),
            "total_utterances": sum(len(v.move.instructions) for v in self.judged),
            "removed_fraction": round(1 - len(kept) / max(len(self.judged), 1), 4),
            "reasons": reason_counts(self.judged),
            "moves": self.counts.summary(),
        }


def filter_split(split: str, configs: Sequence[Configuration], progress: bool = True,
                 calibration: str | Criteria = DEFAULT_CALIBRATION) -> SplitFilter:  # fmt: skip
    """Judge every usable move of a split (states simulated once per configuration and calibration, then cached)."""
    from lgm_lite.bisk.examples import usable_moves

    rules = criteria(calibration)
    moves, counts = usable_moves(configs)
    verdicts = state_verdicts(split, configs, progress=progress, calibration=rules)
    return SplitFilter(split, list(configs), counts, move_verdicts(moves, verdicts), rules.name)


__all__ = [
    "CALIBRATIONS",
    "DEFAULT_CALIBRATION",
    "DRIFT_TOLERANCE",
    "PAPER_CONVENTION_STACKED_LIMIT",
    "PAPER_CONVENTION_STACKED_LIMIT_TOP",
    "PAPER_EXCLUDE_FINAL",
    "PAPER_PENETRATION",
    "PAPER_SETTLE_MOTION",
    "PAPER_STACKED_LIMIT",
    "PAPER_SUPPORT_MARGIN",
    "PAPER_TOPPLE_DEGREES",
    "PENETRATION_TOLERANCE",
    "REASONS",
    "SETTLE_STEPS",
    "TOPPLE_DEGREES",
    "Criteria",
    "MoveVerdict",
    "StateVerdict",
    "check_configuration",
    "check_state",
    "criteria",
    "judge",
    "simulate_state",
    "stacked_blocks",
    "state_figures",
    "move_verdicts",
    "reason_counts",
    "SplitFilter",
    "filter_split",
    "state_verdicts",
    "tolerances",
]
