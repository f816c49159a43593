"""Figure 3: transfer to a camera the masker never saw, pre-trained in simulation and fine-tuned on a little data.

The paper pre-trains the masker on simulated images and fine-tunes it on shares of Hundt et al.'s real robot
images, plotting the test IES against the share (§5.1, Fig. 3: diminishing returns after 30%). The real logs
are not available offline; lgm_lite's stand-in is the shifted (simulated) camera of
:mod:`lgm_lite.world.domain`, whose datasets ``commands build --domain shifted`` records. Everything here names
that domain as simulated.

* :func:`finetune` is one point: the shipped (simulation-trained) masker, fine-tuned on a share of the shifted
  train split (``mode="finetune"``), or the same network trained from scratch on that share alone
  (``mode="scratch"``, the control), or evaluated untouched (share 0, ``mode="zero-shot"``); then tested on the
  shifted test split of each task. A fine-tune keeps the checkpoint's vocabulary, so each word keeps its row
  of the embedding table; both keep its MiniLM layer and training language (a contextual, mixed-language masker
  goes on reading MiniLM's layer it was trained on, and paraphrases).
* :func:`transfer_runs` is the figure's grid of points, and :func:`run_transfer` runs it two at a time, each
  point's result in a file of its own as soon as it is done, so an interrupted sweep resumes where it stopped.
* :func:`transfer_cells` averages the seeds of each point: mean and standard deviation.
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from lgm_lite.provenance import display_path, git_commit
from lgm_lite.world.domain import LABEL as DOMAIN_LABEL

FRACTIONS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
"""Figure 3's shares of the shifted train split (0: zero-shot)."""
SEEDS = (0, 1, 2)
MODES = ("finetune", "scratch", "zero-shot")
FINETUNE_STEPS = 300
"""Steps per point: the same for a fine-tune and its from-scratch control (the same compute)."""
FINETUNE_WARMUP = 100
"""Noam warm-up steps of a fine-tune (the pre-training used 400 over 1,500 steps)."""
FINETUNE_MINUTES = 5.0
"""The issue's bar per fine-tune; a run that hits it is marked ``capped``."""
NOAM_FACTOR = 0.6
"""The Noam rate's scale for a point: the pre-training's (:class:`~lgm_lite.masker.train.MaskerConfig`)."""
RECIPE = {"warmup": FINETUNE_WARMUP, "noam_factor": NOAM_FACTOR, "minutes": FINETUNE_MINUTES}
"""What decides a point besides its :class:`Point`: stored with each result, and a stored point is reused only
under the same recipe."""
LEGACY_RECIPE = {"warmup": 100, "noam_factor": 0.6, "minutes": 5.0}
"""The recipe of the points stored before results recorded theirs (commit 916b29b's sweep)."""
SHIFTED_MASKERS = {"transformer": "masker_transformer_shifted.safetensors"}
"""The masker shipped for the shifted (simulated) camera (App. B.4), which ``guide --domain shifted`` uses by
default (``lgm_lite.guide.maskers``) and ``masker finetune --ship`` writes: the guided agent's own Transformer
(``masker_transformer_language``, as in Table 2), fine-tuned for 300 steps on all of the shifted train split
under its mixed language, seed 0, Figure 3's recipe (``masker finetune --fraction 1.0 --ship``; docs/guide.md).
Figure 3 itself starts from Table 1's template-only TFMR; fine-tuned the same way, that one guided the shifted
stacks worse (``data/results/guide_shifted_*_table1_masker.json``). No UNet is shipped for that camera."""


@dataclass(frozen=True)
class Point:
    """One point of the figure: a mode, a share of the train split and a seed."""

    mode: str
    fraction: float
    seed: int
    steps: int = FINETUNE_STEPS

    @property
    def name(self) -> str:
        return f"{self.mode}_{round(self.fraction * 100):g}pct_seed{self.seed}"


