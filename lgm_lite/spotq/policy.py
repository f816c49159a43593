"""Acting with SPOT-Q: masked argmax over pixel-wise Q maps, with epsilon-greedy exploration.

The primitive follows the gripper: with a block in hand the robot places,
otherwise it grasps. Within that primitive's Q maps (every rotation, every
pixel), the common-sense mask removes actions that cannot succeed (App. B.1)
and the best remaining one is taken. Actions are chosen at the network's
resolution and executed at the centre of the matching 4 x 4 heightmap cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lgm_lite.spotq.masks import action_mask
from lgm_lite.spotq.network import DOWNSAMPLE, NUM_ROTATIONS, QNet, encode_observation, rotation_angles
from lgm_lite.spotq.revisits import without
from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import PIXEL_SIZE
from lgm_lite.world.scene import ActionResult, BlockWorld, check_place_anchor


@dataclass
class Action:
    """One chosen action: primitive, rotation index, cell at the network's resolution, and its Q."""

    primitive: str
    rotation: int
    row: int
    col: int
    angle: float
    q_value: float
    explored: bool

    @property
    def pixel(self) -> tuple[int, int]:
        """The heightmap pixel (224 x 224) at the centre of the chosen cell."""
        return self.row * DOWNSAMPLE + DOWNSAMPLE // 2, self.col * DOWNSAMPLE + DOWNSAMPLE // 2


ROW_GAP_BAND = (0.035, 0.05)
"""Row places explored at random put the block's centre this far (m) from the nearest pixel of
another block: about 6 to 7.5 cm centre to centre along a side, the band in which a set-down
block neither lands on its neighbour nor falls outside the 8 cm row separation."""


def distance_to_blocks(blocks: np.ndarray) -> np.ndarray:
    """Distance (m) from each cell of a network-resolution mask to the nearest block cell."""
    rows, cols = np.nonzero(blocks)
    if not len(rows):
        return np.full(blocks.shape, np.inf)
    rr, cc = np.indices(blocks.shape)
    d2 = (rr[..., None] - rows) ** 2 + (cc[..., None] - cols) ** 2
    return np.sqrt(d2.min(axis=-1)) * PIXEL_SIZE * DOWNSAMPLE


def exploration_region(depth: np.ndarray, mask: np.ndarray, primitive: str, task: str) -> np.ndarray:
    """Where a random (epsilon) action may fall: the mask, narrowed for row places to beside blocks.

    The common-sense mask lets a row place go to any empty location, and it
    still may when acting greedily; but a random place that is not beside some
    block can never extend a row, so exploration draws row places from the
    band :data:`ROW_GAP_BAND` around the blocks. This is lgm_lite's addition to
    Good Robot's uniform exploration: it only chooses which actions are tried,
    and the policy must still learn which of them extend the row.
    """
    if not (task == "row" and primitive == "place"):
        return mask
    distance = distance_to_blocks(small_mask(depth, "grasp", task))
    region = (distance >= ROW_GAP_BAND[0]) & (distance <= ROW_GAP_BAND[1]) & mask
    return region if region.any() else mask


def small_mask(depth: np.ndarray, primitive: str, task: str) -> np.ndarray:
    """The common-sense mask at the network's resolution: a cell is allowed if its centre pixel is."""
    full = action_mask(depth, primitive, task)
    c = DOWNSAMPLE // 2
    return full[c::DOWNSAMPLE, c::DOWNSAMPLE]


class SpotQPolicy:
    """A Q-network plus the rules for turning its maps into actions."""

    def __init__(self, net: QNet, task: str, num_rotations: int = NUM_ROTATIONS, place_anchor: str = "gripper") -> None:
        """``place_anchor`` is what the policy was trained to put over a place pixel (``BlockWorld.place``)."""
        # trained weights produce denormal floats, which make CPU convolutions several times slower
        torch.set_flush_denormal(True)
        self.net = net
        self.task = task
        self.num_rotations = num_rotations
        self.place_anchor = check_place_anchor(place_anchor)
        self.angles = torch.tensor(rotation_angles(num_rotations), dtype=torch.float32)

    def q_maps(self, obs: Observation | np.ndarray) -> np.ndarray:
        """Q maps ``(R, 2, 56, 56)`` for an observation (or an already encoded input)."""
        x = obs if isinstance(obs, np.ndarray) else encode_observation(obs.color, obs.depth)
        with torch.no_grad():
            return self.net.q_maps(torch.from_numpy(x), torch.arange(self.num_rotations), self.angles).numpy()

    def choose(
        self,
        q: np.ndarray,
        depth: np.ndarray,
        primitive: str,
        epsilon: float = 0.0,
        rng: np.random.Generator | None = None,
        avoid: np.ndarray | None = None,
    ) -> Action:
        """The masked argmax of ``q`` for ``primitive``, or with probability ``epsilon`` a random allowed action.

        ``avoid`` (cells at the maps' resolution, from :class:`~lgm_lite.spotq.revisits.RevisitMemory`)
        is removed from the mask, unless that would leave no cell.
        """
        channel = 0 if primitive == "grasp" else 1
        maps = q[:, channel]
        mask = small_mask(depth, primitive, self.task)
        if not mask.any():
            mask = np.ones_like(mask)
        mask = without(mask, avoid)
        explored = rng is not None and epsilon > 0 and rng.random() < epsilon
        if explored:
            rows, cols = np.nonzero(exploration_region(depth, mask, primitive, self.task))
            i = int(rng.integers(len(rows)))
            k = int(rng.integers(self.num_rotations))
            r, c = int(rows[i]), int(cols[i])
        else:
            masked = np.where(mask[None], maps, -np.inf)
            k, r, c = (int(v) for v in np.unravel_index(int(np.argmax(masked)), masked.shape))
        return Action(primitive, k, r, c, float(self.angles[k]), float(maps[k, r, c]), explored)

    def act(self, world: BlockWorld, action: Action) -> ActionResult:
        """Carry out ``action`` in ``world``: a grasp, or a place with the anchor this policy was trained with."""
        if action.primitive == "grasp":
            return world.grasp(action.pixel, action.angle)
        return world.place(action.pixel, action.angle, anchor=self.place_anchor)

    def unmasked_argmax(self, q: np.ndarray, primitive: str) -> tuple[int, int, int]:
        channel = 0 if primitive == "grasp" else 1
        k, r, c = np.unravel_index(int(np.argmax(q[:, channel])), q[:, channel].shape)
        return int(k), int(r), int(c)
