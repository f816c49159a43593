"""The simulated block world (paper §B.2, Fig. 5): a table, a Panda arm and coloured cubes.

:class:`BlockWorld` owns one PyBullet client in DIRECT mode. A scene is made
from a seed, so the same seed always gives the same blocks, colours, poses and,
because PyBullet is deterministic, the same outcome of the same actions. The
two action primitives of SPOT-Q (Hundt et al. 2020) are :meth:`BlockWorld.grasp`
and :meth:`BlockWorld.place`, each at a heightmap pixel and a gripper angle.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from lgm_lite.world.camera import Observation, TopDownCamera
from lgm_lite.world.colors import COLOR_NAMES, COLORS, check_colors
from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace, check_angle
from lgm_lite.world.robot import FINGER_JOINTS, FINGER_OPEN, HAND_LINK, HOME_TCP, Panda, tcp_orientation

TIME_STEP = 1.0 / 240.0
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

GRASP_DEPTH = 0.025
"""The TCP descends this far below the surface seen at the grasp pixel (mid-height of a cube)."""
MIN_TCP_HEIGHT = 0.018
"""Lowest TCP height, keeping the fingertips just off the table."""
LIFT = 0.10
"""How far the TCP rises, under physics, after closing or opening the fingers."""
APPROACH = 0.06
"""The simulated descent starts at least this far above where it ends."""
HAND_REACH = 0.13
"""Blocks whose centres lie this close to the gripper axis may touch the hand on the way down."""
FINGER_LENGTH = 0.06
"""How far the fingers reach below the TCP, with margin."""
APPROACH_SPEED = 0.5
"""Metres per second for simulated moves."""
CONTACT_STOP_FORCE = 30.0
"""Newtons: a descending gripper that pushes this hard on something stops, like a real arm's collision check."""
RELEASE_CLEARANCE = 0.006
"""On release each finger opens this much (m) beyond the block's face, not all the way."""
RELEASE_GAP = 0.004
"""A placed block is let go this high above the surface beneath it."""


@dataclass(frozen=True)
class Block:
    """One cube in the scene: its index in :attr:`BlockWorld.blocks`, its colour and PyBullet body."""

    index: int
    color: str
    body_id: int


@dataclass(frozen=True)
class BlockState:
    """Where a block is: centre position (m), orientation quaternion (x, y, z, w) and yaw (rad)."""

    color: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]

    @property
    def yaw(self) -> float:
        """Rotation about the vertical axis, folded into ``[-pi/4, pi/4)`` by the cube's symmetry."""
        return cube_yaw(self.orientation)


@dataclass
class ActionResult:
    """What one grasp or place did."""

    kind: str
    pixel: tuple[int, int]
    angle: float
    success: bool
    color: str | None
    """The colour grasped (or placed); None when a grasp closed on nothing."""
    detail: str = ""
    sim_steps: int = 0
    position: tuple[float, float, float] | None = None
    """For a place: where the block came to rest."""
    wall_seconds: float = field(default=0.0, compare=False)
    """Wall-clock time the action took, physics included (not part of equality)."""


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
        names = check_colors(colors)
        if num_blocks is not None and num_blocks != len(names):
            raise WorldError(f"num_blocks={num_blocks} but {len(names)} colours were given; expected them to agree")


