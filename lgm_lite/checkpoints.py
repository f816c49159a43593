"""The project's checkpoint format: one ``NAME.safetensors`` file holding the tensors *and* the card.

Every stage that ships weights (SPOT-Q, the masker, the command reader) writes and reads them through
these functions, so all share one convention (docs/design.md, "Files"; issue 27, points 3 and 4):

* **One file, one rename.** The card (a JSON object: what the weights are and how they were made) is
  stored in the safetensors header's metadata, ``{"kind": KIND, "card": json.dumps(card)}``, and the
  file is written to a unique temporary name in the same folder (``tempfile.mkstemp``) and renamed once.
  A crash therefore never pairs new weights with an old card, and two writers never collide: each
  rename is whole, the last one wins, and the file is always one writer's complete pair. A load reads
  the file through one open handle (not ``safe_open``, which reopens it by name for each tensor), so it
  too gets one write's card and tensors while another process renames a new file over it.
* **The ``NAME.json`` beside it is a copy** for people and for git diffs, written after the file (also
  through a unique temporary name). Loading never reads it when the file embeds its card, so a copy
  left stale by a crash or by two writers racing cannot mislead a load.
* **Legacy files** (the shipped checkpoints under ``data/checkpoints/`` and runs that predate the
  embedded card) have only ``{"kind": ...}`` in their metadata; their card is read from ``NAME.json``.
* **A digest seals the pair.** The metadata's ``sha256`` (:func:`digest`) covers the card's text and every
  tensor's name, dtype, shape and bytes; a load recomputes it, so a flipped byte anywhere in the file (a
  weight, a card value, the digest itself) is refused instead of loading a silently different network.
* **Nothing is trusted.** Nothing is unpickled; the card is checked against its kind's schema
  (:class:`Field`: types, required fields, allowed values); tensors holding NaN or inf are refused,
  naming the first; :func:`check_fit` names the first missing, unexpected or mis-shaped tensor. Every
  problem is one line naming the file and the field or tensor (docs/design.md, "Command line").
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load, save

from lgm_lite.provenance import atomic_write_bytes, atomic_write_text

SHOWN = 80
"""Values longer than this many characters are shortened in messages (issue 27, point 6)."""


class CardError(ValueError):
    """A card that breaks its schema; :func:`read_checkpoint` turns it into the caller's error class."""


