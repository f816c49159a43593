"""The command line: JSON on the last stdout line, one-line errors for bad arguments."""

import json
import subprocess
import sys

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
