"""The Transformer VGP model of Eq. (1) and App. A.1.

The n x n image (colour + depth) is tiled into k x k patches; each patch's
pixels are concatenated and linearly projected. Command tokens are embedded.
Each sequence gets its own fixed sinusoidal positional encoding, and the
concatenation [I; W] passes through a shared pre-norm Transformer encoder,
then through two encoders with separate weights, one for grasping and one for
placing. Per-patch heads give a 2-way mask logit (H_m) and a C-way state
reconstruction logit (H_s), and R copies each patch's value to its pixels:

    M^t = R(softmax(H_m^T f_t(f_shared([I; W]))_{0:L})),
    S^t = R(softmax(H_s^T f_t(f_shared([I; W]))_{0:L})),  t in {grasp, place}.

The layers are pre-norm with the scaled initialisation of Nguyen & Salazar
(2019, "Transformers without Tears"): weights ~ N(0, 2 / (5 d)).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class TransformerConfig:
    """Sizes of the Transformer masker."""

    image_size: int = 112
    """Side of the (downsampled) input image, in pixels."""
    in_channels: int = 4
    patch: int = 8
    hidden: int = 64
    ff: int = 128
    heads: int = 4
    shared_layers: int = 2
    split_layers: int = 2
    dropout: float = 0.1
    """Dropout on the embeddings, the residual branches and inside the feed-forward blocks."""
    attention_dropout: float = 0.0
    """Dropout on the attention weights. Off in the CPU config: drawing a mask over every (B, heads,
    L, L) attention map cost more than half of a training step on the CPU, and forces the slow
    attention kernel."""
    positions: str = "grid"
    """Patch positional encoding: ``"grid"`` (2-D, :func:`grid_encoding`) or ``"flat"`` (1-D over the
    flattened patch index, as for the tokens). Both are fixed sinusoids."""
    relative_bias: bool = True
    """Add a learned bias per head and patch offset to the attention scores (:class:`Attention`)."""
    num_classes: int = 9
    """C: background plus one class per block colour."""
    embed_dim: int = 64
    """Width of the incoming token embeddings."""

    @property
    def grid(self) -> int:
        return self.image_size // self.patch


CPU_CONFIG = TransformerConfig()
"""Chosen for a 2-core CPU: 112 x 112 input (4 mm per pixel), 8-pixel patches
(14 x 14 = 196 patches, 3.2 cm each, so a 5 cm block spans 2 x 2 patches),
width 64, 2 shared and 2 + 2 split layers, a 2-D patch encoding and a relative-offset
attention bias. The last two are lgm_lite's additions: a row place lies one block beside
the named block, on the side away from its row neighbour, and both make "beside" and
"away from" a matter of patch offsets. They cost about 50% more time per step; docs/masker.md's
Table 1 section says what they bought on the rows IES."""

PAPER_CONFIG = TransformerConfig(image_size=224, patch=8, hidden=256, ff=512, heads=8, shared_layers=2, split_layers=2,
                                 positions="flat", relative_bias=False)  # fmt: skip
"""The paper's model (hidden 256, feed-forward 512, App. A.2; 1-D sinusoids, no relative bias) at full
resolution, for a GPU."""


def sinusoidal_encoding(length: int, dim: int) -> torch.Tensor:
    """The fixed sinusoidal positional encoding of Vaswani et al. (2017), ``(length, dim)``."""
    position = torch.arange(length, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    enc = torch.zeros(length, dim)
    enc[:, 0::2] = torch.sin(position * freq)
    enc[:, 1::2] = torch.cos(position * freq[: (dim // 2)])
    return enc


def grid_encoding(grid: int, dim: int) -> torch.Tensor:
    """A 2-D sinusoidal encoding for a ``grid`` x ``grid`` patch array, ``(grid * grid, dim)``, row by row.

    Half of the dimensions encode the patch's row and half its column, each with
    the 1-D encoding of :func:`sinusoidal_encoding`. A neighbour above and one to
    the side then differ in separate halves, instead of at offsets 1 and ``grid``
    of one flattened index.
    """
    half = sinusoidal_encoding(grid, dim // 2)
    rows = half.repeat_interleave(grid, dim=0)
    cols = half.repeat(grid, 1)
    return torch.cat([rows, cols], dim=1)


def small_init_(module: nn.Module, dim: int) -> None:
    """Nguyen & Salazar's scaled initialisation: every weight matrix ~ N(0, 2 / (5 d)), biases 0."""
    std = math.sqrt(2.0 / (5.0 * dim))
    for name, param in module.named_parameters():
        if param.dim() >= 2:
            nn.init.normal_(param, 0.0, std)
        elif name.endswith("bias"):
            nn.init.zeros_(param)


