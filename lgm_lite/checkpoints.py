"""The project's checkpoint format: ``NAME.safetensors`` (tensors only) + ``NAME.json`` (the card).

Every stage that ships weights (SPOT-Q, the masker) writes and reads them
through these two functions, so all share one convention (docs/design.md, "Files"):
nothing is unpickled, both files are written atomically, and a missing,
corrupt or foreign checkpoint gets a one-line error naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from lgm_lite.provenance import atomic_write_text


def write_checkpoint(tensors: dict[str, torch.Tensor], path: str | Path, card: dict) -> Path:
    """Write ``tensors`` to ``path`` (.safetensors) and ``card`` beside it (.json), each atomically."""
    path = Path(path).with_suffix(".safetensors")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    save_file({k: v.detach().contiguous() for k, v in tensors.items()}, str(tmp), metadata={"kind": card["kind"]})
    tmp.chmod(0o644)
    tmp.replace(path)
    atomic_write_text(path.with_suffix(".json"), json.dumps(card, indent=2))
    return path


def read_checkpoint(
    path: str | Path, kind: str, error: type[Exception], hint: str
) -> tuple[dict[str, torch.Tensor], dict]:
    """The tensors and card of a ``kind`` checkpoint; raises ``error`` with one clear line otherwise.

    ``hint`` names the command that writes such checkpoints, for the missing-file message.
    """
    path = Path(path).with_suffix(".safetensors")
    card_path = path.with_suffix(".json")
    if not path.is_file():
        raise error(f"checkpoint {path} does not exist; expected a .safetensors file from `{hint}`")
    if not card_path.is_file():
        raise error(f"checkpoint card {card_path} is missing; expected it beside {path.name}")
    try:
        card = json.loads(card_path.read_text())
    except json.JSONDecodeError as exc:
        raise error(f"checkpoint card {card_path} is not valid JSON ({exc.msg})") from None
    if card.get("kind") != kind:
        raise error(f"{path} is a {card.get('kind')!r} checkpoint; expected a {kind!r} one")
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        reason = f"{type(exc).__name__}: {exc}"
        raise error(f"checkpoint {path} is corrupt or truncated ({reason}); expected safetensors") from None
    return tensors, card
