"""Where the guided policy's masks come from (§5.1): a trained masker, the reference masks, or none.

A mask source maps an observation and a command to two 224 x 224 maps of the
probability of "act here", one for the grasp and one for the place
(:class:`PredictedMasks`):

* :class:`NetworkMasks`: a trained Transformer or UNet masker (Eq. (1)). Its
  positive-class softmax at the network's 112 x 112 is copied over 2 x 2 pixels.
* :class:`ReferenceMasks`: the targets of §4.1 built from the simulator's state
  (the grasped block's footprint; the footprint of the block to stack on, or a
  block-sized square in line with the row). Not in the paper: a diagnostic that
  shows what the fusion and SPOT-Q achieve with perfect masks, and the fast
  masker the tests use.
* RL only (the paper's baseline) has no mask source: ``None``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from lgm_lite.commands.targets import footprint, square_mask
from lgm_lite.guide import GUIDE_MODELS
from lgm_lite.guide.commands import parse_guide_command
from lgm_lite.masker.transfer import SHIFTED_MASKERS  # the masker shipped for the shifted camera (App. B.4)
from lgm_lite.world import tasks
from lgm_lite.world.camera import Observation
from lgm_lite.world.oracle import ROW_SPACING
from lgm_lite.world.scene import BlockWorld

DEFAULT_MASKERS = {"transformer": "masker_transformer_language.safetensors",
                   "unet": "masker_unet_language.safetensors"}  # fmt: skip
"""The guided agent's shipped maskers (files in ``provenance.CHECKPOINTS_DIR``): both tasks, trained on templates mixed
with seen paraphrases and side commands, on MiniLM's contextual features, so that they read free-form commands.
Table 1's template-only maskers (``masker_transformer``, ``masker_unet``) stay beside them; each card's
``language`` says which is which."""


def shipped_masker(model: str, domain: str = "sim") -> Path:
    """The shipped masker checkpoint of ``model`` for the camera ``domain``: :data:`DEFAULT_MASKERS` or
    :data:`SHIFTED_MASKERS`. A model with none for that domain raises ``MaskerError`` naming what there is."""
    from lgm_lite.masker.model import MaskerError
    from lgm_lite.provenance import CHECKPOINTS_DIR

    shipped = SHIFTED_MASKERS if domain == "shifted" else DEFAULT_MASKERS
    if model not in shipped:
        raise MaskerError(f"no {model} masker is shipped for the {domain} domain; expected --model "
                          f"{' or '.join(shipped)}, or --masker PATH")  # fmt: skip
    return CHECKPOINTS_DIR / shipped[model]



@dataclass
class PredictedMasks:
    """Probability of "act here" per pixel (224 x 224) for the grasp and for the place."""

    grasp: np.ndarray
    place: np.ndarray


class MaskSource(Protocol):
    def __call__(self, obs: Observation, command: str) -> PredictedMasks: ...


class NetworkMasks:
    """A trained masker (:func:`lgm_lite.masker.model.load_masker`) as a mask source."""

    def __init__(self, masker) -> None:
        self.masker = masker
        self.name = masker.model_name

    def prime(self, command: str, hidden: tuple) -> None:
        """Hand the masker MiniLM's states of ``command`` (all layers, as the reader computed them), so a
        contextual masker does not encode the same command a second time."""
        encoder = self.masker.encoder
        encoder.remember(command, hidden[encoder.layer])

    def __call__(self, obs: Observation, command: str) -> PredictedMasks:
        import torch

        from lgm_lite.commands.augment import encode_input

        image = torch.from_numpy(encode_input(obs.color, obs.depth))[None]
        with torch.no_grad():
            out = self.masker(image, [command])
        maps = []
        for t in ("grasp", "place"):
            prob = torch.softmax(out[f"{t}_mask"], dim=1)[0, 1].numpy().astype(np.float64)
            factor = obs.depth.shape[0] // prob.shape[0]
            maps.append(np.repeat(np.repeat(prob, factor, axis=0), factor, axis=1))
        return PredictedMasks(*maps)


class ReferenceMasks:
    """The §4.1 reference masks from the simulator's true block poses (a diagnostic; an upper bound for stacks)."""

    name = "reference"

    def __init__(self, world: BlockWorld) -> None:
        self.world = world

    def __call__(self, obs: Observation, command: str) -> PredictedMasks:
        task, a, b = parse_guide_command(command)
        world = self.world
        states = world.block_states()
        poses = np.array([[*s.position, *s.orientation] for s in states], dtype=np.float64)
        ia, ib = world.block(a).index, world.block(b).index
        grasp = footprint(poses[ia], world.workspace)
        if task == "stacks":
            place = footprint(poses[ib], world.workspace)
        else:
            place = square_mask(world.workspace.world_to_pixel(*self._row_slot(ia, ib)))
        return PredictedMasks(grasp.astype(np.float64), place.astype(np.float64))

    def _row_slot(self, a: int, b: int) -> tuple[float, float]:
        """Where *a* should stand next to *b*: in line with *b*'s row, away from it, or the freest side."""
        states = self.world.block_states()
        xy = [np.asarray(s.position[:2]) for s in states]
        for row in tasks.rows(states):
            if b in row and len(row) >= 2 and a not in row and row.index(b) in (0, len(row) - 1):
                inner = row[1] if row[0] == b else row[-2]
                away = (xy[b] - xy[inner]) / max(float(np.linalg.norm(xy[b] - xy[inner])), 1e-9)
                return tuple(xy[b] + away * ROW_SPACING)
        ws = self.world.workspace
        best, best_room = None, -1.0
        for k in range(16):
            angle = states[b].yaw + k * math.pi / 8
            slot = xy[b] + ROW_SPACING * np.array([math.cos(angle), math.sin(angle)])
            room = min((float(np.linalg.norm(slot - xy[i])) for i in range(len(xy)) if i not in (a, b)), default=1.0)
            edge = min(slot[0] - ws.x_min, ws.x_max - slot[0], slot[1] - ws.y_min, ws.y_max - slot[1])
            room = min(room, 2 * edge)
            if room > best_room:
                best, best_room = slot, room
        return tuple(best)


