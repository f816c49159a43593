"""Training and evaluating maskers with Eq. (2) and the VGP metrics of §5.1.

Training runs epochs over the (augmented) train split under a wall-clock
budget, evaluates block accuracy and IES on dev after each epoch, and keeps
the best checkpoint (by block accuracy, then IES). The Transformer follows
the Noam warmup schedule (Vaswani et al. 2017, as in App. A.2); the UNet uses
a constant Adam rate.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from lgm_lite.commands.dataset import load_split
from lgm_lite.masker.embeddings import Vocabulary
from lgm_lite.masker.metrics import argmax_location, chosen_block
from lgm_lite.masker.model import Masker, pool_targets, save_masker
from lgm_lite.masker.transformer import loss_eq2, noam_lr
from lgm_lite.world.geometry import BLOCK_SIZE, PIXEL_SIZE


@dataclass
class MaskerConfig:
    model: str = "transformer"
    embed: str = "learned"
    config: str = "cpu"
    epochs: int = 30
    minutes: float = 10.0
    batch: int = 16
    warmup: int = 400
    noam_factor: float = 0.3
    unet_lr: float = 1e-3
    reconstruction_weight: float = 0.1
    positive_weight: float = 5.0
    seed: int = 0
    threads: int = 2
    max_steps: int | None = None
    """Stop after this many steps (quick runs); None for no limit."""


def collate(samples: list[dict]) -> dict:
    out = {"command": [s["command"] for s in samples]}
    for key in ("input", "grasp_mask", "place_mask", "grasp_state", "place_state", "grasp_pixel", "place_pixel"):
        out[key] = torch.stack([s[key] for s in samples])
    return out


@torch.no_grad()
def evaluate_masker(masker: Masker, dataset, batch: int = 32) -> dict:
    """Block accuracy and IES over a split (no augmentation), plus inference time at batch 1."""
    masker.eval()
    loader = DataLoader(dataset, batch_size=batch, shuffle=False, collate_fn=collate)
    size = masker.size
    factor = dataset[0]["input"].shape[-1] // size
    correct, errors = [], []
    for b in loader:
        out = masker(b["input"], b["command"])
        grasp = torch.softmax(out["grasp_mask"], 1)[:, 1].numpy()
        place = torch.softmax(out["place_mask"], 1)[:, 1].numpy()
        targets = pool_targets(b, size)
        for i in range(len(grasp)):
            ids = targets["grasp_state"][i].numpy().astype(np.int64) - 1
            named = ids[targets["grasp_mask"][i].numpy() > 0]
            target = int(np.bincount(named[named >= 0]).argmax()) if (named >= 0).any() else -1
            correct.append(chosen_block(grasp[i], ids) == target)
            row, col = argmax_location(place[i])
            ref = (b["place_pixel"][i].numpy() + 0.5) / factor - 0.5
            errors.append(np.hypot(row - ref[0], col - ref[1]) * PIXEL_SIZE * factor / BLOCK_SIZE)
    sample = dataset[0]
    x, cmd = sample["input"][None], [sample["command"]]
    masker(x, cmd)
    start = time.perf_counter()
    for _ in range(10):
        masker(x, cmd)
    ms = (time.perf_counter() - start) / 10 * 1000
    return {"block_accuracy": float(np.mean(correct)), "ies": float(np.mean(errors)), "ms_per_example": ms,
            "examples": len(correct)}  # fmt: skip


def train_masker(data: str | Path, out: str | Path, config: MaskerConfig, train_split: str = "train",
                 dev_split: str = "dev", progress: bool = True) -> dict:  # fmt: skip
    """Train on ``data``'s train split; writes ``out``.safetensors/.json (the best on dev). Returns a summary."""
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    torch.set_flush_denormal(True)
    train = load_split(data, train_split)
    dev = load_split(data, dev_split, augment=False)
    vocab = Vocabulary.from_commands(train.examples["command"].tolist()) if config.embed == "learned" else None
    masker = Masker(config.model, config.embed, vocab, config.config)
    params = [p for p in masker.parameters() if p.requires_grad]
    base_lr = 1.0 if config.model == "transformer" else config.unet_lr
    optimizer = torch.optim.Adam(params, lr=base_lr, betas=(0.9, 0.98))
    generator = torch.Generator().manual_seed(config.seed)
    loader = DataLoader(train, batch_size=config.batch, shuffle=True, collate_fn=collate, generator=generator)
    start, step, best, history = time.perf_counter(), 0, None, []
    budget = config.minutes * 60
    for epoch in range(config.epochs):
        masker.train()
        bar = tqdm(loader, desc=f"{config.model} epoch {epoch}", disable=not progress, file=sys.stderr, leave=False)
        for b in bar:
            step += 1
            if config.model == "transformer":
                for g in optimizer.param_groups:
                    g["lr"] = noam_lr(step, masker.net.config.hidden, config.warmup, config.noam_factor)
            loss = loss_eq2(masker(b["input"], b["command"]), pool_targets(b, masker.size),
                            config.reconstruction_weight, config.positive_weight)  # fmt: skip
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            bar.set_postfix(loss=round(loss.item(), 4))
            if time.perf_counter() - start > budget or (config.max_steps and step >= config.max_steps):
                break
        metrics = evaluate_masker(masker, dev)
        history.append({"epoch": epoch, "step": step, **metrics, "seconds": round(time.perf_counter() - start, 1)})
        key = (metrics["block_accuracy"], -metrics["ies"])
        if best is None or key > best:
            best = key
            save_masker(masker, out, {"train_config": asdict(config), "data": str(data), "epoch": epoch})
        print(f"epoch {epoch}: dev block accuracy {metrics['block_accuracy']:.3f}, IES {metrics['ies']:.2f}",
              file=sys.stderr)  # fmt: skip
        if time.perf_counter() - start > budget or (config.max_steps and step >= config.max_steps):
            break
    return {"history": history, "steps": step, "wall_seconds": time.perf_counter() - start,
            "unknown_words": dict(vocab.unknown) if vocab else {}}  # fmt: skip
