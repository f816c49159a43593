"""``python -m lgm_lite reproduce``: every stage, in order, from nothing (docs/design.md, "Run levels").

The plan is the list of stage commands that made the shipped files, each a
plain ``python -m lgm_lite STAGE VERB ...`` call, so that any step can be run
(or re-run) by hand. :func:`run_plan` runs them one after another in
subprocesses with ``LGM_DATA_DIR`` pointing at the output folder: each stage
writes its checkpoints and results files there (``OUT/checkpoints``,
``OUT/results``), and later stages read them from there, never from the
shipped ``data/``. ``--out data`` regenerates the shipped files in place.

Two levels:

* **quick**: every stage at a tiny size (a few actions, pairs, steps and
  trials). It checks that the whole pipeline runs end to end, in minutes;
  its figures mean nothing.
* **full**: the sizes of the shipped results. Hours: the SPOT-Q trainings take
  about an hour, Tables 1-3 about two and a half, and the Bisk grids most of
  the rest: every shipped run of Tables 7-8 (:data:`BISK_GRIDS`), each as it
  was made, most capped at 25 minutes of training, some two at a time and
  some alone.

A step's ``minutes`` is its expected wall time on a 2-core CPU, from the
measured runs (the tables in docs/ give the actual times).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from lgm_lite.bisk.subsets import FEASIBLE_SETS, results_stem
from lgm_lite.records import language_guide_record, language_masker_record, row_start_record

LEVELS = ("quick", "full")
STAGES = ("world", "spotq", "commands", "masker", "language", "guide", "bisk", "tables")
"""The stages in pipeline order (docs/design.md, "The pipeline")."""


@dataclass(frozen=True)
class Step:
    """One stage command of the plan."""

    stage: str
    name: str
    argv: tuple[str, ...]
    """The arguments after ``python -m lgm_lite``."""
    minutes: float
    """Expected wall time at this level on a 2-core CPU."""
    needs: tuple[str, ...] = ()
    """The names of the earlier steps whose files this one reads (:mod:`lgm_lite.plan_graph`): it may start
    once they are done, beside any other step whose needs are met."""

    @property
    def command(self) -> str:
        return "python -m lgm_lite " + shlex.join(self.argv)


class ReproduceError(ValueError):
    """An unknown level or stage; the message names it and what was expected."""


def _sizes(level: str) -> dict:
    if level not in LEVELS:
        raise ReproduceError(f"unknown level {level!r}; expected one of {', '.join(LEVELS)}")
    if level == "full":
        return {"stack_actions": 5000, "row_actions": 10000, "spotq_trials": 100, "pairs": None,
                "table1_steps": 1500, "table3_steps": 500, "folds": 4, "guide_trials": 100,
                "row_start_steps": 3400, "row_start_minutes": 9.3, "row_start_seeds": (0, 1, 2),
                "bisk_configs": None, "world_trials": 100,
                "reader_count": 4000, "language_steps": 100000, "language_minutes": 14.0}  # fmt: skip
    return {"stack_actions": 30, "row_actions": 30, "spotq_trials": 2, "pairs": 16, "table1_steps": 3,
            "row_start_steps": 2, "row_start_minutes": 1.0, "row_start_seeds": (0,),
            "table3_steps": 2, "folds": 1, "guide_trials": 1, "bisk_configs": 2, "bisk_steps": 2,
            "bisk_minutes": 1.0, "world_trials": 2, "reader_count": 100, "language_steps": 2,
            "language_minutes": 1.0}  # fmt: skip


@dataclass(frozen=True)
class _Layout:
    """Where a reproduction writes: the run folders, the checkpoints and the results files."""

    root: Path

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def data(self) -> Path:
        return self.runs / "commands"

    def row_start_data(self, start: str) -> Path:
        """The datasets of one row start (:mod:`lgm_lite.commands.row_start`): the default build, or its own."""
        return self.data if start == "policy" else self.runs / f"commands_{start}"

    def checkpoint(self, name: str) -> str:
        return str(self.root / "checkpoints" / name)

    def results(self, name: str) -> str:
        return str(self.root / "results" / f"{name}.json")


def _world_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    argv = ("world", "bench", "--trials", str(s["world_trials"]), "--seed", "0", "--json", "--no-progress",
            "--results", at.results("world_bench"))  # fmt: skip
    return [Step("world", "world_bench", argv, 1.0 if full else 0.2)]


def _spotq_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """Train each policy (Hundt et al.'s SPOT, §3), then test it with Good Robot's protocol."""
    row_options = ("--lr", "1e-3", "--replay-batch", "4", "--place-anchor", "block")
    runs = {"stack": (s["stack_actions"], (), 15.0), "row": (s["row_actions"], row_options, 45.0)}
    steps = []
    for task, (actions, options, minutes) in runs.items():
        train = ("spotq", "train", "--task", task, "--actions", str(actions), "--seed", "0", *options,
                 "--out", str(at.runs / f"spotq_{task}"), "--export", at.checkpoint(f"spotq_{task}"),
                 "--force", "--json", "--no-progress")  # fmt: skip
        steps.append(Step("spotq", f"spotq_{task}_train", train, minutes if full else 0.5))
        evals = [(f"spotq_{task}_eval", 4, ())]
        if task == "stack":
            evals.append((f"spotq_{task}_eval_8blocks", 8, ()))
        else:  # Good Robot's plain greedy protocol too, beside loop breaking (spotq.revisits)
            evals.append((f"spotq_{task}_eval_plain", 4, ("--plain-greedy",)))
        for name, blocks, extra in evals:
            test = ("spotq", "eval", "--task", task, "--checkpoint", at.checkpoint(f"spotq_{task}.safetensors"),
                    "--trials", str(s["spotq_trials"]), "--seed", "0", "--blocks", str(blocks), *extra, "--json",
                    "--no-progress", "--results", at.results(name))  # fmt: skip
            steps.append(Step("spotq", name, test, 8.0 if full else 0.2, (f"spotq_{task}_train",)))
    return steps


_BUILDS = {"policy": ("commands_rows", "commands_stacks"), "centre": ("commands_rows_centre", "commands_stacks_centre")}
"""The steps that record each row start's two template datasets (:func:`_commands_steps`)."""


def _commands_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """The template datasets (§4.1), recorded from the policies just trained; then the same again with
    ``--row-start centre`` for the row-start comparison (its stacks are the default build, recorded again)."""
    pairs = () if s["pairs"] is None else ("--pairs", str(s["pairs"]))
    builds = [("policy", task, ()) for task in ("rows", "stacks")]
    builds += [("centre", "rows", ("--row-start", "centre")), ("centre", "stacks", ())]
    return [Step("commands", f"commands_{task}" + ("" if start == "policy" else f"_{start}"),
                 ("commands", "build", "--task", task, "--out", str(at.row_start_data(start) / task), "--seed", "0",
                  "--source", "spotq", *options, *pairs, "--force", "--json", "--no-progress"),
                 (4.0 if task == "rows" else 3.0) if full else 0.3, (f"spotq_{task.removesuffix('s')}_train",))
            for start, task, options in builds]  # fmt: skip


def _masker_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """Table 1 (shipping the both-task maskers that Table 2 uses) and Table 3, then the rows-IES diagnostics."""
    tables = (("table1", s["table1_steps"], 31.0, ("--ship",)),
              ("table3", s["table3_steps"], 40.0, ("--folds", str(s["folds"]))))  # fmt: skip
    steps = [Step("masker", f"masker_{verb}",
                  ("masker", verb, "--data", str(at.data), "--steps", str(steps), "--jobs", "2",
                   "--out", str(at.runs / f"masker_{verb}"), "--force", *extra,
                   "--results", at.results(f"masker_{verb}"),
                   "--json", "--no-progress"), minutes if full else 0.5, _BUILDS["policy"])
             for verb, steps, minutes, extra in tables]  # fmt: skip
    return steps + _row_sides_steps(s, at, full)


def _row_sides_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """The rows-IES tables of docs/masker.md: the shipped TFMR by row context, and the both-task TFMR trained alone
    on each row start's recording, once per seed (``masker row-sides``, :mod:`lgm_lite.masker.row_sides`)."""
    sides = ("masker", "row-sides", "--checkpoint", at.checkpoint("masker_transformer.safetensors"),
             "--data", str(at.data), "--results", at.results("masker_row_sides"), "--json")  # fmt: skip
    steps = [Step("masker", "masker_row_sides", sides, 0.5 if full else 0.2, ("masker_table1", *_BUILDS["policy"]))]
    for start in ("policy", "centre"):
        for seed in s["row_start_seeds"]:
            name = row_start_record(start, seed)
            model = str(at.runs / "row_start" / f"tfmr_{start}_{seed}")
            data = str(at.row_start_data(start))
            train = ("masker", "train", "--model", "transformer", "--train-on", "both", "--data", data,
                     "--out", model, "--steps", str(s["row_start_steps"]), "--minutes", str(s["row_start_minutes"]),
                     "--threads", "2", "--seed", str(seed), "--results", at.results(f"{name}_train"), "--force",
                     "--json", "--no-progress")  # fmt: skip
            test = ("masker", "row-sides", "--checkpoint", model, "--data", data, "--results", at.results(name),
                    "--json")  # fmt: skip
            steps += [Step("masker", f"{name}_train", train, s["row_start_minutes"] + 0.3 if full else 0.3,
                           _BUILDS[start]),
                      Step("masker", name, test, 0.5 if full else 0.2, (f"{name}_train", *_BUILDS[start]))]  # fmt: skip
    return steps


LANGUAGE_MODELS = {"transformer": "masker_transformer_language", "unet": "masker_unet_language"}
"""The guided agent's default maskers, trained on the mixed language (``lgm_lite.guide.maskers.DEFAULT_MASKERS``)."""


def _language_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """Free-form commands: the reader, the two mixed-language maskers (shipped as the guided agent's defaults),
    their tests per language split, the refusal file and the speed of understanding."""
    reader = ("reader", "train", "--out", at.checkpoint("command_reader"), "--seed", "0", "--count",
              str(s["reader_count"]), "--results", at.results("language_reader"), "--force", "--json",
              "--no-progress")  # fmt: skip
    steps = [Step("language", "language_reader", reader, 2.0 if full else 0.3)]
    for model, name in LANGUAGE_MODELS.items():
        train = ("masker", "train", "--model", model, "--train-on", "both", "--data", str(at.data), "--embed",
                 "contextual", "--minilm-layer", "3", "--language", "mixed", "--out", at.checkpoint(name),
                 "--steps", str(s["language_steps"]), "--epochs", "100", "--minutes", str(s["language_minutes"]),
                 "--threads", "1", "--seed", "0", "--results", at.results(f"{name}_train"), "--force", "--json",
                 "--no-progress")  # fmt: skip
        steps.append(Step("language", f"{name}_train", train, s["language_minutes"] + 0.5 if full else 0.5,
                          _BUILDS["policy"]))  # fmt: skip
        for language in ("template", "seen", "heldout", "side"):
            record = language_masker_record(model, language)
            test = ("masker", "eval", "--checkpoint", at.checkpoint(f"{name}.safetensors"), "--data", str(at.data),
                    "--language", language, "--results", at.results(record), "--json")  # fmt: skip
            steps.append(Step("language", record, test, 0.5 if full else 0.2, (f"{name}_train", *_BUILDS["policy"])))
    trained = ("language_reader", *(f"{name}_train" for name in LANGUAGE_MODELS.values()))
    steps += [Step("language", "language_refusals", ("reader", "refusals", "--results",
                                                     at.results("language_refusals"), "--json"), 0.5 if full else 0.3,
                   ("language_reader",)),
              Step("language", "language_bench", ("reader", "bench", "--results", at.results("language_bench"),
                                                  "--json"), 0.3 if full else 0.2, trained)]  # fmt: skip
    return steps


def _guide_needs(model: str) -> tuple[str, ...]:
    """What a guided trial reads: both policies, the command reader, and the model's mixed-language masker."""
    masker = (f"{LANGUAGE_MODELS[model]}_train",) if model in LANGUAGE_MODELS else ()
    return ("spotq_stack_train", "spotq_row_train", "language_reader", *masker)


def _guide_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """The six cells of Table 2, then the same trials with seen and held-out paraphrases, one after another."""
    return [Step("guide", language_guide_record(task, model, language),
                 ("guide", "--task", task, "--model", model, "--language", language, "--trials",
                  str(s["guide_trials"]), "--seed", "0", "--json", "--no-progress", "--results",
                  at.results(language_guide_record(task, model, language))),
                 (1.5 if task == "stacks" else 5.0) if full else 0.2, _guide_needs(model))
            for language in ("template", "seen", "heldout")
            for task in ("stacks", "rows") for model in ("transformer", "unet", "rl-only")]  # fmt: skip


@dataclass(frozen=True)
class BiskGrid:
    """One ``bisk grid`` call of the full plan: cells of Table 7 or 8 trained as the shipped ones were.

    The shipped grids merge cells from many calls (docs/bisk.md, Tables 7-8; docs/history.md, "The Bisk
    grids"): several recipes and seeds, most of them capped by 25 minutes of training, some at two cells at
    a time with one thread each (``--jobs 2``), some alone with both cores (``--jobs 1 --threads 2``), and
    the oldest two alone with one thread and their own caps. A call reruns one such group, and
    ``tests/test_reproduce.py`` checks every shipped cell and card against these calls.
    """

    table: int
    """7 (the full data) or 8 (the feasible subset)."""
    cells: tuple[str, ...]
    """Each cell's name after ``bisk_full_`` or ``bisk_feasible_`` and without the recipe's suffix."""
    recipe: str = "paper"
    seed: int = 0
    steps: int = 12000
    """The step cap; a cell stops at it or at ``minutes`` of training, whichever comes first."""
    minutes: float = 25.0
    jobs: int = 2
    threads: int = 1
    """Per cell."""
    ship: str | None = None
    """The cell of ``cells`` shipped as ``data/checkpoints/bisk_tfmr_{input}`` (``--ship-cell``)."""
    feasible_set: str = "paper"
    """Table 8's subset (:data:`lgm_lite.bisk.subsets.FEASIBLE_SETS`): its cells' suffix and results file. A call
    that names none is ``paper``'s, the default subset when most of the calls were made (since issue 30's support
    check the default is :data:`~lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`, and its calls name it)."""

    def cell_name(self, cell: str) -> str:
        """The full name of ``cell`` (:attr:`lgm_lite.bisk.training.BiskRun.name`)."""
        data = "feasible" if self.table == 8 else "full"
        subset = FEASIBLE_SETS[self.feasible_set] if self.table == 8 else ""
        return f"bisk_{data}_{cell}" + ("" if self.recipe == "paper" else f"_{self.recipe}") + subset

    @property
    def results(self) -> str:
        """The stem of the results file the call merges its cells into."""
        return results_stem(self.table == 8, self.feasible_set)

    @property
    def subset_args(self) -> tuple[str, ...]:
        """``--feasible`` and how its subset is picked, for Table 8; nothing for Table 7."""
        if self.table != 8:
            return ()
        if self.feasible_set == "paper-train":
            return ("--subset", "paper-train")
        return ("--feasible", "--calibration", self.feasible_set)

    @property
    def name(self) -> str:
        caps = "" if (self.steps, self.minutes) == (12000, 25.0) else f"_{self.steps}steps_{self.minutes:g}min"
        return f"{self.results}_{self.recipe}_seed{self.seed}_jobs{self.jobs}_threads{self.threads}{caps}"

    @property
    def rounds(self) -> int:
        """How many times the machine fills with cells: ``jobs`` at a time."""
        return -(-len(self.cells) // self.jobs)


def _lgm_table8(cells: tuple[str, ...], **kwargs) -> BiskGrid:
    """A Table 8 call on the ``lgm`` subset: the cells trained before the filter's calibration (issue 30)."""
    return BiskGrid(8, cells, feasible_set="lgm", **kwargs)


_TFMR_K4 = tuple(f"transformer_{embed}_{inp}_k4_{recon}" for embed in ("static", "contextual")
                 for inp in ("state", "image") for recon in ("recon", "norecon"))  # fmt: skip
BISK_GRIDS = (
    # Table 7, the full data. The paper's recipe, two at a time: every k = 4 TFMR and the UNet's state cell.
    BiskGrid(7, ("unet_static_state_k1_recon", *_TFMR_K4)),
    BiskGrid(7, ("unet_static_image_k1_norecon",), steps=6000, minutes=28.0, jobs=1),
    BiskGrid(7, ("unet_static_state_k1_norecon", "transformer_contextual_state_k4_recon"), recipe="lgm"),
    BiskGrid(7, ("transformer_contextual_state_k4_norecon", "transformer_contextual_image_k4_recon"),
             recipe="layer3", ship="transformer_contextual_image_k4_recon"),  # fmt: skip
    # alone, with both cores
    BiskGrid(7, ("transformer_contextual_state_k4_recon",), recipe="layer3", jobs=1, threads=2),
    BiskGrid(7, ("transformer_contextual_state_k4_recon",), recipe="layer3_dropout", jobs=1, threads=2,
             ship="transformer_contextual_state_k4_recon"),  # fmt: skip
    BiskGrid(7, ("unet_static_state_k1_norecon", "unet_static_image_k1_recon"), jobs=1, threads=2),
    # more seeds of the cells that Table 4 and the comparison choose, alone
    BiskGrid(7, ("unet_static_state_k1_norecon", "unet_static_image_k1_recon"), seed=1, jobs=1, threads=2),
    BiskGrid(7, ("transformer_contextual_state_k4_recon",), recipe="layer3_dropout", seed=1, jobs=1, threads=2),
    BiskGrid(7, ("transformer_contextual_image_k4_recon",), recipe="layer3", seed=1, jobs=1, threads=2),
    BiskGrid(7, ("transformer_contextual_state_k4_recon",), recipe="layer3_dropout", seed=2, jobs=1, threads=2),
    BiskGrid(7, ("unet_static_state_k1_norecon",), seed=2, jobs=1, threads=2),
    # Table 8 on the filter's first tolerances (feasible set lgm), before its calibration (issue 30)
    _lgm_table8(("unet_static_state_k1_recon", "unet_static_image_k1_recon", *_TFMR_K4)),
    _lgm_table8(("unet_static_state_k1_norecon",), steps=6000, minutes=20.0, jobs=1),
    _lgm_table8(("unet_static_image_k1_norecon", "transformer_static_image_k4_recon"), recipe="lgm"),
    _lgm_table8(("transformer_contextual_image_k4_norecon",), recipe="layer3", jobs=1),
    _lgm_table8(("transformer_contextual_image_k4_recon",), recipe="layer3", jobs=1, threads=2),
    _lgm_table8(("unet_static_image_k1_norecon",), jobs=1, threads=2),
    _lgm_table8(("transformer_contextual_image_k4_recon",), recipe="layer3_dropout_cooldown", jobs=1, threads=2),
    _lgm_table8(("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", jobs=1, threads=2),
    _lgm_table8(("unet_static_image_k1_norecon",), seed=1, jobs=1, threads=2),
    _lgm_table8(("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", seed=1, jobs=1, threads=2),
    # Table 8 on the calibrated filter (feasible set paper, the default until the support check): Table 5's cells,
    # two lanes side by side with one thread each (the cells best on the lgm subset's dev per model and embedding),
    # then the static models' second seed, two at a time
    BiskGrid(8, ("unet_static_image_k1_norecon", "transformer_static_image_k4_recon"), jobs=1),
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", jobs=1),
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", seed=1, jobs=1),
    BiskGrid(8, ("unet_static_image_k1_norecon", "transformer_static_image_k4_recon"), seed=1),
    # then the paper recipe's other cells, one call and one thread each, beside other work on the other core
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), jobs=1),
    BiskGrid(8, ("transformer_contextual_state_k4_recon",), jobs=1),
    BiskGrid(8, ("transformer_static_state_k4_recon",), jobs=1),
    BiskGrid(8, ("unet_static_state_k1_recon",), jobs=1),
    BiskGrid(8, ("unet_static_image_k1_recon",), jobs=1),
    BiskGrid(8, ("transformer_static_image_k4_norecon",), jobs=1),
    BiskGrid(8, ("unet_static_state_k1_norecon",), jobs=1),
    BiskGrid(8, ("transformer_contextual_image_k4_norecon",), jobs=1),
    BiskGrid(8, ("transformer_contextual_state_k4_norecon",), jobs=1),
    BiskGrid(8, ("transformer_static_state_k4_norecon",), jobs=1),
    # Table 8 on the authors' own train subset (dev and test: the calibrated filter's): Table 5's best TFMR
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", jobs=1,
             feasible_set="paper-train"),  # fmt: skip
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", seed=1, jobs=1,
             feasible_set="paper-train"),  # fmt: skip
    # Table 8 on the paper-convention subset (a stack limit per height convention): Table 5's best TFMR, its two
    # seeds side by side with one thread each
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", jobs=1,
             feasible_set="paper-convention"),  # fmt: skip
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", seed=1, jobs=1,
             feasible_set="paper-convention"),  # fmt: skip
    # Table 8 on the paper-support subset (paper-convention with the static support check): the same cell and seeds
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", jobs=1,
             feasible_set="paper-support"),  # fmt: skip
    BiskGrid(8, ("transformer_contextual_image_k4_recon",), recipe="layer3_cooldown", seed=1, jobs=1,
             feasible_set="paper-support"),  # fmt: skip
    # then, with paper-support the default, the paper recipe's cells on it: two lanes side by side, one call and one
    # thread each, in the order they ended (the UNet's state cells in a later session)
    *(BiskGrid(8, (cell,), jobs=1, feasible_set="paper-support") for cell in (
        "transformer_contextual_image_k4_norecon", "transformer_contextual_image_k4_recon",
        "transformer_static_image_k4_norecon", "transformer_static_image_k4_recon",
        "transformer_contextual_state_k4_norecon", "transformer_contextual_state_k4_recon",
        "transformer_static_state_k4_norecon", "transformer_static_state_k4_recon",
        "unet_static_image_k1_norecon", "unet_static_image_k1_recon",
        "unet_static_state_k1_recon", "unet_static_state_k1_norecon")),
    # and the static image pair's second seed, two at a time, as on paper
    BiskGrid(8, ("unet_static_image_k1_norecon", "transformer_static_image_k4_recon"), seed=1,
             feasible_set="paper-support"),  # fmt: skip
)
"""Every shipped cell of ``bisk_table7.json`` and the Table 8 files (``bisk_table8.json``,
``bisk_table8_lgmfilter.json``, ``bisk_table8_papertrain.json``, ``bisk_table8_convention.json`` and
``bisk_table8_support.json``), as the calls
that made them; each file's last call is the one its shipped record names."""


