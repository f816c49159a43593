"""The SPOT-Q network: pixel-wise Q-values for grasp and place at several gripper rotations.

As in Good Robot (Hundt et al. 2020) and this paper's App. A.3, the network is
fully convolutional and sees the heightmap (colour + depth) rotated so that the
gripper's fingers always close along the image's horizontal axis; running it on
``R`` rotations gives ``Q in R^{n x n x 2}`` (grasp, place) per rotation, and
rotating each map back puts every value under the pixel it acts on.

Sized for a CPU: it works at a quarter of the heightmap's resolution (56 x 56,
8 mm per pixel; a block spans about 6 pixels, and a grasp on a 5 cm cube
tolerates errors of well over 8 mm), with a small encoder-decoder of about
0.14 M weights, and its maps are upsampled back to the 224 x 224 heightmap.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

NUM_ROTATIONS = 8
"""Gripper rotations, 22.5 degrees apart over a half turn (a parallel gripper is symmetric)."""
DOWNSAMPLE = 4
"""The network sees the heightmap at a quarter of its resolution."""
PAD = 80
"""Rotated inputs are padded to this side so that no corner is cut off (56 * sqrt 2 < 80)."""
TABLE_RGB = np.array([0.82, 0.80, 0.76], dtype=np.float32)
DEPTH_SCALE = 0.05
"""Heights are fed in block units."""
PRIMITIVES = ("grasp", "place")


def rotation_angles(num_rotations: int = NUM_ROTATIONS) -> np.ndarray:
    """Finger directions (radians, world frame) of the rotations: ``k * pi / R``."""
    return np.arange(num_rotations) * math.pi / num_rotations


def encode_observation(color: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Network input ``(4, 56, 56)`` float32: colour relative to the table, and height.

    The table maps to zeros, so zero padding around a rotated input looks like more table.
    """
    h, w = depth.shape
    f = DOWNSAMPLE
    rgb = color.astype(np.float32).reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3)) / 255.0
    hgt = depth.astype(np.float32).reshape(h // f, f, w // f, f).max(axis=(1, 3))
    rgb = (rgb - TABLE_RGB) / 0.3
    return np.concatenate([rgb.transpose(2, 0, 1), (hgt / DEPTH_SCALE)[None]], axis=0).astype(np.float32)


def _rotation_grid(angles: torch.Tensor, size: int, inverse: bool) -> torch.Tensor:
    """Sampling grids that turn a world direction ``angle`` onto the image's +col axis (or back)."""
    c, s = torch.cos(angles), torch.sin(angles)
    if inverse:
        mat = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)
    else:
        mat = torch.stack([torch.stack([c, s], -1), torch.stack([-s, c], -1)], -2)
    theta = torch.cat([mat, torch.zeros(len(angles), 2, 1)], dim=2)
    return F.affine_grid(theta, [len(angles), 1, size, size], align_corners=False)


def rotate_into_gripper_frame(x: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Pad ``x`` (B, C, n, n) to :data:`PAD` and rotate each so that direction ``angles[b]`` points along +col."""
    n = x.shape[-1]
    pad = (PAD - n) // 2
    x = F.pad(x, (pad, PAD - n - pad, pad, PAD - n - pad))
    return F.grid_sample(x, _rotation_grid(angles, PAD, inverse=False), align_corners=False)


def rotate_back(q: torch.Tensor, angles: torch.Tensor, n: int) -> torch.Tensor:
    """Undo :func:`rotate_into_gripper_frame` and crop to ``n x n``."""
    q = F.grid_sample(q, _rotation_grid(angles, PAD, inverse=True), align_corners=False)
    pad = (PAD - n) // 2
    return q[..., pad : pad + n, pad : pad + n]


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation), nn.ReLU(inplace=True)
    )


class QNet(nn.Module):
    """A small encoder-decoder FCN from a rotated heightmap to two Q maps (grasp, place)."""

    def __init__(self, width: int = 16, in_channels: int = 4) -> None:
        super().__init__()
        w = width
        self.config = {"width": width, "in_channels": in_channels}
        self.enc1 = nn.Sequential(_conv(in_channels, w), _conv(w, w))
        self.enc2 = nn.Sequential(_conv(w, 2 * w, stride=2), _conv(2 * w, 2 * w))
        self.enc3 = nn.Sequential(
            _conv(2 * w, 4 * w, stride=2), _conv(4 * w, 4 * w, dilation=2), _conv(4 * w, 4 * w, dilation=4)
        )
        self.dec2 = _conv(6 * w, 2 * w)
        self.dec1 = _conv(3 * w, w)
        self.head = nn.Conv2d(w, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[-2:], mode="nearest"), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[-2:], mode="nearest"), e1], 1))
        return self.head(d1)

    def q_maps(self, obs: torch.Tensor, rotations: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
        """Q maps ``(len(rotations), 2, n, n)`` at the network's resolution for one encoded observation.

        ``obs`` is ``(4, n, n)``; ``angles`` holds every rotation's angle, indexed by ``rotations``.
        """
        a = angles[rotations]
        x = rotate_into_gripper_frame(obs.unsqueeze(0).expand(len(a), -1, -1, -1), a)
        return rotate_back(self(x), a, obs.shape[-1])

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def upsample_q(q: torch.Tensor, size: int = 224) -> torch.Tensor:
    """Nearest-neighbour upsampling of Q maps to the heightmap's resolution."""
    return F.interpolate(q, size=(size, size), mode="nearest")
