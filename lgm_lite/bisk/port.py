"""The Bisk et al. states in the PyBullet world, and their birds-eye images (§4.4, App. C.2).

"After translating the dataset into the simulated environment used in Section
4.1, we collect color and depth images for the whole blocks dataset ... we also
assign a color to each type" (§4.4). Here each state's blocks are put into a
:class:`~lgm_lite.world.BlockWorld` (:meth:`~lgm_lite.world.BlockWorld.place_blocks`)
and rendered by its orthographic top-down camera (224 x 224, 2 mm per pixel).

**Scale.** The 64 x 64 state grid (:mod:`~lgm_lite.bisk.grid`, 16 block sides
wide) is mapped onto the camera's 0.448 m workspace, so the image and the grid
cover the same square: 3.5 image pixels per grid cell, a block is
:data:`PORT_BLOCK_SIZE` = 2.8 cm (14 pixels) on a side, and one board unit is
``0.448 / (16 x side_length)`` = 0.184 m.

**Frame.** Board ``(x, y, z)``, y up, becomes world ``X = cx + s x``,
``Y = cy + s z``, ``Z = s (y - ground)``: the camera's columns follow x and its
rows fall with z, as the grid's do. The swap of y and z turns the board's
left-handed frame (Unity's) into PyBullet's right-handed one; a rotation
matrix R becomes ``P R P`` with P that swap, i.e. the quaternion
``(qx, qy, qz, qw)`` becomes ``(-qx, -qz, -qy, qw)``.

**Ground.** Most configurations give block *centres* (a block on the table
has y = side / 2), but the ``clean.*`` ones give y = side for a block on the
table (one side higher at each level). :func:`ground_level` tells them apart:
when a configuration's lowest y, over all its states, is at least
:data:`TOP_CONVENTION_MIN` sides, its y values are shifted down by half a side.

**Colours.** One distinct colour per block id (:data:`BLOCK_COLORS`), since
logos are unreadable at this resolution (App. C.2); the paper kept the logos as
well. **Cache.** :func:`render_split` renders every state of a split once and
stores colour, heightmap and block ids in one deterministic compressed npz in
the cache (:func:`render_cache_path`).
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lgm_lite.bisk.grid import BLOCK_CELLS, GRID_SIZE
from lgm_lite.bisk.loader import BLOCK_NAMES, Configuration, check_split, load_split
from lgm_lite.provenance import cache_dir
from lgm_lite.world.geometry import WORKSPACE_SIZE, Workspace

PORT_BLOCK_SIZE = WORKSPACE_SIZE / (GRID_SIZE / BLOCK_CELLS)
"""Edge of a ported block in metres: the workspace holds 16 block sides (0.028 m)."""
TOP_CONVENTION_MIN = 0.75
"""A configuration whose lowest y is at least this many sides gives y one half-side above the centre."""
RENDER_VERSION = 1
"""Bumped whenever the port changes what it renders; part of the cache's file name."""

BLOCK_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.90, 0.10, 0.10),  # 0 adidas: red
    (0.10, 0.30, 0.90),  # 1 bmw: blue
    (0.10, 0.65, 0.20),  # 2 burger king: green
    (0.95, 0.85, 0.10),  # 3 coca cola: yellow
    (1.00, 0.50, 0.00),  # 4 esso: orange
    (0.55, 0.15, 0.75),  # 5 heineken: purple
    (0.10, 0.80, 0.85),  # 6 hp: cyan
    (0.95, 0.30, 0.70),  # 7 mcdonalds: pink
    (0.50, 0.30, 0.10),  # 8 mercedes benz: brown
    (0.60, 0.90, 0.15),  # 9 nvidia: lime
    (0.05, 0.10, 0.40),  # 10 pepsi: navy
    (0.50, 0.50, 0.50),  # 11 shell: grey
    (0.00, 0.45, 0.45),  # 12 sri: teal
    (0.50, 0.00, 0.15),  # 13 starbucks: maroon
    (0.45, 0.45, 0.00),  # 14 stella artois: olive
    (1.00, 0.65, 0.55),  # 15 target: salmon
    (0.65, 0.65, 1.00),  # 16 texaco: lavender
    (0.08, 0.08, 0.08),  # 17 toyota: black
    (1.00, 1.00, 0.65),  # 18 twitter: cream
    (0.25, 0.55, 1.00),  # 19 ups: sky blue
)
"""One colour per block id (linear RGB in [0, 1]), all far from the table's grey-beige and from each other."""


@dataclass(frozen=True)
class Poses:
    """One state's blocks in the world: ``positions`` (blocks, 3) metres and ``orientations`` (blocks, 4)."""

    positions: np.ndarray
    orientations: np.ndarray


def ground_level(config: Configuration) -> float:
    """The board y of the table under a block's *centre*: 0, or half a side for the ``clean.*`` convention."""
    lowest = float(config.states[..., 1].min())
    return config.side_length / 2 if lowest >= TOP_CONVENTION_MIN * config.side_length else 0.0


def board_scale(side_length: float, workspace: Workspace | None = None) -> float:
    """Metres per board unit: the 16-side grid spans the workspace."""
    workspace = workspace or Workspace()
    return workspace.size / (GRID_SIZE / BLOCK_CELLS * side_length)


