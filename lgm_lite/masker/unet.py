"""The UNet baseline: a LingUNet (Misra et al. 2018) with attention-weighted BiLSTM language (paper §5.1).

The command is encoded by a BiLSTM. At every level of the image encoder, a
level-specific attention over the BiLSTM states forms a weighted average of
them (in place of LingUNet's final LSTM state); that vector becomes a 1 x 1
convolution kernel applied to the level's features, and the language-filtered
maps join the decoder through skip connections. The outputs match the
Transformer's: grasp and place mask logits and state-reconstruction logits,
here per pixel at the input resolution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class UNetConfig:
    """Sizes of the UNet baseline. The CPU config sees the heightmap at 56 x 56 (8 mm per pixel) and
    predicts per pixel, still 4 times finer than the Transformer's 14 x 14 patches; at 112 x 112 a
    training step costs 4 times as long."""

    image_size: int = 56
    in_channels: int = 4
    width: int = 16
    levels: int = 3
    lstm_hidden: int = 64
    embed_dim: int = 64
    num_classes: int = 9
    dropout: float = 0.1


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1), nn.GroupNorm(4, cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1), nn.GroupNorm(4, cout), nn.ReLU(inplace=True),
    )  # fmt: skip


class LevelAttention(nn.Module):
    """Attention-weighted average of BiLSTM states, turned into a 1 x 1 filter bank for one level."""

    def __init__(self, state_dim: int, channels: int) -> None:
        super().__init__()
        self.score = nn.Linear(state_dim, 1)
        self.kernel = nn.Linear(state_dim, channels * channels)
        self.channels = channels

    def forward(self, states: torch.Tensor, padding: torch.Tensor | None, features: torch.Tensor) -> torch.Tensor:
        scores = self.score(states).squeeze(-1)
        if padding is not None:
            scores = scores.masked_fill(padding, float("-inf"))
        weights = torch.softmax(scores, dim=1)
        summary = (weights.unsqueeze(-1) * states).sum(1)
        kernels = self.kernel(summary).view(-1, self.channels, self.channels) / self.channels**0.5
        b, c, h, w = features.shape
        filtered = torch.bmm(kernels, features.reshape(b, c, h * w))
        return filtered.view(b, c, h, w)


class UNetMasker(nn.Module):
    """Image + command -> grasp/place mask logits and state logits, LingUNet style."""

    def __init__(self, config: UNetConfig = UNetConfig()) -> None:
        super().__init__()
        c = config
        self.config = c
        widths = [c.width * 2**i for i in range(c.levels)]
        self.lstm = nn.LSTM(c.embed_dim, c.lstm_hidden, batch_first=True, bidirectional=True)
        self.down = nn.ModuleList()
        cin = c.in_channels
        for w in widths:
            self.down.append(_block(cin, w))
            cin = w
        self.attend = nn.ModuleList(LevelAttention(2 * c.lstm_hidden, w) for w in widths)
        # every skip carries the level's features and their language-filtered copy (2 w channels)
        self.up = nn.ModuleList()
        below = 2 * widths[-1]
        for i in range(c.levels - 1, 0, -1):
            self.up.append(_block(below + 2 * widths[i - 1], widths[i - 1]))
            below = widths[i - 1]
        self.drop = nn.Dropout2d(c.dropout)
        out = 2 * (2 + c.num_classes)
        self.head = nn.Conv2d(widths[0], out, 1)

    def forward(
        self, images: torch.Tensor, tokens: torch.Tensor, padding: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        c = self.config
        if images.shape[1:] != (c.in_channels, c.image_size, c.image_size):
            raise ValueError(
                f"images have shape {tuple(images.shape[1:])}; expected ({c.in_channels}, {c.image_size}, "
                f"{c.image_size})"
            )
        states, _ = self.lstm(tokens)
        skips = []
        x = images
        for i, (down, attend) in enumerate(zip(self.down, self.attend)):
            x = down(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(torch.cat([x, attend(states, padding, x)], 1))
        x = skips[-1]
        for j, up in enumerate(self.up):
            skip = skips[-2 - j]
            x = up(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="nearest"), skip], 1))
        logits = self.head(self.drop(x))
        k = c.num_classes
        return {
            "grasp_mask": logits[:, 0:2],
            "place_mask": logits[:, 2:4],
            "grasp_state": logits[:, 4 : 4 + k],
            "place_state": logits[:, 4 + k : 4 + 2 * k],
        }

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def describe(self) -> dict:
        return asdict(self.config)
