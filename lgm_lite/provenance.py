"""Results files with provenance, and atomic writes (docs/design.md, "Files").

Every figure the project reports lives in ``data/results/NAME.json`` as
``{"metrics": ..., "command", "seed", "git_commit", "wall_seconds", "machine",
"created"}``, written only by code. Files are written to a temporary name
and renamed, so a killed run never leaves half a file that looks whole.

Results paths are checked and claimed before the work (issue 27, point 2): :func:`claim_results`
refuses, with one :class:`ResultsPathError` line, a path that cannot take a results file
(:func:`check_results_path`) or one that another live run is writing, and holds an OS file lock
(``filelock``) on ``.NAME.json.lock`` beside it until the run ends; :func:`write_results` writes under
that lock. A crashed run's lock goes with its process, so a stale claim never blocks the next run.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from filelock import BaseFileLock

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_DIR = Path(os.environ.get("LGM_DATA_DIR") or REPO_ROOT / "data")
"""Shipped checkpoints and results; ``LGM_DATA_DIR`` points a run elsewhere (``reproduce`` does)."""
RESULTS_DIR = DATA_DIR / "results"
CHECKPOINTS_DIR = DATA_DIR / "checkpoints"


def cache_dir() -> Path:
    """Where generated data goes (datasets, renders, downloads): ``$LGM_CACHE`` or ``~/.cache/lgm_lite``,
    never the repository."""
    return Path(os.environ.get("LGM_CACHE") or Path.home() / ".cache" / "lgm_lite")


def display_path(path: str | os.PathLike) -> str:
    """``path`` relative to the repository when it lies inside it (so metadata does not name the machine)."""
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The temporary name starts with at most the first 100 characters of the file's, so that a name near the
    file system's limit (255 bytes) still has a temporary one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:100]}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes the file private; results and figures are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


CODE_PATHS = ("lgm_lite", "requirements.txt", "pyproject.toml")
"""What produces results: uncommitted changes here mark a commit ``-dirty`` (prose in the README and docs/ does not)."""


def git_commit() -> str:
    """The current commit (with ``-dirty`` if the code in :data:`CODE_PATHS` has changes), or ``unknown``."""
    root = REPO_ROOT
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=normal", "--", *CODE_PATHS],
            cwd=root,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the OS tells it), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def idle_cores() -> int:
    """How many threads torch should take here and now: the usable cores not already busy (by the
    one-minute load average), at least 1; ``LGM_THREADS`` overrides it.

    Notebooks ask rather than assume the machine is theirs: two torch processes on two shared cores
    made one masker pass 10-100 times slower than one thread did.
    """
    value = os.environ.get("LGM_THREADS", "")
    if value:
        if not value.isdigit() or int(value) < 1:
            raise ValueError(f"LGM_THREADS={value!r} is not a thread count; expected a positive integer")
        return int(value)
    cores = usable_cores()
    busy = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    return max(1, min(cores, cores - round(busy)))


def machine() -> str:
    """A one-line description of this machine: CPU model, core count, OS and Python."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    system = f"{platform.system()} {platform.release()}"
    return f"{cpu}, {os.cpu_count()} cores, {system}, Python {platform.python_version()}"


def command_line() -> str:
    """The command that started this process, as a shell would read it."""
    argv = list(sys.argv)
    if argv and argv[0].endswith("__main__.py"):
        argv[0] = "python -m lgm_lite"
        return " ".join([argv[0], *map(shlex.quote, argv[1:])])
    return " ".join(map(shlex.quote, argv))


