"""A masker: command embeddings + a VGP network (Transformer or UNet), saved as safetensors with its card inside.

The dataset's 224 x 224 inputs are average-pooled to the network's resolution
(112 x 112 for the CPU Transformer, 56 x 56 for the UNet); targets are pooled to match (a pixel is
positive if any of its 2 x 2 pixels is).
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from lgm_lite.checkpoints import (
    CardError,
    Field,
    check_card,
    check_fit,
    check_value,
    clip,
    read_card,
    read_checkpoint,
    shorten,
    show_path,
    write_checkpoint,
)
from lgm_lite.masker import EMBEDDINGS, MODELS
from lgm_lite.masker.embeddings import MINILM_DIM, MINILM_LAYERS, CommandEncoder, Vocabulary, check_kind
from lgm_lite.masker.transformer import CPU_CONFIG, PAPER_CONFIG, TransformerConfig, TransformerMasker, to_pixels
from lgm_lite.masker.unet import UNetConfig, UNetMasker

KIND = "masker"


class MaskerError(ValueError):
    """A masker checkpoint that is missing, corrupt or of another kind."""


SHAPE_KEYS = ("image_size", "in_channels", "patch", "num_classes")
"""Network sizes another dataset may change (the Bisk et al. data: 64 x 64 one-hot states, 21 classes)."""


def build_network(model: str, config: str, embed_dim: int, shape: dict | None = None) -> nn.Module:
    """The VGP network of ``model`` in the named config, with ``shape`` overriding fields of its config.

    ``shape`` may name any field of :class:`TransformerConfig` or :class:`UNetConfig` (a checkpoint's
    card stores them all); :data:`SHAPE_KEYS` are the ones another dataset changes.
    """
    shape = {k: v for k, v in (shape or {}).items() if k != "embed_dim"}
    base = base_config(model, config)
    kind = type(base)
    if model == "unet":
        shape.pop("patch", None)
    unknown = set(shape) - set(base.__dict__)
    if unknown:
        raise ValueError(f"unknown network sizes {sorted(unknown)}; expected fields of {kind.__name__}")
    net = TransformerMasker if model == "transformer" else UNetMasker
    return net(kind(**{**base.__dict__, "embed_dim": embed_dim, **shape}))


def base_config(model: str, config: str) -> TransformerConfig | UNetConfig:
    """The sizes of ``model``'s network in the named config (``"cpu"`` or ``"paper"``), before any override."""
    if model == "transformer":
        return PAPER_CONFIG if config == "paper" else CPU_CONFIG
    if model == "unet":
        return UNetConfig()
    raise ValueError(f"unknown model {model!r}; expected one of {', '.join(MODELS)}")


def network_side(model: str, config: str, shape: dict | None = None) -> int:
    """The input side of ``model``'s network in the named config (``shape`` may override it), without building it."""
    return int((shape or {}).get("image_size", base_config(model, config).image_size))


class Masker(nn.Module):
    """Image (B, 4, 224, 224) + commands -> grasp/place mask and state logits at the network's resolution."""

    def __init__(
        self, model: str, embed: str, vocabulary: Vocabulary | None, config: str = "cpu", shape: dict | None = None,
        layer: int = MINILM_LAYERS,
    ) -> None:
        super().__init__()
        self.model_name, self.embed_kind, self.config_name = model, check_kind(embed), config
        self.shape = dict(shape or {})
        self.encoder = CommandEncoder(embed, vocabulary, dim=64, layer=layer)
        self.net = build_network(model, config, self.encoder.dim, self.shape)
        self.size = self.net.config.image_size
        self.channels = self.net.config.in_channels

    def prepare(self, images: torch.Tensor) -> torch.Tensor:
        """Average-pool a (B, C, S, S) batch to the network's side (S a multiple of it)."""
        if (images.ndim != 4 or images.shape[1] != self.channels or images.shape[2] != images.shape[3]
                or images.shape[-1] % self.size):  # fmt: skip
            expected = "(B, 4, 224, 224) colour + depth" if self.channels == 4 else f"(B, {self.channels}, S, S)"
            raise ValueError(f"images have shape {tuple(images.shape)}; expected {expected}, S a multiple of "
                             f"{self.size}")  # fmt: skip
        factor = images.shape[-1] // self.size
        return F.avg_pool2d(images, factor) if factor > 1 else images

    def logits(self, images: torch.Tensor, commands: list[str]) -> dict[str, torch.Tensor]:
        """The network's own outputs: per patch for the Transformer, per pixel for the UNet (for the loss)."""
        check_batch(images, commands)
        tokens, padding = self.encoder(commands)
        return self.net(self.prepare(images), tokens, padding)

    def forward(self, images: torch.Tensor, commands: list[str]) -> dict[str, torch.Tensor]:
        """Mask and state logits per pixel at the network's resolution (R applied for the Transformer)."""
        return {k: to_pixels(v, self.size) for k, v in self.logits(images, commands).items()}

    def card(self) -> dict:
        vocab = self.encoder.vocabulary.itos if self.encoder.vocabulary is not None else None
        return {"kind": KIND, "model": self.model_name, "embed": self.embed_kind, "config": self.config_name,
                "shape": {k: v for k, v in self.net.config.__dict__.items() if k != "embed_dim"},
                "vocabulary": vocab,
                **({"minilm_layer": self.encoder.layer} if self.embed_kind == "contextual" else {})}  # fmt: skip


