"""Extrinsic calibration of the shifted camera: where the rig's camera really is, measured from its own images.

A real rig's camera is never where its mount says. Hundt et al.'s robot, like every bin-picking cell, calibrates
it: a target is put at known places on the table, the camera finds it, and the fitted pose is what projects the
point cloud to the bird's-eye heightmap. What is left is the calibration's residual and the mount's jitter.

The shifted camera (:mod:`lgm_lite.world.domain`) has a rig error of about 1 cm and 1 degree, fixed for the
rig, plus a small jitter per scene. :func:`calibrate` is the lab's procedure, done in the simulator: a block is
set down flat at :data:`TARGETS` known places, each in a scene of its own (so each reading has its own jitter),
its centre is found in the shifted heightmap (pixels between :data:`TARGET_LOW` and :data:`TARGET_HIGH`: the
block's top, not the table, the holes or the gripper), and a rotation and translation of the image plane is fitted
to the nine readings by least squares (the 2-D Kabsch fit). :meth:`Calibration.correct` then resamples each view
into the nominal frame, as the real pipeline's projection with the fitted pose does. It never reads the drawn
error itself: only the images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lgm_lite.world.camera import Observation
from lgm_lite.world.geometry import BLOCK_SIZE, Workspace

TARGETS = 9
"""Known places of the calibration target: a 3 x 3 grid."""
TARGET_SPAN = 0.24
"""The grid's width (m), inside the workspace so that the target stays in view at any rig error."""
CALIBRATION_SCENES = 1_000_003
"""The scene seeds of the calibration readings start here, apart from any trial's."""
TARGET_LOW, TARGET_HIGH = 0.6 * BLOCK_SIZE, 1.6 * BLOCK_SIZE
"""Heights (m) that count as the target's top: above the table and below the gripper."""


@dataclass(frozen=True)
class Calibration:
    """The fitted map from nominal pixels to where the camera shows them: ``seen = R(angle) @ nominal + offset``
    about the image centre (pixels, radians), and its fit residual (RMS, pixels) over the targets."""

    angle: float
    offset: tuple[float, float]
    residual_px: float
    pixels: int

    def source_index(self) -> np.ndarray:
        """For each nominal pixel, the flat index of the seen pixel it is read from (nearest, clipped)."""
        n = self.pixels
        centre = (n - 1) / 2
        rows, cols = np.mgrid[0:n, 0:n].astype(np.float64) - centre
        c, s = math.cos(self.angle), math.sin(self.angle)
        seen_r = c * rows - s * cols + centre + self.offset[0]
        seen_c = s * rows + c * cols + centre + self.offset[1]
        r = np.clip(np.rint(seen_r), 0, n - 1).astype(np.intp)
        k = np.clip(np.rint(seen_c), 0, n - 1).astype(np.intp)
        return (r * n + k).reshape(n, n)

    def correct(self, obs: Observation, index: np.ndarray) -> Observation:
        """``obs`` resampled into the nominal frame (``index``: :meth:`source_index`)."""
        n = self.pixels
        colour = np.take(obs.color.reshape(n * n, 3), index, axis=0).reshape(n, n, 3)  # take: 3x a fancy index
        return Observation(color=colour, depth=np.take(obs.depth, index), ids=np.take(obs.ids, index))


def fit_rigid(nominal: np.ndarray, seen: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Least-squares rotation and translation with ``seen ≈ R @ nominal + t`` (points as rows, 2-D Kabsch):
    returns the angle, ``t`` and the RMS residual."""
    mn, ms = nominal.mean(0), seen.mean(0)
    a, b = nominal - mn, seen - ms
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = float(np.sum(a * b))
    angle = math.atan2(cross, dot)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    t = ms - rot @ mn
    residual = float(np.sqrt(np.mean(np.sum((seen - (nominal @ rot.T + t)) ** 2, axis=1))))
    return angle, t, residual


def target_places(workspace: Workspace) -> list[tuple[float, float]]:
    """The calibration target's known places (m): a 3 x 3 grid of :data:`TARGET_SPAN` about the centre."""
    steps = np.linspace(-TARGET_SPAN / 2, TARGET_SPAN / 2, 3)
    return [(workspace.center_x + dx, workspace.center_y + dy) for dy in steps for dx in steps][:TARGETS]


def calibrate(domain, workspace: Workspace) -> Calibration:
    """Measure the rig's pose error from its images (the module's procedure) and return the :class:`Calibration`.

    ``domain`` is the :class:`~lgm_lite.world.domain.ShiftedDomain`; the target scenes are seen through it
    uncalibrated, with every effect on."""
    import dataclasses

    import pybullet as p

    from lgm_lite.world.errors import WorldError
    from lgm_lite.world.scene import BlockWorld

    raw = dataclasses.replace(domain, calibrate=False, cache={})
    centre = (workspace.pixels - 1) / 2
    nominal, seen = [], []
    with BlockWorld(seed=0, colors=["red"], domain=raw, workspace=workspace) as world:
        body = world.blocks[0].body_id
        for k, (x, y) in enumerate(target_places(workspace)):
            # each reading in a scene of its own, so with its own jitter (the scene's draw, without rebuilding it)
            world.use_scene_draw(CALIBRATION_SCENES + k)
            p.resetBasePositionAndOrientation(body, [x, y, BLOCK_SIZE / 2], [0, 0, 0, 1], physicsClientId=world.client)
            top = world.observe().depth
            pixels = np.argwhere((top > TARGET_LOW) & (top < TARGET_HIGH))
            if len(pixels) < 20:
                raise WorldError(f"calibration target {k} at ({x:.3f}, {y:.3f}) m was not found in the shifted view "
                                 f"({len(pixels)} pixels); expected a block's top")  # fmt: skip
            row = (workspace.y_max - y) / workspace.resolution - 0.5  # the target's centre, in pixel units
            col = (x - workspace.x_min) / workspace.resolution - 0.5
            nominal.append((row - centre, col - centre))
            seen.append(pixels.mean(0) - centre)
    angle, offset, residual = fit_rigid(np.array(nominal, float), np.array(seen, float))
    return Calibration(angle, (float(offset[0]), float(offset[1])), residual, workspace.pixels)