def transfer_runs(fractions=FRACTIONS, seeds=SEEDS, steps: int = FINETUNE_STEPS) -> list[Point]:
    """The figure's points: zero-shot once (it trains nothing, so seeds cannot differ), and for every share
    above 0 and every seed a fine-tune and its from-scratch control."""
    points = [Point("zero-shot", 0.0, 0, 0)] if 0.0 in fractions else []
    for fraction in (f for f in fractions if f > 0):
        for seed in seeds:
            points += [Point("finetune", fraction, seed, steps), Point("scratch", fraction, seed, steps)]
    return points


def _check_point(point: Point) -> None:
    if point.mode not in MODES:
        raise ValueError(f"transfer mode {point.mode!r} is unknown; expected one of {', '.join(MODES)}")
    if not 0.0 <= point.fraction <= 1.0:
        raise ValueError(f"share {point.fraction!r} is out of range; expected 0 to 1")
    if (point.fraction == 0.0) != (point.mode == "zero-shot"):
        raise ValueError(f"share {point.fraction:g} with mode {point.mode}; expected share 0 exactly for zero-shot")


def finetune(checkpoint: str | Path, folders: dict[str, Path], point: Point, out: str | Path,
             threads: int = 1, progress: bool = False) -> dict:  # fmt: skip
    """Run one :class:`Point` from ``checkpoint`` on the dataset ``folders`` (task to folder); returns its result:
    the test block accuracy and IES per task, what it trained on, its time, and the checkpoint's own
    simulation-domain test figures (its card's ``test``) for comparison."""
    import torch

    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.embeddings import MINILM_LAYERS
    from lgm_lite.masker.model import load_masker, read_masker_card
    from lgm_lite.masker.train import MaskerConfig, evaluate_masker, train_masker

    _check_point(point)
    card = read_masker_card(checkpoint)
    torch.set_num_threads(threads)
    start = time.perf_counter()
    summary: dict = {"steps": 0, "wall_seconds": 0.0}
    if point.mode == "zero-shot":
        masker, _ = load_masker(checkpoint)
    else:
        config = MaskerConfig(model=card["model"], embed=card["embed"], config=card["config"], seed=point.seed,
                              threads=threads, max_steps=point.steps, epochs=10**6, minutes=FINETUNE_MINUTES,
                              warmup=FINETUNE_WARMUP, noam_factor=NOAM_FACTOR, train_fraction=point.fraction,
                              dropout=card["shape"].get("dropout"), language=card.get("language", "template"),
                              minilm_layer=card.get("minilm_layer", MINILM_LAYERS),
                              init=None if point.mode == "scratch" else str(checkpoint))  # fmt: skip
        vocabulary = card.get("vocabulary") if point.mode == "finetune" else None
        summary = train_masker([folders[t] for t in folders], out, config, progress=progress, vocabulary=vocabulary)
        masker, _ = load_masker(out)
    tests, pairs, domains = {}, {}, {}
    for task, folder in folders.items():
        test = load_split(folder, "test", augment=False)
        metrics = evaluate_masker(masker, test)
        tests[task] = {k: metrics[k] for k in ("block_accuracy", "ies", "ies_ci95", "examples")}
        train = load_split(folder, "train", augment=False)
        pairs[task] = 0 if point.fraction == 0 else train.subset(point.fraction, point.seed).base_size
        domains[task] = test.meta.get("domain", "sim")
    steps = summary["steps"]
    return {"name": point.name, **asdict(point), "model": card["model"], "test": tests, "train_pairs": pairs,
            "domain": sorted(set(domains.values())), "steps_run": steps,
            "capped": bool(point.steps and steps < point.steps and point.mode != "zero-shot"),
            "train_seconds": round(summary["wall_seconds"], 1), "seconds": round(time.perf_counter() - start, 1),
            "pretrained": display_path(checkpoint), "pretrained_sim_test": card.get("test"), "recipe": RECIPE,
            "git_commit": git_commit()}  # fmt: skip