def results_record(metrics: dict[str, Any], seed: int | None, wall_seconds: float, command: str | None = None) -> dict:
    """A results record in the project's schema."""
    return {
        "metrics": metrics,
        "command": command or command_line(),
        "seed": seed,
        "git_commit": git_commit(),
        "wall_seconds": round(float(wall_seconds), 3),
        "machine": machine(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def write_results(path: str | os.PathLike, record: dict) -> Path:
    """Write a results record (from :func:`results_record`) atomically as pretty JSON, under the file's lock.

    A path this process has claimed (:func:`claim_results`) is written at once. Any other is claimed for
    the write, waiting up to :data:`WRITE_WAIT` seconds for another writer's short write; a path another
    live run has claimed for its whole run is refused with a :class:`ResultsPathError` naming that run,
    so neither run's results are lost without a word.
    """
    path = Path(path)
    if _claim_key(path) in _CLAIMS:  # claimed by this run before its work
        return atomic_write_text(path, json.dumps(record, indent=2, sort_keys=False) + "\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = _results_lock(path)
    _acquire(lock, path, WRITE_WAIT)
    try:
        return atomic_write_text(path, json.dumps(record, indent=2, sort_keys=False) + "\n")
    finally:
        lock.release()


MERGE_WAIT = 120.0
"""Seconds :func:`merge_results` waits for another writer of the same file before it gives up."""


def merge_results(path: str | os.PathLike, merge: Callable[[dict | None], dict]) -> dict:
    """Write ``merge(the record now in path, or None)`` to ``path`` with the file's lock held from the read to the
    write, and return it: for a verb whose runs each add their part to one shared file (``bisk grid``), so that
    runs side by side, on one machine or on a cluster's shared disk, never drop each other's parts.

    Such a verb checks the path before its work (:func:`check_results_path`) but does not claim it for its whole
    run. If another run holds the file for longer than :data:`MERGE_WAIT`, the merged record goes beside it,
    as ``NAME.unmerged-PID.json``, and the :class:`ResultsPathError` names both, so nothing is lost.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    held = _claim_key(path) in _CLAIMS
    lock = None if held else _results_lock(path)
    try:
        if lock is not None:
            _acquire(lock, path, MERGE_WAIT)
    except ResultsPathError as exc:
        aside = path.with_name(f"{path.stem}.unmerged-{os.getpid()}.json")
        record = merge(_record_now(path))
        atomic_write_text(aside, json.dumps(record, indent=2, sort_keys=False) + "\n")
        raise ResultsPathError(f"{exc}; this run's record is kept as {_shown(aside)}") from None
    try:
        record = merge(_record_now(path))
        atomic_write_text(path, json.dumps(record, indent=2, sort_keys=False) + "\n")
        return record
    finally:
        if lock is not None:
            lock.release()


def _record_now(path: Path) -> dict | None:
    """The results record ``path`` holds now, or None for a missing or empty file (what a merge starts from)."""
    return read_results(path) if path.is_file() and path.stat().st_size else None


# -- results paths: checked and claimed before the work (issue 27, point 2) ---------------------------------------
class ResultsPathError(ValueError):
    """A results path that cannot take a results file, or that another live run is writing; one line that names
    the path (shortened when long) and what was expected."""


WRITE_WAIT = 10.0
"""Seconds :func:`write_results` waits for another process's write of the same unclaimed file."""

_CLAIMS: dict[str, BaseFileLock] = {}
"""The results files this process has claimed, by :func:`_claim_key`, with the lock it holds on each."""


def _shown(path: str | os.PathLike) -> str:
    """A path as an error message shows it: quoted, and shortened when long (issue 27, point 6)."""
    from lgm_lite.cli_support import shorten

    return shorten(os.fspath(path))


def lock_path(path: str | os.PathLike) -> Path:
    """The lock file of a results file: ``.NAME.lock`` beside it, in the folder as the OS resolves it, so that
    every spelling of one file (relative, absolute, through a symlinked folder) takes the same lock."""
    path = Path(path)
    return Path(os.path.realpath(path.parent)) / f".{path.name}.lock"


def _claim_key(path: str | os.PathLike) -> str:
    path = Path(path)
    return os.path.join(os.path.realpath(path.parent), path.name)


def _nearest_existing(folder: Path) -> Path:
    """``folder`` or its nearest ancestor that exists (the one that must let the rest be made)."""
    while not os.path.lexists(folder) and folder != folder.parent:
        folder = folder.parent
    return folder


def _results_problem(path: Path) -> str | None:
    """Why an existing file at ``path`` must not be replaced by a results record, or None if it may be."""
    if not path.is_file():
        return "it is not a regular file"
    if path.stat().st_size == 0:
        return None  # an empty file holds nothing to lose
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return "it is not JSON"
    if not isinstance(record, dict) or any(k not in record for k in REQUIRED_KEYS):
        return "it is JSON but not a results record"
    theirs, ours = _verb_of(record.get("command")), _verb_of(command_line())
    if theirs and ours and theirs != ours:
        return f"holds the results of `{' '.join(theirs)}`, another command's"
    return None


CLI_PREFIX = "python -m lgm_lite "


def _verb_of(command: object) -> tuple[str, ...] | None:
    """The stage and verb of an lgm_lite command line, the words before its first option (``("world", "bench")``;
    ``("guide",)`` for ``guide --task rows``), or None for anything else (a test, a notebook): a results record may
    be replaced only by a re-run of the command that wrote it."""
    if not isinstance(command, str) or not command.startswith(CLI_PREFIX):
        return None
    words = []
    for word in command[len(CLI_PREFIX) :].split()[:2]:
        if word.startswith("-"):
            break
        words.append(word)
    return tuple(words) or None


def _check_writable(text: str, what: str) -> Path:
    """``text`` as a path that a file can be written to (``what`` names it in the message), else one line."""
    if not text.strip():
        raise ResultsPathError(f"{what} '' is empty; expected a JSON file path such as results.json")
    if "\0" in text:
        raise ResultsPathError(f"{what} {_shown(text)} holds a NUL character; expected a JSON file path")
    path = Path(text)
    if path.is_dir():
        raise ResultsPathError(f"{what} {_shown(text)} is a directory; expected a JSON file path such as "
                               f"{_shown(path / 'results.json')}")  # fmt: skip
    if text.endswith(("/", os.sep)):
        raise ResultsPathError(f"{what} {_shown(text)} names a folder (it ends in a slash); expected a JSON file "
                               "path such as DIR/results.json")  # fmt: skip
    folder = _nearest_existing(path.parent)
    if not folder.is_dir():
        raise ResultsPathError(f"{what} {_shown(text)} cannot be made: {_shown(folder)} is a file, not a folder; "
                               "expected a path inside a folder")  # fmt: skip
    _check_name_lengths(path, folder, text, what)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ResultsPathError(f"{what} {_shown(text)} cannot be written: the folder {_shown(folder)} is not "
                               "writable; expected a path in a folder this user can write")  # fmt: skip
    return path


LOCK_SUFFIX_BYTES = len(".") + len(".lock")
"""What the lock file's name adds to a results file's (``.NAME.lock``, :func:`lock_path`)."""


def _check_name_lengths(path: Path, folder: Path, text: str, what: str) -> None:
    """Refuse, before any folder is made, a path with a name the file system cannot hold: each folder to make
    within its limit, and the file's name with room for its lock file's."""
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    names = [*path.relative_to(folder).parts] if path.is_relative_to(folder) else [path.name]
    for i, name in enumerate(names):
        size = len(os.fsencode(name)) + (LOCK_SUFFIX_BYTES if i == len(names) - 1 else 0)
        if size > limit:
            raise ResultsPathError(f"{what} {_shown(text)} cannot be made: the name {_shown(name)} is too long for "
                                   f"the file system ({size} bytes with its lock file's; at most {limit}); expected "
                                   "a shorter name")  # fmt: skip


def _checked(text: str, what: str, check: Callable[[Path], None]) -> Path:
    """Run ``check`` on ``text`` as a path; an OS error (a name too long, a NUL byte) becomes one line too."""
    try:
        path = _check_writable(text, what)
        check(path)
    except ResultsPathError:
        raise
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).splitlines()[0]
        raise ResultsPathError(f"{what} {_shown(text)} cannot be used ({reason}); expected a JSON file path") from None
    return path


def _replaceable(path: Path) -> None:
    """Refuse an existing file that a results record must not replace (see :func:`check_results_path`)."""
    problem = _results_problem(path) if os.path.lexists(path) else None
    if problem:
        raise ResultsPathError(f"results file {_shown(path)} already exists and {problem}, so writing results "
                               "there would lose it; expected a new path or a results file to replace")  # fmt: skip


def check_results_path(path: str | os.PathLike) -> Path:
    """``path`` as a :class:`~pathlib.Path` if a results file can be written there, else a :class:`ResultsPathError`.

    Refused, before any work: an empty path or one ending in a slash; a directory; a path whose folder
    cannot be made (an ancestor is a file) or cannot be written; an existing file that is not a regular
    file, that holds something other than a results record, or that holds the record of another lgm_lite
    command (replacing it would lose it). Allowed: a new file, an empty one, and an existing results record of
    the same command (a re-run replaces it; a verb that merges into it reads it with :func:`read_results` before
    its work). This only looks; :func:`claim_results` also locks.
    """
    return _checked(os.fspath(path), "results file", _replaceable)


def _stamp_holder(fd: int) -> None:
    """Write this process's id and command into a lock file it has just locked (read by :func:`_holder`)."""
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps({"pid": os.getpid(), "command": command_line()}).encode() + b"\n", 0)


STAMP_WAIT = 0.5
"""Seconds :func:`_holder` waits for a stamp that names a live process: a run that has just taken the lock
writes its stamp a moment later, over the stamp of whichever run held the lock before."""


def _read_stamp(lock: Path) -> tuple[int, str] | None:
    """The ``(pid, command)`` of a lock file's stamp, or None while it is missing, empty or half written."""
    try:
        stamp = json.loads(lock.read_text(encoding="utf-8"))
        return int(stamp["pid"]), str(stamp.get("command", ""))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _alive(pid: int) -> bool:
    """Whether a process with this id runs on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's process: it exists
        return True
    return True


def _holder(lock: Path, wait: float = STAMP_WAIT) -> str:
    """Who holds a results lock, as its stamp says: ``pid N: COMMAND`` (shortened), or ``pid unknown``. A stamp
    that is not yet written, or still names a process that has ended, is read again for up to ``wait`` seconds."""
    import time

    deadline = time.monotonic() + wait
    found = _read_stamp(lock)
    while (found is None or not _alive(found[0])) and time.monotonic() < deadline:
        time.sleep(0.01)
        found = _read_stamp(lock)
    if found is None:
        return "pid unknown"
    pid, command = found
    if len(command) > 60:
        command = command[:57] + "..."  # the start says which command it is; the rest would only lengthen the line
    return f"pid {pid}: {command}" if command else f"pid {pid}"


def _results_lock(path: Path) -> BaseFileLock:
    from filelock import FileLock

    return FileLock(lock_path(path), thread_local=False, on_acquired=_stamp_holder)


def write_refusal(folder: str | os.PathLike) -> str | None:
    """Why no file can be made in ``folder`` (the OS's reason), or None when one can: a file is made and removed
    there, since permission bits alone do not tell (root ignores them; a read-only file system does not)."""
    try:
        handle, name = tempfile.mkstemp(prefix=".lgm_probe_", dir=folder)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(handle)
    os.unlink(name)
    return None


def _acquire(lock: BaseFileLock, path: Path, wait: float, what: str = "results file",
             instead: str = "a different --results path") -> None:  # fmt: skip
    """Take ``lock`` within ``wait`` seconds (0: one try), or refuse with a line naming the run that holds it."""
    from filelock import Timeout

    try:
        if wait > 0:
            lock.acquire(timeout=wait)
        else:
            lock.acquire(blocking=False)
    except Timeout:
        folder = Path(lock.lock_file).parent
        if write_refusal(folder):  # filelock reads a lock it may not create as one that another run holds
            raise ResultsPathError(f"{what} {_shown(path)} cannot be locked: its folder {_shown(folder)} cannot be "
                                   "written; expected a path in a folder this user can write") from None
        raise ResultsPathError(f"{what} {_shown(path)} is being written by another run "
                               f"({_holder(Path(lock.lock_file))}); expected {instead}, or wait for that run to "
                               "finish") from None  # fmt: skip
    except OSError as exc:
        raise ResultsPathError(f"{what} {_shown(path)} cannot be locked ({exc.strerror or exc}); expected a path "
                               "in a folder that takes file locks") from None  # fmt: skip


def claim_file(path: str | os.PathLike, what: str = "file", instead: str = "a different path") -> Path:
    """Claim ``path`` for this run, before the work: the lock of :func:`claim_results`, without its check that
    an existing file is a results record (for a run's own record, such as ``reproduce``'s). ``what`` and
    ``instead`` word the refusal: what the file is, and what was expected instead of it."""
    path = _checked(os.fspath(path), what, lambda _: None)
    if _claim_key(path) in _CLAIMS:
        return path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ResultsPathError(f"{what} {_shown(path)} cannot be made ({exc.strerror or exc}); expected a path in "
                               "a folder this user can write") from None  # fmt: skip
    lock = _results_lock(path)
    _acquire(lock, path, 0, what, instead)
    _CLAIMS[_claim_key(path)] = lock
    return path


def claim_results(path: str | os.PathLike) -> Path:
    """Check ``path`` (:func:`check_results_path`) and claim it for this run, before the work; returns it.

    The claim is an OS lock on :func:`lock_path`, held until :func:`release_results` or the end of the
    process (a killed run's lock goes with it, so a stale claim never blocks). A file another live run has
    claimed is refused at once with a :class:`ResultsPathError` that names that run's pid and command: of
    two runs aimed at one results file, the second is told before it starts, and the first keeps its file.
    Claiming a path this process already holds is a no-op.
    """
    check_results_path(path)
    return claim_file(path, "results file", "a different --results path")


def claim_results_option(path: str | os.PathLike | None) -> None:
    """A verb's ``--results`` path, claimed (:func:`claim_results`) before its work when one was given; an
    empty one is refused, not skipped. A refusal reaches ``lgm_lite.cli.main``, which prints its one line."""
    if path is not None:
        claim_results(path)


def release_results(path: str | os.PathLike | None = None) -> None:
    """Give up this process's claim on ``path`` (every claim when None); the lock files stay, unlocked."""
    keys = list(_CLAIMS) if path is None else [_claim_key(path)]
    for key in keys:
        lock = _CLAIMS.pop(key, None)
        if lock is not None:
            lock.release(force=True)


REQUIRED_KEYS = ("metrics", "command", "seed", "git_commit", "wall_seconds", "machine", "created")


def read_results(path: str | os.PathLike) -> dict:
    """Read a results file, with a clear error if it is missing a provenance key or is not JSON."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"results file {path} does not exist; run the command that writes it") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"results file {path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    missing = [k for k in REQUIRED_KEYS if k not in record]
    if missing:
        raise ValueError(f"results file {path} lacks {', '.join(missing)}; expected keys {', '.join(REQUIRED_KEYS)}")
    return record


def short_commit(commit: str) -> str:
    """A commit for a table: its first 12 characters, keeping the ``-dirty`` mark of an uncommitted tree."""
    commit = str(commit)
    return commit[:12] + ("-dirty" if commit.endswith("-dirty") else "")