def shorten(value: object, limit: int = SHOWN) -> str:
    """``value`` as JSON (``repr`` when it is not JSON), cut to ``limit`` characters with ``...``."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def clip(text: str, limit: int = 2 * SHOWN) -> str:
    """Plain ``text`` (an exception's first line) cut to ``limit`` characters with ``...``."""
    text = text.splitlines()[0] if text else ""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def show_path(path: str | Path, limit: int = 2 * SHOWN) -> str:
    """A path for a message: whole unless very long, then its last ``limit`` characters after ``...``."""
    text = str(path)
    return text if len(text) <= limit else "..." + text[-(limit - 3) :]


def show_name(name: str, limit: int = SHOWN) -> str:
    """A tensor's or field's name, quoted as Python does, cut to about ``limit`` characters."""
    return repr(name if len(name) <= limit - 2 else name[: limit - 5] + "...")


# -- card schemas ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Field:
    """What one card field may hold.

    ``kind`` is the JSON type (``string``, ``integer``, ``number``, ``boolean``, ``object``, ``list``);
    ``low``/``high`` bound numbers; ``choices`` lists the allowed values; ``items`` describes a list's
    elements; ``fields`` an object's keys, with ``closed`` refusing keys it does not name.
    """

    kind: str
    required: bool = False
    nullable: bool = False
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    items: Field | None = None
    fields: Mapping[str, Field] | None = None
    closed: bool = False

    def expected(self) -> str:
        """What this field expects, in words, for a message."""
        if self.choices is not None:
            text = "one of " + ", ".join(json.dumps(c) for c in self.choices)
        else:
            text = {"string": "a string", "integer": "an integer", "number": "a finite number",
                    "boolean": "true or false", "object": "an object", "list": "a list"}[self.kind]  # fmt: skip
            text += _bounds(self.low, self.high)
            if self.kind == "list" and self.items is not None:
                text += f", each {self.items.expected()}"
        return ("null or " if self.nullable else "") + text


def _bounds(low: float | None, high: float | None) -> str:
    if low is not None and high is not None:
        return f" from {low:g} to {high:g}"
    if low is not None:
        return f" >= {low:g}"
    return f" <= {high:g}" if high is not None else ""


def _is_type(value: object, kind: str) -> bool:
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "number":  # an int of any size is finite (and may be too large for math.isfinite)
        if isinstance(value, float):
            return math.isfinite(value)
        return isinstance(value, int) and not isinstance(value, bool)
    types = {"string": str, "boolean": bool, "object": dict, "list": list}
    return isinstance(value, types[kind])


def check_value(value: object, spec: Field, name: str) -> None:
    """Raise :class:`CardError` naming ``name`` unless ``value`` fits ``spec`` (nested fields included)."""
    if value is None and spec.nullable:
        return
    wrong = CardError(f"field {name!r} is {shorten(value)}; expected {spec.expected()}")
    if not _is_type(value, spec.kind) or (spec.choices is not None and value not in spec.choices):
        raise wrong
    if spec.kind in ("integer", "number") and (
        (spec.low is not None and value < spec.low) or (spec.high is not None and value > spec.high)
    ):
        raise wrong
    if spec.kind == "list" and spec.items is not None:
        for i, item in enumerate(value):
            check_value(item, spec.items, f"{name}[{i}]")
    if spec.kind == "object" and spec.fields is not None:
        check_fields(value, spec.fields, spec.closed, prefix=f"{name}.")


def check_fields(card: dict, fields: Mapping[str, Field], closed: bool = False, prefix: str = "") -> None:
    """Check the keys of ``card`` that ``fields`` names (and, when ``closed``, refuse any other)."""
    if closed:
        unknown = [k for k in card if k not in fields]
        if unknown:
            raise CardError(f"field {prefix.rstrip('.') or 'card'!r} has unknown key {show_name(str(unknown[0]))}; "
                            f"expected only {', '.join(fields)}")  # fmt: skip
    for key, spec in fields.items():
        if key not in card:
            if spec.required:
                raise CardError(f"field {prefix + key!r} is missing; expected {spec.expected()}")
            continue
        check_value(card[key], spec, prefix + key)


def check_card(card: object, kind: str, fields: Mapping[str, Field] | None = None) -> dict:
    """``card`` if it is an object of ``kind`` whose fields fit ``fields``; else :class:`CardError`."""
    if not isinstance(card, dict):
        raise CardError(f"card is {shorten(card)}; expected a JSON object")
    if "kind" not in card:
        raise CardError(f"field 'kind' is missing; expected {kind!r}")
    if card["kind"] != kind:
        raise CardError(f"is a {shorten(card['kind'])} checkpoint; expected a {kind!r} one")
    check_fields(card, fields or {})
    _check_all_finite(card, "")
    return card


def _check_all_finite(value: object, name: str) -> None:
    """Refuse NaN and infinity anywhere in a card (JSON has neither; Python's json reads and writes them)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise CardError(f"field {name!r} is {value}; expected a finite number (JSON has no NaN or Infinity)")
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        _check_all_finite(item, f"{name}.{key}" if isinstance(key, str) and name else
                          f"{name}[{key}]" if not isinstance(key, str) else key)  # fmt: skip


# -- writing ---------------------------------------------------------------------------------------------------
def digest(card_text: str, tensors: Mapping[str, torch.Tensor]) -> str:
    """The sha256 that seals a checkpoint: over the card's JSON text, then each tensor in name order (its
    name, dtype, shape and raw bytes). Any change to either gives another digest."""
    sha = hashlib.sha256(card_text.encode("utf-8"))
    for name in sorted(tensors):
        tensor = tensors[name].detach().contiguous().cpu()
        sha.update(f"\0{name}\0{tensor.dtype}\0{tuple(tensor.shape)}\0".encode())
        sha.update(tensor.view(torch.uint8).numpy().tobytes() if tensor.numel() else b"")
    return sha.hexdigest()


def encode(tensors: Mapping[str, torch.Tensor], card: dict) -> bytes:
    """The safetensors bytes of ``tensors`` with ``card`` and its :func:`digest` in the metadata (what
    :func:`write_checkpoint` writes)."""
    tensors = {k: v.detach().contiguous() for k, v in tensors.items()}
    text = json.dumps(card)
    metadata = {"kind": str(card.get("kind")), "card": text, "sha256": digest(text, tensors)}
    return save(tensors, metadata=metadata)


def write_checkpoint(tensors: Mapping[str, torch.Tensor], path: str | Path, card: dict) -> Path:
    """Write ``tensors`` and ``card`` to ``path`` (.safetensors) in one rename, then the card's ``.json`` copy.

    The bytes go to a unique temporary file beside ``path`` (``tempfile.mkstemp``, fsynced) that is then
    renamed over it, so readers see the old pair or the new one, never a mix or a part.
    """
    path = weights_path(path, ValueError)  # "m.v2" would write m.safetensors: refused, as on reading
    atomic_write_bytes(path, encode(tensors, card))
    atomic_write_text(path.with_suffix(".json"), json.dumps(card, indent=2))
    return path


# -- reading ---------------------------------------------------------------------------------------------------
def read_checkpoint(
    path: str | Path, kind: str, error: type[Exception], hint: str, schema: Mapping[str, Field] | None = None,
    check: Callable[[dict], None] | None = None,
) -> tuple[dict[str, torch.Tensor], dict]:
    """The tensors and the checked card of a ``kind`` checkpoint; raises ``error`` with one clear line otherwise.

    ``hint`` names the command that writes such checkpoints, for the missing-file message; ``schema``
    gives the kind's card fields (:func:`check_card`) and ``check`` any further test of the card (raising
    :class:`CardError`), such as one field's values depending on another's. The card embedded in the file
    wins over the ``.json`` copy beside it, which is read only for legacy files without one. Both come
    from one open file, so they are one write's pair even while another process replaces it. Tensors
    holding NaN or inf are refused.
    """
    tensors, card = _read(weights_path(path, error), kind, error, hint, schema, check, True)
    check_finite(tensors, Path(path).with_suffix(".safetensors"), error)
    return tensors, card


CHECKPOINT_SUFFIXES = ("", ".safetensors", ".json")
"""What a checkpoint path may end in: nothing (the stem), the weights' suffix, or the card's."""


def weights_path(path: str | Path, error: type[Exception]) -> Path:
    """The ``.safetensors`` file of a checkpoint path; a path with another suffix (``m.bogus`` would read
    ``m.safetensors``) is one line of ``error``, as is a path that is no path (a number, None, empty text)."""
    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise error(f"checkpoint path {path!r} is not a path; expected the path of a .safetensors file")
    path = Path(path)
    if path.suffix not in CHECKPOINT_SUFFIXES:
        raise error(f"checkpoint {show_path(path)} ends in {path.suffix!r}; expected a path ending in .safetensors, "
                    ".json or no suffix")  # fmt: skip
    return path.with_suffix(".safetensors")


def read_card(
    path: str | Path, kind: str, error: type[Exception], hint: str, schema: Mapping[str, Field] | None = None,
    check: Callable[[dict], None] | None = None,
) -> dict:
    """The checked card of a ``kind`` checkpoint without its tensors (cheap: the file's header alone, or the
    legacy ``.json``), with the same one-line errors as :func:`read_checkpoint`."""
    return _read(weights_path(path, error), kind, error, hint, schema, check, False)[1]


def _read(
    path: Path, kind: str, error: type[Exception], hint: str, schema: Mapping[str, Field] | None,
    check: Callable[[dict], None] | None, with_tensors: bool,
) -> tuple[dict[str, torch.Tensor], dict]:  # fmt: skip
    if not path.is_file():
        raise error(f"checkpoint {show_path(path)} does not exist; expected a .safetensors file from `{hint}`")
    try:
        data = _file_bytes(path, whole=with_tensors)  # one read: the card and tensors of one write
        metadata = _metadata(data)
        card, source = _card(path, metadata, kind, error)
        try:
            check_card(card, kind, schema)
            if check is not None:
                check(card)
        except CardError as exc:
            raise error(f"checkpoint card {source}: {exc}") from None
        tensors = load(data) if with_tensors else {}
        if with_tensors:
            _check_digest(path, metadata, tensors, error)
    except (SafetensorError, OSError, ValueError) as exc:
        if isinstance(exc, error):
            raise
        reason = clip(f"{type(exc).__name__}: {exc}")
        raise error(f"checkpoint {show_path(path)} is corrupt or truncated ({reason}); expected safetensors") from None
    return tensors, card


def _file_bytes(path: Path, whole: bool) -> bytes:
    """The file's bytes, or only its header (8-byte length, then the JSON header) when not ``whole``.

    Read through one open file, not by name twice (``safe_open`` reopens the file by name for each
    tensor), so a writer renaming a new file over it cannot mix two writes' bytes.
    """
    with path.open("rb") as handle:
        if whole:
            return handle.read()
        head = handle.read(8)
        size = int.from_bytes(head, "little") if len(head) == 8 else 0
        return head + handle.read(min(size, MAX_HEADER))


MAX_HEADER = 100_000_000
"""The largest safetensors header read (the format's own limit)."""


def _metadata(data: bytes) -> dict[str, str]:
    """The ``__metadata__`` of a safetensors header in ``data``; ValueError for a header that is not one."""
    if len(data) < 8:
        raise ValueError("header too small")
    size = int.from_bytes(data[:8], "little")
    if size > min(len(data) - 8, MAX_HEADER):
        raise ValueError(f"header length {size} exceeds the file")
    header = json.loads(data[8 : 8 + size].decode("utf-8"))
    metadata = header.get("__metadata__") if isinstance(header, dict) else None
    if not isinstance(header, dict) or not isinstance(metadata or {}, dict):
        raise ValueError("header is not a JSON object with an object of metadata")
    return metadata or {}


def _card(path: Path, metadata: dict[str, str], kind: str, error: type[Exception]) -> tuple[object, str]:
    """The card (unchecked) and where it came from: the file's metadata, or the legacy ``.json`` beside it."""
    if "kind" in metadata and metadata["kind"] != kind:
        raise error(f"{show_path(path)} is a {shorten(metadata['kind'])} checkpoint; expected a {kind!r} one")
    if "card" in metadata:
        source = f"{show_path(path)} (embedded)"
        text = metadata["card"]
    else:
        card_path = path.with_suffix(".json")
        source = show_path(card_path)
        if not card_path.is_file():
            raise error(f"checkpoint card {source} is missing; expected it embedded in {path.name} or beside it")
        try:
            text = card_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"checkpoint card {source} cannot be read ({type(exc).__name__}); expected JSON") from None
    try:
        return json.loads(text), source
    except json.JSONDecodeError as exc:
        raise error(f"checkpoint card {source} is not valid JSON ({exc.msg}); expected a JSON object") from None