def _bisk_grid_step(grid: BiskGrid, s: dict, at: _Layout, full: bool) -> Step:
    """``grid`` as a step: as it was made at the full level; at the quick level its shipped cell, or its first,
    for a few steps on a few configurations."""
    cells = grid.cells if full else (grid.ship or grid.cells[0],)
    configs = () if full else ("--configs", str(s["bisk_configs"]))
    steps, minutes = (grid.steps, grid.minutes) if full else (s["bisk_steps"], s["bisk_minutes"])
    ship = ("--ship-cell", grid.cell_name(grid.ship)) if grid.ship else ()
    argv = ("bisk", "grid", *grid.subset_args, "--recipe", grid.recipe,
            "--seed", str(grid.seed), "--only", *(grid.cell_name(c) for c in cells), *configs,
            "--steps", str(steps), "--minutes", f"{minutes:g}", "--jobs", str(grid.jobs), "--threads",
            str(grid.threads), "--out", str(at.runs / grid.results), "--force", *ship,
            "--results", at.results(grid.results), "--json", "--no-progress")  # fmt: skip
    # --force: the grid's calls share one folder, and a cell run again in a later call replaces its checkpoint
    # a cell's wall time is its cap plus loading and the test: 25.4-27.5 minutes at the 25-minute cap
    return Step("bisk", grid.name, argv, grid.rounds * (grid.minutes + 2.0) if full else 1.5)


