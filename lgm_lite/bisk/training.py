"""The masker on the Bisk et al. blocks data (§5.2, App. C.5): Tables 4, 5, 7 and 8.

"We are able to train from images and from state representations with no
modifications to the architecture" (§5.2): the same Transformer and UNet as
for the template commands, with the input and the class count of this data:

* ``state``: the 64 x 64 one-hot grid of :mod:`lgm_lite.bisk.dataset` (21
  channels: empty and 20 block ids), a block 4 cells on a side; the
  Transformer tiles it into k x k patches, k in {2, 4} (1024 or 256 patches);
* ``image``: the rendered 224 x 224 colour + depth image pooled to 56 x 56 (a
  block 3.5 pixels on a side, so k = 4 is about one block, as k = 4 is on the grid).

The state reconstruction has 21 classes (background and the 20 blocks), and
can be switched off (λ = 0), one of the grid's axes. The paper's GloVe and
BERT are MiniLM's static and contextual embeddings here (see docs/bisk.md's
table of differences). There is no flip augmentation: these commands talk
about directions and logos, and a flipped logo is not the same logo.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass
from functools import partial

import torch

from lgm_lite.bisk.seeds import cell_seed
from lgm_lite.bisk.subsets import DEFAULT_FEASIBLE_SET, FEASIBLE_SETS, check_feasible_set
from lgm_lite.masker.data import TrainingSet
from lgm_lite.masker.embeddings import Vocabulary
from lgm_lite.masker.model import Masker
from lgm_lite.masker.train import MaskerConfig, evaluate_masker, fit_masker
from lgm_lite.parallel import Backend, backend
from lgm_lite.provenance import usable_cores

NUM_CLASSES = 21
IMAGE_SIDE = 56
"""The image model's input side: 224 pooled by 4."""
EMBEDDING_NAMES = {"static": "GloVe", "contextual": "BERT"}
"""The paper's embedding each MiniLM stand-in replaces (docs/bisk.md, "Differences from the paper")."""
_COOLDOWN = {"cooldown": 0.3}
_LAYER3 = {"minilm_layer": 3}
_DROPOUT = {"dropout": 0.3}
RECIPES: dict[str, dict] = {"paper": {}, "lgm": {"location_weight": 1.0, **_COOLDOWN}, "layer3": {**_LAYER3},
                            "layer3_cooldown": {**_LAYER3, **_COOLDOWN}, "layer3_dropout": {**_LAYER3, **_DROPOUT},
                            "layer3_dropout_cooldown": {**_LAYER3, **_DROPOUT, **_COOLDOWN}}  # fmt: skip
"""How a cell is trained, as :class:`MaskerConfig` overrides. ``paper``: the loss of Eq. (2), the
Noam rate for the TFMR and a constant Adam rate for the UNet. ``lgm``: lgm_lite's recipe for both
models, Eq. (2) plus the location loss (:func:`~lgm_lite.masker.transformer.location_loss`), and
the rate cooled linearly to 0 over the last 30% of the time cap (:func:`~lgm_lite.masker.train.cooldown_factor`).
``layer3``: the paper's training, with ``contextual`` embeddings taken from MiniLM's layer 3 of 6 instead of
its last, where a linear probe tells the block a command moves from the other blocks it names best
(``bisk probe``); the same as ``paper`` for the other embeddings. ``layer3_cooldown``: ``layer3`` with the
rate cooled linearly to 0 over the last 30% of the time cap, as in ``lgm`` but without its location loss:
a run cut off by wall time otherwise stops at whatever rate the schedule has reached, and linear decay to
zero is the schedule that budgeted training favours (Li et al., ICLR 2020). ``layer3_dropout``: ``layer3`` with
dropout 0.3 instead of 0.1: the layer3 TFMR on full-data states fits its train commands far better
than dev's (issue 7's notes), so it overfits rather than runs out of steps. ``layer3_dropout_cooldown``:
``layer3_dropout`` with that cooldown."""