def load_mask_source(model: str, world: BlockWorld, path: str | Path | None = None,
                     domain: str = "sim") -> MaskSource | None:  # fmt: skip
    """The mask source for ``model`` (one of :data:`GUIDE_MODELS`); None for RL only.

    ``path`` overrides the shipped checkpoint for ``domain`` (:func:`shipped_masker`); a missing or broken one
    raises :class:`lgm_lite.masker.model.MaskerError` with one line naming the file.
    """
    if model == "rl-only":
        return None
    if model == "reference":
        return ReferenceMasks(world)
    if model not in DEFAULT_MASKERS:
        raise ValueError(f"unknown model {model!r}; expected one of {', '.join(GUIDE_MODELS)}")
    from lgm_lite.masker.model import MaskerError, load_masker

    checkpoint = Path(path) if path is not None else shipped_masker(model, domain)
    masker, card = load_masker(checkpoint)
    if card.get("model") != model:
        raise MaskerError(f"{checkpoint} holds a {card.get('model')!r} masker; expected a {model!r} one")
    return NetworkMasks(masker)


def masker_checkpoint(model: str = "transformer", steps: int = 30, progress: bool = False) -> tuple[Path, bool]:
    """The shipped masker checkpoint for ``model`` if it is there, else a tiny one trained now (and cached).

    Returns ``(path, shipped)``. The stand-in is trained for ``steps`` steps on small
    cached oracle datasets of both tasks: enough to run everything, not to do well.
    """
    from lgm_lite.provenance import CHECKPOINTS_DIR

    shipped = CHECKPOINTS_DIR / DEFAULT_MASKERS[model]
    if shipped.is_file() and shipped.with_suffix(".json").is_file():
        return shipped, True
    from lgm_lite.commands.build import ensure_dataset
    from lgm_lite.masker.train import MaskerConfig, train_masker
    from lgm_lite.provenance import cache_dir

    out = cache_dir() / "guide" / f"tiny_{model}_{steps}"
    if not out.with_suffix(".safetensors").is_file():
        data = [ensure_dataset(t, seed=0, pairs=16, source="oracle", progress=progress) for t in ("stacks", "rows")]
        train_masker(data, out, MaskerConfig(model=model, epochs=1, max_steps=steps, batch=8, threads=1),
                     progress=progress)  # fmt: skip
    return out.with_suffix(".safetensors"), False
