"""Reading the Bisk et al. v2 blocks data (paper §4.4; Bisk, Shih, Choi and Marcu, AAAI-18).

Three gzip files of JSON lines, one configuration per line:
``trainset_v2.json.gz`` (70 configurations), ``devset_v2.json.gz`` (10) and
``testset_v2.json.gz`` (20). A configuration holds ``states``, n + 1 lists of
``[x, y, z]`` block centres (x and z in [-1, 1] on the board, y up), the
matching ``rotations`` (quaternions ``[x, y, z, w]``), ``side_length`` (a
block's edge, 0.1524 board units) and ``notes``: one entry per move, from
``states[start]`` to ``states[finish]``, with about nine crowdsourced
instructions. A block's index in a state list is its logo id (:data:`BLOCK_NAMES`).

Where the files are looked for, in order (:func:`bisk_dir`):

1. the ``directory`` argument;
2. the environment variable ``LGM_BISK_DIR``;
3. the cache, ``$LGM_CACHE/bisk`` (default ``~/.cache/lgm_lite/bisk``), where
   :func:`download` puts them: from GitHub ``ybisk/GroundedLanguage`` at commit
   :data:`SOURCE_COMMIT`, each file checked against :data:`SHA256`.

Offline with no files, :class:`BiskError` says where to put them. A malformed
record raises :class:`BiskError` naming the file, the line and the key.
The files are never part of this repository.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import math
import os
import urllib.error
import urllib.request
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lgm_lite.cli_support import shorten
from lgm_lite.provenance import atomic_write_bytes, cache_dir

SPLITS: tuple[str, ...] = ("train", "dev", "test")
FILES: dict[str, str] = {split: f"{split}set_v2.json.gz" for split in SPLITS}
SOURCE_REPOSITORY = "ybisk/GroundedLanguage"
SOURCE_COMMIT = "753072850d05ffe1669bec8c105b289e00f8bd95"
SOURCE_URL = f"https://raw.githubusercontent.com/{SOURCE_REPOSITORY}/{SOURCE_COMMIT}/Data"
SHA256: dict[str, str] = {
    "trainset_v2.json.gz": "25d03109dd5596fcd766df161fe37a2e96c5661048bd76bbb442c0b634b1ed5b",
    "devset_v2.json.gz": "af084bc3da3ff7e374806c4b110906d223ecd30e717c74d1a4ad3be6e9ca137b",
    "testset_v2.json.gz": "bf673728e1c2a6a85fa5e1d932a66d2d0934e6b91125bcec4fd55dc804259d8e",
}
"""The sha256 of each published ``.gz`` file."""
ENV_VAR = "LGM_BISK_DIR"
DOWNLOAD_TIMEOUT = 30.0
"""Seconds to wait for GitHub before calling the machine offline."""

BLOCK_NAMES: tuple[str, ...] = (
    "adidas", "bmw", "burger king", "coca cola", "esso", "heineken", "hp", "mcdonalds", "mercedes benz", "nvidia",
    "pepsi", "shell", "sri", "starbucks", "stella artois", "target", "texaco", "toyota", "twitter", "ups",
)  # fmt: skip
"""The 20 logos, by block id: a block's index in a state list (checked against the instructions in notebook 07)."""
MAX_BLOCKS = len(BLOCK_NAMES)


class BiskError(ValueError):
    """Missing or malformed Bisk data: the message names the file (and the line and key) and what was expected."""


@dataclass(frozen=True)
class Note:
    """One move of a configuration and its instructions: ``states[start]`` becomes ``states[finish]``."""

    start: int
    finish: int
    instructions: tuple[str, ...]
    type: str = ""


@dataclass(frozen=True)
class Configuration:
    """One configuration (one line of a file): the states of its blocks and the annotated moves between them.

    ``states`` is ``(n + 1, blocks, 3)`` board coordinates ``(x, y, z)``, y up;
    ``rotations`` is ``(n + 1, blocks, 4)`` quaternions ``(x, y, z, w)`` in the same frame.
    """

    split: str
    filename: str
    line: int
    side_length: float
    states: np.ndarray
    rotations: np.ndarray
    notes: tuple[Note, ...]

    @property
    def num_blocks(self) -> int:
        return int(self.states.shape[1])


