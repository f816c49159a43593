"""Benchmarks of free-form commands: how fast a new command is understood, and what is refused.

* :func:`understanding_benchmark`: on one core, the time from a command never seen before to its
  reading (task, *a*, *b*) and both predicted masks. The reader's MiniLM pass is handed to a
  contextual masker (:meth:`~lgm_lite.guide.maskers.NetworkMasks.prime`), so it is encoded once.
* :func:`refusal_benchmark`: each command of a file that cannot be carried out is given to the
  guided agent in a scene of the file's colours. It counts as refused when the agent raises a
  one-line :class:`~lgm_lite.guide.commands.GuideError`; a block that moved more than
  :data:`MOVED` is reported whatever the agent said.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

MOVED = 0.002
"""A block counts as moved when its centre shifted more than this (m)."""


def understanding_benchmark(masker: str | None = None, commands: int = 50, seed: int = 0) -> dict:
    """Milliseconds (median, 90th percentile) to read ``commands`` fresh paraphrases and predict their masks."""
    import torch

    from lgm_lite.commands.paraphrase import paraphrase
    from lgm_lite.guide.maskers import DEFAULT_MASKERS, NetworkMasks
    from lgm_lite.guide.reader import default_reader
    from lgm_lite.masker.model import load_masker
    from lgm_lite.provenance import CHECKPOINTS_DIR
    from lgm_lite.world.scene import BlockWorld

    torch.set_num_threads(1)
    path = masker or CHECKPOINTS_DIR / DEFAULT_MASKERS["transformer"]
    source = NetworkMasks(load_masker(path)[0])
    reader = default_reader()
    with BlockWorld(seed=seed, num_blocks=8) as world:
        obs = world.observe()
        colours = world.colors
    rng = np.random.default_rng([seed, 50])
    read_ms, mask_ms, total_ms = [], [], []
    for i in range(commands + 3):
        task = ("stacks", "rows")[i % 2]
        a, b = (str(c) for c in rng.permutation(colours)[:2])
        command = paraphrase(task, a, b, ("seen", "heldout")[i % 2], (seed, i, 4242))
        start = time.perf_counter()
        reading = reader.read(command)
        source.prime(command, reader.last["features"].hidden)
        middle = time.perf_counter()
        source(obs, command)
        end = time.perf_counter()
        if i >= 3:  # the first calls warm the caches of torch and the tokenizer
            read_ms.append((middle - start) * 1e3)
            mask_ms.append((end - middle) * 1e3)
            total_ms.append((end - start) * 1e3)
        assert reading.a in colours
    from lgm_lite.provenance import display_path

    return {"commands": commands, "threads": 1, "masker": display_path(path),
            "ms_median": round(statistics.median(total_ms), 2),
            "ms_p90": round(float(np.percentile(total_ms, 90)), 2),
            "read_ms_median": round(statistics.median(read_ms), 2),
            "masks_ms_median": round(statistics.median(mask_ms), 2)}  # fmt: skip


def load_refusal_file(path: Path) -> list[dict]:
    """The entries of a refusal file: each ``{"command", "colors", "why"}``; a bad entry is a one-line error."""
    try:
        entries = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc.msg}); expected a list of {{command, colors, why}}") from None
    if not isinstance(entries, list):
        raise ValueError(f"{path} holds a {type(entries).__name__}; expected a list of {{command, colors, why}}")
    for i, e in enumerate(entries):
        if not (isinstance(e, dict) and isinstance(e.get("command"), str) and isinstance(e.get("colors"), list)
                and isinstance(e.get("why"), str)):  # fmt: skip
            raise ValueError(f"{path} entry {i} is {e!r}; expected {{command: str, colors: [str], why: str}}")
    return entries


def refusal_benchmark(path: Path, model: str = "transformer", seed: int = 0) -> dict:
    """Give every command of ``path`` to the guided agent; the share refused with one line, and any that moved."""
    import torch

    from lgm_lite.guide.agent import GuidedAgent, load_policies
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.guide.maskers import load_mask_source
    from lgm_lite.world.scene import BlockWorld

    torch.set_num_threads(1)
    entries = load_refusal_file(path)
    world = BlockWorld(seed=seed, colors=entries[0]["colors"])
    agent = GuidedAgent(world, load_policies(), load_mask_source(model, world))
    rows = []
    for e in entries:
        world.reset(seed, colors=e["colors"])
        agent.forget()
        before = np.array([s.position for s in world.block_states()])
        try:
            step = agent.step(e["command"])
            message, refused = f"carried out: {step.primitive} {step.result.color}", False
        except GuideError as exc:
            message, refused = str(exc), True
        after = np.array([s.position for s in world.block_states()])
        moved = bool(np.abs(after - before).max() > MOVED) or world.held is not None
        rows.append({"command": e["command"], "why": e["why"], "refused": refused,
                     "one_line": refused and "\n" not in message, "moved": moved, "message": message})  # fmt: skip
    world.close()
    refused = sum(r["refused"] and r["one_line"] for r in rows)
    reasons = dict.fromkeys(r["why"] for r in rows)
    by_reason = {w: f"{sum(r['refused'] for r in rows if r['why'] == w)}/{sum(r['why'] == w for r in rows)}"
                 for w in reasons}  # fmt: skip
    return {"commands": len(rows), "refused": refused / len(rows), "refused_count": refused,
            "moved": sum(r["moved"] for r in rows), "model": model, "by_reason": by_reason, "per_command": rows}
