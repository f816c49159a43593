"""Training and evaluating maskers with Eq. (2) and the VGP metrics of §5.1.

Training runs epochs over the (augmented) train split under a wall-clock
budget, evaluates block accuracy and IES on dev after each epoch, and keeps
the best checkpoint (by block accuracy, then IES). The Transformer follows
the Noam warmup schedule (Vaswani et al. 2017, as in App. A.2); the UNet uses
a constant Adam rate. Two additions of lgm_lite are off unless asked for: a
cooldown of either rate to 0 at the end of the time cap, and the location loss
of :func:`~lgm_lite.masker.transformer.location_loss` (the Bisk cells' ``lgm``
recipe turns both on).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lgm_lite.commands.dataset import CommandDataset, load_split
from lgm_lite.masker.data import TrainingSet
from lgm_lite.masker.embeddings import MINILM_LAYERS, Vocabulary
from lgm_lite.masker.metrics import bootstrap_interval, chosen_block, ies_at_input
from lgm_lite.masker.model import Masker, network_side, pool_targets, save_masker
from lgm_lite.masker.transformer import loss_eq2, noam_lr
from lgm_lite.provenance import git_commit
from lgm_lite.world.geometry import BLOCK_SIZE, PIXEL_SIZE

STRICTLY_POSITIVE = frozenset({"minutes", "noam_factor", "unet_lr", "train_fraction"})
"""MaskerConfig fields that must lie above 0, not merely at 0 or more."""


@dataclass
class MaskerConfig:
    model: str = "transformer"
    embed: str = "learned"
    config: str = "cpu"
    epochs: int = 30
    minutes: float = 10.0
    batch: int = 16
    warmup: int = 400
    noam_factor: float = 0.6
    """Scale of the Noam rate; 0.6 learns the row places in fewer steps than 0.3 (1.0 diverged early)."""
    unet_lr: float = 1e-3
    reconstruction_weight: float = 0.1
    positive_weight: float = 5.0
    seed: int = 0
    threads: int = 2
    max_steps: int | None = None
    """Stop after this many steps (quick runs); None for no limit."""
    location_weight: float = 0.0
    """lgm_lite's addition: weight of :func:`~lgm_lite.masker.transformer.location_loss` in the loss; 0 is Eq. (2)."""
    cooldown: float = 0.0
    """lgm_lite's addition: the rate falls linearly to zero over this last share of the budget
    (:func:`cooldown_factor`); 0 keeps the paper's schedules."""
    minilm_layer: int = MINILM_LAYERS
    """``contextual`` embeddings: the MiniLM layer whose hidden states they are (6, the last, by default;
    :mod:`lgm_lite.masker.embeddings`)."""
    dropout: float | None = None
    """The network's dropout rate (App. A.2's dropout, both models), or None for the config's (0.1)."""
    init: str | None = None
    """lgm_lite's addition: a masker checkpoint to start from. Every tensor whose name and shape match is copied;
    the rest (e.g. the word projection when the embeddings change) starts fresh (:func:`init_from`)."""
    train_fraction: float = 1.0
    """lgm_lite's addition: train on this share of each train split's recorded pairs (seeded by ``seed``,
    :meth:`~lgm_lite.commands.dataset.CommandDataset.subset`), for the data-efficiency curve; 1 is all."""
    language: str = "template"
    """The training commands: ``template`` (§4.1's two templates, the paper's data) or ``mixed`` (each example
    also under seen paraphrases and side commands, :func:`~lgm_lite.masker.language_mix.mixed_training_set`)."""

    def __post_init__(self) -> None:
        """Refuse a value no run can use, in one line naming the field (the CLI's types check the same)."""
        ranges = {"epochs": (1, None, int), "batch": (1, None, int), "threads": (1, None, int),
                  "warmup": (0, None, int), "seed": (0, None, int), "minilm_layer": (0, MINILM_LAYERS, int),
                  "minutes": (0, None, float), "noam_factor": (0, None, float), "unet_lr": (0, None, float),
                  "reconstruction_weight": (0, None, float), "positive_weight": (0, None, float),
                  "location_weight": (0, None, float), "cooldown": (0, 1, float), "train_fraction": (0, 1, float),
                  "max_steps": (1, None, int), "dropout": (0, 1, float)}  # fmt: skip
        for name, (low, high, kind) in ranges.items():
            value = getattr(self, name)
            if value is None and name in ("max_steps", "dropout"):
                continue
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok = number and (kind is float or isinstance(value, int)) and math.isfinite(value)
            ok = ok and (value > low if name in STRICTLY_POSITIVE else value >= low) and (high is None or value <= high)
            if not ok:
                above = "above" if name in STRICTLY_POSITIVE else "at least"
                span = f"{above} {low}" + ("" if high is None else f" and at most {high}")
                what = "an integer" if kind is int else "a finite number"
                raise ValueError(f"MaskerConfig {name}={value!r}; expected {what} {span}")

    def network_shape(self, shape: dict | None = None) -> dict:
        """``shape`` (the network-size overrides of a dataset) with this run's dropout added when it sets one."""
        return {**(shape or {}), **({} if self.dropout is None else {"dropout": self.dropout})}