# -- where the files are ---------------------------------------------------------


def default_cache_dir() -> Path:
    """Where :func:`download` puts the files: ``<lgm_lite cache>/bisk``."""
    return cache_dir() / "bisk"


def _missing(folder: Path) -> list[str]:
    return [name for name in FILES.values() if not (folder / name).is_file()]


def where_to_put_them() -> str:
    """The one-line advice for an offline machine without the files."""
    names = ", ".join(FILES.values())
    return (
        f"put {names} (from github.com/{SOURCE_REPOSITORY}, Data/, commit {SOURCE_COMMIT[:12]}) "
        f"in a folder and set {ENV_VAR} to it, pass --data DIR (directory=... in Python), or copy them to "
        f"{default_cache_dir()}"
    )


def bisk_dir(directory: str | os.PathLike | None = None, download_missing: bool = True) -> Path:
    """The folder holding the three v2 files (see the module docstring for the search order).

    A folder named by the argument or by ``LGM_BISK_DIR`` must hold all three
    files; otherwise the cache is used, and filled by :func:`download` when
    ``download_missing`` and the machine is online.
    """
    for given, origin in ((directory, "directory"), (os.environ.get(ENV_VAR) or None, ENV_VAR)):
        if given is None:
            continue
        folder = Path(given).expanduser()
        missing = _missing(folder)
        if missing:
            raise BiskError(f"{origin}={str(folder)!r} lacks {', '.join(missing)}; {where_to_put_them()}")
        return folder
    folder = default_cache_dir()
    if not _missing(folder):
        return folder
    if download_missing:
        try:
            return download(folder)
        except OSError as exc:
            problem = f"the Bisk data is not here and could not be downloaded ({exc})"
            raise BiskError(f"{problem}; {where_to_put_them()}") from None
    raise BiskError(f"the Bisk data is not in {folder}; {where_to_put_them()}")


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def download(
    folder: str | os.PathLike,
    base_url: str = SOURCE_URL,
    sums: Mapping[str, str] = SHA256,
    timeout: float = DOWNLOAD_TIMEOUT,
) -> Path:
    """Fetch the three files into ``folder`` and check each against ``sums``; a wrong sum keeps nothing.

    Raises ``OSError`` when the machine is offline and :class:`BiskError` on a checksum mismatch.
    """
    folder = Path(folder)
    for name in FILES.values():
        if (folder / name).is_file() and file_sha256(folder / name) == sums[name]:
            continue
        url = f"{base_url.rstrip('/')}/{name}"
        try:
            with urllib.request.urlopen(url, timeout=timeout) as response:  # noqa: S310 (a fixed https or file URL)
                data = response.read()
        except urllib.error.URLError as exc:
            raise OSError(f"could not fetch {url}: {exc.reason}") from None
        digest = hashlib.sha256(data).hexdigest()
        if digest != sums[name]:
            raise BiskError(f"{url} has sha256 {digest}; expected {sums[name]} (the published file)")
        atomic_write_bytes(folder / name, data)
    return folder


def verify(folder: str | os.PathLike) -> dict[str, bool]:
    """Whether each file in ``folder`` is the published one (its sha256 matches :data:`SHA256`)."""
    folder = Path(folder)
    return {name: (folder / name).is_file() and file_sha256(folder / name) == SHA256[name] for name in FILES.values()}


# -- reading and checking records ------------------------------------------------


