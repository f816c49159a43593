"""Results files with provenance, and atomic writes (docs/design.md, "Files").

Every figure the project reports lives in ``data/results/NAME.json`` as
``{"metrics": ..., "command", "seed", "git_commit", "wall_seconds", "machine",
"created"}``, written only by code. Files are written to a temporary name
and renamed, so a killed run never leaves half a file that looks whole.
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
from pathlib import Path
from typing import Any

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
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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
    """Write a results record (from :func:`results_record`) atomically as pretty JSON."""
    return atomic_write_text(path, json.dumps(record, indent=2, sort_keys=False) + "\n")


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
