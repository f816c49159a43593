"""Kill-and-resume check of ``spotq train`` (issue 27, point 1 and its "Kill and resume" bar).

``python -m lgm_lite.spotq.resume_check --actions 1000 --kills 5 --seed 0 --json`` trains one run
uninterrupted, then the same run again as a subprocess (``python -m lgm_lite spotq train ... --no-progress``)
that is killed with SIGKILL at ``--kills`` random points and resumed with ``--resume`` after each, and
reports whether the two ended the same: the final weights, optimiser state and replay, the logs
``actions.csv`` and ``trials.csv`` byte for byte, and the counters of ``state.json`` (all but wall time
and the sessions' commands).

The kill points are seeded (``--seed``, which also seeds the training run). For each, an action count is
drawn; once the run's log holds that many actions it is killed after a further random delay of up to
:data:`MAX_DELAY` seconds, so kills land inside actions and inside checkpoint writes as well as between
them. ``--commit-kills K`` of the kills instead use the trainer's testing hook
(:data:`lgm_lite.spotq.train.DIE_BEFORE_COMMIT`): the run kills itself while writing the next checkpoint,
after its replay and weights and before its ``state.json``. A run killed before its first checkpoint
committed is started again with ``--force``. The default ``--checkpoint-every`` (37) puts kills both
between checkpoints and during them.

It prints one JSON line (``--json``: the last stdout line) with ``kills`` (the action counts logged when
each kill struck), ``how`` (``timer`` or ``commit`` per kill), ``identical``, ``files`` (each compared item
and whether it matched), ``wall_seconds`` (``uninterrupted``, ``killed`` and ``total``), and exits 0 when
identical, 1 when not.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lgm_lite.cli_support import _emit_json, _nonnegative_int, _Parser, _positive_int

REPO_ROOT = Path(__file__).resolve().parents[2]
MAX_DELAY = 0.4
"""The longest extra wait, in seconds, between a kill point's action count being logged and the kill."""
POLL = 0.01
"""Seconds between looks at the killed run's log."""
VOLATILE_STATE = ("wall_seconds", "sessions")
"""``state.json`` keys that differ between any two runs (time, and each session's command); not compared."""
VOLATILE_LOGS = ("times.csv",)
"""Logs of wall times, which differ between any two runs: neither they nor their lengths are compared."""


def train_command(out: Path, task: str, actions: int, seed: int, checkpoint_every: int, extra: tuple = ()) -> list:
    """The ``spotq train`` subprocess for the run in ``out``."""
    return [sys.executable, "-m", "lgm_lite", "spotq", "train", "--task", task, "--actions", str(actions),
            "--seed", str(seed), "--checkpoint-every", str(checkpoint_every), "--out", str(out), "--no-progress",
            *extra]  # fmt: skip


def _env(hook: int | None = None) -> dict:
    from lgm_lite.spotq.train import DIE_BEFORE_COMMIT

    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(
        p for p in (str(REPO_ROOT), os.environ.get("PYTHONPATH", "")) if p)}  # fmt: skip
    env.pop(DIE_BEFORE_COMMIT, None)
    if hook is not None:
        env[DIE_BEFORE_COMMIT] = str(hook)
    return env


def logged_actions(out: Path) -> int:
    """Complete rows in the run's ``actions.csv`` (0 before it exists)."""
    try:
        data = (out / "actions.csv").read_bytes()
    except OSError:
        return 0
    return max(data.count(b"\n") - 1, 0)


def _committed(out: Path) -> bool:
    return (out / "checkpoint" / "state.json").is_file()


def committed_actions(out: Path) -> int:
    """The action count of the run's committed checkpoint (0 without one)."""
    return json.loads((out / "checkpoint" / "state.json").read_text())["actions"] if _committed(out) else 0


def _start(out: Path, base: list, hook: int | None = None) -> subprocess.Popen:
    """Start (or resume) the killed run: ``--resume`` once a checkpoint is committed, else afresh."""
    extra = ["--resume"] if _committed(out) else (["--force"] if out.exists() else [])
    return subprocess.Popen([*base, *extra], env=_env(hook), cwd=REPO_ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)  # fmt: skip


def _finish(proc: subprocess.Popen, what: str) -> None:
    _, err = proc.communicate()
    if proc.returncode != 0:
        tail = err.decode(errors="replace").strip().splitlines()[-1:] or ["(no message)"]
        raise RuntimeError(f"{what} exited {proc.returncode}: {tail[0]}")


def kill_at(out: Path, base: list, target: int, delay: float) -> int:
    """Run until ``target`` actions are logged, wait ``delay`` seconds, SIGKILL; returns the actions logged then."""
    proc = _start(out, base)
    while proc.poll() is None and logged_actions(out) < target:
        time.sleep(POLL)
    time.sleep(delay)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    return logged_actions(out)


def kill_in_commit(out: Path, base: list, checkpoint: int) -> int:
    """Run with the trainer's hook set to die while writing checkpoint ``checkpoint``; returns the actions logged."""
    proc = _start(out, base, hook=checkpoint)
    proc.communicate()
    if proc.returncode != -signal.SIGKILL:
        raise RuntimeError(f"the run was to kill itself at checkpoint {checkpoint} but exited {proc.returncode}")
    return logged_actions(out)


def kill_plan(actions: int, kills: int, commit_kills: int, checkpoint_every: int, seed: int) -> list[tuple[str, int]]:
    """``kills`` seeded kill points ``(how, action count)`` in increasing order; ``commit_kills`` of them use the
    hook at a checkpoint (a multiple of ``checkpoint_every`` below ``actions``)."""
    rng = np.random.default_rng(seed)
    checkpoints = list(range(checkpoint_every, actions, checkpoint_every))
    commit_kills = min(commit_kills, kills, len(checkpoints))
    plan = [("commit", int(c)) for c in rng.choice(checkpoints, size=commit_kills, replace=False)]
    timers = rng.choice(np.arange(1, actions), size=min(kills - commit_kills, actions - 1), replace=False)
    plan += [("timer", int(t)) for t in timers]
    return sorted(plan, key=lambda p: (p[1], p[0]))