def cooldown_factor(progress: float, share: float) -> float:
    """The rate multiplier at ``progress`` (0 to 1) through the budget: 1, then linear to 0 over the last ``share``.

    Training here is capped by wall time, so the budget's end is known in advance; annealing
    into it settles the weights that the last dev evaluation sees, instead of stopping at
    the full Noam (or constant Adam) rate.
    """
    if share <= 0:
        return 1.0
    return min(1.0, max(0.0, (1.0 - progress) / share))


def collate(samples: list[dict]) -> dict:
    out = {"command": [s["command"] for s in samples]}
    for key in ("input", "grasp_mask", "place_mask", "grasp_state", "place_state", "grasp_pixel", "place_pixel"):
        out[key] = torch.stack([s[key] for s in samples])
    return out


TEMPLATE_BLOCK_PIXELS = BLOCK_SIZE / PIXEL_SIZE
"""A block's side in heightmap pixels (25): IES is measured in block lengths (§5.1)."""


@torch.no_grad()
def example_outcomes(masker: Masker, dataset, batch: int = 32) -> Iterator[dict]:
    """Per example of ``dataset``, in order: the block the grasp argmax picks against the named one, and the IES (§5.1).

    Yields ``index``, ``command``, ``chosen`` and ``named`` (block ids, -1 for none), ``correct`` and ``ies``.
    A sample's ``block_pixels`` (a block's side at the input's resolution) sets the IES unit, by default the
    template data's 25 pixels.
    """
    masker.eval()
    size = masker.size
    first = dataset[0]
    factor = first["input"].shape[-1] // size
    block_pixels = float(first.get("block_pixels", TEMPLATE_BLOCK_PIXELS))
    for start in range(0, len(dataset), batch):
        b = collate([dataset[i] for i in range(start, min(start + batch, len(dataset)))])
        out = masker(b["input"], b["command"])
        grasp = torch.softmax(out["grasp_mask"], 1)[:, 1].numpy()
        place = torch.softmax(out["place_mask"], 1)[:, 1].numpy()
        targets = pool_targets(b, size)
        for i in range(len(grasp)):
            ids = targets["grasp_state"][i].numpy().astype(np.int64) - 1
            named = ids[targets["grasp_mask"][i].numpy() > 0]
            target = int(np.bincount(named[named >= 0]).argmax()) if (named >= 0).any() else -1
            chosen = chosen_block(grasp[i], ids)
            yield {"index": start + i, "command": b["command"][i], "chosen": chosen, "named": target,
                   "correct": chosen == target,
                   "ies": ies_at_input(place[i], b["place_pixel"][i].numpy(), factor, block_pixels)}  # fmt: skip


@torch.no_grad()
def evaluate_masker(masker: Masker, dataset, batch: int = 32) -> dict:
    """Block accuracy and IES (§5.1) over a split (no augmentation), the IES's 95% bootstrap interval
    (:func:`~lgm_lite.masker.metrics.bootstrap_interval`), plus inference time at batch 1.

    Works for any dataset whose samples hold ``input``, ``command``, the grasp targets and
    ``place_pixel``; the means are those of :func:`example_outcomes`.
    """
    outcomes = list(example_outcomes(masker, dataset, batch))
    correct = [o["correct"] for o in outcomes]
    errors = [o["ies"] for o in outcomes]
    first = dataset[0]
    x, cmd = first["input"][None], [first["command"]]
    masker(x, cmd)
    start = time.perf_counter()
    for _ in range(10):
        masker(x, cmd)
    ms = (time.perf_counter() - start) / 10 * 1000
    return {"block_accuracy": float(np.mean(correct)), "ies": float(np.mean(errors)),
            "ies_ci95": bootstrap_interval(errors), "ms_per_example": ms, "examples": len(correct)}  # fmt: skip