def _check_digest(path: Path, metadata: dict[str, str], tensors: Mapping[str, torch.Tensor],
                  error: type[Exception]) -> None:  # fmt: skip
    """Refuse a file whose card and tensors are not the ones its ``sha256`` sealed. A legacy file (its card in
    the ``.json`` beside it) predates the digest and has none."""
    if "card" not in metadata:
        return
    sealed = metadata.get("sha256")
    if sealed != digest(metadata["card"], tensors):
        problem = "has no sha256" if sealed is None else "does not match the sha256 it was written with"
        raise error(f"checkpoint {show_path(path)} is corrupt: its card and tensors {problem}; expected the "
                    "file as `write_checkpoint` wrote it")  # fmt: skip


def check_finite(tensors: Mapping[str, torch.Tensor], path: str | Path, error: type[Exception]) -> None:
    """Raise ``error`` naming the first floating-point tensor (in name order) that holds NaN or inf."""
    for name in sorted(tensors):
        tensor = tensors[name]
        if tensor.is_floating_point() or tensor.is_complex():
            bad = ~torch.isfinite(tensor)
            if bad.any():
                nans, infs = int(torch.isnan(tensor).sum()), int(torch.isinf(tensor).sum())
                raise error(f"checkpoint {show_path(path)}: tensor {show_name(name)} holds {nans} NaN and {infs} inf "
                            "values; expected finite weights")  # fmt: skip


