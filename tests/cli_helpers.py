"""Helpers shared by the test modules that drive ``python -m lgm_lite`` in process."""

from __future__ import annotations


def run_main(args: list[str], capsys) -> tuple[int, str, list[str]]:
    """Run ``lgm_lite.cli.main(args)``; its exit code, its stdout, and its non-blank stderr lines (pybullet's
    build-time banner aside)."""
    from lgm_lite.cli import main

    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, [line for line in out.err.splitlines() if line.strip() and "pybullet build time" not in line]
