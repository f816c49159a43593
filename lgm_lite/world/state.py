"""The block world's state between actions (paper §B.2): block poses, the held block, snapshots, listeners.

:class:`StateMixin` is the part of :class:`~lgm_lite.world.scene.BlockWorld`
that reads the scene and hands it on: where every block is, which one the
gripper holds, the scene as plain data (:meth:`StateMixin.snapshot` and
:meth:`StateMixin.restore`), and the callbacks visualisers and replays listen with.
The cube's pose helpers (:func:`cube_yaw`, :func:`cube_bottom`, :func:`cube_tilt`) live here too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import BLOCK_SIZE
from lgm_lite.world.robot import HOME_TCP, Panda

if TYPE_CHECKING:
    from lgm_lite.world.building import SceneSpec
    from lgm_lite.world.scene import BlockWorld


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


class StateMixin:
    """:class:`~lgm_lite.world.scene.BlockWorld`'s state: block poses, the held block, snapshots, listeners.

    It relies on the scene that :class:`~lgm_lite.world.building.BuildingMixin`
    builds (``client``, ``robot``, ``spec``, ``_blocks``) and on the gripper of
    :class:`~lgm_lite.world.primitives.PrimitivesMixin` (``_attach``, ``_held``, ``_tcp_to_block``).
    """

    client: int
    robot: Panda
    spec: SceneSpec
    _blocks: list[Block]
    _held: Block | None
    _tcp_to_block: tuple | None
    _gripper_angle: float
    _listeners: list[Callable[[BlockWorld], None]]

    @property
    def blocks(self) -> list[Block]:
        return getattr(self, "_blocks", [])

    def block_states(self) -> list[BlockState]:
        """Pose of every block, in block-index order."""
        states = []
        for b in self._blocks:
            pos, orn = p.getBasePositionAndOrientation(b.body_id, physicsClientId=self.client)
            states.append(BlockState(b.color, tuple(pos), tuple(orn)))
        return states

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
