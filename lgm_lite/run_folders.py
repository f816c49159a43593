"""Run folders that are safe to start, stop and resume (issue 27, point 1).

A *run folder* is where a training verb keeps what it writes while it runs: logs, checkpoints, replay.
:func:`prepare_run_folder` is the one check every such verb makes before any work, so that a run is never
wiped or mixed with another without a word:

* a folder that does not exist yet, or is empty, starts a new run;
* an existing non-empty folder is refused unless ``--resume`` (continue the run it holds) or ``--force``
  (start afresh) is given;
* ``--resume`` needs the run's *marker*, the file a verb writes last when it commits a checkpoint
  (``spotq train``: ``checkpoint/state.json``); a folder without one holds nothing to continue;
* ``--force`` first removes the marker, so that a fresh run killed early can never be resumed as the old
  one, then the entries the verb names as its own (``owned``); anything else in the folder is left alone;
* ``--resume`` and ``--force`` together, or a path that is a file, are refused.

Each refusal is a :class:`RunFolderError` whose message is one line naming the folder and what was
expected (docs/design.md, "Errors"); the command line prints it and exits with status 2. Usage::

    try:
        prepare_run_folder(Path(args.out), args.resume, args.force, marker="checkpoint/state.json",
                           owned=("checkpoint", "actions.csv"))
    except RunFolderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

MAX_SHOWN = 80
"""Paths longer than this are shortened in messages (issue 27, point 6)."""


class RunFolderError(ValueError):
    """A run folder that cannot be used as asked: one line naming the folder and what was expected."""


def shown(value: object, limit: int = MAX_SHOWN) -> str:
    """``value`` as text for a message, its middle cut out when it is longer than ``limit`` characters."""
    text = str(value)
    if len(text) <= limit:
        return text
    keep = (limit - 3) // 2
    return f"{text[:keep]}...{text[-keep:]}"


def prepare_run_folder(out: str | Path, resume: bool, force: bool, marker: str,
                       owned: Sequence[str] = ()) -> Path:  # fmt: skip
    """Check ``out`` for a run started (``resume=False``) or continued (``resume=True``); returns it as a Path.

    ``marker`` is the path, relative to ``out``, of the file whose presence means the folder holds a
    checkpoint to resume. ``owned`` are the entries (files or folders, relative to ``out``) the verb
    writes; ``force`` removes the marker and those, so a fresh run starts from an empty slate. A new run's
    folder is created. Raises :class:`RunFolderError` (see the module's docstring for the rules).
    """
    if not str(out).strip():
        raise RunFolderError("run folder '' is empty; expected a folder path (new, empty or holding a run)")
    out = Path(out)
    try:
        return _prepare(out, resume, force, marker, owned)
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte, a folder that cannot be read
        if isinstance(exc, RunFolderError):
            raise
        reason = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
        raise RunFolderError(
            f"cannot use run folder {shown(out)} ({shown(reason, 60)}); expected a folder path that can be written"
        ) from None


def _prepare(out: Path, resume: bool, force: bool, marker: str, owned: Sequence[str]) -> Path:
    if resume and force:
        raise RunFolderError(
            f"--resume and --force were both given for {shown(out)}; expected one: --resume to continue the run, "
            "--force to start afresh"
        )
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"run folder {shown(out)} is a file; expected a folder (new, empty or holding a run)")
    if resume:
        if not (out / marker).is_file():
            what = "does not exist" if not out.exists() else f"holds no checkpoint ({marker})"
            raise RunFolderError(
                f"run folder {shown(out)} {what}, so there is nothing to resume; expected a run folder with a "
                "checkpoint, or no --resume to start a new run"
            )
        return out
    if out.is_dir() and any(out.iterdir()):
        if not force:
            held = (out / marker).is_file() or any((out / name).exists() for name in owned)
            what = "already holds a run" if held else "is not empty (it holds no run, but files a run would sit beside)"
            advice = "--resume to continue it or --force to start afresh" if held else (
                "a new or empty folder, or --force to start a run beside those files (only a run's own files are "
                "removed)")  # fmt: skip
            raise RunFolderError(f"run folder {shown(out)} {what}; expected {advice}")
        _remove(out, [marker, *owned])
    out.mkdir(parents=True, exist_ok=True)
    return out


def _remove(out: Path, entries: Sequence[str]) -> None:
    """Delete ``entries`` of ``out`` (files or folders), the marker first; absent ones are skipped."""
    for name in entries:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def check_outputs(folder: str | Path, names: Sequence[str], force: bool, option: str = "--out") -> Path:
    """Check the folder a verb writes one named file per run into (``masker table1``/``table3``/``efficiency``,
    ``bisk train``/``grid``: ``NAME.safetensors`` per run or cell), before any run starts.

    Refused with one line: a path that is a file, or a folder that already holds one of ``names`` (an
    earlier run's checkpoint, which this one would replace) unless ``force``. Files the runs do not
    write are left alone, so several ``--only`` selections may share a folder. Nothing is created here.
    """
    if not str(folder).strip():
        raise RunFolderError(f"{option} {str(folder)!r} is empty; expected a folder path for the runs' checkpoints")
    if "\0" in str(folder):
        raise RunFolderError(f"cannot use {option} {shown(repr(str(folder)))} (it holds a NUL character); expected a "
                             "folder path that can be written")  # fmt: skip
    folder = Path(folder)
    try:
        if folder.exists() and not folder.is_dir():
            raise RunFolderError(f"{option} {shown(folder)} is a file; expected a folder for the runs' checkpoints")
        parent = folder
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise RunFolderError(f"{option} {shown(folder)} cannot be made: {shown(parent)} is a file; expected a "
                                 "folder path")  # fmt: skip
        taken = [name for name in names if (folder / name).exists()] if folder.is_dir() else []
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        if isinstance(exc, RunFolderError):
            raise
        reason = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
        raise RunFolderError(f"cannot use {option} {shown(folder)} ({shown(reason, 60)}); expected a folder path "
                             "that can be written") from None  # fmt: skip
    if taken and not force:
        more = f" and {len(taken) - 1} more of this run's files" if len(taken) > 1 else ""
        raise RunFolderError(f"{option} {shown(folder)} already holds {shown(taken[0], 60)}{more} from an earlier "
                             "run; expected a new folder, or --force to replace them")  # fmt: skip
    return folder


def _probe_writable(folder: Path) -> None:
    """An ``OSError`` now when no file can be made in ``folder`` (a read-only file system, no permission:
    :func:`lgm_lite.provenance.write_refusal`), rather than after the work whose output it would lose."""
    from lgm_lite.provenance import write_refusal

    reason = write_refusal(folder)
    if reason:
        raise OSError(13, reason)


def check_output_path(path: str | Path, option: str = "--out", folder: bool = False) -> Path:
    """Check, before any work, that an output (a file, or with ``folder`` a folder) can be made at ``path``.

    Refused with one line: an empty path, a NUL character, a path under a regular file, a path whose nearest
    existing folder cannot be written (:func:`_probe_writable`), and with ``folder`` a path that is a file.
    Nothing is left behind here.
    """
    text = str(path)
    what = "folder" if folder else "file"
    if not text.strip():
        raise RunFolderError(f"{option} {text!r} is empty; expected a {what} path")
    if "\0" in text:
        raise RunFolderError(f"{option} {shown(repr(text))} holds a NUL character; expected a {what} path")
    path = Path(text)
    try:
        if folder and path.exists() and not path.is_dir():
            raise RunFolderError(f"{option} {shown(path)} is a file; expected a folder path")
        parent = path.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise RunFolderError(f"{option} {shown(path)} cannot be made: {shown(parent)} is a file; expected a "
                                 f"{what} path inside a folder")  # fmt: skip
        _probe_writable(parent)
    except OSError as exc:  # a name too long, a folder that cannot be written
        raise RunFolderError(f"cannot use {option} {shown(path)} ({shown(exc.strerror or exc, 60)}); expected a "
                             f"{what} path that can be written") from None  # fmt: skip
    return path


def check_checkpoint_path(path: str | Path, force: bool, option: str = "--out", may_replace: bool = False) -> Path:
    """Check, before any work, that a checkpoint (``STEM.safetensors`` and its ``STEM.json`` card) can be written at
    ``path``: what :func:`check_output_path` checks, and one line for a path that is a folder, one whose suffix is
    neither :data:`CHECKPOINT_SUFFIXES` (``m.v2`` would write ``m.safetensors``), or one where a checkpoint already
    lies, unless ``force`` (or ``may_replace``: a resumed run replacing its own export). Returns the weights' path."""
    from lgm_lite.checkpoints import CHECKPOINT_SUFFIXES

    checked = check_output_path(path, option)
    if checked.is_dir():
        raise RunFolderError(f"{option} {shown(checked)} is a folder; expected a checkpoint path in it, such as "
                             f"{shown(checked / 'model')}")  # fmt: skip
    if checked.suffix not in CHECKPOINT_SUFFIXES:
        raise RunFolderError(f"{option} {shown(checked)} ends in {checked.suffix!r}; expected a checkpoint path "
                             "ending in .safetensors or in no suffix (the card goes beside it as .json)")  # fmt: skip
    weights = checked.with_suffix(".safetensors")
    taken = [p for p in (weights, weights.with_suffix(".json")) if p.exists()]
    if taken and not (force or may_replace):
        raise RunFolderError(f"{option} {shown(checked)}: {shown(taken[0])} already holds a checkpoint; expected a "
                             "new path, or --force to replace it")  # fmt: skip
    return weights
