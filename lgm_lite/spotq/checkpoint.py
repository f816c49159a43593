"""Shipped SPOT-Q checkpoints: safetensors weights plus a JSON card (DESIGN.md, "Files").

``NAME.safetensors`` holds only tensors, so loading it runs no pickled code;
``NAME.json`` beside it holds the task, the network's config, the training
command, seed, git commit and training summary. Loading checks that the file
exists and parses, that it is a SPOT-Q checkpoint for the expected task, and
that its tensors fit the network.
"""

from __future__ import annotations

import json
from pathlib import Path

from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from lgm_lite.provenance import atomic_write_text
from lgm_lite.spotq.network import QNet

KIND = "spotq"


class CheckpointError(ValueError):
    """A SPOT-Q checkpoint that is missing, corrupt, or for another task or shape."""


def save_checkpoint(net: QNet, path: str | Path, card: dict) -> Path:
    """Write ``path`` (.safetensors) and its card (.json) atomically."""
    path = Path(path).with_suffix(".safetensors")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    state = {k: v.detach().contiguous() for k, v in net.state_dict().items()}
    save_file(state, str(tmp), metadata={"kind": KIND, "task": str(card.get("task"))})
    tmp.chmod(0o644)
    tmp.replace(path)
    atomic_write_text(path.with_suffix(".json"), json.dumps({"kind": KIND, **card, "config": net.config}, indent=2))
    return path


def load_checkpoint(path: str | Path, task: str | None = None) -> tuple[QNet, dict]:
    """Load a Q-network and its card; a clear :class:`CheckpointError` names what is wrong."""
    path = Path(path)
    if path.suffix != ".safetensors":
        path = path.with_suffix(".safetensors")
    card_path = path.with_suffix(".json")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist; expected a .safetensors file from `spotq train`")
    if not card_path.is_file():
        raise CheckpointError(f"checkpoint card {card_path} is missing; expected it beside {path.name}")
    try:
        card = json.loads(card_path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint card {card_path} is not valid JSON ({exc.msg})") from None
    if card.get("kind") != KIND:
        raise CheckpointError(f"{path} is a {card.get('kind')!r} checkpoint; expected a {KIND!r} one")
    if task is not None and card.get("task") != task:
        raise CheckpointError(f"{path} was trained for task {card.get('task')!r}; expected {task!r}")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        reason = f"{type(exc).__name__}: {exc}"
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated ({reason}); expected safetensors") from None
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