class _Record:
    """Checks one JSON record; every error names the file, the line and the key."""

    def __init__(self, path: Path, line: int, record: object) -> None:
        self.path, self.line = path, line
        if not isinstance(record, dict):
            raise self.fail(None, f"is a {type(record).__name__}", "a JSON object (one configuration)")
        self.record = record

    def fail(self, key: str | None, problem: str, expected: str) -> BiskError:
        where = f"{self.path.name} line {self.line}" + ("" if key is None else f", key {key!r}")
        return BiskError(f"{where}: {problem}; expected {expected}")

    def get(self, key: str) -> object:
        if key not in self.record:
            raise self.fail(key, "is missing", "keys filename, side_length, states, rotations and notes")
        return self.record[key]

    def number(self, key: str) -> float:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise self.fail(key, f"is {shorten(value)}", "a positive number")
        return float(value)

    def text(self, key: str) -> str:
        value = self.get(key)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"is {shorten(value)}", "a non-empty string")
        return value

    def array(self, key: str, width: int, what: str) -> np.ndarray:
        """A list of states, each a list of ``width``-number lists, as ``(states, blocks, width)`` float64."""
        value = self.get(key)
        expected = f"a non-empty list of states, each a list of 1 to {MAX_BLOCKS} {what} ({width} numbers)"
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"is {type(value).__name__ if value else value!r}", expected)
        try:
            out = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            out = None
        if out is None or out.ndim != 3 or out.shape[2] != width or not 1 <= out.shape[1] <= MAX_BLOCKS:
            lengths = sorted({len(s) for s in value if isinstance(s, list)})
            raise self.fail(key, f"has states of {lengths or 'no'} entries that are not all alike", expected)
        if not np.isfinite(out).all():
            raise self.fail(key, "holds a non-finite number", expected)
        return out

    def notes(self, states: int) -> tuple[Note, ...]:
        value = self.get("notes")
        if not isinstance(value, list):
            raise self.fail("notes", f"is a {type(value).__name__}", "a list of {start, finish, notes} objects")
        return tuple(self.note(k, entry, states) for k, entry in enumerate(value))

    def note(self, k: int, entry: object, states: int) -> Note:
        key = f"notes[{k}]"
        if not isinstance(entry, dict):
            raise self.fail(key, f"is a {type(entry).__name__}", "an object with start, finish and notes")
        for field in ("start", "finish"):
            index = entry.get(field)
            if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < states:
                raise self.fail(f"{key}.{field}", f"is {shorten(index)}", f"a state index from 0 to {states - 1}")
        texts = entry.get("notes")
        if not isinstance(texts, list) or not texts or not all(isinstance(t, str) for t in texts):
            raise self.fail(f"{key}.notes", f"is {shorten(texts)}", "a non-empty list of instruction strings")
        kind = entry.get("type", "")
        return Note(int(entry["start"]), int(entry["finish"]), tuple(texts), kind if isinstance(kind, str) else "")

    def configuration(self, split: str) -> Configuration:
        states = self.array("states", 3, "[x, y, z] positions")
        rotations = self.array("rotations", 4, "[x, y, z, w] quaternions")
        if rotations.shape[:2] != states.shape[:2]:
            expected = f"one per block of states {states.shape[:2]}"
            raise self.fail("rotations", f"has shape {rotations.shape[:2]}", expected)
        return Configuration(
            split=split,
            filename=self.text("filename"),
            line=self.line,
            side_length=self.number("side_length"),
            states=states,
            rotations=rotations,
            notes=self.notes(len(states)),
        )


def read_file(path: str | os.PathLike, split: str = "") -> list[Configuration]:
    """Every configuration in one gzip JSON-lines file, checked (errors name the file, the line and the key)."""
    path = Path(path)
    configs = []
    try:
        with gzip.open(path, "rt", encoding="utf-8") as fh:
            for line, text in enumerate(fh, start=1):
                if not text.strip():
                    continue
                try:
                    record = json.loads(text)
                except json.JSONDecodeError as exc:
                    problem = f"{path.name} line {line}: not JSON ({exc.msg})"
                    raise BiskError(f"{problem}; expected one JSON object") from None
                configs.append(_Record(path, line, record).configuration(split))
    except (OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise BiskError(f"{path} does not exist; {where_to_put_them()}") from None
        raise BiskError(f"{path.name}: not a readable gzip file ({exc}); expected gzip JSON lines") from None
    return configs


def check_split(split: str) -> str:
    if split not in SPLITS:
        raise BiskError(f"split {split!r} is unknown; expected one of {', '.join(SPLITS)}")
    return split


def load_split(split: str, directory: str | os.PathLike | None = None) -> list[Configuration]:
    """The configurations of one split (``train``, ``dev`` or ``test``)."""
    folder = bisk_dir(directory)
    return read_file(folder / FILES[check_split(split)], split)


def load_all(directory: str | os.PathLike | None = None, splits: Sequence[str] = SPLITS) -> dict[str, list]:
    """The configurations of every split, by split."""
    folder = bisk_dir(directory)
    return {split: read_file(folder / FILES[check_split(split)], split) for split in splits}
