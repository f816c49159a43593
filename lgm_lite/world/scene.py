"""The simulated block world (paper §B.2, Fig. 5): a table, a Panda arm and coloured cubes.

:class:`BlockWorld` owns one PyBullet client in DIRECT mode. A scene is made
from a seed, so the same seed always gives the same blocks, colours, poses and,
because PyBullet is deterministic, the same outcome of the same actions. The
two action primitives of SPOT-Q (Hundt et al. 2020) are :meth:`BlockWorld.grasp`
and :meth:`BlockWorld.place`, each at a heightmap pixel and a gripper angle.

:class:`BlockWorld` combines one mixin per concern, each in its own module:

* :mod:`lgm_lite.world.building`: the scene from a seed (``reset``, ``place_blocks``) and its constants;
* :mod:`lgm_lite.world.primitives`: ``grasp`` and ``place``, the motion and gripper control they use,
  and the motion constants;
* :mod:`lgm_lite.world.observation`: the camera's views (``observe``, ``block_pixel``);
* :mod:`lgm_lite.world.state`: block poses, the held block, snapshots and listeners, and the cube's pose helpers.

Their constants, data classes and cube helpers are re-exported here, so ``from lgm_lite.world.scene import
...`` works as before the split.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pybullet as p

from lgm_lite.world.building import (
    BLOCK_FRICTION,
    BLOCK_MASS,
    DEFAULT_BLOCKS,
    EDGE_MARGIN,
    FLOOR_RGBA,
    FLOOR_Z,
    MIN_SEPARATION,
    OFF_TABLE_Z,
    TABLE_RGBA,
    TABLE_THICKNESS,
    TABLE_X,
    TABLE_Y,
    BuildingMixin,
    SceneSpec,
    _check_scene_args,
)
from lgm_lite.world.domain import ShiftedDomain, make_domain
from lgm_lite.world.geometry import Workspace
from lgm_lite.world.observation import ObservationMixin
from lgm_lite.world.primitives import (
    APPROACH,
    APPROACH_SPEED,
    CONTACT_STOP_FORCE,
    FINGER_LENGTH,
    GRASP_DEPTH,
    HAND_REACH,
    LIFT,
    MIN_TCP_HEIGHT,
    PLACE_ANCHORS,
    RELEASE_CLEARANCE,
    RELEASE_GAP,
    TIME_STEP,
    ActionResult,
    PrimitivesMixin,
    check_place_anchor,
)
from lgm_lite.world.state import Block, BlockState, StateMixin, cube_bottom, cube_tilt, cube_yaw

__all__ = [
    "APPROACH",
    "APPROACH_SPEED",
    "BLOCK_FRICTION",
    "BLOCK_MASS",
    "CONTACT_STOP_FORCE",
    "DEFAULT_BLOCKS",
    "EDGE_MARGIN",
    "FINGER_LENGTH",
    "FLOOR_RGBA",
    "FLOOR_Z",
    "GRASP_DEPTH",
    "HAND_REACH",
    "LIFT",
    "MIN_SEPARATION",
    "MIN_TCP_HEIGHT",
    "OFF_TABLE_Z",
    "PLACE_ANCHORS",
    "RELEASE_CLEARANCE",
    "RELEASE_GAP",
    "TABLE_RGBA",
    "TABLE_THICKNESS",
    "TABLE_X",
    "TABLE_Y",
    "TIME_STEP",
    "ActionResult",
    "Block",
    "BlockState",
    "BlockWorld",
    "SceneSpec",
    "check_place_anchor",
    "cube_bottom",
    "cube_tilt",
    "cube_yaw",
]


class BlockWorld(BuildingMixin, PrimitivesMixin, ObservationMixin, StateMixin):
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
        domain: str | ShiftedDomain | None = None,
    ) -> None:
        """A new scene; ``num_blocks`` defaults to the number of ``colors``, or 4.

        ``domain`` is what the camera is: ``"sim"`` (the default, the training renderer) or ``"shifted"``
        (a :class:`~lgm_lite.world.domain.ShiftedDomain`, a simulated second camera with a real sensor's
        faults: the one rig of :func:`~lgm_lite.world.domain.make_domain`, unless given as a domain).

        ``place_anchor`` says what :meth:`place` puts over its pixel: the
        ``"gripper"`` (its TCP; the held block lands wherever it sits in the hand)
        or the ``"block"`` (the TCP is shifted by the block's offset in the hand).
        """
        self.workspace = workspace or Workspace()
        _check_scene_args(seed, num_blocks, colors)
        self.place_anchor = check_place_anchor(place_anchor)
        self.domain = make_domain(domain)
        self.client = p.connect(p.DIRECT)
        self._closed = False
        self._listeners: list[Callable[[BlockWorld], None]] = []
        self.sim_steps = 0
        if num_blocks is None and colors is None:
            num_blocks = DEFAULT_BLOCKS
        try:
            self.reset(seed, num_blocks, colors)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Disconnect the PyBullet client, once.

        PyBullet hands a disconnected client's id to the next connection, so a second ``close`` must not
        disconnect by id again: it would close whichever world connected since.
        """
        if self.client is not None and not self._closed and p.isConnected(self.client):
            p.disconnect(self.client)
        self._closed = True

    def __enter__(self) -> BlockWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
