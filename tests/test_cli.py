"""The command line: JSON on the last stdout line, one-line errors for bad arguments."""

import argparse
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH_KEYS = {
    "oracle_stack_success",
    "oracle_row_success",
    "grasp_success",
    "seconds_per_action_median",
    "render_ms_median",
    "peak_rss_mb",
}


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "lgm_lite", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_world_bench_json_last_line_has_every_key():
    proc = run_cli("world", "bench", "--trials", "1", "--seed", "4", "--json", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(metrics) >= BENCH_KEYS
    assert 0.0 <= metrics["grasp_success"] <= 1.0
    assert metrics["seconds_per_action_median"] > 0 and metrics["render_ms_median"] > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (("world", "bench", "--trials", "0"), "expected a whole number >= 1"),
        (("world", "bench", "--trials", "many"), "'many' is not an integer"),
        (("demo", "--order", "red,pink"), "unknown colour 'pink'"),
        (("demo", "--masker", "/nonexistent/masker"), "does not exist"),
        (("nonsense",), "invalid choice"),
    ],
)
def test_bad_arguments_exit_nonzero_with_one_line(args, needle, tmp_path):
    proc = run_cli(*args, cwd=tmp_path)
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "pybullet build time" not in line]
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]


def test_demo_builds_the_stack_from_commands_and_writes_its_files(tmp_path):
    proc = run_cli("demo", "--seed", "7", "--out", str(tmp_path / "out"), "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["success"] is True and summary["model"] == "transformer"
    assert summary["final_stack"] == summary["goal"] and len(summary["goal"]) == 4
    assert "stack the" in proc.stdout and "grasp" in proc.stdout and "place" in proc.stdout
    assert {s["primitive"] for s in summary["steps"]} == {"grasp", "place"}
    assert len(summary["mask_pngs"]) == summary["actions"] == len(summary["steps"])
    for name in ("replay.html", "observation.png", "final.png", "step_01_grasp.png"):
        assert (tmp_path / "out" / name).stat().st_size > 1000


def test_demo_follows_the_named_order(tmp_path):
    proc = run_cli("demo", "--seed", "3", "--order", "green,yellow,blue,red", "--model", "reference",
                   "--out", str(tmp_path / "out"), "--json", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["goal"] == ["green", "yellow", "blue", "red"]
    assert summary["steps"][0]["command"] == "stack the yellow block on the green block"


# -- the layout: the stages' command lines import cli_support, never the top of the command line -------
PACKAGE = Path(__file__).resolve().parents[1] / "lgm_lite"


def imported_modules(source: str, module: str, package: bool = False) -> set[str]:
    """Every module that the source of ``module`` (dotted; ``package`` for an ``__init__.py``) imports:
    import statements anywhere, relative ones resolved, and ``import_module("...")`` of a constant."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".") if package else module.split(".")[:-1]
                base = ".".join([*parts[: len(parts) - node.level + 1], *([base] if base else [])])
            names |= {base} | {f"{base}.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) in (
            "import_module", "__import__"
        ) and node.args and isinstance(node.args[0], ast.Constant):  # fmt: skip
            names.add(str(node.args[0].value))
    return names


def package_modules() -> dict[str, tuple[Path, bool]]:
    """Each module of lgm_lite by dotted name: its file, and whether it is a package's ``__init__.py``."""
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"):
            (p, p.name == "__init__.py") for p in sorted(PACKAGE.rglob("*.py"))}  # fmt: skip


@pytest.mark.parametrize(
    "source, module, hit",
    [
        ("from lgm_lite.cli import _Parser", "lgm_lite.masker.cli", True),
        ("import lgm_lite.cli", "lgm_lite.x", True),
        ("from lgm_lite import cli", "lgm_lite.x", True),
        ("def f():\n    from ..cli import main", "lgm_lite.guide.cli", True),
        ("from . import cli", "lgm_lite.world.cli", False),  # lgm_lite.world.cli
        ("from . import cli", "lgm_lite", True),  # in lgm_lite/__init__.py
        ("importlib.import_module('lgm_lite.cli')", "lgm_lite.x", True),
        ("from lgm_lite.cli_support import _Parser", "lgm_lite.masker.cli", False),
    ],
)
def test_the_import_check_sees_every_spelling(source, module, hit):
    assert ("lgm_lite.cli" in imported_modules(source, module, package=module == "lgm_lite")) is hit


def test_only_main_imports_the_top_level_command_line():
    importers = [name for name, (path, package) in package_modules().items()
                 if "lgm_lite.cli" in imported_modules(path.read_text(), name, package)]  # fmt: skip
    assert importers == ["lgm_lite.__main__"]
    support = imported_modules((PACKAGE / "cli_support.py").read_text(), "lgm_lite.cli_support")
    assert not [m for m in support if m.startswith("lgm_lite")], "cli_support imports no stage"
    for stage in ("world", "spotq", "commands", "masker", "guide", "bisk", "envs"):
        path = PACKAGE / stage / "cli.py"
        assert "lgm_lite.cli_support" in imported_modules(path.read_text(), f"lgm_lite.{stage}.cli"), path


# -- task spellings: stack or stacks, row or rows; each stage keeps the name it records ----------------
@pytest.mark.parametrize(
    "argv, key, recorded",
    [
        (("spotq", "train", "--actions", "3", "--out", "x", "--task"), "task", {"stack": "stack", "row": "row"}),
        (("spotq", "eval", "--checkpoint", "c", "--task"), "task", {"stack": "stack", "row": "row"}),
        (("commands", "build", "--out", "x", "--seed", "0", "--task"), "task", {"stack": "stacks", "row": "rows"}),
        (("masker", "train", "--model", "unet", "--out", "x", "--train-on"), "train_on",
         {"stack": "stacks", "row": "rows"}),
        (("masker", "eval", "--checkpoint", "c", "--task"), "task", {"stack": "stacks", "row": "rows"}),
        (("guide", "--task"), "task", {"stack": "stacks", "row": "rows"}),
        (("guide", "trials", "--task"), "task", {"stack": "stacks", "row": "rows"}),
    ],
)  # fmt: skip
def test_every_task_option_takes_both_spellings(argv, key, recorded):
    from lgm_lite.cli import build_parser

    parser = build_parser()
    for task, name in recorded.items():
        for spelling in (task, task + "s"):
            assert getattr(parser.parse_args([*argv, spelling]), key) == name, (argv, spelling)


def test_an_unknown_task_is_named_with_the_stages_choices(capsys):
    from lgm_lite.cli import build_parser

    for argv, choices in ((("spotq", "eval", "--checkpoint", "c", "--task", "towers"), "'stack', 'row'"),
                          (("guide", "--task", "towers"), "'stacks', 'rows'")):  # fmt: skip
        with pytest.raises(SystemExit):
            build_parser().parse_args(list(argv))
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"invalid choice: 'towers' (choose from {choices})" in err[0]


# -- a data folder is --data everywhere; --dir (bisk) and the positional (commands stats) still work ------
def verbs(parser, path=()):
    """Every (path, parser) of the command line, down to the verbs."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from verbs(sub, (*path, name))


def test_every_data_folder_option_is_spelt_data():
    from lgm_lite.cli import build_parser

    seen = []
    for path, parser in verbs(build_parser()):
        for action in parser._actions:
            folder = {"--dir", "--data", "--data-dir"} & set(action.option_strings)
            if folder or action.dest in ("data", "dir", "directory"):
                seen.append(" ".join(path))
                assert action.dest in ("data", "directory"), (path, action.option_strings)
                assert action.dest == "directory" or "--data" in action.option_strings, (path, action.option_strings)
    assert {"masker train", "masker eval", "bisk stats", "bisk probe", "commands stats"} <= set(seen)


@pytest.mark.parametrize(
    "argv",
    [
        ("bisk", "stats", "--data", "d"),
        ("bisk", "stats", "--dir", "d"),
        ("bisk", "grid", "--dir", "d", "--only", "a"),
        ("commands", "stats", "--data", "d"),
        ("masker", "eval", "--checkpoint", "c", "--data", "d"),
    ],
)
def test_data_and_its_old_spellings_give_the_folder(argv):
    from lgm_lite.cli import build_parser

    assert build_parser().parse_args(list(argv)).data == "d"
    assert build_parser().parse_args(["commands", "stats", "d"]).directory == "d"


# -- guide's verbs, beside its flag forms: the same runs, the same output ----------------------------------
def run_main(capsys, *argv):
    """``main(argv)`` in this process: (exit status, stdout, stderr lines without pybullet's banner)."""
    from lgm_lite.cli import main

    try:
        status = main(list(argv))
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, [line for line in err.splitlines() if line.strip() and "pybullet" not in line]


def test_guide_trials_is_guide_task(capsys):
    options = ("--model", "reference", "--trials", "1", "--seed", "1001", "--json", "--no-progress")
    old = run_main(capsys, "guide", "--task", "stacks", *options)
    new = run_main(capsys, "guide", "trials", "--task", "stack", *options)
    first = run_main(capsys, "guide", "--seed", "1001", "--model", "reference", "trials", "--task", "stacks",
                     "--trials", "1", "--json", "--no-progress")  # fmt: skip
    runs = [(status, json.loads(out.strip().splitlines()[-1])) for status, out, _ in (old, new, first)]
    for _, metrics in runs:
        metrics.pop("seconds_per_action")
    assert runs[0][0] == 0 and runs[0][1]["task"] == "stacks" and runs[0][1]["trials"] == 1
    assert runs[1] == runs[0] and runs[2] == runs[0]


def test_guide_run_is_guide_command(capsys):
    command = "stack the brown block on the red block"
    old = run_main(capsys, "guide", "--model", "reference", "--seed", "1001", "--command", command)
    new = run_main(capsys, "guide", "run", command, "--model", "reference", "--seed", "1001")
    assert old[0] == new[0] == 0 and new[1] == old[1] and "understood: stacks: move brown onto red" in new[1]
    status, out, _ = run_main(capsys, "guide", "run", "--command", command, "--model", "reference", "--seed", "1001",
                              "--json")  # fmt: skip
    summary = json.loads(out.strip().splitlines()[-1])
    assert status == 0 and summary["commands"][0]["done"] and summary["seed"] == 1001


@pytest.mark.parametrize(
    "argv, needle",
    [
        (("guide", "run"), "guide run needs one or more commands"),
        (("guide", "run", "stack the red block on the blue block", "--command", "x"), "both as arguments and with"),
        (("guide", "trials", "--model", "unet"), "the following arguments are required: --task"),
        (("guide", "trials", "--task", "towers"), "invalid choice: 'towers'"),
    ],
)
def test_guide_verbs_refuse_bad_input_in_one_line(capsys, argv, needle):
    status, _, err = run_main(capsys, *argv)
    assert status == 2 and len(err) == 1 and needle in err[0], err


# -- --json works wherever it is offered -----------------------------------------------------------------
def test_spotq_train_json_names_the_run_and_records_the_singular_task(tmp_path, monkeypatch, capsys):
    from lgm_lite import provenance

    monkeypatch.setattr(provenance, "RESULTS_DIR", tmp_path / "results")  # where a shipped export's record goes
    tiny = ("--actions", "2", "--checkpoint-every", "2", "--no-progress")
    status, out, _ = run_main(capsys, "spotq", "train", "--task", "row", "--out", str(tmp_path / "plain"), *tiny)
    plain = json.loads(out.strip().splitlines()[-1])
    assert status == 0 and list(plain) == ["actions", "trials", "recent_trial_success", "wall_seconds"]
    export = tmp_path / "spotq_stack"
    status, out, _ = run_main(capsys, "spotq", "train", "--task", "stacks", "--out", str(tmp_path / "j"), *tiny,
                              "--export", str(export), "--json")  # fmt: skip
    summary = json.loads(out.strip().splitlines()[-1])
    assert status == 0 and list(summary)[:4] == list(plain) and summary["actions"] == 2
    assert summary["task"] == "stack" and summary["seed"] == 0 and summary["out"] == str(tmp_path / "j")
    assert summary["checkpoint"] == str(export.with_suffix(".safetensors"))
    assert json.loads(export.with_suffix(".json").read_text())["task"] == "stack"  # SPOT-Q's name, as before
    # exported outside the shipped checkpoints: its record lies beside it, never over the shipped record
    assert (tmp_path / "spotq_stack_train.json").is_file() and not (tmp_path / "results").exists()


def test_reproduce_dry_run_json_is_the_plan_on_one_line(tmp_path, capsys):
    status, out, _ = run_main(capsys, "reproduce", "--dry-run", "--out", str(tmp_path), "--only", "spotq", "--json")
    lines = out.rstrip("\n").splitlines()
    plan = json.loads(lines[-1])
    assert status == 0 and plan["level"] == "quick" and len(plan["steps"]) == 6 == len(lines) - 2
    assert [f"{s['minutes']:7.1f} min  {s['command']}" for s in plan["steps"]] == lines[:-2]
    assert not any(tmp_path.iterdir())