def relative_offsets(grid: int) -> torch.Tensor:
    """(g*g, g*g) indices into a table of the (2g - 1)^2 row and column offsets between two patches."""
    rows, cols = torch.meshgrid(torch.arange(grid), torch.arange(grid), indexing="ij")
    dr = rows.reshape(-1)[:, None] - rows.reshape(-1)[None, :] + grid - 1
    dc = cols.reshape(-1)[:, None] - cols.reshape(-1)[None, :] + grid - 1
    return dr * (2 * grid - 1) + dc


class Attention(nn.Module):
    """Multi-head self-attention, with an optional learned bias per head for each patch-to-patch offset.

    The bias (Shaw et al. 2018; Raffel et al. 2020) lets a patch attend to "the patch two to my left"
    without recovering that offset from the absolute sinusoidal encodings; it is 0 for every pair
    that involves a word token. An addition to the paper's model, on in the CPU config and off in the
    paper config (``TransformerConfig.relative_bias``).
    """

    def __init__(self, dim: int, heads: int, dropout: float = 0.0, grid: int | None = None) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.grid = grid
        if grid:
            self.rel_bias = nn.Parameter(torch.zeros(heads, (2 * grid - 1) ** 2))
            self.register_buffer("rel_index", relative_offsets(grid), persistent=False)
            self._cached_bias: torch.Tensor | None = None
            self._cached_key: tuple | None = None

    def _offset_mask(self, length: int) -> torch.Tensor:
        """(1, heads, length, length): the learned bias of each patch pair, 0 wherever a word token is involved."""
        patches = self.grid * self.grid
        mask = self.rel_bias.new_zeros(1, self.heads, length, length)
        mask[0, :, :patches, :patches] = self._patch_bias()
        return mask

    def _patch_bias(self) -> torch.Tensor:
        """(heads, g*g, g*g): the offset table gathered for every patch pair.

        The gather costs about 2 ms a layer on one core; without autograd (evaluation, the guided
        agent) its result is kept until the table changes (its version counter moves on every
        optimiser step and state-dict load)."""
        if torch.is_grad_enabled():
            return self.rel_bias[:, self.rel_index]
        key = (self.rel_bias._version, self.rel_bias.data_ptr())
        if self._cached_key != key:
            self._cached_bias, self._cached_key = self.rel_bias[:, self.rel_index], key
        return self._cached_bias

    def _mask(self, length: int, padding: torch.Tensor | None) -> torch.Tensor | None:
        mask = self._offset_mask(length) if self.grid else None
        if padding is not None:
            pad = torch.zeros(padding.shape[0], 1, 1, length, device=padding.device)
            pad = pad.masked_fill(padding[:, None, None, :], float("-inf"))
            mask = pad if mask is None else mask + pad
        return mask

    def forward(self, x: torch.Tensor, padding: torch.Tensor | None) -> torch.Tensor:
        b, length, dim = x.shape
        q, k, v = self.qkv(x).view(b, length, 3, self.heads, dim // self.heads).permute(2, 0, 3, 1, 4)
        dropout = self.dropout if self.training else 0.0
        mask = self._mask(length, padding)
        if self.grid and not dropout:
            out = _biased_attention(q, k, v, mask)
        else:
            out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=dropout)
        return self.out(out.transpose(1, 2).reshape(b, length, dim))


def _biased_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """softmax(q k^T / sqrt(d) + mask) v, written out.

    It gives exactly what ``scaled_dot_product_attention`` gives with a float mask (forward and
    backward), but a mask that needs a gradient (the learned bias) sends that call to its generic
    kernel, whose guard against all-masked rows costs about a tenth of a CPU training step.
    No row is all masked here: the patches are never padding.
    """
    scores = torch.matmul(q, k.transpose(-1, -2)) * q.shape[-1] ** -0.5 + mask
    return torch.matmul(torch.softmax(scores, dim=-1), v)


class PreNormLayer(nn.Module):
    """x + Attn(LN(x)), then x + FF(LN(x)): the pre-norm Transformer layer."""

    def __init__(self, dim: int, ff: int, heads: int, dropout: float, attention_dropout: float = 0.0,
                 grid: int | None = None) -> None:  # fmt: skip
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, heads, attention_dropout, grid)
        self.norm2 = nn.LayerNorm(dim)
        self.ff = nn.Sequential(nn.Linear(dim, ff), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff, dim))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, padding: torch.Tensor | None) -> torch.Tensor:
        x = x + self.drop(self.attn(self.norm1(x), padding))
        return x + self.drop(self.ff(self.norm2(x)))