def check_fit(
    state: Mapping[str, torch.Tensor], expected: Mapping[str, torch.Tensor], path: str | Path,
    error: type[Exception], owner: str,
) -> None:  # fmt: skip
    """Raise ``error`` naming the first tensor missing from ``state``, the first unexpected one, or the first
    whose shape differs from ``expected``'s (the ``owner`` network's own state dict), with both shapes."""
    where = f"checkpoint {show_path(path)}"
    missing = [k for k in expected if k not in state]
    if missing:
        raise error(f"{where} lacks tensor {show_name(missing[0])} ({len(missing)} missing); expected every "
                    f"tensor of the {owner} its card describes")  # fmt: skip
    unexpected = [k for k in state if k not in expected]
    if unexpected:
        raise error(f"{where} has unexpected tensor {show_name(sorted(unexpected)[0])} ({len(unexpected)} in all); "
                    f"expected only the tensors of the {owner} its card describes")  # fmt: skip
    for key, want in expected.items():
        have, need = tuple(state[key].shape), tuple(want.shape)
        if have != need:
            raise error(f"{where}: tensor {show_name(key)} has shape {have}; expected {need} for the {owner} its card "
                        "describes")  # fmt: skip
        if state[key].dtype != want.dtype:  # load_state_dict would cast int64 or float16 weights in silence
            raise error(f"{where}: tensor {show_name(key)} has dtype {str(state[key].dtype).removeprefix('torch.')}; "
                        f"expected {str(want.dtype).removeprefix('torch.')} for the {owner} its card describes")
