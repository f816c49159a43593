"""The fixed top-down RGB-D camera and its heightmap (paper App. B.2).

PyBullet's TinyRenderer draws the scene through an *orthographic* projection
matrix, so every pixel looks straight down and a cube's top face keeps its true
size at any height. The renderer reports depth as if the matrix were a
perspective one: :func:`buffer_to_distance` undoes that to give metres from
the camera, and the heightmap is the camera height minus that distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from lgm_lite.world.geometry import Workspace

CAMERA_HEIGHT = 1.0
"""Height of the orthographic camera above the table top, in metres."""
NEAR, FAR = 0.5, 1.5
"""Clip planes, in metres from the camera: the heightmap spans 0 to 0.5 m."""


@dataclass
class Observation:
    """One top-down view of the workspace.

    ``color`` is ``(224, 224, 3)`` uint8, ``depth`` the heightmap in metres above
    the table ``(224, 224)`` float32, and ``ids`` the block index at each pixel
    ``(224, 224)`` int16, with -1 for the table and anything that is not a block.
    """

    color: np.ndarray
    depth: np.ndarray
    ids: np.ndarray


def orthographic_projection(half_width: float, near: float = NEAR, far: float = FAR) -> list[float]:
    """Column-major OpenGL orthographic projection for a square view ``2*half_width`` wide."""
    s = 1.0 / half_width
    return [
        s, 0, 0, 0,
        0, s, 0, 0,
        0, 0, -2 / (far - near), 0,
        0, 0, -(far + near) / (far - near), 1,
    ]  # fmt: skip


def buffer_to_distance(buffer: np.ndarray, projection: list[float]) -> np.ndarray:
    """Metres from the camera for PyBullet's depth buffer values.

    PyBullet maps a true distance ``d`` to ``(1/n - 1/d) / (1/n - 1/f)``, where
    ``n`` and ``f`` are read off the matrix as if it were a perspective one:
    ``n = P[14] / (P[10] - 1)`` and ``f = P[14] / (P[10] + 1)``.
    """
    p10, p14 = projection[10], projection[14]
    inv_n = (p10 - 1) / p14
    inv_f = (p10 + 1) / p14
    return 1.0 / (inv_n - buffer * (inv_n - inv_f))


class TopDownCamera:
    """Renders :class:`Observation` s of a :class:`Workspace` from a fixed overhead pose."""

    def __init__(self, workspace: Workspace, client: int) -> None:
        self.workspace = workspace
        self.client = client
        cx, cy = workspace.center_x, workspace.center_y
        self.view = p.computeViewMatrix(
            cameraEyePosition=[cx, cy, CAMERA_HEIGHT],
            cameraTargetPosition=[cx, cy, 0.0],
            cameraUpVector=[0.0, 1.0, 0.0],
        )
        projection = orthographic_projection(workspace.size / 2)
        # TinyRenderer samples each pixel at its corner; shift the image by half a
        # pixel so that it samples pixel centres, where Workspace.pixel_to_world points
        half_pixel = 1.0 / workspace.pixels
        projection[12] -= half_pixel
        projection[13] -= half_pixel
        self.projection = projection

    def render(self, body_to_block: dict[int, int]) -> Observation:
        """Render colour, heightmap and block-id map; ``body_to_block`` maps body ids to block indices."""
        n = self.workspace.pixels
        _, _, rgba, buffer, seg = p.getCameraImage(
            n,
            n,
            self.view,
            self.projection,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(n, n, 4)
        buffer = np.asarray(buffer, dtype=np.float64).reshape(n, n)
        seg = np.asarray(seg, dtype=np.int64).reshape(n, n)
        height = CAMERA_HEIGHT - buffer_to_distance(buffer, self.projection)
        ids = np.full((n, n), -1, dtype=np.int16)
        for body, block in body_to_block.items():
            ids[seg == body] = block
        return Observation(
            color=np.ascontiguousarray(rgba[..., :3]),
            depth=np.clip(height, 0.0, None).astype(np.float32),
            ids=ids,
        )