def compare_runs(a: Path, b: Path) -> dict[str, bool]:
    """Whether two finished run folders hold the same run: weights, optimiser, replay, logs and counters."""
    from lgm_lite.spotq.replay import ReplayBuffer

    result = {name: (a / name).read_bytes() == (b / name).read_bytes() for name in ("actions.csv", "trials.csv")}
    states = [json.loads((x / "checkpoint" / "state.json").read_text()) for x in (a, b)]
    counters = [{k: v for k, v in s.items() if k not in VOLATILE_STATE} for s in states]
    for c in counters:
        c["logs"] = {name: size for name, size in c["logs"].items() if name not in VOLATILE_LOGS}
    result["state.json counters"] = counters[0] == counters[1]
    tags = [s["tag"] for s in states]
    for kind in ("model", "optimizer"):
        files = [x / "checkpoint" / f"{kind}_{t}.safetensors" for x, t in zip((a, b), tags)]
        result[f"{kind} tensors"] = files[0].read_bytes() == files[1].read_bytes()
    buffers = [ReplayBuffer.load(x / "checkpoint" / "replay", s["replay_size"], tag=s["tag"]) for x, s in zip((a, b),
                                                                                                             states)]
    same = len(buffers[0]) == len(buffers[1])
    same = same and all(np.array_equal(buffers[0].meta[k], buffers[1].meta[k]) for k in buffers[0].meta)
    same = same and all(np.array_equal(x, y) for x, y in zip(buffers[0].rgb, buffers[1].rgb))
    same = same and all(np.array_equal(x, y) for x, y in zip(buffers[0].height, buffers[1].height))
    result["replay"] = bool(same)
    return result


def check(actions: int, kills: int, seed: int, task: str = "row", checkpoint_every: int = 37, commit_kills: int = 1,
          work: Path | None = None, log=None) -> dict:  # fmt: skip
    """Run the check in ``work`` (a temporary folder when None) and return the report."""
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    start = time.perf_counter()
    temp = None
    if work is None:
        temp = tempfile.mkdtemp(prefix="lgm_resume_check_")
        work = Path(temp)
    try:
        straight, killed = work / "uninterrupted", work / "killed"
        for folder in (straight, killed):
            shutil.rmtree(folder, ignore_errors=True)
        log(f"uninterrupted run of {actions} actions")
        clock = time.perf_counter()
        proc = subprocess.Popen(train_command(straight, task, actions, seed, checkpoint_every), env=_env(),
                                cwd=REPO_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
        _finish(proc, "the uninterrupted run")
        straight_seconds = time.perf_counter() - clock
        rng = np.random.default_rng([seed, 1])
        base = train_command(killed, task, actions, seed, checkpoint_every)
        died, hows = [], []
        clock = time.perf_counter()
        for how, point in kill_plan(actions, kills, commit_kills, checkpoint_every, seed):
            done = committed_actions(killed)
            if how == "commit":  # the first checkpoint this resume will write, from the plan's on
                point = max(point, (done // checkpoint_every + 1) * checkpoint_every)
                if point >= actions:
                    how = "timer"
            if how == "commit":
                died.append(kill_in_commit(killed, base, point))
            else:  # a resumed run's log holds the last run's rows until it cuts them back to its checkpoint
                point = max(point, (died[-1] if died else 0) + 1)
                died.append(kill_at(killed, base, point, float(rng.uniform(0, MAX_DELAY))))
            hows.append(how)
            log(f"kill {len(died)} ({how}) at {died[-1]} actions logged")
        _finish(_start(killed, base), "the last resume")
        killed_seconds = time.perf_counter() - clock
        files = compare_runs(straight, killed)
    finally:
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)
    return {
        "task": task, "actions": actions, "seed": seed, "checkpoint_every": checkpoint_every,
        "kills": died, "how": hows, "identical": all(files.values()), "files": files,
        "wall_seconds": {"uninterrupted": round(straight_seconds, 1), "killed": round(killed_seconds, 1),
                         "total": round(time.perf_counter() - start, 1)},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="python -m lgm_lite.spotq.resume_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("--actions", type=_positive_int, default=1000)
    parser.add_argument("--kills", type=_nonnegative_int, default=5)
    parser.add_argument("--commit-kills", type=_nonnegative_int, default=1,
                        help="how many of the kills strike inside a checkpoint write, before its state.json")
    parser.add_argument("--seed", type=_nonnegative_int, default=0, help="seeds the kill points and the run")
    parser.add_argument("--task", choices=("stack", "row"), default="row")
    parser.add_argument("--checkpoint-every", type=_positive_int, default=37)
    parser.add_argument("--work", default=None, help="folder for the two runs (kept); default a temporary one")
    parser.add_argument("--json", action="store_true", help="the report as one JSON line (the last on stdout)")
    args = parser.parse_args(argv)
    if args.actions < 2:
        parser.error(f"argument --actions: {args.actions} is too small; expected at least 2 to kill a run inside")
    work = None if args.work is None else Path(args.work)
    report = check(args.actions, args.kills, args.seed, args.task, args.checkpoint_every, args.commit_kills, work)
    if args.json:
        _emit_json(report)
    else:
        for key, value in report.items():
            print(f"{key:17s} {json.dumps(value)}")
    return 0 if report["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
