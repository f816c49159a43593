"""Fuzzing every verb's command line (issue 27, point 7): argument vectors with bad values, generated from the
parser itself, so that a verb added later is fuzzed too.

Each vector is a verb, its required arguments with harmless values, some of its on/off flags, and one to
three **poisons**: values that are bad by construction, whatever else the vector holds:

* a value the option's own type or choices refuse (``--lr nan``, ``--seed 99999999999999999999999``);
* a results path that cannot take a results file (a folder, a path under a file, a JSON file that is not a
  results record: replacing it would lose it);
* an input file that is missing, a folder, random bytes, empty, or a cut-off checkpoint;
* an output or data path that cannot be made (under a regular file), or empty;
* a run, cell, stage, split or notebook name no one has (it holds characters no name does);
* colours no block has, or one colour twice; a command with no words or far too long;
* an option that does not exist, or a required one left out.

The property: exit status 2, one line on stderr, no traceback, and nothing written, neither the verb's output
path nor any file in the sandbox or in the repository's ``data/``, within :data:`ALARM` seconds (a verb that
starts its work before it checks its arguments runs past it).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import os
import signal
import string
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from lgm_lite.provenance import REPO_ROOT
from lgm_lite.world.colors import COLOR_NAMES
from tests.fuzz import check_one_line, examples, tried

ALARM = 60
"""Seconds a refused vector may take: the imports and a model load, never training or a trial."""
CHECKPOINTS = REPO_ROOT / "data" / "checkpoints"
INPUT_FILES = {"checkpoint", "masker", "spotq_stack", "spotq_row", "reader", "init", "file", "extend"}
OUTPUTS = {"out", "export"}
DATA = {"data", "directory"}
NAMES = {"only", "ship_cell", "split"}
COLOUR_LISTS = {"order", "colors"}
COMMAND_TEXTS = {"command", "words"}
NEVER = {"update_readme", "ship", "help"}
"""Flags never set: they rewrite the README or the shipped checkpoints."""
BENIGN_CHECKPOINT = {("spotq", "eval"): "spotq_stack", ("masker", "eval"): "masker_unet",
                     ("masker", "row-sides"): "masker_unet", ("bisk", "eval"): "bisk_tfmr_state"}  # fmt: skip


def _verbs() -> dict[tuple[str, ...], argparse.ArgumentParser]:
    from lgm_lite.cli import build_parser

    found = {}

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            found[path] = parser
        for name, sub in (subs[0].choices.items() if subs else ()):
            walk(sub, (*path, name))

    walk(build_parser(), ())
    return found


VERBS = _verbs()


class WorkStarted(BaseException):
    """Raised by the alarm: the verb ran past :data:`ALARM` seconds, so it began its work before refusing."""


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    """The files the poisons point at, the working folder of every vector, and the guard on ``data/``."""
    root = tmp_path_factory.mktemp("fuzz_cli")
    (root / "dir").mkdir()
    (root / "file.txt").write_text("a regular file\n")
    (root / "list.json").write_text("[1, 2]\n")
    (root / "garbage.bin").write_bytes(bytes(range(256)) * 4)
    (root / "empty.safetensors").write_bytes(b"")
    (root / "cut.safetensors").write_bytes((CHECKPOINTS / "spotq_stack.safetensors").read_bytes()[:5000])
    (root / "outs").mkdir()
    data_before = _tree(REPO_ROOT / "data")
    cwd = os.getcwd()
    os.chdir(root)  # relative defaults (lgm_out, runs/...) land here, not in the repository
    yield root
    os.chdir(cwd)
    assert _tree(REPO_ROOT / "data") == data_before, "a refused vector changed the repository's data/"


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` (lock files aside) with its size and modification time."""
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
            if p.is_file() and not p.name.endswith(".lock")}  # fmt: skip


def _sandbox_state(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))
            if not p.name.endswith(".lock")}  # fmt: skip