def check_batch(images: object, commands: object) -> None:
    """A batch the masker can read: a float32 tensor of images and a list of as many command strings; else one
    line of :class:`MaskerError` naming what was given (a numpy array, one string, a count that differs)."""
    if not isinstance(images, torch.Tensor) or images.dtype != torch.float32:
        given = type(images).__name__ if not isinstance(images, torch.Tensor) else f"a {images.dtype} tensor"
        raise MaskerError(f"images are {given}; expected a float32 torch tensor (B, C, S, S), e.g. "
                          "torch.from_numpy(array).float()")  # fmt: skip
    if isinstance(commands, str) or not isinstance(commands, (list, tuple)):
        raise MaskerError(f"commands are {type(commands).__name__} {str(commands)[:40]!r}; expected a list of "
                          "strings, one per image")  # fmt: skip
    if not commands or len(commands) != len(images) or not all(isinstance(c, str) for c in commands):
        raise MaskerError(f"{len(images)} images and {len(commands)} commands "
                          f"({', '.join(sorted({type(c).__name__ for c in commands})) or 'none'}); expected one "
                          "command string per image, at least one")  # fmt: skip


def pool_targets(batch: dict, size: int) -> dict[str, torch.Tensor]:
    """Targets at ``size`` x ``size``: masks by max-pooling, state maps by taking every k-th pixel."""
    out = {}
    for t in ("grasp", "place"):
        mask = batch[f"{t}_mask"].float()
        factor = mask.shape[-1] // size
        out[f"{t}_mask"] = F.max_pool2d(mask[:, None], factor)[:, 0] if factor > 1 else mask
        out[f"{t}_state"] = batch[f"{t}_state"][:, factor // 2 :: factor, factor // 2 :: factor]
    return out


CARD_SIZE_LIMIT = 4096
"""The largest network size (``shape`` field) a card may give: far above any trained masker, low enough that
a corrupt card cannot ask for a network that fills the memory before its tensors are compared."""
CARD_MAX_LAYERS = 32
"""The most layers (a Transformer's ``*_layers``, a UNet's ``levels``) a card may give: far above any trained
masker (2 + 2 + 2 layers, 3 levels), few enough that even building the network's shapes stays quick."""
CARD: dict[str, Field] = {
    "model": Field("string", required=True, choices=MODELS),
    "embed": Field("string", required=True, choices=EMBEDDINGS),
    "config": Field("string", choices=("cpu", "paper")),
    "shape": Field("object"),
    "vocabulary": Field("list", nullable=True, items=Field("string")),
    "minilm_layer": Field("integer", low=0, high=MINILM_LAYERS),
    "train_config": Field("object"), "tasks": Field("list", items=Field("string")),
    "epoch": Field("integer", low=0), "step": Field("integer", low=0), "git_commit": Field("string"),
    "command": Field("string"), "data": Field("list", items=Field("string")), "bisk_run": Field("object"),
    "init": Field("object"), "test": Field("object"), "language": Field("string"),
    "mix": Field("list", items=Field("string")), "train_results": Field("string"),
}  # fmt: skip
"""A masker card (:meth:`Masker.card` plus what training adds); :func:`check_masker_card` also checks
``shape`` against the model's config and ``vocabulary`` against the embedding. Other top-level fields
are allowed and kept."""


def check_masker_card(card: dict) -> None:
    """The checks of a masker card that depend on other fields; raises :class:`CardError` naming the field."""
    if card["embed"] == "learned":
        vocab = card.get("vocabulary")
        if not vocab:
            raise CardError(f"field 'vocabulary' is {shorten(vocab)}; expected the word list of learned embeddings")
        if Vocabulary(vocab).itos != vocab:
            raise CardError(f"field 'vocabulary' is {shorten(vocab)}; expected <pad>, <unk>, then distinct "
                            "words in sorted order")  # fmt: skip
    base = base_config(card["model"], card.get("config", "cpu"))
    check_value(card.get("shape", {}), Field("object", closed=True, fields=shape_fields(base)), "shape")


def shape_fields(base: TransformerConfig | UNetConfig) -> dict[str, Field]:
    """The fields a card's ``shape`` may give for a network of ``base``'s kind, typed as its defaults are."""
    fields = {}
    for name, default in base.__dict__.items():
        if isinstance(default, bool):
            fields[name] = Field("boolean")
        elif isinstance(default, int):
            layers = name.endswith("_layers") or name == "levels"
            fields[name] = Field("integer", low=0 if name.endswith("_layers") else 1,
                                 high=CARD_MAX_LAYERS if layers else CARD_SIZE_LIMIT)  # fmt: skip
        elif isinstance(default, float):
            fields[name] = Field("number", low=0, high=0.999) if "dropout" in name else Field("number")
        else:
            fields[name] = Field("string")
    if isinstance(base, UNetConfig):
        fields["patch"] = Field("integer", low=1, high=CARD_SIZE_LIMIT)  # build_network ignores it for the UNet
    return fields


def save_masker(masker: Masker, path: str | Path, extra: dict) -> Path:
    """Write ``path`` (.safetensors, the card inside) in one rename, and its ``.json`` copy.

    The card is checked first (:data:`CARD`), so that no checkpoint is written that would not load.
    """
    return write_checkpoint(masker.state_dict(), path, _card_to_write({**masker.card(), **extra}, path))


def copy_masker(source: str | Path, target: str | Path, updates: dict) -> Path:
    """Copy the checkpoint ``source`` to ``target`` with ``updates`` merged into its card (e.g. test metrics
    when shipping), weights and card together in one rename (:func:`lgm_lite.checkpoints.write_checkpoint`).

    Copying the file's bytes and editing only the ``.json`` beside it would leave the embedded card, which
    loading reads, without the updates.
    """
    state, card = read_checkpoint(source, KIND, MaskerError, "masker train", CARD, check_masker_card)
    return write_checkpoint(state, target, _card_to_write({**card, **updates}, target))


def _card_to_write(card: dict, path: str | Path) -> dict:
    """``card`` if it would load again; else a one-line :class:`MaskerError`, before anything is written."""
    try:
        check_card(card, KIND, CARD)
        check_masker_card(card)
    except CardError as exc:
        raise MaskerError(f"checkpoint card for {show_path(path)}: {exc}") from None
    return card


def read_masker_card(path: str | Path) -> dict:
    """A masker checkpoint's checked card without its weights or its network (cheap: no MiniLM, no tensors).

    The card embedded in the file, or for a legacy file the ``.json`` beside it: never read that copy
    directly, as it can lag the file (:mod:`lgm_lite.checkpoints`).
    """
    return read_card(path, KIND, MaskerError, "masker train", CARD, check_masker_card)


def _check_network_fits(card: dict, state: dict, path: Path) -> None:
    """The file's network tensors against the network the card describes, built on the meta device (shapes,
    no memory) before the real one: a corrupt card cannot ask for a network that fills the memory."""
    dim = 64 if card["embed"] == "learned" else MINILM_DIM  # the command encoder's width (CommandEncoder)
    try:
        with torch.device("meta"):
            net = build_network(card["model"], card.get("config", "cpu"), dim, card.get("shape"))
    except Exception as exc:  # noqa: BLE001 - any failure to build from the card's sizes is a bad card
        reason = clip(str(exc) or type(exc).__name__)
        raise MaskerError(f"masker checkpoint {show_path(path)} has a card that names no valid model "
                          f"({reason})") from None  # fmt: skip
    expected = {f"net.{k}": v for k, v in net.state_dict().items()}
    check_fit({k: v for k, v in state.items() if k.startswith("net.")}, expected, path, MaskerError,
              f"{card['model']} masker")  # fmt: skip


def load_masker(path: str | Path) -> tuple[Masker, dict]:
    """Load a masker and its card; a clear one-line :class:`MaskerError` names what is wrong.

    The card is checked against :data:`CARD` before any network is built, the weights for NaN and inf, and
    the tensors against the network the card describes (the first missing, unexpected or mis-shaped one).
    """
    state, card = read_checkpoint(path, KIND, MaskerError, "masker train", CARD, check_masker_card)
    path = Path(path).with_suffix(".safetensors")
    # the stored word list is <pad>, <unk>, then sorted words: rebuilding from it gives the same indices
    vocab = Vocabulary(card["vocabulary"]) if card.get("vocabulary") else None
    _check_network_fits(card, state, path)
    try:
        masker = Masker(card["model"], card["embed"], vocab, card.get("config", "cpu"), card.get("shape"),
                        card.get("minilm_layer", MINILM_LAYERS))
    except (TypeError, ValueError, AssertionError, RuntimeError) as exc:
        reason = clip(str(exc) or type(exc).__name__)
        raise MaskerError(f"masker checkpoint {show_path(path)} has a card that names no valid model "
                          f"({reason})") from None  # fmt: skip
    check_fit(state, masker.state_dict(), path, MaskerError, f"{card['model']} masker")
    masker.load_state_dict(state)
    masker.eval()
    return masker, card
