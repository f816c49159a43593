"""Building the block world's scene from a seed (paper §B.2, Fig. 5): the table, the Panda arm and the cubes.

:class:`BuildingMixin` is the part of :class:`~lgm_lite.world.scene.BlockWorld`
that makes a scene: :meth:`BuildingMixin.reset` draws the colours, positions and
yaws from the seed (so the same seed always gives the same scene), builds the
floor, the table, the arm and the blocks in a fresh simulation, and
:meth:`BuildingMixin.place_blocks` sets blocks at given poses (layouts from a data set).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from lgm_lite.world.camera import TopDownCamera
from lgm_lite.world.colors import COLOR_NAMES, COLORS, check_colors
from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace
from lgm_lite.world.primitives import TIME_STEP
from lgm_lite.world.robot import Panda
from lgm_lite.world.state import Block

BLOCK_MASS = 0.1
BLOCK_FRICTION = 0.8
TABLE_X = (-0.15, 0.80)
TABLE_Y = (-0.32, 0.32)
TABLE_THICKNESS = 0.04
TABLE_RGBA = (0.82, 0.80, 0.76, 1.0)
FLOOR_RGBA = (0.35, 0.35, 0.38, 1.0)
FLOOR_Z = -0.6
"""The floor under the table; a block below ``OFF_TABLE_Z`` has fallen off."""
OFF_TABLE_Z = -0.05

DEFAULT_BLOCKS = 4
EDGE_MARGIN = 0.06
"""Blocks start at least this far (centre to edge) inside the workspace."""
MIN_SEPARATION = 0.09
"""Starting centres lie at least this far apart: no overlap, and room for open fingers."""


@dataclass
class SceneSpec:
    """The seed and layout a scene was built from."""

    seed: int
    colors: list[str]
    positions: list[tuple[float, float]] = field(default_factory=list)
    yaws: list[float] = field(default_factory=list)


def _check_scene_args(seed: object, num_blocks: object, colors: Sequence[str] | None) -> None:
    """One-line errors for a bad seed, block count or colour list, before anything is built."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise WorldError(f"seed={seed!r}; expected a non-negative integer")
    if num_blocks is not None and (
        isinstance(num_blocks, (bool, np.bool_))
        or not isinstance(num_blocks, numbers.Integral)
        or not 1 <= num_blocks <= len(COLOR_NAMES)
    ):
        raise WorldError(f"num_blocks={num_blocks!r}; expected an integer from 1 to {len(COLOR_NAMES)}")
    if colors is not None:
        if isinstance(colors, str):  # a single name would be read letter by letter
            raise WorldError(f"colors={colors!r} is one string; expected a list of colour names, e.g. ['red', 'blue']")
        names = check_colors(colors)
        if not names:
            raise WorldError(f"colors=[] names no block; expected 1 to {len(COLOR_NAMES)} distinct colour names")
        if num_blocks is not None and num_blocks != len(names):
            raise WorldError(f"num_blocks={num_blocks} but {len(names)} colours were given; expected them to agree")