def _dev_metrics(masker: Masker, devs: dict[str, CommandDataset]) -> dict:
    """Dev metrics per task and their mean (the selection key when training on both tasks)."""
    per_task = {task: evaluate_masker(masker, d) for task, d in devs.items()}
    mean = {k: float(np.mean([m[k] for m in per_task.values()])) for k in ("block_accuracy", "ies")}
    return {**mean, "per_task": {t: {k: m[k] for k in ("block_accuracy", "ies")} for t, m in per_task.items()}}


def not_empty(split, folder: str | Path):
    """``split``, or a one-line :class:`~lgm_lite.commands.storage.DatasetError` when it holds no example (a build
    with too few pairs leaves dev or test empty), before any training that could not be scored."""
    from lgm_lite.commands.storage import DatasetError

    if len(split) == 0:
        raise DatasetError(f"the {split.split!r} split of {folder} holds no example; expected at least one (build "
                           "the dataset with more --pairs)")  # fmt: skip
    return split


def train_masker(data: str | Path | Sequence[str | Path], out: str | Path, config: MaskerConfig,
                 train_split: str = "train", dev_split: str = "dev", progress: bool = True,
                 vocabulary: Sequence[str] | None = None) -> dict:  # fmt: skip
    """Train on the train split of each dataset folder in ``data`` (one per task); keep the best on dev.

    ``vocabulary`` fixes the learned embeddings' words (a fine-tune keeps its checkpoint's, so that each word
    keeps its row of the table); by default it is every word of the training commands.

    Writes ``out``.safetensors/.json whenever the mean dev block accuracy (then IES) improves, and
    returns a summary: the per-epoch dev history, steps, wall seconds and unknown words.
    """
    from lgm_lite.checkpoints import weights_path

    weights_path(out, ValueError)  # a path the checkpoint can be saved at, before any training
    folders = [data] if isinstance(data, (str, Path)) else list(data)
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    splits = [not_empty(load_split(f, train_split), f) for f in folders]
    if config.train_fraction < 1.0:
        splits = [s.subset(config.train_fraction, config.seed) for s in splits]
    devs = {}
    for f in folders:
        dev = not_empty(load_split(f, dev_split, augment=False), f)
        devs[dev.task] = dev
    side = network_side(config.model, config.config)
    if config.language == "mixed":
        from lgm_lite.commands.language import TRAINING_MIX, LanguageDataset
        from lgm_lite.masker.language_mix import mixed_training_set

        train = mixed_training_set(splits, side, config.seed)
        card_mix = list(TRAINING_MIX)
        for task, dev in list(devs.items()):  # select on the templates and the seen paraphrases alike
            devs[f"{task}/seen"] = LanguageDataset(dev, "seen", config.seed)
    elif config.language == "template":
        train = TrainingSet.from_command_datasets(splits, side)
        card_mix = ["template"]
    else:
        raise ValueError(f"unknown training language {config.language!r}; expected template or mixed")
    # every flip of every command: flipped commands may hold direction words that the base commands lack
    vocab = None
    if config.embed == "learned":
        commands = [c for v in train.commands for c in v]
        vocab = Vocabulary(vocabulary) if vocabulary else Vocabulary.from_commands(commands)
    masker = Masker(config.model, config.embed, vocab, config.config, config.network_shape(), config.minilm_layer)
    card = {"data": [str(f) for f in folders], "tasks": sorted({d.task for d in devs.values()}),
            "language": config.language, "mix": card_mix}
    if config.init:
        card["init"] = init_from(masker, config.init)
    summary = fit_masker(masker, train, devs, config, out, card, progress)
    return {**summary, **({"init": card["init"]} if "init" in card else {})}


def init_from(masker: Masker, path: str | Path) -> dict:
    """Copy into ``masker`` every tensor of the checkpoint at ``path`` whose name and shape match its own.

    Pre-training and fine-tuning, as the paper does for its real-robot data (§5.1, Fig. 3): a masker
    trained on the templates already knows where blocks are and where places go; moving it to new
    embeddings re-learns only what reads the words. Returns what was copied and what was not.
    """
    from lgm_lite.checkpoints import read_checkpoint
    from lgm_lite.masker.model import CARD, KIND, MaskerError, check_masker_card
    from lgm_lite.provenance import display_path

    state, card = read_checkpoint(path, KIND, MaskerError, "masker train", CARD, check_masker_card)
    if card.get("model") != masker.model_name:
        raise MaskerError(f"{path} holds a {card.get('model')!r} masker; expected a {masker.model_name!r} one to "
                          "start from")  # fmt: skip
    own = masker.state_dict()
    copied = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    masker.load_state_dict({**own, **copied})
    fresh = sorted(k for k in own if k not in copied)
    return {"checkpoint": display_path(Path(path).with_suffix(".safetensors")), "copied": len(copied),
            "fresh": fresh}  # fmt: skip


