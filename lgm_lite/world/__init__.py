"""The simulated block world: scene, camera, actions, task checks and the scripted oracle."""

from lgm_lite.world.camera import Observation
from lgm_lite.world.colors import COLOR_NAMES, COLORS
from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import BLOCK_SIZE, IMAGE_SIZE, PIXEL_SIZE, Workspace
from lgm_lite.world.scene import ActionResult, Block, BlockState, BlockWorld

__all__ = [
    "BLOCK_SIZE",
    "COLORS",
    "COLOR_NAMES",
    "IMAGE_SIZE",
    "PIXEL_SIZE",
    "ActionResult",
    "Block",
    "BlockState",
    "BlockWorld",
    "Observation",
    "Workspace",
    "WorldError",
]