def _bisk_steps(s: dict, at: _Layout, full: bool) -> list[Step]:
    """Table 6, the role probe, then every shipped cell of Tables 7 and 8 (:data:`BISK_GRIDS`); the quick level
    runs one cell of each call that ships a TFMR or ends a table's record."""
    configs = () if s["bisk_configs"] is None else ("--configs", str(s["bisk_configs"]))
    stats = ("bisk", "stats", *configs, "--json", "--no-progress", "--results", at.results("bisk_table6"))
    probe = ("bisk", "probe", *configs, *(() if full else ("--train", "50")), "--json", "--no-progress",
             "--results", at.results("bisk_role_probe"))  # fmt: skip
    steps = [Step("bisk", "bisk_table6", stats, 13.0 if full else 0.3),
             Step("bisk", "bisk_role_probe", probe, 3.0 if full else 0.3)]  # fmt: skip
    last = {grid.results: grid for grid in BISK_GRIDS}
    grids = [g for g in BISK_GRIDS if full or g.ship or g is last[g.results]]
    # the grid calls need nothing: calls into one results file each merge their cells into it as they end
    return steps + _distinct_names([_bisk_grid_step(grid, s, at, full) for grid in grids])


def _distinct_names(steps: list[Step]) -> list[Step]:
    """The steps with a name used before suffixed ``_call2``, ``_call3``, ... (calls alike but for their cells)."""
    seen: dict[str, int] = {}
    out = []
    for step in steps:
        seen[step.name] = seen.get(step.name, 0) + 1
        out.append(step if seen[step.name] == 1 else replace(step, name=f"{step.name}_call{seen[step.name]}"))
    return out


