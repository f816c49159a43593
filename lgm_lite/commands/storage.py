"""The dataset's files: one compressed ``.npz`` per split, byte-identical for one seed (docs/design.md, "Files").

A split file is a zip of ``.npy`` arrays, written here rather than by
``np.savez_compressed`` so that nothing in it depends on the clock: every
member has the fixed zip date 1980-01-01, the same order and the same
compression level. Strings (commands, colour names, the metadata) are
fixed-width unicode arrays, so loading needs no pickle (``allow_pickle=False``).

Every file holds ``format`` (:data:`FORMAT`), ``schema_version``
(:data:`SCHEMA_VERSION`) and ``meta`` (JSON: task, split, seed, the generating
command, the source, the augmentation), and then either

* the base examples themselves (``kind: "examples"``: the main train, dev and test splits), or
* ``uid``: references to examples in those three files (``kind: "reference"``: the
  compositional folds of §4.3 and their random-split controls), so that every
  base example is stored once.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lgm_lite.commands.recording import Pair
from lgm_lite.provenance import atomic_write_bytes

FORMAT = "lgm_lite.commands"
SCHEMA_VERSION = 1
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
COMPRESS_LEVEL = 6
COMMAND_WIDTH = 64
"""Commands are stored as ``<U64``: the longest template command is 47 characters."""
HEADER_KEYS = ("format", "schema_version", "meta")

EXAMPLE_FIELDS: dict[str, str] = {
    "uid": "int32",
    "episode": "int32",
    "step": "int16",
    "scene_seed": "int64",
    "colors": "<U8",
    "color": "uint8",
    "depth": "float32",
    "ids": "int8",
    "ids_after": "int8",
    "grasp_pixel": "int16",
    "grasp_angle": "float64",
    "place_pixel": "int16",
    "place_angle": "float64",
    "poses": "float64",
    "poses_after": "float64",
    "grasped": "int8",
    "target": "int8",
    "command": f"<U{COMMAND_WIDTH}",
    "grasp_mask": "bool",
    "place_mask": "bool",
}
"""Every array of an examples file and its dtype; each has one row per example."""
REFERENCE_FIELDS: dict[str, str] = {"uid": "int32"}


class DatasetError(ValueError):
    """A split file that is missing, truncated, foreign or of another schema; the message names it."""


def pairs_to_arrays(pairs: Sequence[Pair], uids: Sequence[int]) -> dict[str, np.ndarray]:
    """The arrays of an examples file for ``pairs``, which get the example ids ``uids``."""
    n = len(pairs)
    blocks = len(pairs[0].colors) if pairs else 0

    def column(name: str, values, shape: tuple[int, ...] = ()) -> np.ndarray:
        if n == 0:
            return np.zeros((0, *shape), dtype=EXAMPLE_FIELDS[name])
        return np.asarray(values, dtype=EXAMPLE_FIELDS[name])

    image = (224, 224)
    return {
        "uid": column("uid", list(uids)),
        "episode": column("episode", [p.episode for p in pairs]),
        "step": column("step", [p.step for p in pairs]),
        "scene_seed": column("scene_seed", [p.scene_seed for p in pairs]),
        "colors": column("colors", [p.colors for p in pairs], (blocks,)),
        "color": column("color", [p.color for p in pairs], (*image, 3)),
        "depth": column("depth", [p.depth for p in pairs], image),
        "ids": column("ids", [p.ids for p in pairs], image),
        "ids_after": column("ids_after", [p.ids_after for p in pairs], image),
        "grasp_pixel": column("grasp_pixel", [p.grasp_pixel for p in pairs], (2,)),
        "grasp_angle": column("grasp_angle", [p.grasp_angle for p in pairs]),
        "place_pixel": column("place_pixel", [p.place_pixel for p in pairs], (2,)),
        "place_angle": column("place_angle", [p.place_angle for p in pairs]),
        "poses": column("poses", [p.poses for p in pairs], (blocks, 7)),
        "poses_after": column("poses_after", [p.poses_after for p in pairs], (blocks, 7)),
        "grasped": column("grasped", [p.grasped for p in pairs]),
        "target": column("target", [p.target for p in pairs]),
        "command": column("command", [p.command for p in pairs]),
        "grasp_mask": column("grasp_mask", [p.grasp_mask for p in pairs], image),
        "place_mask": column("place_mask", [p.place_mask for p in pairs], image),
    }


def take(arrays: dict[str, np.ndarray], rows: Sequence[int] | np.ndarray) -> dict[str, np.ndarray]:
    """The given rows of every array."""
    index = np.asarray(rows, dtype=np.int64)
    return {k: v[index] for k, v in arrays.items()}


def concatenate(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Examples files' arrays joined row-wise."""
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def split_bytes(arrays: dict[str, np.ndarray], meta: dict) -> bytes:
    """The bytes of a split file: the header, then ``arrays`` in the given order, deterministically."""
    members = {
        "format": np.array(FORMAT),
        "schema_version": np.array(SCHEMA_VERSION, dtype=np.int32),
        "meta": np.array(json.dumps(meta, sort_keys=True)),
        **arrays,
    }
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=COMPRESS_LEVEL) as zf:
        for name, array in members.items():
            data = io.BytesIO()
            array = np.asarray(array)  # (np.ascontiguousarray would turn a 0-d header into 1-d)
            np.lib.format.write_array(data, array if array.flags.c_contiguous else array.copy(), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data.getvalue(), compresslevel=COMPRESS_LEVEL)
    return buffer.getvalue()