def point_checkpoint(run_dir: str | Path, point: Point) -> Path:
    """Where a sweep keeps ``point``'s trained masker (``.safetensors`` and its ``.json`` card): beside, not under,
    the result file ``RUNDIR/{name}.json``, which would otherwise overwrite the card."""
    return Path(run_dir) / "checkpoints" / point.name


def _run_one(args: tuple) -> dict:
    checkpoint, folders, point, run_dir = args
    out = point_checkpoint(run_dir, point)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = finetune(checkpoint, folders, point, out)
    atomic = Path(run_dir) / f"{point.name}.json"
    tmp = atomic.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=1) + "\n")
    tmp.replace(atomic)  # a finished point is one whole file: an interrupted sweep never reads half of one
    return result


def finished(run_dir: Path, point: Point, checkpoint: str | Path) -> dict | None:
    """The stored result of ``point`` in ``run_dir`` when it is there, whole and made from the same checkpoint and
    settings; else None (to be run)."""
    path = Path(run_dir) / f"{point.name}.json"
    if not path.is_file():
        return None
    try:
        result = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    same = {k: result.get(k) for k in ("mode", "fraction", "seed", "steps")} == asdict(point)
    stored = result.get("pretrained")  # written as given in earlier runs, relative to the repository now
    same = same and isinstance(stored, str) and display_path(stored) == display_path(checkpoint)
    same = same and result.get("recipe", LEGACY_RECIPE) == RECIPE
    return result if same and not result.get("capped") else None


