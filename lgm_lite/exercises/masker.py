"""Checkers for the exercises of notebook 04 (the masker, §3, App. A.1, the metrics of §5.1).

* 4.1 :func:`ies`: the Idealized Error Score of one place map, against :func:`lgm_lite.masker.metrics.ies`,
  on seeded maps with one peak and on a map constant over 8 x 8 patches (a tie, as the Transformer's are);
* 4.2 :func:`block_accuracy`: the block accuracy of a batch of grasp maps, against
  :func:`lgm_lite.masker.metrics.block_accuracy`, on seeded scenes where the highest score lies on the table;
* 4.3 :func:`patch_tokens`: the number of patch tokens and the values per patch for a patch size, against
  the model's own :func:`~lgm_lite.masker.transformer.patchify` and patch embedding.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import torch

from lgm_lite.exercises import close, verdict
from lgm_lite.masker import metrics
from lgm_lite.masker.transformer import CPU_CONFIG, TransformerMasker, patchify
from lgm_lite.world.geometry import BLOCK_SIZE, PIXEL_SIZE

SIDE = 224
"""The maps of these exercises are at the input's resolution: 224 x 224 pixels of 2 mm."""


# -- 4.1 ----------------------------------------------------------------------------------------------------
def _place_cases(seed: int = 41) -> list[tuple[str, np.ndarray, tuple[float, float]]]:
    """(what, place scores (224, 224), reference (row, col)) with one peak each, then a patch-constant tie."""
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(3):
        scores = rng.uniform(0, 0.5, size=(SIDE, SIDE))
        peak = tuple(int(v) for v in rng.integers(10, SIDE - 10, size=2))
        scores[peak] = 0.97
        reference = (float(rng.integers(0, SIDE)), float(rng.integers(0, SIDE)))
        cases.append((f"a map peaking at pixel {peak}, reference {reference}", scores, reference))
    patches = rng.uniform(0, 0.5, size=(SIDE // 16, SIDE // 16))
    patches[3, 9] = 0.9
    tied = np.kron(patches, np.ones((16, 16)))  # every pixel of one 16 x 16 patch ties for the maximum
    cases.append(("a map constant over 16 x 16 patches (the best patch: rows 48-63, cols 144-159)", tied, (60.0, 20.0)))
    return cases


def _try_ies(answer: Callable) -> tuple[bool, str]:
    for k, (what, scores, reference) in enumerate(_place_cases()):
        got = float(answer(scores.copy(), reference))
        want = metrics.ies(scores, reference)
        if close(got, want, 1e-4):
            continue
        pixels = want * BLOCK_SIZE / PIXEL_SIZE
        if close(got, pixels, 1e-4):
            return False, (f"for {what} you returned {got:.3f}, the distance in pixels; IES is in block lengths: "
                           f"x {PIXEL_SIZE * 1000:g} mm per pixel / {BLOCK_SIZE * 1000:g} mm per block = {want:.3f}")
        if close(got, pixels * PIXEL_SIZE, 1e-4):
            return False, f"for {what} you returned {got:.4f}, the distance in metres; divide by a block's 0.05 m"
        first = np.unravel_index(int(np.argmax(scores)), scores.shape)
        first_ies = float(np.hypot(first[0] - reference[0], first[1] - reference[1]) * PIXEL_SIZE / BLOCK_SIZE)
        if k == len(_place_cases()) - 1 and close(got, first_ies, 1e-4):
            return False, (f"for {what} you returned {got:.3f}, from the first pixel of the tied patch {first}; the "
                           "library takes the centroid of all tied maxima (the patch centre, row 55.5, col 151.5), "
                           f"which gives {want:.3f}")  # fmt: skip
        return False, f"for {what} you returned {got:.3f}; expected {want:.3f} block lengths"
    return True, ("your IES matches lgm_lite.masker.metrics.ies, ties included: a Transformer's place map is constant "
                  "over a patch, so its argmax is the patch centre.")  # fmt: skip


def ies(answer: Callable) -> bool:
    """Exercise 4.1: ``answer(place_scores, reference)``: the distance, in block lengths, from the argmax of a
    224 x 224 place map (2 mm per pixel; ties: their centroid) to the reference (row, col)."""
    return verdict("4.1", lambda: _try_ies(answer))


# -- 4.2 ----------------------------------------------------------------------------------------------------
def _block_scene(rng: np.random.Generator, blocks: int = 4) -> np.ndarray:
    """A 224 x 224 id map (-1 table, 0.. blocks) with ``blocks`` axis-aligned 25-pixel blocks apart."""
    ids = np.full((SIDE, SIDE), -1, dtype=np.int64)
    corners = rng.permutation([(r, c) for r in range(20, 190, 45) for c in range(20, 190, 45)])[:blocks]
    colours = rng.permutation(8)[:blocks]
    for (r, c), k in zip(corners, colours):
        ids[r : r + 25, c : c + 25] = k
    return ids


def _grasp_batch(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A batch of grasp maps, id maps and named blocks; in half the examples the highest score is on the table."""
    rng = np.random.default_rng(seed)
    grasp, ids, named = [], [], []
    for k in range(8):
        scene = _block_scene(rng)
        present = np.unique(scene[scene >= 0])
        target = int(rng.choice(present))
        scores = rng.uniform(0, 0.3, size=(SIDE, SIDE))
        pick = int(rng.choice(present)) if k % 3 else target  # right in some examples, wrong in the others
        rows, cols = np.nonzero(scene == pick)
        scores[rows[len(rows) // 2], cols[len(cols) // 2]] = 0.8
        if k % 2 == 0:  # a brighter spot on the table, which the metric must ignore
            table = np.argwhere(scene < 0)[int(rng.integers(0, int((scene < 0).sum())))]
            scores[tuple(table)] = 0.95
        grasp.append(scores)
        ids.append(scene)
        named.append(target)
    return np.stack(grasp), np.stack(ids), np.asarray(named)


def _try_block_accuracy(answer: Callable) -> tuple[bool, str]:
    for seed in (42, 43, 44):
        grasp, ids, named = _grasp_batch(seed)
        got = float(answer(grasp.copy(), ids.copy(), named.copy()))
        want = float(np.mean([metrics.block_accuracy(g, i, t) for g, i, t in zip(grasp, ids, named)]))
        if close(got, want, 1e-6):
            continue
        anywhere = float(np.mean([i.flat[int(np.argmax(g))] == t for g, i, t in zip(grasp, ids, named)]))
        if close(got, anywhere, 1e-6):
            return False, (f"for batch seed {seed} you returned {got:.3f}: your argmax ran over every pixel, and where "
                           "the highest score lies on the table it picks no block. Take the argmax only over block "
                           f"pixels (ids >= 0): {want:.3f}")  # fmt: skip
        if close(got, 100 * want, 1e-6):
            return False, f"for batch seed {seed} you returned {got:g}, a percentage; expected a share: {want}"
        return False, f"for batch seed {seed} you returned {got:.3f}; expected {want:.3f}"
    return True, ("your block accuracy matches lgm_lite.masker.metrics.block_accuracy over three batches, including "
                  "the examples whose brightest pixel is on the table.")  # fmt: skip


def block_accuracy(answer: Callable) -> bool:
    """Exercise 4.2: ``answer(grasp_scores, ids, named)``: the share of a batch (B, H, W) whose grasp argmax over
    block pixels (ids >= 0) lands on the named block ``named[b]``."""
    return verdict("4.2", lambda: _try_block_accuracy(answer))


# -- 4.3 ----------------------------------------------------------------------------------------------------
PATCH_CASES = ((112, 8), (112, 4), (112, 16), (224, 8), (64, 2))
"""(image side, patch side) of the checks; every patch side divides its image side."""


def _model_sequence(image_size: int, patch: int, channels: int) -> tuple[int, int]:
    """(patch tokens, values per patch) as the model sees them: patchify's shape and the patch embedding's input."""
    config = replace(CPU_CONFIG, image_size=image_size, patch=patch, in_channels=channels)
    model = TransformerMasker(config)
    tiles = patchify(torch.zeros(1, channels, image_size, image_size), patch)
    assert tiles.shape[2] == model.patch_proj.in_features
    return int(tiles.shape[1]), int(model.patch_proj.in_features)


def _try_patch_tokens(answer: Callable) -> tuple[bool, str]:
    channels = CPU_CONFIG.in_channels
    for image_size, patch in PATCH_CASES:
        got = tuple(int(v) for v in answer(image_size, patch, channels))
        want = _model_sequence(image_size, patch, channels)
        if got == want:
            continue
        grid = image_size // patch
        if got[0] == grid:
            return False, (f"for a {image_size}-pixel image and {patch}-pixel patches you said {got[0]} tokens: "
                           f"that is one row of the {grid} x {grid} grid; the model has {want[0]}")  # fmt: skip
        if got[1] == patch * patch:
            return False, (f"for {patch}-pixel patches you said {got[1]} values per patch: every pixel holds "
                           f"{channels} channels (colour and height), so {want[1]}")  # fmt: skip
        return False, f"for image {image_size}, patch {patch} you said {got}; the model has {want} (tokens, values)"
    return True, ("your counts match the model's patchify and patch embedding: halving the patch side gives four times "
                  "the tokens, and attention compares every pair of them.")  # fmt: skip


def patch_tokens(answer: Callable) -> bool:
    """Exercise 4.3: ``answer(image_size, patch, channels)`` -> (number of patch tokens, values per patch)."""
    return verdict("4.3", lambda: _try_patch_tokens(answer))