def world_quaternions(rotations: np.ndarray) -> np.ndarray:
    """Board quaternions ``(x, y, z, w)`` (y up, left-handed) as world ones (z up, right-handed)."""
    q = np.asarray(rotations, dtype=np.float64)
    out = np.stack([-q[..., 0], -q[..., 2], -q[..., 1], q[..., 3]], axis=-1)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def state_poses(config: Configuration, state: int, workspace: Workspace | None = None) -> Poses:
    """Where the blocks of ``config.states[state]`` go in the world."""
    workspace = workspace or Workspace()
    s = board_scale(config.side_length, workspace)
    xyz = config.states[state]
    positions = np.stack(
        [
            workspace.center_x + s * xyz[:, 0],
            workspace.center_y + s * xyz[:, 2],
            s * (xyz[:, 1] - ground_level(config)),
        ],
        axis=-1,
    )
    return Poses(positions, world_quaternions(config.rotations[state]))


def block_rgba(blocks: int) -> list[tuple[float, float, float, float]]:
    """The colours of blocks ``0 .. blocks - 1``, opaque."""
    return [(*BLOCK_COLORS[i], 1.0) for i in range(blocks)]


def load_configuration(world, config: Configuration) -> None:
    """Replace ``world``'s blocks by ``config``'s (their names and colours by id), at its first state."""
    poses = state_poses(config, 0, world.workspace)
    names = list(BLOCK_NAMES[: config.num_blocks])
    world.place_blocks(poses.positions, poses.orientations, names, block_rgba(config.num_blocks), PORT_BLOCK_SIZE)


def show_state(world, config: Configuration, state: int) -> None:
    """Move ``world``'s blocks (already those of ``config``) to ``state``, with no physics."""
    poses = state_poses(config, state, world.workspace)
    world.place_blocks(poses.positions, poses.orientations)


def render_state(world, config: Configuration, state: int):
    """The top-down :class:`~lgm_lite.world.Observation` of one state (blocks as given, before any physics)."""
    show_state(world, config, state)
    return world.observe()


# -- the render cache ---------------------------------------------------------------


def data_digest(configs: Sequence[Configuration]) -> str:
    """A short digest of the states and rotations the renders come from."""
    h = hashlib.sha256()
    for c in configs:
        h.update(c.filename.encode())
        h.update(np.ascontiguousarray(c.states).tobytes())
        h.update(np.ascontiguousarray(c.rotations).tobytes())
    return h.hexdigest()[:16]


def render_cache_path(split: str, configs: Sequence[Configuration]) -> Path:
    """``<cache>/bisk/render_v{RENDER_VERSION}/{split}_{digest}.npz``: keyed by the data, so a change re-renders."""
    return cache_dir() / "bisk" / f"render_v{RENDER_VERSION}" / f"{split}_{data_digest(configs)}.npz"


@dataclass
class Renders:
    """Every state of a split rendered: row ``offsets[c] + s`` is state ``s`` of configuration ``c``.

    ``color`` (S, 224, 224, 3) uint8, ``depth`` (S, 224, 224) float32 metres above the table,
    ``ids`` (S, 224, 224) int8 block id or -1.
    """

    color: np.ndarray
    depth: np.ndarray
    ids: np.ndarray
    offsets: np.ndarray

    def row(self, config: int, state: int) -> int:
        return int(self.offsets[config]) + int(state)


def _render_all(configs: Sequence[Configuration], progress: bool, label: str) -> Renders:
    from tqdm.auto import tqdm

    from lgm_lite.world.scene import BlockWorld

    sizes = [len(c.states) for c in configs]
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if sizes else np.zeros(0, np.int64)
    n, side = int(sum(sizes)), Workspace().pixels
    color = np.zeros((n, side, side, 3), np.uint8)
    depth = np.zeros((n, side, side), np.float32)
    ids = np.full((n, side, side), -1, np.int8)
    bar = tqdm(total=n, desc=f"render {label}", unit="state", disable=not progress, file=sys.stderr)
    with BlockWorld(seed=0, num_blocks=1) as world:
        for c, config in enumerate(configs):
            load_configuration(world, config)
            for s in range(len(config.states)):
                obs = render_state(world, config, s)
                row = offsets[c] + s
                color[row], depth[row], ids[row] = obs.color, obs.depth, obs.ids
                bar.update(1)
    bar.close()
    return Renders(color, depth, ids, offsets)


def _npz_bytes(renders: Renders, meta: dict) -> bytes:
    from lgm_lite.commands.storage import split_bytes

    arrays = {"color": renders.color, "depth": renders.depth, "ids": renders.ids, "offsets": renders.offsets}
    return split_bytes(arrays, meta)


def render_split(
    split: str,
    directory: str | Path | None = None,
    configs: Sequence[Configuration] | None = None,
    progress: bool = True,
    use_cache: bool = True,
    refresh: bool = False,
) -> Renders:
    """Every state of ``split`` rendered, from the cache when it is there, else rendered once and cached.

    ``configs`` (default: the whole split) may be a subset, e.g. a few
    configurations at the quick run level; its cache file is its own. With
    ``refresh`` the renders are made again (and cached) even when cached.
    """
    from lgm_lite.provenance import atomic_write_bytes

    check_split(split)
    configs = list(load_split(split, directory) if configs is None else configs)
    path = render_cache_path(split, configs)
    if use_cache and not refresh and path.is_file():
        with np.load(path, allow_pickle=False) as npz:
            return Renders(npz["color"], npz["depth"], npz["ids"], npz["offsets"])
    renders = _render_all(configs, progress, split)
    meta = {
        "kind": "bisk_renders",
        "split": split,
        "configurations": [c.filename for c in configs],
        "render_version": RENDER_VERSION,
        "block_size_m": PORT_BLOCK_SIZE,
    }
    if use_cache:
        atomic_write_bytes(path, _npz_bytes(renders, json.loads(json.dumps(meta))))
    return renders