@dataclass(frozen=True)
class BiskRun:
    """One cell of Tables 7 and 8."""

    model: str
    embed: str
    input: str
    patch: int
    reconstruction: bool
    feasible: bool = False
    recipe: str = "paper"
    """A key of :data:`RECIPES`."""
    feasible_set: str = DEFAULT_FEASIBLE_SET
    """With ``feasible``, which subset (:data:`lgm_lite.bisk.dataset.FEASIBLE_SUBSETS`; the default
    :data:`~lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`): ``paper``, the filter's
    calibrated criteria; ``lgm``, its first tolerances; ``paper-convention``, the calibrated criteria with a stack
    limit for each height convention; ``paper-support``, those with the static support check;
    ``paper-train``, the authors' own train moves, with dev and
    test from the ``paper`` criteria (the authors' dev and test are not here)."""

    def __post_init__(self) -> None:
        if self.recipe not in RECIPES:
            raise ValueError(f"unknown recipe {self.recipe!r}; expected one of {', '.join(RECIPES)}")
        check_feasible_set(self.feasible_set)

    @property
    def name(self) -> str:
        recon = "recon" if self.reconstruction else "norecon"
        data = "feasible" if self.feasible else "full"
        subset = FEASIBLE_SETS[self.feasible_set] if self.feasible else ""
        suffix = "" if self.recipe == "paper" else f"_{self.recipe}"
        return f"bisk_{data}_{self.model}_{self.embed}_{self.input}_k{self.patch}_{recon}{suffix}{subset}"

    def subset(self, split: str) -> bool | str:
        """What :func:`~lgm_lite.bisk.dataset.load_bisk` gets as ``feasible`` for ``split``."""
        if not self.feasible:
            return False
        return "paper" if self.feasible_set == "paper-train" and split != "train" else self.feasible_set

    def shape(self) -> dict:
        side = 64 if self.input == "state" else IMAGE_SIDE
        channels = NUM_CLASSES if self.input == "state" else 4
        shape = {"image_size": side, "in_channels": channels, "num_classes": NUM_CLASSES}
        return {**shape, "patch": self.patch} if self.model == "transformer" else shape


def grid_runs(feasible: bool, recipe: str = "paper", feasible_set: str = DEFAULT_FEASIBLE_SET) -> list[BiskRun]:
    """Every cell of the paper's Table 7 (``feasible=False``) or Table 8: UNet + GloVe, and TFMR with both,
    each trained with ``recipe`` (and, for Table 8, on ``feasible_set``)."""
    runs = [BiskRun("unet", "static", inp, 1, rec, feasible, recipe, feasible_set) for inp in ("state", "image")
            for rec in (True, False)]  # fmt: skip
    for embed in ("static", "contextual"):
        for inp in ("state", "image"):
            for k in (4, 2):
                for rec in (True, False):
                    runs.append(BiskRun("transformer", embed, inp, k, rec, feasible, recipe, feasible_set))
    return runs


def training_set(dataset, size: int) -> TrainingSet:
    """A :class:`TrainingSet` over a :class:`~lgm_lite.bisk.dataset.BiskDataset`, inputs pooled to ``size``."""
    stacked = dataset.stacked(input_side=size)
    targets = {k: stacked[k] for k in ("grasp_mask", "place_mask", "grasp_state", "place_state")}
    return TrainingSet(stacked["input"], targets, [[c] for c in stacked["command"]],
                       input_index=stacked["input_index"], target_index=stacked["move_index"])  # fmt: skip


def load_run_data(run: BiskRun, split: str, configs: int | None = None, progress: bool = False,
                  directory: str | None = None):  # fmt: skip
    from lgm_lite.bisk.dataset import load_bisk

    return load_bisk(split, run.input, run.subset(split), directory=directory, configs=configs, progress=progress)


def train_bisk(run: BiskRun, out: str, config: MaskerConfig, configs: int | None = None,
               progress: bool = True, directory: str | None = None) -> dict:  # fmt: skip
    """Train one cell on the train split, keep the best on dev; returns :func:`fit_masker`'s summary."""
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    train = load_run_data(run, "train", configs, progress, directory)
    dev = load_run_data(run, "dev", configs, progress, directory)
    vocab = Vocabulary.from_commands([train.examples[i].command for i in range(len(train))])
    vocab = vocab if config.embed == "learned" else None
    masker = Masker(config.model, config.embed, vocab, config.config, config.network_shape(run.shape()),
                    config.minilm_layer)  # fmt: skip
    data = training_set(train, masker.size)
    card = {"bisk_run": asdict(run), "tasks": ["bisk"]}
    return fit_masker(masker, data, {"bisk": dev}, config, out, card, progress)


def cell_path(out_dir: str, name: str, seed: int) -> str:
    """Where a cell's checkpoint goes (no suffix): ``OUT/NAME``; another seed keeps its own, ``OUT/NAME_seedS``."""
    return f"{out_dir}/{name}" + (f"_seed{seed}" if seed else "")