class BuildingMixin:
    """:class:`~lgm_lite.world.scene.BlockWorld`'s scene construction: reset from a seed, and blocks set at poses.

    It fills in the scene that the other parts act on (``spec``, ``floor_id``,
    ``table_id``, ``robot``, ``camera``, ``_blocks``, ``_body_to_block``) and
    resets the gripper's state; it calls :class:`~lgm_lite.world.primitives.PrimitivesMixin`'s
    ``_go_home``, ``_step`` and ``_release`` and :class:`~lgm_lite.world.state.StateMixin`'s ``_emit``.
    """

    client: int
    workspace: Workspace
    sim_steps: int
    spec: SceneSpec
    robot: Panda
    camera: TopDownCamera
    floor_id: int
    table_id: int
    _blocks: list[Block]
    _body_to_block: dict[int, int]
    _held: Block | None

    def reset(self, seed: int, num_blocks: int | None = None, colors: Sequence[str] | None = None) -> None:
        """Rebuild the scene from nothing for ``seed``, with ``num_blocks`` cubes or the given colours.

        ``num_blocks`` defaults to the number of ``colors``, or to the current scene's count.
        """
        _check_scene_args(seed, num_blocks, colors)
        if colors is not None:
            colors = check_colors(colors)
            num_blocks = len(colors)
        num_blocks = int(len(self.blocks) if num_blocks is None else num_blocks)
        seed = int(seed)
        rng = np.random.default_rng(seed)
        if colors is None:
            colors = [COLOR_NAMES[i] for i in rng.permutation(len(COLOR_NAMES))[:num_blocks]]
        positions = self._sample_positions(rng, num_blocks)
        yaws = [float(v) for v in rng.uniform(-math.pi / 4, math.pi / 4, size=num_blocks)]
        self.spec = SceneSpec(seed=seed, colors=list(colors), positions=positions, yaws=yaws)
        self._build()

    def _sample_positions(self, rng: np.random.Generator, count: int) -> list[tuple[float, float]]:
        ws = self.workspace
        chosen: list[tuple[float, float]] = []
        for _ in range(10_000):
            if len(chosen) == count:
                break
            x = rng.uniform(ws.x_min + EDGE_MARGIN, ws.x_max - EDGE_MARGIN)
            y = rng.uniform(ws.y_min + EDGE_MARGIN, ws.y_max - EDGE_MARGIN)
            if all(math.hypot(x - cx, y - cy) >= MIN_SEPARATION for cx, cy in chosen):
                chosen.append((float(x), float(y)))
        if len(chosen) < count:
            raise WorldError(f"could not place {count} blocks without overlap; expected at most 8")
        return chosen

    def _build(self) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setAdditionalSearchPath(Panda.data_path(), physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=TIME_STEP, numSolverIterations=60, physicsClientId=c)
        self.sim_steps = 0
        self._held: Block | None = None
        self._grip_constraint: int | None = None
        self._tcp_to_block: tuple | None = None
        self.floor_id = self._box([2.0, 2.0, 0.01], [0.3, 0.0, FLOOR_Z - 0.01], FLOOR_RGBA, mass=0)
        # the floor lies beyond the camera's far plane: keep the renderer from filling it at all
        p.changeVisualShape(self.floor_id, -1, rgbaColor=[0, 0, 0, 0], physicsClientId=c)
        tx, ty = TABLE_X, TABLE_Y
        ws = self.workspace
        self.table_id = self._box(
            [(tx[1] - tx[0]) / 2, (ty[1] - ty[0]) / 2, TABLE_THICKNESS / 2],
            [(tx[0] + tx[1]) / 2, (ty[0] + ty[1]) / 2, -TABLE_THICKNESS / 2],
            TABLE_RGBA,
            mass=0,
            visual_half_extents=[ws.size / 2, ws.size / 2, TABLE_THICKNESS / 2],
            visual_offset=[ws.center_x - (tx[0] + tx[1]) / 2, ws.center_y - (ty[0] + ty[1]) / 2, 0.0],
        )
        self.robot = Panda(c)
        half = BLOCK_SIZE / 2
        self._blocks = []
        for i, (color, (x, y), yaw) in enumerate(zip(self.spec.colors, self.spec.positions, self.spec.yaws)):
            body = self._box([half] * 3, [x, y, half], (*COLORS[color], 1), mass=BLOCK_MASS, yaw=yaw)
            self._blocks.append(Block(index=i, color=color, body_id=body))
        self.camera = TopDownCamera(self.workspace, c)
        self.use_scene_draw(self.spec.seed)
        self._frames = 0
        self._body_to_block = {b.body_id: b.index for b in self._blocks}
        self._go_home(0.0)
        self._step(24)

    def use_scene_draw(self, scene_seed: int) -> None:
        """See through the shifted camera's draws for scene ``scene_seed`` (its pose error and lighting,
        :meth:`~lgm_lite.world.domain.ShiftedDomain.scene`) without rebuilding the scene; nothing for the sim camera.
        A reset uses its own seed's; the calibration (``lgm_lite/world/calibration.py``) reads one target per draw."""
        domain = getattr(self, "domain", None)
        self._shift = None if domain is None else domain.scene(scene_seed, self.workspace)
        if domain is not None:  # the shifted camera's pose is off by this scene's error (lgm_lite/world/domain.py)
            self.camera.view = domain.view_matrix(self.workspace, self._shift)

    def _box(
        self,
        half_extents: Sequence[float],
        position: Sequence[float],
        rgba: Sequence[float],
        mass: float,
        yaw: float = 0.0,
        visual_half_extents: Sequence[float] | None = None,
        visual_offset: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> int:
        """A box body.

        TinyRenderer's cost grows with the screen area a triangle spans, even
        off the image, so the table is *drawn* only over the workspace (the
        camera sees nothing else of it) while it *collides* over its full size.
        """
        c = self.client
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents, physicsClientId=c)
        vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=visual_half_extents or half_extents,
            visualFramePosition=visual_offset,
            rgbaColor=rgba,
            physicsClientId=c,
        )
        body = p.createMultiBody(
            mass, col, vis, position, p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=c
        )
        p.changeDynamics(body, -1, lateralFriction=BLOCK_FRICTION, physicsClientId=c)
        return body

    def place_blocks(
        self,
        positions: Sequence[Sequence[float]],
        orientations: Sequence[Sequence[float]],
        names: Sequence[str] | None = None,
        rgba: Sequence[Sequence[float]] | None = None,
        size: float = BLOCK_SIZE,
    ) -> None:
        """Put blocks at given poses (centres in metres, quaternions ``(x, y, z, w)``), without stepping physics.

        With ``names`` (and their ``rgba`` colours), the scene's blocks are
        replaced by ``len(names)`` cubes of edge ``size``, block ``i`` named
        ``names[i]``; without, the existing blocks are moved, and come to rest.
        For layouts that come from a data set, such as the Bisk et al. states of
        §4.4; :meth:`snapshot` and :meth:`restore` cover only seeded scenes.
        """
        c = self.client
        if names is not None:
            if self._held is not None:
                self._release()
            rgba = list(rgba) if rgba is not None else [(*COLORS[COLOR_NAMES[0]], 1.0)] * len(names)
            if len(rgba) != len(names):
                raise WorldError(f"{len(rgba)} colours for {len(names)} blocks; expected one colour per block")
            for b in self._blocks:
                p.removeBody(b.body_id, physicsClientId=c)
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[size / 2] * 3, physicsClientId=c)
            self._blocks = []
            for i, (name, colour) in enumerate(zip(names, rgba)):
                vis = p.createVisualShape(
                    p.GEOM_BOX, halfExtents=[size / 2] * 3, rgbaColor=list(colour), physicsClientId=c
                )
                body = p.createMultiBody(BLOCK_MASS, shape, vis, [0, 0, -1.0 - i], physicsClientId=c)
                p.changeDynamics(body, -1, lateralFriction=BLOCK_FRICTION, physicsClientId=c)
                self._blocks.append(Block(index=i, color=str(name), body_id=body))
            self._body_to_block = {b.body_id: b.index for b in self._blocks}
        if len(positions) != len(self._blocks) or len(orientations) != len(self._blocks):
            raise WorldError(
                f"{len(positions)} positions and {len(orientations)} orientations for {len(self._blocks)} blocks; "
                "expected one pose per block"
            )
        for b, pos, orn in zip(self._blocks, positions, orientations):
            p.resetBasePositionAndOrientation(b.body_id, list(pos), list(orn), physicsClientId=c)
            p.resetBaseVelocity(b.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        self._emit()