def write_split(path: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write a split file atomically (a temporary name, then a rename)."""
    return atomic_write_bytes(path, split_bytes(arrays, meta))


def _fail(path: Path, problem: str) -> DatasetError:
    expected = f"expected a {FORMAT} split file (schema {SCHEMA_VERSION}) from `commands build`"
    return DatasetError(f"{path}: {problem}; {expected}")


def _scalar(array: np.ndarray) -> object:
    """The value of a one-element header array (anything else: None, so that the check fails clearly)."""
    return array.reshape(()).item() if array.size == 1 else None


def read_split(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """A split file's arrays and metadata, checked; a :class:`DatasetError` names the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path} does not exist; expected a split file from `commands build`")
    try:
        with np.load(path, allow_pickle=False) as npz:
            names = set(npz.files)
            missing = [k for k in HEADER_KEYS if k not in names]
            if missing:
                raise _fail(path, f"it lacks {', '.join(missing)} (a foreign .npz?)")
            fmt, version = _scalar(npz["format"]), _scalar(npz["schema_version"])
            if fmt != FORMAT:
                raise _fail(path, f"its format is {fmt!r}")
            if version != SCHEMA_VERSION:
                raise _fail(path, f"it has schema version {version}")
            meta = json.loads(str(_scalar(npz["meta"])))
            if not isinstance(meta, dict):
                raise _fail(path, "its metadata is not a JSON object")
            fields = EXAMPLE_FIELDS if meta.get("kind") == "examples" else REFERENCE_FIELDS
            missing = [k for k in fields if k not in names]
            if missing:
                raise _fail(path, f"it lacks the arrays {', '.join(missing)}")
            arrays = {k: npz[k] for k in fields}
    except DatasetError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as exc:
        raise _fail(path, f"it is truncated or corrupt ({type(exc).__name__}: {exc})") from None
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise _fail(path, f"its arrays disagree in length ({lengths})")
    if meta.get("kind") == "examples":
        problem = examples_problem(arrays)
        if problem:
            raise _fail(path, problem)
    return arrays, meta


def examples_problem(arrays: dict[str, np.ndarray]) -> str | None:
    """What is wrong with an examples file's arrays, or None: each array's dtype (:data:`EXAMPLE_FIELDS`) and shape
    (square images of one size, ``(n, 2)`` pixels, ``(n, blocks)`` colours and ``(n, blocks, 7)`` poses), and its
    values (known colours, block indices and pixels in range, finite depths, angles and poses)."""
    from lgm_lite.world.colors import COLOR_NAMES

    for name, dtype in EXAMPLE_FIELDS.items():
        if arrays[name].dtype != np.dtype(dtype):
            return f"its array {name!r} has dtype {arrays[name].dtype}, not {dtype}"
    n, size = len(arrays["depth"]), arrays["depth"].shape[1:2] or (0,)
    blocks = arrays["colors"].shape[1] if arrays["colors"].ndim == 2 else -1
    shapes = {"depth": (n, size[0], size[0]), "color": (n, size[0], size[0], 3), "colors": (n, blocks),
              "grasp_pixel": (n, 2), "place_pixel": (n, 2), "poses": (n, blocks, 7), "poses_after": (n, blocks, 7),
              **{k: (n, size[0], size[0]) for k in ("ids", "ids_after", "grasp_mask", "place_mask")}}  # fmt: skip
    for name, shape in shapes.items():
        if arrays[name].shape != shape or blocks < 1:
            return f"its array {name!r} has shape {arrays[name].shape}; expected {shape}"
    unknown = sorted(set(arrays["colors"].ravel().tolist()) - set(COLOR_NAMES))
    if unknown:
        return f"it names the colour {unknown[0]!r}; expected one of {', '.join(COLOR_NAMES)}"
    for name in ("grasped", "target"):
        bad = (arrays[name] < 0) | (arrays[name] >= blocks)
        if bad.any():
            return f"example {int(np.argmax(bad))} has {name} {int(arrays[name][bad][0])}; expected 0 to {blocks - 1}"
    for name in ("grasp_pixel", "place_pixel"):
        bad = ((arrays[name] < 0) | (arrays[name] >= size[0])).any(axis=1)
        if bad.any():
            return (f"example {int(np.argmax(bad))} has {name} {arrays[name][bad][0].tolist()}; expected pixels "
                    f"0 to {size[0] - 1}")  # fmt: skip
    for name in ("depth", "grasp_angle", "place_angle", "poses", "poses_after"):
        if not np.isfinite(arrays[name]).all():
            return f"its array {name!r} holds NaN or infinite values; expected finite ones"
    return None
