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
from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import PIXEL_SIZE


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


EXPLORE_RADIUS = 0.055
"""Row places explored at random fall within this distance (m) of some block's edge, i.e. at most
about 8 cm centre to centre: where a place can extend a row."""


def exploration_region(depth: np.ndarray, mask: np.ndarray, primitive: str, task: str) -> np.ndarray:
    """Where a random (epsilon) action may fall: the mask, narrowed for row places to near blocks.

    The common-sense mask lets a row place go anywhere, and it still may when
    acting greedily; but a random place far from every block can never extend
    a row, so exploration draws row places from within :data:`EXPLORE_RADIUS`
    of a block. This is lgm_lite's addition to Good Robot's uniform exploration.
    """
    if not (task == "row" and primitive == "place"):
        return mask
    blocks = small_mask(depth, "grasp", task)
    if not blocks.any():
        return mask
    radius = int(round(EXPLORE_RADIUS / (PIXEL_SIZE * DOWNSAMPLE)))
    near = np.zeros_like(blocks)
    rows, cols = np.nonzero(blocks)
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            if dr * dr + dc * dc <= radius * radius:
                rr, cc = rows + dr, cols + dc
                ok = (rr >= 0) & (rr < near.shape[0]) & (cc >= 0) & (cc < near.shape[1])
                near[rr[ok], cc[ok]] = True
    region = near & mask & ~blocks
    return region if region.any() else mask


def small_mask(depth: np.ndarray, primitive: str, task: str) -> np.ndarray:
    """The common-sense mask at the network's resolution: a cell is allowed if its centre pixel is."""
    full = action_mask(depth, primitive, task)
    c = DOWNSAMPLE // 2
    return full[c::DOWNSAMPLE, c::DOWNSAMPLE]


class SpotQPolicy:
    """A Q-network plus the rules for turning its maps into actions."""

    def __init__(self, net: QNet, task: str, num_rotations: int = NUM_ROTATIONS) -> None:
        # trained weights produce denormal floats, which make CPU convolutions several times slower
        torch.set_flush_denormal(True)
        self.net = net
        self.task = task
        self.num_rotations = num_rotations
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
    ) -> Action:
        """The masked argmax of ``q`` for ``primitive``, or with probability ``epsilon`` a random allowed action."""
        channel = 0 if primitive == "grasp" else 1
        maps = q[:, channel]
        mask = small_mask(depth, primitive, self.task)
        if not mask.any():
            mask = np.ones_like(mask)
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

    def unmasked_argmax(self, q: np.ndarray, primitive: str) -> tuple[int, int, int]:
        channel = 0 if primitive == "grasp" else 1
        k, r, c = np.unravel_index(int(np.argmax(q[:, channel])), q[:, channel].shape)
        return int(k), int(r), int(c)