def run_cell(run: BiskRun, out_dir: str, steps: int, minutes: float, seed: int = 0, threads: int = 1,
             configs: int | None = None, directory: str | None = None) -> dict:  # fmt: skip
    """Train one cell, then test its best checkpoint; the result row of Tables 7/8."""
    from lgm_lite.masker.model import load_masker

    weight = 0.1 if run.reconstruction else 0.0
    config = MaskerConfig(model=run.model, embed=run.embed, seed=seed, minutes=minutes, max_steps=steps, epochs=1000,
                          threads=threads, reconstruction_weight=weight, **RECIPES[run.recipe])  # fmt: skip
    start = time.perf_counter()
    path = cell_path(out_dir, run.name, seed)
    summary = train_bisk(run, path, config, configs, progress=False, directory=directory)
    masker, card = load_masker(path)
    test = evaluate_masker(masker, load_run_data(run, "test", configs, directory=directory))
    print(f"{run.name}: test block accuracy {test['block_accuracy']:.3f}, IES {test['ies']:.2f}", file=sys.stderr)
    best = max(summary["history"], key=lambda h: (h["block_accuracy"], -h["ies"]))
    return {**asdict(run), "name": run.name, "steps": summary["steps"], "best_step": card["step"],
            "dev_block_accuracy": best["block_accuracy"], "dev_ies": best["ies"],
            "seconds": round(time.perf_counter() - start, 1), "threads": threads, "test": test, "checkpoint": path,
            "dev_history": summary["history"], "git_commit": card["git_commit"], "seed": seed, "max_steps": steps,
            "minutes": minutes}  # fmt: skip


def grid_backend(jobs: int = 2, threads: int | None = None, ray: str | None = None,
                 tune: str | None = None) -> Backend:  # fmt: skip
    """Where a grid's cells train: ``jobs`` at a time, each with ``threads`` CPUs, or by default one (every core for
    one cell at a time, which has the machine to itself); on Ray at ``ray`` (or ``$LGM_RAY_ADDRESS``), or with
    ``tune`` (a folder for Tune's records) as the trials of a Ray Tune grid search (:mod:`lgm_lite.parallel`)."""
    each = threads or (usable_cores() if backend(jobs, 1, ray, tune).serial else 1)
    return backend(jobs, each, ray, tune)


def run_grid(runs: list[BiskRun], out_dir: str, steps: int, minutes: float, seed: int = 0,
             where: Backend | None = None, configs: int | None = None,
             directory: str | None = None) -> list[dict]:  # fmt: skip
    """Run cells on ``where`` (:func:`grid_backend`; default: two at a time, one thread each), in the order of
    ``runs``: a fresh process each, or in this process for one at a time; on Ray each cell is a task (or a Tune
    trial) that declares its threads as CPUs, and its row records the node that ran it (``node``). The rows are
    the same on every backend."""
    from lgm_lite.parallel import run_tasks

    where = where or grid_backend()
    cell = partial(run_cell, out_dir=out_dir, steps=steps, minutes=minutes, seed=seed, threads=where.threads,
                   configs=configs, directory=directory)  # fmt: skip
    done = run_tasks(cell, runs, where, progress=False)
    return [row if where.serial else {**row, "node": node} for row, node in done]


def merge_cells(old: list[dict], new: list[dict]) -> list[dict]:
    """Cells of a results file updated with newly run ones, in grid order, then by seed.

    A cell is its name and its seed: a new run of the same cell with the same seed replaces the old
    one, while another seed sits beside it, so that the tables can average over seeds (:mod:`lgm_lite.bisk.seeds`).
    """
    by_key = {(c["name"], cell_seed(c)): c for c in old}
    by_key.update({(c["name"], cell_seed(c)): c for c in new})
    runs = [r for recipe in RECIPES for feasible in (False, True) for subset in FEASIBLE_SETS
            for r in grid_runs(feasible, recipe, subset)]  # fmt: skip
    order: dict[str, int] = {}
    for r in runs:
        order.setdefault(r.name, len(order))
    return [by_key[k] for k in sorted(by_key, key=lambda k: (order.get(k[0], len(order)), k[1]))]


def evaluate_checkpoint(path: str, split: str, feasible: bool | None = None, configs: int | None = None,
                        directory: str | None = None, calibration: str | None = None) -> dict:  # fmt: skip
    """Block accuracy, IES and ms per example of a Bisk checkpoint on ``split`` (its input kind from the card);
    ``feasible`` and ``calibration`` override the card's subset (without ``calibration``, a feasible evaluation is on
    the card's own feasible set: the default one, :data:`~lgm_lite.bisk.subsets.DEFAULT_FEASIBLE_SET`, for a cell
    trained on the full data)."""
    from lgm_lite.masker.model import MaskerError, load_masker

    masker, card = load_masker(path)
    if "bisk_run" not in card:
        raise MaskerError(f"masker checkpoint {path} was not trained on the Bisk data; expected one from `bisk train`")
    run = BiskRun(**card["bisk_run"])
    if calibration is None and not run.feasible:  # a full-data card's subset is the default of its day: no choice
        calibration = DEFAULT_FEASIBLE_SET
    if feasible is not None:
        run = BiskRun(**{**asdict(run), "feasible": feasible})
    if calibration is not None:
        run = BiskRun(**{**asdict(run), "feasible_set": calibration})
    return {"checkpoint": str(path), "split": split, "feasible": run.feasible, "subset": run.subset(split),
            "input": run.input,
            **evaluate_masker(masker, load_run_data(run, split, configs, directory=directory))}  # fmt: skip