def plan(level: str, out: str | Path) -> list[Step]:
    """Every step of a reproduction at ``level``, writing under ``out`` (runs and datasets in ``out/runs``)."""
    sizes, at, full = _sizes(level), _Layout(Path(out)), level == "full"
    stages = (_world_steps, _spotq_steps, _commands_steps, _masker_steps, _language_steps, _guide_steps,
              _bisk_steps)  # fmt: skip
    steps = [step for stage in stages for step in stage(sizes, at, full)]
    return [*steps, Step("tables", "tables", ("tables",), 0.1, tuple(step.name for step in steps))]


def select(steps: Sequence[Step], stages: Sequence[str] | None) -> list[Step]:
    """The steps of the named stages (all of them for None), in plan order."""
    if not stages:
        return list(steps)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ReproduceError(f"unknown stage {unknown[0]!r}; expected some of {', '.join(STAGES)}")
    return [step for step in steps if step.stage in stages]


def run_plan(steps: Sequence[Step], out: str | Path, log: Callable[[str], None] | None = None,
             where=None) -> dict:  # fmt: skip
    """Run ``steps`` in order with ``LGM_DATA_DIR=out``; stop at the first that fails. With ``where`` a Ray
    :class:`~lgm_lite.parallel.Backend`, run them as a graph of Ray tasks instead, each step once the steps it
    needs are done (:func:`lgm_lite.plan_graph.run_on_ray`), skipping those after a failure.

    Returns ``{"steps": [...], "ok": bool, "wall_seconds": T}``, each step with its
    command, exit code and wall time, and appends it to the ``"runs"`` of
    ``out/reproduce.json``, so a later ``--only`` call keeps the record of the earlier ones.

    Before any step runs (issue 27, point 2), ``out/reproduce.json`` is claimed for the whole run
    (:func:`lgm_lite.provenance.claim_file`): a folder that cannot hold it, a record that is not one, or a
    second reproduction into a folder another live one is writing is a :class:`ReproduceError`, one line.
    """
    from lgm_lite.provenance import ResultsPathError, claim_file, release_results

    out = Path(out)
    record = out / "reproduce.json"
    try:
        claim_file(record, "reproduce record", "a different --out")
    except ResultsPathError as exc:
        raise ReproduceError(str(exc)) from None
    try:
        return _run_claimed(steps, out, record, log, where)
    finally:
        release_results(record)


