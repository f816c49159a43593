"""Imports go one way (docs/design.md, "Imports"; issue 25): no stage imports a later stage, the masker never
imports the Bisk stage, and the runner does not import the table renderer.

Every module under ``lgm_lite/`` is parsed with :mod:`ast`, nothing imported: each ``import`` and
``from ... import`` counts, at the top of a module or inside a function (a lazy import is still a dependency),
as does ``importlib.import_module`` of a literal name.

* The stages, in pipeline order: world, spotq, commands, masker, guide, bisk, envs (the Gymnasium environments,
  which wrap the guided trials). A stage's module may import
  its own stage, an earlier one, :data:`VIZ`, and the base modules (:data:`BASE`).
* :data:`VIZ` draws any stage and imports only world and the base modules.
* :data:`BASE` (the package root, the checkpoint format, provenance, the paper's numbers, the record names,
  ``cli_support``, whose helpers every stage's ``cli.py`` uses, ``run_folders``, the run-folder rule of every
  verb that writes one, and ``parallel``, the backends that run independent tasks) imports only other base
  modules.
* :data:`TOP` (the command line, the runner, the tables and figures, the demo, and the teaching aids: the
  exercise checkers and the notebooks' measured times) may import anything, except that
  ``reproduce`` must not import ``tables``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lgm_lite"
STAGES = ("world", "spotq", "commands", "masker", "guide", "bisk", "envs")
"""The stage packages in pipeline order (``lgm_lite.reproduce.STAGES`` adds language, which is no package)."""
VIZ = "viz"
BASE = ("", "checkpoints", "provenance", "paper", "records", "cli_support", "run_folders", "parallel")
"""Top-level modules below every stage ("" is the package root, ``lgm_lite/__init__.py``)."""
TOP = ("cli", "reproduce", "plan_graph", "tables", "figures", "demo", "exercises", "notebook_times", "__main__")
FORBIDDEN = {("reproduce", "tables"), ("masker", "bisk")}
"""Pairs (importer, imported) refused whatever the rules above allow."""
KNOWN_EXCEPTIONS: set[tuple[str, str]] = set()
"""Backward imports that are still there, each named; the test fails when one disappears, so the list shrinks."""


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every ``lgm_lite`` module that ``source`` (the text of ``module``) imports, relative imports resolved.

    ``from lgm_lite.x import y`` imports ``lgm_lite.x``, and ``lgm_lite.x.y`` too where that is a module of the
    package (``from lgm_lite import bisk`` imports the Bisk stage; ``from lgm_lite import run_level``, the root).
    """
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            found.add(name)
            found.update(f"{name}.{alias.name}" for alias in node.names if _is_module(f"{name}.{alias.name}"))
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module":
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
                arg = arg.values[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                found.add(arg.value.rstrip("."))
    return {name for name in found if name == "lgm_lite" or name.startswith("lgm_lite.")}


def _is_module(name: str) -> bool:
    """Whether ``name`` (``lgm_lite.a.b``) is a module or package of ``lgm_lite/``."""
    if not name.startswith("lgm_lite."):
        return False
    path = PACKAGE.joinpath(*name.split(".")[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def layer(module: str) -> str:
    """The stage, ``viz``, or the top-level module name of ``lgm_lite.X...`` ("" for the package root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _known_layer(name: str) -> bool:
    return name in STAGES or name == VIZ or name in BASE or name in TOP


def violation(importer: str, imported: str) -> str | None:
    """Why ``importer`` may not import ``imported`` (both module names), or None when it may."""
    src, dst = layer(importer), layer(imported)
    if src == dst:
        return None
    if (src, dst) in FORBIDDEN:
        return f"{importer} imports {imported}: {src} never imports {dst}"
    if src in TOP:
        return None
    if src in BASE:
        allowed = dst in BASE
    elif src == VIZ:
        allowed = dst in BASE or dst == "world"
    elif src in STAGES:
        allowed = dst in BASE or dst == VIZ or (dst in STAGES and STAGES.index(dst) < STAGES.index(src))
    else:
        return f"{importer} is in no layer ({src!r}); add it to tests/test_imports.py's layers"
    if allowed:
        return None
    if dst in STAGES and src in STAGES:
        return f"{importer} imports {imported}: stage {src} imports the later stage {dst}"
    return f"{importer} imports {imported}: {src or 'the package root'} may not import {dst or 'the package root'}"


def violations(sources: dict[str, tuple[str, bool]]) -> list[tuple[str, str, str]]:
    """(importer, imported, why) of every import in ``sources`` (module: (source, is package)) the rules refuse."""
    out = []
    for module, (source, is_package) in sorted(sources.items()):
        for imported in sorted(imported_modules(source, module, is_package)):
            why = violation(module, imported)
            if why:
                out.append((module, imported, why))
    return out


def package_sources() -> dict[str, tuple[str, bool]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    return {module_name(p): (p.read_text(encoding="utf-8"), p.name == "__init__.py") for p in paths}


def test_every_module_is_in_a_layer():
    layers = {layer(m) for m in package_sources()}
    assert "world" in layers and "bisk" in layers and "" in layers
    assert all(_known_layer(name) for name in layers), sorted(n for n in layers if not _known_layer(n))


def test_no_stage_imports_a_later_stage_and_masker_never_imports_bisk():
    found = violations(package_sources())
    unexpected = [why for importer, imported, why in found if (importer, imported) not in KNOWN_EXCEPTIONS]
    assert not unexpected, "\n".join(unexpected)
    gone = KNOWN_EXCEPTIONS - {(importer, imported) for importer, imported, _ in found}
    assert not gone, f"no longer imported, so drop them from KNOWN_EXCEPTIONS: {sorted(gone)}"


@pytest.mark.parametrize(
    ("module", "source", "flagged"),
    [
        ("lgm_lite.masker.train", "from lgm_lite.bisk.seeds import cell_seed", "masker never imports bisk"),
        ("lgm_lite.masker.plots", "def f():\n    from lgm_lite.bisk import plots\n", "masker never imports bisk"),
        ("lgm_lite.world.scene", "import lgm_lite.spotq.policy", "stage world imports the later stage spotq"),
        ("lgm_lite.commands.build", "from lgm_lite.guide.agent import GuidedAgent", "later stage guide"),
        ("lgm_lite.guide.cli", "from lgm_lite import bisk", "stage guide imports the later stage bisk"),
        ("lgm_lite.spotq.train", "from lgm_lite.tables import render", "spotq may not import tables"),
        ("lgm_lite.reproduce", "from lgm_lite.tables import row_start_record", "reproduce never imports tables"),
        ("lgm_lite.provenance", "from lgm_lite.world.scene import BlockWorld", "provenance may not import world"),
        ("lgm_lite.viz.plots", "from lgm_lite.masker.model import Masker", "viz may not import masker"),
        ("lgm_lite.masker.plots", "from ..bisk import training", "masker never imports bisk"),
        ("lgm_lite.guide.report", "import_module(f'lgm_lite.bisk.{name}')", "later stage bisk"),
        ("lgm_lite.guide.trials", "from lgm_lite.envs.guided import GuidedEnv", "guide imports the later stage envs"),
    ],
)
def test_a_backward_import_is_flagged(module, source, flagged):
    found = violations({module: (source, False)})
    assert found and all(flagged in why for _, _, why in found), found


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("lgm_lite.bisk.training", "from lgm_lite.masker.train import MaskerConfig\nfrom lgm_lite.bisk import seeds"),
        ("lgm_lite.guide.agent", "from lgm_lite.masker.model import Masker\nfrom lgm_lite.spotq.policy import P"),
        ("lgm_lite.masker.plots", "from lgm_lite.viz import pyplot\nfrom lgm_lite.provenance import RESULTS_DIR"),
        ("lgm_lite.tables", "from lgm_lite.bisk.seeds import seed_means\nfrom lgm_lite.guide import report"),
        ("lgm_lite.reproduce", "from lgm_lite.records import row_start_record"),
        ("lgm_lite.commands.sources", "from lgm_lite import run_level\nfrom lgm_lite.spotq import policy"),
        ("lgm_lite.world.cli", "from lgm_lite.cli_support import _Parser"),
        ("lgm_lite.envs.policy", "from lgm_lite.guide.agent import GuidedAgent\nfrom lgm_lite.viz import plots"),
        ("lgm_lite.cli", "from lgm_lite.bisk.cli import add_parser\nfrom lgm_lite.tables import print_tables"),
    ],
)
def test_a_forward_import_passes(module, source):
    assert violations({module: (source, False)}) == []


def test_the_runner_names_its_records_without_the_tables():
    from lgm_lite import records, tables

    assert tables.row_start_record is records.row_start_record
    assert tables.language_masker_record is records.language_masker_record
    assert tables.language_guide_record is records.language_guide_record
