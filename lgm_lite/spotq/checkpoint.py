"""Shipped SPOT-Q checkpoints: safetensors weights plus a JSON card (docs/design.md, "Files").

``NAME.safetensors`` holds only tensors, so loading it runs no pickled code;
``NAME.json`` beside it holds the task, the network's config, the training
command, seed, git commit and training summary. Loading checks that the file
exists and parses, that it is a SPOT-Q checkpoint for the expected task, and
that its tensors fit the network.
"""

from __future__ import annotations

from pathlib import Path

from lgm_lite.checkpoints import read_checkpoint, write_checkpoint
from lgm_lite.spotq.network import QNet

KIND = "spotq"


class CheckpointError(ValueError):
    """A SPOT-Q checkpoint that is missing, corrupt, or for another task or shape."""


def save_checkpoint(net: QNet, path: str | Path, card: dict) -> Path:
    """Write ``path`` (.safetensors) and its card (.json) atomically."""
    return write_checkpoint(net.state_dict(), path, {"kind": KIND, **card, "config": net.config})


def load_checkpoint(path: str | Path, task: str | None = None) -> tuple[QNet, dict]:
    """Load a Q-network and its card; a clear :class:`CheckpointError` names what is wrong."""
    state, card = read_checkpoint(path, KIND, CheckpointError, "spotq train")
    path = Path(path).with_suffix(".safetensors")
    if task is not None and card.get("task") != task:
        raise CheckpointError(f"{path} was trained for task {card.get('task')!r}; expected {task!r}")
    net = QNet(**card.get("config", {}))
    expected = net.state_dict()
    if set(state) != set(expected):
        raise CheckpointError(f"checkpoint {path} has tensors {sorted(state)[:3]}...; expected those of QNet")
    for key, tensor in state.items():
        if tensor.shape != expected[key].shape:
            raise CheckpointError(
                f"checkpoint {path}: {key} has shape {tuple(tensor.shape)}; expected {tuple(expected[key].shape)}"
            )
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