def fit_masker(masker: Masker, train: TrainingSet, devs: dict, config: MaskerConfig, out: str | Path,
               card: dict | None = None, progress: bool = True) -> dict:  # fmt: skip
    """The training loop: Eq. (2), Adam (Noam warmup for the Transformer), dev metrics after every epoch.

    ``devs`` maps a name to an evaluation split; the best mean dev block accuracy (then IES) is
    saved to ``out`` with ``card`` added to its JSON card. Each epoch's history entry gives the wall seconds when
    its training ended (``trained_seconds``; the step that crossed a time cap ends it) and when its dev
    evaluation ended (``seconds``); the time cap counts both. Returns the history, steps, wall
    seconds, each step's loss (``losses``) and the unknown words met by a learned vocabulary. A run that a
    step budget (``max_steps``) ends mid-epoch shows that epoch's bar counting to the steps left, not its length.
    """
    # Denormal floats (the Adam moments of rarely active weights, far tails of the softmax) run at a
    # fraction of the normal speed on x86 CPUs: on the Bisk one-hot grids a Transformer step took 1.0 s
    # with them and 0.59 s flushed to zero (one thread). Only values below float32's normal range (1e-38) change.
    torch.set_flush_denormal(True)
    vocab = masker.encoder.vocabulary
    card = {**(card or {}), "git_commit": git_commit()}
    params = [p for p in masker.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=config.unet_lr, betas=(0.9, 0.98))  # the rate is set every step
    generator = torch.Generator().manual_seed(config.seed)
    start, step, best, history = time.perf_counter(), 0, None, []
    budget = config.minutes * 60
    steps_per_epoch = math.ceil(len(train) / config.batch)
    masker.encoder.precompute([c for variants in train.commands for c in variants])  # frozen features, once

    def out_of_time() -> bool:
        return time.perf_counter() - start > budget or bool(config.max_steps and step >= config.max_steps)

    def spent() -> float:  # the share of the budget spent: wall time or steps, whichever binds first
        return max((time.perf_counter() - start) / budget, step / config.max_steps if config.max_steps else 0.0)

    losses: list[float] = []
    for epoch in range(config.epochs):
        masker.train()
        total = min(steps_per_epoch, config.max_steps - step) if config.max_steps else steps_per_epoch
        bar = tqdm(train.epoch(config.batch, generator), total=total, desc=f"{config.model} epoch {epoch}",
                   disable=not progress, file=sys.stderr, leave=False)  # fmt: skip
        for b in bar:
            step += 1
            if config.model == "transformer":
                rate = noam_lr(step, masker.net.config.hidden, config.warmup, config.noam_factor)
            else:
                rate = config.unet_lr
            for g in optimizer.param_groups:
                g["lr"] = rate * cooldown_factor(spent(), config.cooldown)
            loss = loss_eq2(masker.logits(b["input"], b["command"]), b, config.reconstruction_weight,
                            config.positive_weight, config.location_weight)  # fmt: skip
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(round(loss.item(), 5))
            bar.set_postfix(loss=round(losses[-1], 4))
            if out_of_time():
                break
        trained = time.perf_counter() - start  # before the dev evaluation: what the time cap cut
        metrics = _dev_metrics(masker, devs)
        history.append({"epoch": epoch, "step": step, **metrics, "trained_seconds": round(trained, 1),
                        "seconds": round(time.perf_counter() - start, 1)})  # fmt: skip
        key = (metrics["block_accuracy"], -metrics["ies"])
        if best is None or key > best:
            best = key
            save_masker(masker, out, {"train_config": asdict(config), **card, "epoch": epoch, "step": step})
        print(f"epoch {epoch} (step {step}): dev block accuracy {metrics['block_accuracy']:.3f}, "
              f"IES {metrics['ies']:.2f}", file=sys.stderr)  # fmt: skip
        if out_of_time():
            break
    return {"history": history, "steps": step, "wall_seconds": time.perf_counter() - start, "losses": losses,
            "unknown_words": dict(vocab.unknown) if vocab else {}}  # fmt: skip