class Encoder(nn.Module):
    """A stack of pre-norm layers with a final LayerNorm."""

    def __init__(self, layers: int, dim: int, ff: int, heads: int, dropout: float, attention_dropout: float = 0.0,
                 grid: int | None = None) -> None:  # fmt: skip
        super().__init__()
        self.layers = nn.ModuleList(
            PreNormLayer(dim, ff, heads, dropout, attention_dropout, grid) for _ in range(layers)
        )
        self.norm = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, padding: torch.Tensor | None) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, padding)
        return self.norm(x)


def patchify(images: torch.Tensor, patch: int) -> torch.Tensor:
    """(B, C, n, n) -> (B, L, C * k * k): non-overlapping k x k tiles, row by row (App. A.1)."""
    b, c, n, _ = images.shape
    g = n // patch
    tiles = images.reshape(b, c, g, patch, g, patch).permute(0, 2, 4, 1, 3, 5)
    return tiles.reshape(b, g * g, c * patch * patch)


def unpatchify(values: torch.Tensor, grid: int, patch: int) -> torch.Tensor:
    """R of Eq. (1): (B, L, D) per-patch values -> (B, D, n, n), each copied over its k x k pixels."""
    b, _, d = values.shape
    maps = values.transpose(1, 2).reshape(b, d, grid, grid)
    return maps.repeat_interleave(patch, dim=2).repeat_interleave(patch, dim=3)