def run_transfer(checkpoint: str | Path, folders: dict[str, Path], points: list[Point], run_dir: str | Path,
                 jobs: int = 2) -> tuple[list[dict], int]:  # fmt: skip
    """Every point not already finished in ``run_dir``, ``jobs`` at a time (one thread each); returns all the
    results in the order of ``points`` and how many were reused."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    done = {p.name: finished(run_dir, p, checkpoint) for p in points}
    todo = [p for p in points if done[p.name] is None]
    print(f"transfer: {len(points) - len(todo)} of {len(points)} points already done in {run_dir}", file=sys.stderr)
    work = [(str(checkpoint), folders, p, str(run_dir)) for p in todo]
    if jobs <= 1:
        fresh = map(_run_one, work)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"))
        fresh = pool.map(_run_one, work)
    try:
        for i, result in enumerate(fresh):
            done[result["name"]] = result
            scores = ", ".join(f"{t} {m['block_accuracy']:.3f} / IES {m['ies']:.2f}" for t, m in result["test"].items())
            print(f"[{i + 1}/{len(todo)}] {result['name']}: {scores} ({result['seconds']:.0f} s)", file=sys.stderr,
                  flush=True)  # fmt: skip
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return [done[p.name] for p in points], len(points) - len(todo)


def transfer_cells(results: list[dict]) -> list[dict]:
    """Per mode, share and test task: mean and standard deviation over seeds of block accuracy and IES."""
    cells = []
    for mode in MODES:
        for fraction in sorted({r["fraction"] for r in results if r["mode"] == mode}):
            rs = [r for r in results if r["mode"] == mode and r["fraction"] == fraction]
            for task in sorted(rs[0]["test"]):
                acc = [r["test"][task]["block_accuracy"] for r in rs]
                ies = [r["test"][task]["ies"] for r in rs]
                cells.append({"mode": mode, "fraction": fraction, "test": task, "seeds": [r["seed"] for r in rs],
                              "train_pairs": rs[0]["train_pairs"][task], "block_accuracy": float(np.mean(acc)),
                              "block_accuracy_std": float(np.std(acc)), "ies": float(np.mean(ies)),
                              "ies_std": float(np.std(ies)), "ies_per_seed": ies,
                              "block_accuracy_per_seed": acc})  # fmt: skip
    return cells


def transfer_bar(cells: list[dict], sim_test: dict, fraction: float = 0.3, within: float = 0.2,
                 twin_test: dict | None = None) -> dict:  # fmt: skip
    """The issue's bar: at ``fraction``, the fine-tuned test IES within ``within`` of the same model's simulation
    IES on clean images, per task. Two readings of "clean images" are kept side by side:

    * ``sim_ies``: the checkpoint card's ``test``, its own simulation test split (other scenes, recorded by the
      simulation policy);
    * ``twin_ies`` (when ``twin_test`` is given): the same shifted test scenes rebuilt from their poses and seen
      by the training renderer (:func:`clean_twin`), so that only the camera differs.
    """
    out = {}
    for cell in cells:
        if cell["mode"] == "finetune" and cell["fraction"] == fraction and cell["test"] in (sim_test or {}):
            sim = sim_test[cell["test"]]["ies"]
            entry = {"shifted_ies": cell["ies"], "sim_ies": sim, "gap": cell["ies"] - sim,
                     "met": cell["ies"] - sim <= within}  # fmt: skip
            if twin_test and cell["test"] in twin_test:
                twin = twin_test[cell["test"]]["ies"]
                entry |= {"twin_ies": twin, "twin_gap": cell["ies"] - twin, "twin_met": cell["ies"] - twin <= within}
            out[cell["test"]] = entry
    return out


def clean_twin(folder: str | Path, split: str = "test", progress: bool = False):
    """The base examples of ``split`` in ``folder`` (a shifted build) seen by the training renderer instead:
    each scene rebuilt from its recorded block poses (:meth:`~lgm_lite.world.state.StateMixin.restore`) and
    observed by the simulation camera, its colour, heights and block ids replaced, its command and labels kept.

    The paired control of Figure 3's bar: the same scenes, only the camera differs, so a gap between a model's IES
    on the split and on its twin is the camera's alone, not the scenes' (the shifted builds are recorded by the
    fine-tuned policy, whose rows differ from the simulation policy's)."""
    from tqdm import tqdm

    from lgm_lite.commands.dataset import CommandDataset, load_split
    from lgm_lite.world.scene import BlockWorld

    dataset = load_split(folder, split, augment=False)
    ex = {k: v.copy() for k, v in dataset.examples.items()}
    colors = [[str(c) for c in row] for row in ex["colors"]]
    with BlockWorld(seed=0, colors=colors[0]) as world:
        for row in tqdm(range(dataset.base_size), desc=f"clean twin of {Path(folder).name} {split}", unit="scene",
                        disable=not progress, file=sys.stderr):  # fmt: skip
            poses = [[list(pose[:3]), list(pose[3:])] for pose in ex["poses"][row]]
            world.restore({"seed": int(ex["scene_seed"][row]), "colors": colors[row], "poses": poses, "held": None})
            obs = world.observe()
            ex["color"][row], ex["depth"][row], ex["ids"][row] = obs.color, obs.depth, obs.ids
    meta = {**dataset.meta, "domain": "sim", "twin_of": dataset.meta.get("domain", "sim")}
    return CommandDataset(ex, meta, augment=False)


def twin_scores(checkpoint: str | Path, folders: dict[str, Path], progress: bool = False) -> dict:
    """``checkpoint``'s test block accuracy and IES on the clean twin (:func:`clean_twin`) of each task's test
    split: the simulation model on clean images of the very scenes of the shifted test split."""
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.train import evaluate_masker

    masker, _ = load_masker(checkpoint)
    out = {}
    for task, folder in folders.items():
        metrics = evaluate_masker(masker, clean_twin(folder, progress=progress))
        out[task] = {k: metrics[k] for k in ("block_accuracy", "ies", "ies_ci95", "examples")}
    return out


LABEL = DOMAIN_LABEL
"""The domain these results are on, as every file and plot names it."""
