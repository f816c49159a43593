"""The two action primitives of SPOT-Q (Hundt et al. 2020) in the block world (paper §B.2): grasp and place.

:class:`PrimitivesMixin` is the part of :class:`~lgm_lite.world.scene.BlockWorld`
that moves the arm: :meth:`PrimitivesMixin.grasp` and :meth:`PrimitivesMixin.place`,
each at a heightmap pixel and a gripper angle, and the motion they are made of
(kinematic free-space moves, simulated straight-line moves with a contact guard,
closing and opening the fingers, holding a block with a fixed constraint,
letting the blocks settle). The motion constants below tune them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace, check_angle
from lgm_lite.world.robot import FINGER_JOINTS, FINGER_OPEN, HAND_LINK, HOME_TCP, Panda, tcp_orientation
from lgm_lite.world.state import Block, cube_bottom, cube_tilt

if TYPE_CHECKING:
    from lgm_lite.world.scene import BlockWorld

TIME_STEP = 1.0 / 240.0
"""Seconds per physics step (PyBullet's fixed time step, 240 Hz)."""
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


PLACE_ANCHORS = ("gripper", "block")


def check_place_anchor(anchor: str) -> str:
    """``anchor`` if it names a place anchor, else a one-line WorldError."""
    if anchor not in PLACE_ANCHORS:
        raise WorldError(f"unknown place anchor {anchor!r}; expected one of {', '.join(PLACE_ANCHORS)}")
    return anchor


class PrimitivesMixin:
    """:class:`~lgm_lite.world.scene.BlockWorld`'s grasp and place, and the motion and gripper control they use.

    It acts on the scene that :class:`~lgm_lite.world.building.BuildingMixin`
    builds (``client``, ``robot``, ``workspace``, ``_blocks``) and keeps the
    gripper's state (``_held``, ``_grip_constraint``, ``_tcp_to_block``, ``_gripper_angle``)
    and the physics step count (``sim_steps``); it calls
    :class:`~lgm_lite.world.state.StateMixin`'s ``block_states`` and ``_emit``.
    """

    client: int
    robot: Panda
    workspace: Workspace
    place_anchor: str
    sim_steps: int
    _blocks: list[Block]
    _held: Block | None
    _grip_constraint: int | None
    _tcp_to_block: tuple | None
    _gripper_angle: float
    _listeners: list[Callable[[BlockWorld], None]]

    def step_physics(self, steps: int) -> int:
        """Step the simulation ``steps`` times (1/240 s each) with nothing commanded; returns the steps taken."""
        return self._step(int(steps))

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
