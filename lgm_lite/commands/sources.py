"""Where recorded pairs come from (§4.1): the two sources, and the shipped SPOT-Q policy.

* ``spotq``: the shipped SPOT-Q policy (``data/checkpoints/spotq_{stack,row}.safetensors``,
  :func:`checkpoint_path`), loaded by :func:`load_spotq` with a description of it for
  the dataset's metadata; it acts greedily on its masked Q maps with a little
  epsilon-greedy exploration (:data:`SPOTQ_EPSILON`), on :data:`SPOTQ_THREADS` torch threads;
* ``oracle``: the scripted oracle with exploration noise (:mod:`lgm_lite.commands.exploring`),
  for when no checkpoint has been shipped yet.

:func:`resolve_source` picks the default (``spotq`` when its checkpoint is shipped) or checks the
one asked for, and :func:`check_row_start` checks ``--row-start`` against the task and source.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from lgm_lite import provenance
from lgm_lite.commands import row_start as row_start_module
from lgm_lite.commands.templates import SPOTQ_TASK, check_task

SOURCES: tuple[str, ...] = ("spotq", "oracle")
SPOTQ_EPSILON = 0.05
"""Rows and stacks recorded from SPOT-Q: the share of its actions that explore."""
SPOTQ_THREADS = 1
"""Torch threads for SPOT-Q's inference while recording: on 2 busy cores one thread is 4x faster than two,
and a fixed count keeps the floating-point sums, and so the argmax, the same from run to run."""


class RecordingError(ValueError):
    """A recording that cannot run: no checkpoint for ``spotq``, an unknown source, or too few successes."""


def checkpoint_path(task: str, domain: str = "sim") -> Path:
    """Where the shipped SPOT-Q checkpoint for a dataset task lives: ``data/checkpoints/spotq_{stack,row}``, or
    for ``domain="shifted"`` its fine-tune on the shifted camera, ``spotq_{stack,row}_shifted``, when shipped
    (else the simulation one: SPOT-Q zero-shot)."""
    stem = f"spotq_{SPOTQ_TASK[check_task(task)]}"
    shifted = provenance.CHECKPOINTS_DIR / f"{stem}_shifted.safetensors"
    if domain == "shifted" and shifted.is_file():
        return shifted
    return provenance.CHECKPOINTS_DIR / f"{stem}.safetensors"


def default_source(task: str) -> str:
    """``spotq`` when the task's checkpoint is shipped, else ``oracle``."""
    return "spotq" if checkpoint_path(task).is_file() else "oracle"


def resolve_source(task: str, source: str | None) -> str:
    """The source to record from: ``source``, checked, or the default for ``task``."""
    check_task(task)
    if source is None:
        return default_source(task)
    if source not in SOURCES:
        raise RecordingError(f"unknown source {source!r}; expected one of {', '.join(SOURCES)}")
    if source == "spotq" and not checkpoint_path(task).is_file():
        raise RecordingError(
            f"--source spotq needs the shipped SPOT-Q checkpoint {checkpoint_path(task)}, which does not exist; "
            f"expected it from `spotq train --task {SPOTQ_TASK[task]} --export`, or use --source oracle"
        )
    return source


def check_row_start(task: str, source: str, row_start: str) -> str:
    """``row_start`` if it is one of :data:`~lgm_lite.commands.row_start.ROW_STARTS` and fits the task and source."""
    if row_start not in row_start_module.ROW_STARTS:
        expected = ", ".join(row_start_module.ROW_STARTS)
        raise RecordingError(f"unknown row start {row_start!r}; expected one of {expected}")
    if row_start != "policy" and (task, source) != ("rows", "spotq"):
        raise RecordingError(f"--row-start {row_start} applies to rows recorded from SPOT-Q; expected --task rows "
                             f"--source spotq (got --task {task} --source {source})")  # fmt: skip
    return row_start


def load_spotq(task: str, domain: str = "sim"):
    """The shipped SPOT-Q policy for ``task`` (seeing through ``domain``: :func:`checkpoint_path`) and a
    description of it for the dataset's metadata."""
    from lgm_lite.spotq.checkpoint import load_policy

    path = checkpoint_path(task, domain)
    policy, card = load_policy(path, task=SPOTQ_TASK[task])
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    info = {
        "checkpoint": provenance.display_path(path),
        "sha256": digest,
        "trained_by": card.get("command"),
        "checkpoint_seed": card.get("seed"),
        "epsilon": SPOTQ_EPSILON,
        "threads": SPOTQ_THREADS,
    }
    return policy, info


def _set_threads(count: int) -> int:
    """Set torch's intra-op thread count; returns the previous one."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    return previous