# -- poisons ---------------------------------------------------------------------------------------------------
TEXT = st.one_of(
    st.sampled_from(("", " ", "-1", "0", "1.5", "nan", "inf", "-inf", "1e309", "99999999999999999999999", "0x10",
                     "1,2,,", "٣", "None", "true", "\0", "--", "-")),
    st.integers(-(10**30), 10**30).map(str), st.floats(allow_subnormal=False).map(repr), st.text(max_size=12),
    st.text(alphabet=string.digits, min_size=5000, max_size=6000),
)  # fmt: skip


def _refused_by_parser(action: argparse.Action, text: str) -> bool:
    """Whether argparse itself refuses ``text`` for ``action``: its type raises, or the value is not a choice."""
    try:
        value = action.type(text) if action.type is not None else text
    except (argparse.ArgumentTypeError, ValueError, TypeError):
        return True
    return action.choices is not None and value not in action.choices


def _poisons(verb: tuple[str, ...], action: argparse.Action, root: Path):
    """The strategy of bad values for one option of ``verb``, or None if it takes none (a flag)."""
    dest = action.dest
    if action.nargs == 0:
        return None
    if dest == "results":
        return st.sampled_from((str(root / "dir"), str(root / "dir") + "/", str(root / "file.txt" / "r.json"),
                                str(root / "list.json"), "", "r\0.json", str(root / ("x" * 300 + ".json"))))
    if dest in INPUT_FILES:
        return st.sampled_from((str(root / "missing.safetensors"), str(root / "dir"), str(root / "garbage.bin"),
                                str(root / "empty.safetensors"), str(root / "cut.safetensors"), str(root / "list.json"),
                                ""))  # fmt: skip
    if dest in OUTPUTS or dest in DATA:
        return st.sampled_from((str(root / "file.txt" / "sub"), "", "a\0b"))
    if dest in NAMES:
        return st.text(max_size=15).map(lambda t: t + "!?")
    if dest in COLOUR_LISTS:
        odd = st.text(alphabet=string.digits + "!@#%", min_size=1, max_size=6)
        some = st.lists(st.one_of(st.sampled_from(COLOR_NAMES), odd), min_size=1, max_size=10)
        bad = some.filter(lambda c: len(set(c)) < len(c) or not set(c) <= set(COLOR_NAMES))
        return bad.map(",".join)
    if dest in COMMAND_TEXTS:
        return st.one_of(st.sampled_from(("", "   ")), st.text(alphabet=string.digits + "!?,. ", min_size=1,
                                                               max_size=40),
                         st.text(alphabet="ab ", min_size=3000, max_size=4000))  # fmt: skip
    if action.type is not None or action.choices is not None:
        return TEXT.filter(lambda t: _refused_by_parser(action, t))
    return None


def _benign(verb: tuple[str, ...], action: argparse.Action, root: Path, n: int) -> list[str] | None:
    """A harmless value for a required argument of ``verb`` (a fresh output path, the first choice, ...)."""
    dest = action.dest
    if dest in OUTPUTS:
        value = str(root / "outs" / f"out{n}")
    elif dest == "checkpoint":
        value = str(CHECKPOINTS / BENIGN_CHECKPOINT[verb])
    elif action.choices is not None:
        value = sorted(action.choices)[0]
    elif dest == "command":
        value = "put the red block on the blue block"
    elif dest == "data":  # a folder with no builds in it: a verb reaching it refuses, having done nothing
        value = str(root / "no_builds")
    else:
        value = {"actions": "1", "seed": "0", "fraction": "0.5"}[dest]
    return [value] if not action.option_strings else [f"{action.option_strings[0]}={value}"]


def _argument(action: argparse.Action, value: str) -> list[str]:
    return [value] if not action.option_strings else [f"{action.option_strings[-1]}={value}"]


_COUNTER = itertools.count()