def _run_claimed(steps: Sequence[Step], out: Path, record: Path, log: Callable[[str], None] | None,
                 where=None) -> dict:  # fmt: skip
    """:func:`run_plan` once ``record`` is claimed: read the earlier runs, run the steps, append this run."""
    from lgm_lite.provenance import atomic_write_text, git_commit

    log = log or (lambda text: print(text, file=sys.stderr))
    earlier = _earlier_runs(record)  # before anything runs: a bad record must not cost a run
    start = time.perf_counter()
    if where is not None and where.ray is not None:
        from lgm_lite.plan_graph import run_on_ray

        done = run_on_ray(steps, out, where, log)
    else:
        done = _run_in_order(steps, out, log)
    summary = {"ok": len(done) == len(steps) and all(d["returncode"] == 0 for d in done),
               "wall_seconds": round(time.perf_counter() - start, 1), "git_commit": git_commit(),
               "steps": done}  # fmt: skip
    if where is not None and where.ray is not None:
        summary["backend"] = where.describe()
    atomic_write_text(record, json.dumps({"runs": [*earlier, summary]}, indent=1))
    return summary


def _run_in_order(steps: Sequence[Step], out: Path, log: Callable[[str], None]) -> list[dict]:
    """The steps one after another in subprocesses, up to the first that fails."""
    env = {**os.environ, "LGM_DATA_DIR": str(out.resolve())}
    done: list[dict] = []
    for i, step in enumerate(steps, 1):
        log(f"[{i}/{len(steps)}] {step.name} (about {step.minutes:g} min): {step.command}")
        clock = time.perf_counter()
        code = subprocess.run([sys.executable, "-m", "lgm_lite", *step.argv], env=env, check=False).returncode
        seconds = round(time.perf_counter() - clock, 1)
        done.append({**asdict(step), "command": step.command, "returncode": code, "wall_seconds": seconds})
        log(f"[{i}/{len(steps)}] {step.name}: {'done' if code == 0 else f'FAILED (exit {code})'} in {seconds:.0f} s")
        if code != 0:
            break
    return done


def _earlier_runs(record: Path) -> list[dict]:
    """The runs already recorded in ``record``; a missing file has none, an unreadable one is refused."""
    if not record.is_file():
        return []
    try:
        runs = json.loads(record.read_text())["runs"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ReproduceError(f"{record} is not a reproduce record ({exc}); expected {{\"runs\": [...]}}; "
                             "move it aside to start a new one") from exc
    return list(runs)
