"""Shipped SPOT-Q checkpoints: safetensors weights with their card inside (docs/design.md, "Files").

``NAME.safetensors`` holds only tensors, so loading it runs no pickled code, and its metadata holds the
card: the task, the network's config, the training command, seed, git commit and training summary
(:mod:`lgm_lite.checkpoints`; ``NAME.json`` beside it is a copy for people, read only for legacy files).
Loading checks that the file exists and parses, that the card fits :data:`CARD` (issue 27, point 4:
types, required fields, allowed values), that it is a SPOT-Q checkpoint for the expected task, that no
weight is NaN or inf, and that its tensors fit the network, each with one line naming what is wrong.
"""

from __future__ import annotations

from pathlib import Path

from lgm_lite.checkpoints import CardError, Field, check_card, check_fit, read_checkpoint, shorten, write_checkpoint
from lgm_lite.spotq.network import QNet

KIND = "spotq"
TASKS = ("stack", "row")
"""SPOT-Q's names of the tasks, as its checkpoints record them (``spotq/cli.py``'s ``SPOTQ_TASKS``)."""
PLACE_ANCHORS = ("gripper", "block")
"""As :data:`lgm_lite.world.primitives.PLACE_ANCHORS` (not imported: loading a card needs no simulator)."""

_COUNT = Field("integer", low=1)
_RATE = Field("number", low=0)
TRAIN_CONFIG: dict[str, Field] = {
    "task": Field("string", choices=TASKS), "actions": _COUNT, "seed": Field("integer", low=0),
    "blocks": Field("list", items=Field("integer", low=1, high=8)), "goal": _COUNT,
    "width": Field("integer", low=1, high=256),
    "lr": Field("number", low=0), "weight_decay": _RATE, "gamma": Field("number", low=0, high=1),
    "epsilon_start": Field("number", low=0, high=1), "epsilon_end": Field("number", low=0, high=1),
    "epsilon_decay": _RATE, "replay_batch": Field("integer", low=0), "checkpoint_every": _COUNT,
    "max_trial_actions": _COUNT,
    "huber_delta": _RATE, "threads": _COUNT, "place_anchor": Field("string", choices=PLACE_ANCHORS),
}  # fmt: skip
"""The known fields of :class:`lgm_lite.spotq.train.TrainConfig` as a card records them, no stricter than
``spotq.train.check_config``. The object is open (a later config may add fields): only what is named here
is checked."""
CARD: dict[str, Field] = {
    "task": Field("string", required=True, choices=TASKS),
    "config": Field("object", required=True, closed=True, fields={
        "width": Field("integer", required=True, low=1, high=256),
        "in_channels": Field("integer", required=True, low=1, high=64),
    }),
    "train_config": Field("object", fields=TRAIN_CONFIG),
    "command": Field("string"), "seed": Field("integer", low=0), "git_commit": Field("string"),
    "wall_seconds": Field("number", low=0), "machine": Field("string"), "created": Field("string"),
}  # fmt: skip
"""A SPOT-Q card: ``config`` is :class:`QNet`'s keyword arguments (bounded to sizes a CPU can build), the rest
what ``spotq train --export`` records. Other top-level fields are allowed and kept."""


def check_spotq_card(card: dict) -> None:
    """The checks of a SPOT-Q card across fields: its training config is for the card's task."""
    trained_for = card.get("train_config", {}).get("task", card["task"])
    if trained_for != card["task"]:
        raise CardError(f"field 'train_config.task' is {shorten(trained_for)}; expected {shorten(card['task'])}, "
                        "the card's task")  # fmt: skip


class CheckpointError(ValueError):
    """A SPOT-Q checkpoint that is missing, corrupt, or for another task or shape."""


def save_checkpoint(net: QNet, path: str | Path, card: dict) -> Path:
    """Write ``path`` (.safetensors, the card inside) in one rename, and its ``.json`` copy.

    The card is checked first, so that no checkpoint is written that would not load.
    """
    card = {"kind": KIND, **card, "config": net.config}
    try:
        check_card(card, KIND, CARD)
        check_spotq_card(card)
    except CardError as exc:
        raise CheckpointError(f"checkpoint card for {path}: {exc}") from None
    return write_checkpoint(net.state_dict(), path, card)


def load_checkpoint(path: str | Path, task: str | None = None) -> tuple[QNet, dict]:
    """Load a Q-network and its card; a clear :class:`CheckpointError` names what is wrong."""
    state, card = read_checkpoint(path, KIND, CheckpointError, "spotq train", CARD, check_spotq_card)
    path = Path(path).with_suffix(".safetensors")
    if task is not None and card["task"] != task:
        raise CheckpointError(f"{path} was trained for task {card['task']!r}; expected {task!r}")
    net = QNet(**card["config"])
    check_fit(state, net.state_dict(), path, CheckpointError, "QNet")
    net.load_state_dict(state)
    net.eval()
    return net, card


def place_anchor(card: dict) -> str:
    """The place anchor a checkpoint's policy was trained with (``"gripper"`` for cards that predate the choice)."""
    return card.get("train_config", {}).get("place_anchor", "gripper")


def load_policy(path: str | Path, task: str):
    """A :class:`~lgm_lite.spotq.policy.SpotQPolicy` for ``task`` from a checkpoint, acting as it was trained."""
    from lgm_lite.spotq.policy import SpotQPolicy

    net, card = load_checkpoint(path, task=task)
    return SpotQPolicy(net, task, place_anchor=place_anchor(card)), card
