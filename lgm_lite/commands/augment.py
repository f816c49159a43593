"""Training-set augmentation of §4.1: four flips, and pixelwise Gaussian noise on the inputs.

"The training data is augmented by flipping each image across 4 axes,
manipulating the command accordingly, as well as by the addition of pixelwise
Gaussian noise drawn from N(0, 0.05)." Here every training example gives
``5 x 3 = 15`` samples: the identity and the four flips of
:mod:`~lgm_lite.commands.directions`, each clean and with two independent
noise draws. The flips move every target with the image (masks, state maps,
action pixels and gripper angles) and change any direction word in the
command. Noise is added to the inputs scaled to [0, 1] (colour / 255, height /
:data:`DEPTH_RANGE`) and is not clipped, so it stays zero-mean. Nothing is
stored: a sample's noise is drawn when it is loaded from a generator seeded by
``(seed, example uid, variant, copy)``, so it is the same on every load.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lgm_lite.commands.directions import FLIPS, IDENTITY, VARIANTS, check_flip, flip_direction_words
from lgm_lite.world.camera import CAMERA_HEIGHT, NEAR

NOISE_SIGMA = 0.05
"""Standard deviation of the pixelwise Gaussian noise (§4.1), on inputs scaled to [0, 1]."""
NOISE_COPIES = 2
"""Noisy copies of every training example and flip."""
DEPTH_RANGE = CAMERA_HEIGHT - NEAR
"""Heights are divided by this (0.5 m, the camera's whole depth range) to scale them to [0, 1]."""
TRAIN_MULTIPLIER = len(VARIANTS) * (1 + NOISE_COPIES)
"""Training samples per base pair: 5 geometric variants x (clean + 2 noisy) = 15."""

__all__ = [
    "DEPTH_RANGE",
    "FLIPS",
    "IDENTITY",
    "NOISE_COPIES",
    "NOISE_SIGMA",
    "TRAIN_MULTIPLIER",
    "VARIANTS",
    "add_noise",
    "encode_input",
    "flip_angle",
    "flip_array",
    "flip_command",
    "flip_pixel",
    "flip_xy",
    "noise_rng",
]


def flip_array(array: np.ndarray, flip: str) -> np.ndarray:
    """``array`` (rows and cols first: ``(H, W)`` or ``(H, W, C)``) after ``flip``, as a contiguous copy."""
    a = np.asarray(array)
    out = {
        IDENTITY: a,
        "horizontal": a[:, ::-1],
        "vertical": a[::-1],
        "diagonal": a.swapaxes(0, 1),
        "antidiagonal": a[::-1, ::-1].swapaxes(0, 1),
    }[check_flip(flip)]
    return np.ascontiguousarray(out)


def flip_pixel(pixel: Sequence[int], flip: str, pixels: int = 224) -> tuple[int, int]:
    """Where pixel ``(row, col)`` goes under ``flip`` (the same map :func:`flip_array` applies)."""
    row, col = (int(v) for v in pixel)
    last = pixels - 1
    return {
        IDENTITY: (row, col),
        "horizontal": (row, last - col),
        "vertical": (last - row, col),
        "diagonal": (col, row),
        "antidiagonal": (last - col, last - row),
    }[check_flip(flip)]


def flip_xy(x: float, y: float, flip: str, center: tuple[float, float] = (0.5, 0.0)) -> tuple[float, float]:
    """Where world point ``(x, y)`` goes when the image is flipped (about the workspace centre)."""
    dx, dy = x - center[0], y - center[1]
    fx, fy = {
        IDENTITY: (dx, dy),
        "horizontal": (-dx, dy),
        "vertical": (dx, -dy),
        "diagonal": (-dy, -dx),
        "antidiagonal": (dy, dx),
    }[check_flip(flip)]
    return center[0] + fx, center[1] + fy


def flip_angle(angle: float, flip: str) -> float:
    """A gripper angle (radians, world frame) after ``flip``, in ``[0, pi)`` (a parallel gripper's symmetry)."""
    turned = {
        IDENTITY: angle,
        "horizontal": math.pi - angle,
        "vertical": -angle,
        "diagonal": -math.pi / 2 - angle,
        "antidiagonal": math.pi / 2 - angle,
    }[check_flip(flip)]
    return float(turned % math.pi)


def flip_command(command: str, flip: str) -> str:
    """The command to go with a flipped image: direction words flipped, everything else kept."""
    return flip_direction_words(command, flip)


def encode_input(color: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The model's input ``(4, H, W)`` float32 in [0, 1]: RGB / 255 and height / :data:`DEPTH_RANGE` (§4.1)."""
    rgb = np.asarray(color, dtype=np.float32).transpose(2, 0, 1) / 255.0
    height = np.clip(np.asarray(depth, dtype=np.float32), 0.0, DEPTH_RANGE)[None] / DEPTH_RANGE
    return np.concatenate([rgb, height.astype(np.float32)], axis=0)


def noise_rng(seed: int, uid: int, variant: int, copy: int) -> np.random.Generator:
    """The generator for one noisy sample: the same ``(seed, uid, variant, copy)`` always draws the same noise."""
    return np.random.default_rng([int(seed), int(uid), int(variant), int(copy)])


def add_noise(inputs: np.ndarray, rng: np.random.Generator, sigma: float = NOISE_SIGMA) -> np.ndarray:
    """``inputs`` plus pixelwise N(0, sigma) noise, float32, not clipped."""
    noise = rng.standard_normal(inputs.shape, dtype=np.float32) * np.float32(sigma)
    return (inputs + noise).astype(np.float32)