class TransformerMasker(nn.Module):
    """Image + command -> grasp and place mask logits and state-reconstruction logits (Eq. 1)."""

    def __init__(self, config: TransformerConfig = CPU_CONFIG) -> None:
        super().__init__()
        c = config
        self.config = c
        self.patch_proj = nn.Linear(c.in_channels * c.patch * c.patch, c.hidden)
        self.token_proj = nn.Linear(c.embed_dim, c.hidden)
        flat = c.positions == "flat"
        patch_pos = sinusoidal_encoding(c.grid**2, c.hidden) if flat else grid_encoding(c.grid, c.hidden)
        self.register_buffer("patch_pos", patch_pos, persistent=False)
        self.register_buffer("token_pos", sinusoidal_encoding(256, c.hidden), persistent=False)
        self.drop = nn.Dropout(c.dropout)
        grid = c.grid if c.relative_bias else None
        self.shared = Encoder(c.shared_layers, c.hidden, c.ff, c.heads, c.dropout, c.attention_dropout, grid)
        self.split = nn.ModuleDict(
            {t: Encoder(c.split_layers, c.hidden, c.ff, c.heads, c.dropout, c.attention_dropout, grid)
             for t in ("grasp", "place")}
        )  # fmt: skip
        self.mask_head = nn.ModuleDict({t: nn.Linear(c.hidden, 2) for t in ("grasp", "place")})
        self.state_head = nn.ModuleDict({t: nn.Linear(c.hidden, c.num_classes) for t in ("grasp", "place")})
        small_init_(self, c.hidden)
        for name, param in self.named_parameters():
            if name.endswith("rel_bias"):
                nn.init.zeros_(param)  # no offset preferred at the start

    def forward(
        self, images: torch.Tensor, tokens: torch.Tensor, padding: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """``images`` (B, C, n, n); ``tokens`` (B, T, embed_dim); ``padding`` (B, T) True at pad tokens.

        Returns patch-level logits ``{t}_mask`` (B, 2, g, g) and ``{t}_state`` (B, C, g, g) for t in
        grasp, place; :func:`unpatchify` (R) or :func:`to_pixels` spreads them over the image.
        """
        c = self.config
        b = images.shape[0]
        if images.shape[1:] != (c.in_channels, c.image_size, c.image_size):
            raise ValueError(
                f"images have shape {tuple(images.shape[1:])}; expected ({c.in_channels}, {c.image_size}, "
                f"{c.image_size})"
            )
        patches = self.patch_proj(patchify(images, c.patch)) + self.patch_pos
        words = self.token_proj(tokens) + self.token_pos[: tokens.shape[1]]
        x = self.drop(torch.cat([patches, words], dim=1))
        pad = None
        if padding is not None:
            pad = torch.cat([torch.zeros(b, patches.shape[1], dtype=torch.bool, device=padding.device), padding], 1)
        shared = self.shared(x, pad)
        out = {}
        length = patches.shape[1]
        for t in ("grasp", "place"):
            h = self.split[t](shared, pad)[:, :length]
            out[f"{t}_mask"] = self.mask_head[t](h).transpose(1, 2).reshape(b, 2, c.grid, c.grid)
            out[f"{t}_state"] = self.state_head[t](h).transpose(1, 2).reshape(b, c.num_classes, c.grid, c.grid)
        return out

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def describe(self) -> dict:
        return asdict(self.config)


def to_pixels(patch_logits: torch.Tensor, size: int) -> torch.Tensor:
    """R for a (B, D, g, g) patch map: copy every value over its pixels of a ``size`` x ``size`` image."""
    factor = size // patch_logits.shape[-1]
    return patch_logits.repeat_interleave(factor, dim=2).repeat_interleave(factor, dim=3)


def noam_lr(step: int, hidden: int, warmup: int, factor: float = 1.0) -> float:
    """Vaswani et al.'s schedule: linear warmup for ``warmup`` steps, then decay as step^-0.5."""
    step = max(step, 1)
    return factor * hidden**-0.5 * min(step**-0.5, step * warmup**-1.5)


def _patch_fractions(target: torch.Tensor, grid: int, classes: int) -> torch.Tensor:
    """(B, n, n) class ids -> (B, classes, g, g): the share of each class among each patch's pixels."""
    b, n, _ = target.shape
    factor = n // grid
    cell = torch.arange(n, device=target.device) // factor
    patch = (cell[:, None] * grid + cell[None, :]).view(1, n, n)
    sample = torch.arange(b, device=target.device).view(b, 1, 1)
    index = (sample * classes + target.long()) * (grid * grid) + patch
    counts = torch.bincount(index.reshape(-1), minlength=b * classes * grid * grid)
    return counts.view(b, classes, grid, grid).float() / (factor * factor)


def soft_cross_entropy(
    logits: torch.Tensor, fractions: torch.Tensor, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """Pixel-wise cross-entropy of Eq. (2), computed once per patch.

    Every pixel of a patch shares the patch's logits (R copies them), so the
    mean over pixels of the (class-weighted) cross-entropy equals a per-patch
    cross-entropy against the patch's class shares ``fractions``, with the
    same class weights. ``weight``: one per class; the mean is normalised by the
    summed weights of the targets, as :func:`torch.nn.functional.cross_entropy` does.
    """
    w = fractions if weight is None else fractions * weight.view(1, -1, 1, 1)
    return -(w * F.log_softmax(logits, 1)).sum() / w.sum()


def location_loss(logits: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
    """lgm_lite's addition to Eq. (2): cross-entropy of one softmax over every location of the map.

    ``logits`` (B, 2, g, g) mask logits; ``positive`` (B, g, g) each location's share of target pixels.
    The metrics of §5.1 read only the argmax of a mask, but Eq. (2) scores each location on its
    own, so two candidate blocks can both be called likely at no cost. Here the locations compete:
    the log-odds of every location share one softmax, whose target is the mask spread evenly
    over its pixels.
    """
    odds = (logits[:, 1] - logits[:, 0]).flatten(1)
    target = positive.flatten(1)
    target = target / target.sum(1, keepdim=True).clamp_min(1e-8)
    return -(target * F.log_softmax(odds, 1)).sum(1).mean()


def loss_eq2(
    out: dict[str, torch.Tensor],
    targets: dict[str, torch.Tensor],
    reconstruction_weight: float = 0.1,
    positive_weight: float = 5.0,
    location_weight: float = 0.0,
) -> torch.Tensor:
    """Eq. (2): per-pixel mask cross-entropy + lambda * state cross-entropy, summed over grasp and place.

    ``out`` holds logits ``{t}_mask`` (B, 2, g, g) and ``{t}_state`` (B, C, g, g), per patch or per
    pixel; ``targets`` holds ``{t}_mask`` (B, n, n) in {0, 1} and ``{t}_state`` (B, n, n) class ids at a
    resolution that is a multiple of g. The rare positive pixels get ``positive_weight``. The value
    is the per-pixel loss at the targets' resolution (see :func:`soft_cross_entropy`), plus
    ``location_weight`` times :func:`location_loss` (0 in the paper).
    """
    total = 0.0
    for t in ("grasp", "place"):
        logits = out[f"{t}_mask"]
        weight = torch.tensor([1.0, positive_weight], device=logits.device)
        fractions = _patch_fractions(targets[f"{t}_mask"], logits.shape[-1], 2)
        total = total + soft_cross_entropy(logits, fractions, weight)
        if location_weight > 0:
            total = total + location_weight * location_loss(logits, fractions[:, 1])
        if reconstruction_weight > 0:
            state = out[f"{t}_state"]
            fractions = _patch_fractions(targets[f"{t}_state"], state.shape[-1], state.shape[1])
            total = total + reconstruction_weight * soft_cross_entropy(state, fractions)
    return total