def cube_yaw(orientation: Sequence[float]) -> float:
    """Yaw of a cube, folded into ``[-pi/4, pi/4)``: a quarter turn maps a cube onto itself.

    Uses whichever body axis lies closest to horizontal-x, so it is meaningful for an
    upright cube resting on any face.
    """
    rot = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    # the body axis that is most vertical is the "up" axis; either of the others gives the yaw
    up = int(np.argmax(np.abs(rot[2])))
    side = rot[:, (up + 1) % 3]
    yaw = math.atan2(side[1], side[0])
    return (yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4


def cube_bottom(position: Sequence[float], orientation: Sequence[float]) -> float:
    """Height of a cube's lowest corner (exact, unlike PyBullet's padded AABB)."""
    rot = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    return float(position[2] - BLOCK_SIZE / 2 * np.abs(rot[2]).sum())


def cube_tilt(orientation: Sequence[float]) -> float:
    """Angle (rad) between the vertical and the cube's most vertical body axis."""
    rot = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    return float(math.acos(min(1.0, float(np.max(np.abs(rot[2]))))))


PLACE_ANCHORS = ("gripper", "block")


def check_place_anchor(anchor: str) -> str:
    """``anchor`` if it names a place anchor, else a one-line WorldError."""
    if anchor not in PLACE_ANCHORS:
        raise WorldError(f"unknown place anchor {anchor!r}; expected one of {', '.join(PLACE_ANCHORS)}")
    return anchor


class BlockWorld:
    """A seeded PyBullet scene with a Panda arm, a table and up to eight 5 cm cubes.

    >>> world = BlockWorld(seed=3, num_blocks=4)
    >>> obs = world.observe()              # colour, heightmap and block ids
    >>> world.grasp((112, 100), 0.0)       # pixel (row, col), finger direction in radians
    """

    def __init__(
        self,
        seed: int = 0,
        num_blocks: int | None = None,
        colors: Sequence[str] | None = None,
        workspace: Workspace | None = None,
        place_anchor: str = "gripper",
    ) -> None:
        """A new scene; ``num_blocks`` defaults to the number of ``colors``, or 4.

        ``place_anchor`` says what :meth:`place` puts over its pixel: the
        ``"gripper"`` (its TCP; the held block lands wherever it sits in the hand)
        or the ``"block"`` (the TCP is shifted by the block's offset in the hand).
        """
        self.workspace = workspace or Workspace()
        _check_scene_args(seed, num_blocks, colors)
        self.place_anchor = check_place_anchor(place_anchor)
        self.client = p.connect(p.DIRECT)
        self._listeners: list[Callable[[BlockWorld], None]] = []
        self.sim_steps = 0
        if num_blocks is None and colors is None:
            num_blocks = DEFAULT_BLOCKS
        try:
            self.reset(seed, num_blocks, colors)
        except BaseException:
            self.close()
            raise

    # -- scene construction --------------------------------------------------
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

    @property
    def blocks(self) -> list[Block]:
        return getattr(self, "_blocks", [])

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
        self._body_to_block = {b.body_id: b.index for b in self._blocks}
        self._go_home(0.0)
        self._step(24)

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

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> BlockWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- state -----------------------------------------------------------------
    def block_states(self) -> list[BlockState]:
        """Pose of every block, in block-index order."""
        states = []
        for b in self._blocks:
            pos, orn = p.getBasePositionAndOrientation(b.body_id, physicsClientId=self.client)
            states.append(BlockState(b.color, tuple(pos), tuple(orn)))
        return states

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

    def step_physics(self, steps: int) -> int:
        """Step the simulation ``steps`` times (1/240 s each) with nothing commanded; returns the steps taken."""
        return self._step(int(steps))

    @property
    def held(self) -> Block | None:
        """The block in the gripper, if any."""
        return self._held

    @property
    def colors(self) -> list[str]:
        return [b.color for b in self._blocks]

    def block(self, color: str) -> Block:
        """The block of ``color``; a clear error lists the colours present otherwise."""
        for b in self._blocks:
            if b.color == color:
                return b
        raise WorldError(f"no {color!r} block in this scene; expected one of {', '.join(self.colors)}")

    def observe(self) -> Observation:
        """Render the top-down colour image, heightmap and block-id map (224 x 224, 2 mm/pixel)."""
        return self.camera.render(self._body_to_block)

    def block_pixel(self, color: str) -> tuple[int, int]:
        """The heightmap pixel under the centre of the block of ``color``."""
        x, y, _ = self.block_states()[self.block(color).index].position
        return self.workspace.world_to_pixel(x, y)

    def snapshot(self) -> dict:
        """The scene's state between actions, as plain JSON-able data (see :meth:`restore`)."""
        return {
            "seed": self.spec.seed,
            "colors": list(self.spec.colors),
            "poses": [[list(s.position), list(s.orientation)] for s in self.block_states()],
            "held": None if self._held is None else self._held.index,
            "grip": None if self._held is None else [list(v) for v in self._tcp_to_block],
            "gripper_angle": self._gripper_angle,
            "finger_opening": self.robot.finger_opening(),
        }

    def restore(self, snapshot: dict) -> None:
        """Rebuild the scene of :meth:`snapshot`: the same blocks, at the same poses, the same block held.

        Contact caches start afresh, so physics from here on need not match a run that was never saved.
        """
        self.reset(snapshot["seed"], colors=snapshot["colors"])
        for block, (pos, orn) in zip(self._blocks, snapshot["poses"]):
            p.resetBasePositionAndOrientation(block.body_id, pos, orn, physicsClientId=self.client)
        held = snapshot.get("held")
        if held is not None:
            block = self._blocks[held]
            angle = float(snapshot["gripper_angle"])
            self.robot.set_joints(self.robot.solve_ik(HOME_TCP, angle), fingers=snapshot["finger_opening"] / 2)
            self._gripper_angle = angle
            tcp_pos, tcp_orn = self.robot.tcp_pose()
            pos, orn = p.multiplyTransforms(tcp_pos, tcp_orn, *snapshot["grip"])
            p.resetBasePositionAndOrientation(block.body_id, pos, orn, physicsClientId=self.client)
            self._attach(block)
            self.robot.command_fingers(0.0, force=60.0)
        self._emit()

    # -- listeners (for visualisers and replays) ------------------------------
    def add_listener(self, callback: Callable[[BlockWorld], None]) -> None:
        """Call ``callback(world)`` at each motion keyframe (about 30 per simulated second)."""
        self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[BlockWorld], None]) -> None:
        self._listeners.remove(callback)

    def _emit(self) -> None:
        for callback in self._listeners:
            callback(self)

    # -- low-level motion ---------------------------------------------------------
    def _step(self, n: int, stop: Callable[[], bool] | None = None) -> int:
        """Step physics ``n`` times (or until ``stop()``); returns the steps taken."""
        for i in range(n):
            p.stepSimulation(physicsClientId=self.client)
            self.sim_steps += 1
            if self._listeners and self.sim_steps % 8 == 0:
                self._emit()
            if stop is not None and stop():
                return i + 1
        return n

    def _teleport(self, position: tuple[float, float, float], angle: float, fingers: float | None = None) -> None:
        """Kinematic free-space move of the gripper (and any held block) to ``position``."""
        q = self.robot.solve_ik(position, angle)
        self.robot.set_joints(q, fingers)
        if self._held is not None and self._tcp_to_block is not None:
            tcp_pos, tcp_orn = self.robot.tcp_pose()
            pos, orn = p.multiplyTransforms(tcp_pos, tcp_orn, *self._tcp_to_block)
            p.resetBasePositionAndOrientation(self._held.body_id, pos, orn, physicsClientId=self.client)
            p.resetBaseVelocity(self._held.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self._emit()

    def _go_home(self, angle: float) -> None:
        self._gripper_angle = angle
        self._teleport(HOME_TCP, angle)

    def _move_linear(
        self, target: tuple[float, float, float], angle: float, guard: bool = False
    ) -> tuple[int, bool]:
        """Simulated straight-line move of the TCP to ``target``; returns (steps, stopped_on_contact).

        IK is solved at waypoints 1 cm apart and the joint targets are
        interpolated between them, so the position controllers track a straight
        line at :data:`APPROACH_SPEED`. With ``guard``, a contact force on the
        gripper or the held block above :data:`CONTACT_STOP_FORCE` stops the move.
        """
        start_pos, _ = self.robot.tcp_pose()
        goal = np.asarray(target, dtype=float)
        distance = float(np.linalg.norm(goal - start_pos))
        n_way = max(1, int(math.ceil(distance / 0.01)))
        path = [self.robot.joints()]
        for k in range(1, n_way + 1):
            point = start_pos + (goal - start_pos) * (k / n_way)
            path.append(self.robot.solve_ik(tuple(point), angle, seed=path[-1], iterations=2))
        steps = max(4, int(math.ceil(distance / APPROACH_SPEED / TIME_STEP)))
        taken, stopped = 0, False
        for k in range(1, steps + 1):
            u = k / steps * n_way
            i = min(int(u), n_way - 1)
            a, b = path[i], path[i + 1]
            q = [qa + (qb - qa) * (u - i) for qa, qb in zip(a, b)]
            self.robot.hold_position(q)
            taken += self._step(1)
            if guard and self._gripper_contact_force() > CONTACT_STOP_FORCE:
                self.robot.hold_position(self.robot.joints())
                stopped = True
                break
        taken += self._step(6)
        return taken, stopped

    def _gripper_contact_force(self) -> float:
        """Total normal force on the hand, the fingers and the held block from anything else."""
        held = self._held.body_id if self._held is not None else None
        force = 0.0
        for c in p.getContactPoints(bodyA=self.robot.body_id, physicsClientId=self.client):
            if c[3] >= HAND_LINK and c[2] != held:
                force += c[9]
        if held is not None:
            for c in p.getContactPoints(bodyA=held, physicsClientId=self.client):
                if c[2] != self.robot.body_id:
                    force += c[9]
        return force

    def _settle(self, max_steps: int = 240) -> int:
        """Let the blocks come to rest (they may tumble, topple or fall off the table)."""

        def still() -> bool:
            if self.sim_steps % 6:
                return False
            for b in self._blocks:
                if self._held is not None and b.body_id == self._held.body_id:
                    continue
                lin, ang = p.getBaseVelocity(b.body_id, physicsClientId=self.client)
                if max(map(abs, lin)) > 0.005 or max(map(abs, ang)) > 0.05:
                    return False
            return True

        return self._step(max_steps, stop=still)

    def _surface_height(self, x: float, y: float, half_width: float, yaw: float = 0.0) -> float:
        """Highest table or block surface under a square patch around ``(x, y)``, by ray casting."""
        offsets = np.linspace(-half_width, half_width, 5) if half_width > 0 else np.zeros(1)
        cos, sin = math.cos(yaw), math.sin(yaw)
        starts, ends = [], []
        for u in offsets:
            for v in offsets:
                px, py = x + cos * u - sin * v, y + sin * u + cos * v
                starts.append([px, py, 0.8])
                ends.append([px, py, -0.02])
        hits = p.rayTestBatch(starts, ends, physicsClientId=self.client)
        skip = {self.robot.body_id}
        if self._held is not None:
            skip.add(self._held.body_id)
        heights = [h[3][2] for h in hits if h[0] >= 0 and h[0] not in skip]
        return max(heights, default=0.0)

    def _approach_height(self, x: float, y: float, floor: float) -> float:
        """A TCP height above ``(x, y)`` from which the gripper can come straight down.

        It clears every block within reach of the hand (and the held block's
        own height) and is at least ``APPROACH`` above ``floor``, the TCP height
        where the descent ends.
        """
        held = self._held.body_id if self._held is not None else None
        tops = [
            s.position[2] + BLOCK_SIZE / 2
            for b, s in zip(self._blocks, self.block_states())
            if b.body_id != held and math.hypot(s.position[0] - x, s.position[1] - y) < HAND_REACH
        ]
        carried = BLOCK_SIZE if held is not None else 0.0
        clear = max(tops, default=0.0) + FINGER_LENGTH + carried + 0.01
        return max(clear, floor + APPROACH)

    # -- the two action primitives ------------------------------------------------
    def grasp(self, pixel: tuple[int, int], angle: float) -> ActionResult:
        """Grasp at heightmap ``pixel`` (row, col) with the fingers closing along ``angle`` (radians).

        The gripper comes down over the pixel to mid-height of whatever is
        there, closes under physics, and succeeds only if both fingers are in
        contact with the same block and have not closed completely. A fixed
        constraint then holds that block until :meth:`place`.
        """
        row, col = self.workspace.check_pixel(pixel)
        angle = check_angle(angle)
        if self._held is not None:
            raise WorldError(f"grasp called while holding the {self._held.color} block; expected a place first")
        start, clock = self.sim_steps, time.perf_counter()
        x, y = self.workspace.pixel_to_world(row, col)
        top = self._surface_height(x, y, 0.0)
        z = max(top - GRASP_DEPTH, MIN_TCP_HEIGHT)
        self._teleport((x, y, self._approach_height(x, y, z)), angle, fingers=FINGER_OPEN)
        self._move_linear((x, y, z), angle, guard=True)
        block = self._close_fingers()
        if block is not None:
            self._attach(block)
        self._move_linear((x, y, z + LIFT), angle)
        if block is not None and not self._still_holding(block):
            self._release()
            block = None
        if block is None:
            self.robot.command_fingers(FINGER_OPEN, force=40.0)
            self._step(10)
        self._go_home(angle)
        self._settle()
        self._emit()
        detail = "fingers closed on a block" if block else "fingers closed on nothing"
        return ActionResult(
            "grasp",
            (row, col),
            angle,
            block is not None,
            block.color if block else None,
            detail,
            self.sim_steps - start,
            wall_seconds=time.perf_counter() - clock,
        )

    def place(self, pixel: tuple[int, int], angle: float, anchor: str | None = None) -> ActionResult:
        """Place the held block on heightmap ``pixel`` (row, col), the fingers along ``angle``.

        ``anchor`` (default: the world's ``place_anchor``) is what goes over the
        pixel: the ``"gripper"``'s TCP, so the block lands off the pixel by its
        offset in the hand, or the ``"block"``'s centre. The block is lowered onto
        the highest surface under its footprint and let go there; physics then
        decides where it comes to rest. Success means it rests upright within
        half a block of the target, on the table or a block.
        """
        row, col = self.workspace.check_pixel(pixel)
        angle = check_angle(angle)
        anchor = self.place_anchor if anchor is None else check_place_anchor(anchor)
        if self._held is None:
            raise WorldError("place called while nothing is held; expected a successful grasp first")
        start, clock = self.sim_steps, time.perf_counter()
        block = self._held
        x, y = self.workspace.pixel_to_world(row, col)
        support = self._surface_height(x, y, BLOCK_SIZE / 2 * 0.9, yaw=angle)
        tcp_above_bottom = self._tcp_above_block_bottom()
        z = support + RELEASE_GAP + tcp_above_bottom
        dx, dy = self._held_offset(angle) if anchor == "block" else (0.0, 0.0)
        tx, ty = x - dx, y - dy
        self._teleport((tx, ty, self._approach_height(tx, ty, z)), angle)
        self._move_linear((tx, ty, z), angle, guard=True)
        self._release()
        self._step(12)
        self._move_linear((tx, ty, float(self.robot.tcp_pose()[0][2]) + LIFT), angle)
        self.robot.command_fingers(FINGER_OPEN, force=40.0)
        self._go_home(angle)
        self._settle()
        self._emit()
        state = self.block_states()[block.index]
        bx, by, bz = state.position
        on_target = math.hypot(bx - x, by - y) <= BLOCK_SIZE / 2
        upright = cube_tilt(state.orientation) < math.radians(10)
        success = on_target and upright and bz > 0
        detail = "block rests at the target" if success else "block did not come to rest at the target"
        return ActionResult(
            "place",
            (row, col),
            angle,
            success,
            block.color,
            detail,
            self.sim_steps - start,
            tuple(state.position),
            wall_seconds=time.perf_counter() - clock,
        )

    # -- gripper -----------------------------------------------------------------
    def _close_fingers(self) -> Block | None:
        """Close the fingers under physics; the block both pads touch, if the closure is real."""
        self.robot.command_fingers(0.0, force=60.0)
        self._step(60)
        if self.robot.finger_opening() < 0.01:
            return None
        touched = []
        for finger in FINGER_JOINTS:
            bodies = {
                c[2]
                for c in p.getContactPoints(bodyA=self.robot.body_id, linkIndexA=finger, physicsClientId=self.client)
            }
            touched.append(bodies)
        common = touched[0] & touched[1]
        for b in self._blocks:
            if b.body_id in common:
                return b
        return None

    def _attach(self, block: Block) -> None:
        tcp_pos, tcp_orn = self.robot.tcp_pose()
        pos, orn = p.getBasePositionAndOrientation(block.body_id, physicsClientId=self.client)
        inv_pos, inv_orn = p.invertTransform(tcp_pos, tcp_orn)
        self._tcp_to_block = p.multiplyTransforms(inv_pos, inv_orn, pos, orn)
        # constraint frames are relative to the link's centre of mass, not its URDF frame
        hand_pos, hand_orn = p.getLinkState(self.robot.body_id, HAND_LINK, physicsClientId=self.client)[0:2]
        inv_hand = p.invertTransform(hand_pos, hand_orn)
        rel_pos, rel_orn = p.multiplyTransforms(*inv_hand, pos, orn)
        self._grip_constraint = p.createConstraint(
            self.robot.body_id,
            HAND_LINK,
            block.body_id,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            rel_pos,
            [0, 0, 0],
            rel_orn,
            physicsClientId=self.client,
        )
        p.changeConstraint(self._grip_constraint, maxForce=200.0, physicsClientId=self.client)
        self._held = block

    def _still_holding(self, block: Block) -> bool:
        tcp_pos, _ = self.robot.tcp_pose()
        pos, _ = p.getBasePositionAndOrientation(block.body_id, physicsClientId=self.client)
        return float(np.linalg.norm(np.asarray(pos) - tcp_pos)) < BLOCK_SIZE

    def _release(self) -> None:
        """Let go of the held block, opening the fingers only a little wider than the block.

        A full opening (8 cm) would swing the pads into a neighbour standing
        next to the block, so a release never knocks over a row being built.
        The fingers open fully once the gripper is back in free space.
        """
        if self._grip_constraint is not None:
            p.removeConstraint(self._grip_constraint, physicsClientId=self.client)
        self._grip_constraint = None
        self._held = None
        self._tcp_to_block = None
        release = min(FINGER_OPEN, self.robot.finger_opening() / 2 + RELEASE_CLEARANCE)
        self.robot.command_fingers(release, force=40.0)

    def _held_offset(self, angle: float) -> tuple[float, float]:
        """Where the held block's centre sits (x, y, metres) from the TCP once the fingers point along ``angle``."""
        if self._tcp_to_block is None:
            return 0.0, 0.0
        rot = np.array(p.getMatrixFromQuaternion(tcp_orientation(angle))).reshape(3, 3)
        offset = rot @ np.asarray(self._tcp_to_block[0])
        return float(offset[0]), float(offset[1])

    def _tcp_above_block_bottom(self) -> float:
        """Height of the TCP above the held block's lowest point."""
        tcp_pos, _ = self.robot.tcp_pose()
        pos, orn = p.getBasePositionAndOrientation(self._held.body_id, physicsClientId=self.client)
        return float(tcp_pos[2] - cube_bottom(pos, orn))