@st.composite
def bad_vectors(draw, root: Path, verb: tuple[str, ...]):
    """An argument vector of ``verb`` holding at least one poison; with the names of the poisoned options."""
    parser = VERBS[verb]
    actions = [a for a in parser._actions if a.dest not in NEVER]
    poisonable = [(a, s) for a in actions if (s := _poisons(verb, a, root)) is not None]
    kinds = (["unknown flag"] + (["missing required"] if any(a.required for a in actions) else []))
    chosen = draw(st.lists(st.sampled_from(range(len(poisonable) + len(kinds))), min_size=1, max_size=3,
                           unique=True), "poisons")  # fmt: skip
    n = next(_COUNTER)
    required = [a for a in actions if a.required]
    poisoned = {poisonable[i][0].dest for i in chosen if i < len(poisonable)}
    dropped = draw(st.sampled_from(required)).dest if any(i >= len(poisonable) and
                                                          kinds[i - len(poisonable)] == "missing required"
                                                          for i in chosen) else None  # fmt: skip
    argv = list(verb)
    for action in required:
        if action.dest not in poisoned and action.dest != dropped:
            argv += _benign(verb, action, root, n)
    for i in chosen:
        if i < len(poisonable):
            action, strategy = poisonable[i]
            argv += _argument(action, draw(strategy, action.dest))
        elif kinds[i - len(poisonable)] == "unknown flag":
            options = tuple(o for a in parser._actions for o in a.option_strings)  # --h would be --help
            flag = draw(st.text(alphabet=string.ascii_lowercase + "-", min_size=1, max_size=12).map(lambda t: "--" + t)
                        .filter(lambda f, known=options: not any(o.startswith(f) for o in known)))
            argv.append(flag)
    flags = [a.option_strings[0] for a in actions if a.nargs == 0 and a.option_strings]
    argv += draw(st.lists(st.sampled_from(flags), unique=True, max_size=3)) if flags else []
    labels = sorted(poisoned | ({"missing " + dropped} if dropped else set())
                    | ({"unknown flag"} if any(i >= len(poisonable) and kinds[i - len(poisonable)] == "unknown flag"
                                               for i in chosen) else set()))  # fmt: skip
    assert labels, "a vector with no poison"
    return verb, argv, labels, root / "outs" / f"out{n}"


def _alarm(signum, frame):
    """Stop the verb: its worker processes first (a pool would wait for them), then the verb itself."""
    import multiprocessing

    for child in multiprocessing.active_children():
        child.kill()
    raise WorkStarted


def run_refused(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` in this process with an alarm: its exit status, stdout and stderr."""
    from lgm_lite.cli import main

    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(ALARM)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
    except WorkStarted:
        pytest.fail(f"{argv!r} ran past {ALARM} s: the verb began its work before refusing its bad arguments")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("verb", sorted(VERBS), ids=" ".join)
@examples(0.5)
@given(data=st.data())
def test_bad_vectors_refused_in_one_line(sandbox, verb, data):
    """Each verb, a vector with a poison: exit 2, one line on stderr, no traceback, nothing written."""
    verb, argv, labels, out_path = data.draw(bad_vectors(sandbox, verb), "vector")
    tried("command lines (every verb, bad vectors)", argv)
    before = _sandbox_state(sandbox)
    code, out, err = run_refused(argv)
    shown = " ".join(argv)[:300]
    assert code == 2, f"{shown!r} (poisons {labels}) exited {code}; stderr: {err[-1500:]}"
    check_one_line(err, f"{shown!r} (poisons {labels})", bars="--no-progress" not in argv)
    assert "Traceback" not in out
    assert not out_path.exists(), f"{shown!r} made its output {out_path.name} before refusing"
    assert _sandbox_state(sandbox) == before, f"{shown!r} changed a file it was pointed at"


@examples(3)
@given(command=st.one_of(st.text(max_size=200), st.lists(st.sampled_from(COLOR_NAMES + ("on", "next", "to", "the",
       "block", "put", "stack", "purple", "teal")), max_size=12).map(" ".join)))  # fmt: skip
def test_reader_read_any_command(sandbox, command):
    """``reader read TEXT`` for any text: a reading on stdout (exit 0: its two colours named by the text), or
    exit 2 with one line."""
    import json

    tried("command lines (reader read, any text)", command)
    code, out, err = run_refused(["reader", "read", "--json", "--no-progress", "--", command])
    if code == 0:
        reading = json.loads(out.strip().splitlines()[-1])
        assert reading["a"] != reading["b"] and {reading["a"], reading["b"]} <= set(COLOR_NAMES)
        return
    assert code == 2, f"reader read {command[:80]!r} exited {code}: {err[-1500:]}"
    check_one_line(err, f"reader read {command[:80]!r}")
