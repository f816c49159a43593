"""Building the template-command dataset of §4.1 and §4.3 into a folder, and describing one.

``build_dataset`` records the pairs (:mod:`~lgm_lite.commands.recording`),
splits them (:mod:`~lgm_lite.commands.splits`) and writes one file per split
(:mod:`~lgm_lite.commands.storage`):

* ``train.npz``, ``dev.npz``, ``test.npz``: the base examples (Table 1's data);
* ``unseen{k}_{train,dev,test}.npz`` and ``random{k}_{train,dev,test}.npz`` for
  ``k = 0..3``: the compositional folds and their random controls (Table 3),
  as references to the base examples;
* ``build.json``: the results record of the build (wall time, git commit, machine,
  the label check, every file's SHA-256). It is the one file that differs between
  two builds of one seed; the split files are byte-identical.

At the paper's sizes (460 row pairs, 748 stack pairs), the augmented train
split has 5520 and 8970 samples, and dev/test 46/46 and 74/76.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from lgm_lite.commands.augment import FLIPS, NOISE_COPIES, NOISE_SIGMA
from lgm_lite.commands.dataset import augmentation_of, load_split, split_names, split_path
from lgm_lite.commands.labels import check_labels
from lgm_lite.commands.recording import check_row_start, record_pairs, resolve_source
from lgm_lite.commands.splits import MAIN_SPLITS, compositional_folds, fold_split_name, main_splits
from lgm_lite.commands.storage import SCHEMA_VERSION, concatenate, pairs_to_arrays, read_split, take, write_split
from lgm_lite.commands.targets import PLACE_SQUARE, STATE_CLASS_NAMES
from lgm_lite.commands.templates import TEMPLATES, check_task, pair_key, vocabulary
from lgm_lite.provenance import atomic_write_text, cache_dir, results_record, usable_cores
from lgm_lite.world.domain import DOMAINS
from lgm_lite.world.domain import LABEL as DOMAIN_LABEL

PAPER_PAIRS: dict[str, int] = {"rows": 460, "stacks": 748}
"""Base pairs per task, from the paper's split sizes (§4.1): 5520/46/46 and 8970/74/76."""
SHIFTED_PAIRS = 748
"""Base pairs of a shifted-camera build: the real logs' 1,496 actions per task are 748 grasp-and-place pairs (§5.1)."""
MANIFEST = "build.json"
QUICK_PAIRS: dict[str, int] = {"rows": 24, "stacks": 24}
"""Base pairs at the quick run level (tests, CI)."""


class BuildError(ValueError):
    """A build that cannot start: a non-empty output folder without ``force``, or a bad argument."""


def default_dataset_dir(task: str, seed: int = 0, source: str | None = None, pairs: int | None = None,
                        domain: str = "sim") -> Path:  # fmt: skip
    """The cache folder for one build, e.g. ``~/.cache/lgm_lite/commands/stacks_oracle_seed0_748`` (with
    ``_shifted`` after it for the shifted camera's)."""
    source = resolve_source(task, source)
    suffix = "" if domain == "sim" else f"_{domain}"
    return cache_dir() / "commands" / f"{task}_{source}_seed{seed}_{pairs or default_pairs(task, domain)}{suffix}"


def default_pairs(task: str, domain: str = "sim") -> int:
    """The pairs a build records by default: the paper's simulated dataset's (460 rows, 748 stacks), or for the
    shifted camera the real logs' 1,496 actions, 748 grasp-and-place pairs, for either task (§5.1)."""
    return PAPER_PAIRS[task] if domain == "sim" else SHIFTED_PAIRS


def build_command(task: str, seed: int, source: str, pairs: int, row_start: str = "policy",
                  domain: str = "sim") -> str:  # fmt: skip
    """The command that regenerates a dataset's split files (the output folder does not change them)."""
    command = f"python -m lgm_lite commands build --task {task} --out DIR --seed {seed} --source {source}"
    command += "" if pairs == default_pairs(task, domain) else f" --pairs {pairs}"
    command += "" if domain == "sim" else f" --domain {domain}"
    return command + ("" if row_start == "policy" else f" --row-start {row_start}")


def _check_out(out: Path, force: bool) -> None:
    """The output folder, before any episode is recorded: one that can be made, new or empty (or ``force``)."""
    from lgm_lite.run_folders import RunFolderError, check_output_path

    try:
        check_output_path(out, "output", folder=True)  # empty, a NUL, a path under a regular file
    except RunFolderError as exc:
        raise BuildError(str(exc)) from None
    if out.exists() and not out.is_dir():
        raise BuildError(f"output {out} is a file; expected a folder (new or empty)")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise BuildError(f"output folder {out} is not empty; expected a new or empty folder, or pass --force")


def _augmentation(split: str) -> dict:
    if split == "train":
        return {"flips": list(FLIPS), "noise_copies": NOISE_COPIES, "noise_sigma": NOISE_SIGMA}
    if split.endswith("_train"):
        return {"flips": list(FLIPS), "noise_copies": 0, "noise_sigma": NOISE_SIGMA}
    return {"flips": [], "noise_copies": 0, "noise_sigma": NOISE_SIGMA}


def build_dataset(
    task: str,
    out: str | Path,
    seed: int = 0,
    source: str | None = None,
    pairs: int | None = None,
    force: bool = False,
    progress: bool = True,
    row_start: str = "policy",
    jobs: int = 1,
    domain: str = "sim",
) -> dict:
    """Record, split and write the dataset for ``task`` into ``out``; returns the build's summary.

    ``row_start``: see :mod:`lgm_lite.commands.row_start` (rows recorded from SPOT-Q only). ``jobs``: the
    processes that record episodes (:func:`~lgm_lite.commands.recording.record_pairs`); the files are the
    same for any count. ``domain="shifted"`` records through the shifted (simulated) camera of
    :mod:`lgm_lite.world.domain`, with SPOT-Q's fine-tune on it when shipped, 748 pairs by default.
    """
    check_task(task)
    if domain not in DOMAINS:
        raise BuildError(f"domain {domain!r} is unknown; expected one of {', '.join(DOMAINS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BuildError(f"seed={seed!r}; expected a non-negative integer")
    pairs = default_pairs(task, domain) if pairs is None else int(pairs)
    if pairs < 1:
        raise BuildError(f"pairs={pairs}; expected at least 1")
    out = Path(out)
    _check_out(out, force)
    source = resolve_source(task, source)
    check_row_start(task, source, row_start)
    start = time.perf_counter()
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise BuildError(f"jobs={jobs!r}; expected a positive number of processes")
    recorded, description = record_pairs(task, pairs, seed, source, progress=progress, row_start=row_start,
                                         jobs=int(jobs), domain=domain)  # fmt: skip
    arrays = pairs_to_arrays(recorded, range(pairs))
    del recorded  # the arrays hold everything now; keep one copy of the images in memory
    base = {
        "task": task,
        "seed": int(seed),
        "command": build_command(task, seed, source, pairs, row_start, domain),
        "domain": "sim" if domain == "sim" else DOMAIN_LABEL,
        "source": description,
        "pairs_total": pairs,
        "template": TEMPLATES[task],
        "state_classes": list(STATE_CLASS_NAMES),
        "depth_range_m": 0.5,
        "place_square_px": PLACE_SQUARE,
        "schema_version": SCHEMA_VERSION,
    }
    out.mkdir(parents=True, exist_ok=True)
    for stale in split_names(out):  # a forced rebuild leaves no split of an older build behind
        split_path(out, stale).unlink()
    written = _write_splits(out, arrays, base, seed)
    del arrays
    summary = dataset_stats(out)
    manifest = results_record(summary, seed, time.perf_counter() - start)
    manifest["files"] = {name: hashlib.sha256(split_path(out, name).read_bytes()).hexdigest() for name in written}
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    summary["wall_seconds"] = manifest["wall_seconds"]
    summary["out"] = str(out)
    return summary


def _write_splits(out: Path, arrays: dict, base: dict, seed: int) -> list[str]:
    """Write the main splits and every fold's splits; returns the split names written."""
    main = main_splits(len(arrays["uid"]), seed)
    sizes = {name: len(uids) for name, uids in main.items()}
    for name, uids in main.items():
        meta = {**base, "kind": "examples", "split": name, "split_sizes": sizes, "augmentation": _augmentation(name)}
        write_split(split_path(out, name), take(arrays, uids), meta)
    keys = [pair_key(*_colors_of(arrays, u)) for u in range(len(arrays["uid"]))]
    written = list(MAIN_SPLITS)
    for fold in compositional_folds(keys, seed):
        for design, parts in (("unseen", fold.unseen), ("random", fold.random)):
            for part, uids in parts.items():
                name = fold_split_name(design, fold.index, part)
                meta = {
                    **base,
                    "kind": "reference",
                    "split": name,
                    "examples_from": list(MAIN_SPLITS),
                    "design": design,
                    "fold": fold.index,
                    "heldout_colors": fold.heldout_colors,
                    "heldout_pairs": fold.heldout_pairs,
                    "heldout_fraction": round(fold.heldout_fraction, 4),
                    "augmentation": _augmentation(name),
                }
                write_split(split_path(out, name), {"uid": uids.astype(np.int32)}, meta)
                written.append(name)
    return written


def _colors_of(arrays: dict, row: int) -> tuple[str, str]:
    colors = arrays["colors"][row]
    return str(colors[int(arrays["grasped"][row])]), str(colors[int(arrays["target"][row])])


def ensure_dataset(
    task: str, seed: int = 0, pairs: int | None = None, source: str | None = None, progress: bool = True,
    jobs: int | None = None, domain: str = "sim",
) -> Path:
    """The cached dataset folder for these arguments, built first if it is not there yet.

    A first build records with ``jobs`` processes, by default one per usable core
    (:func:`~lgm_lite.provenance.usable_cores`: this process waits on them, so its own load does not count);
    the files do not depend on it. ``domain="shifted"``: the shifted (simulated) camera's build, cached apart.
    """
    out = default_dataset_dir(task, seed, source, pairs, domain)
    if not (out / MANIFEST).is_file() or not all(split_path(out, s).is_file() for s in MAIN_SPLITS):
        jobs = usable_cores() if jobs is None else jobs
        build_dataset(task, out, seed, source, pairs, force=True, progress=progress, jobs=jobs, domain=domain)
    return out


# -- describing a built dataset -------------------------------------------------------------
def _pair_histograms(examples: dict) -> tuple[Counter, Counter]:
    ordered: Counter = Counter()
    unordered: Counter = Counter()
    for row in range(len(examples["uid"])):
        a, b = _colors_of(examples, row)
        ordered[f"{a}>{b}"] += 1
        unordered[pair_key(a, b)] += 1
    return ordered, unordered


def dataset_stats(directory: str | Path, check: bool = True) -> dict:
    """Counts per split (base and augmented), colour-pair histograms, vocabulary, folds and the label check."""
    directory = Path(directory)
    if not directory.is_dir():
        raise BuildError(f"dataset folder {directory} does not exist; expected the folder of a `commands build`")
    names = split_names(directory)
    if not names:
        raise BuildError(f"{directory} holds no split files; expected the folder of a `commands build`")
    splits, folds, commands = {}, {}, []
    main_sets = {}
    for name in names:
        if name in MAIN_SPLITS:
            dataset = load_split(directory, name)
            main_sets[name] = dataset
            commands += [str(c) for c in dataset.examples["command"]]
            splits[name] = {"base": dataset.base_size, "augmented": len(dataset)}
            continue
        arrays, meta = read_split(split_path(directory, name))
        variants, copies = augmentation_of(meta)
        splits[name] = {"base": len(arrays["uid"]), "augmented": len(arrays["uid"]) * len(variants) * copies}
        keep = ("heldout_colors", "heldout_pairs", "heldout_fraction")
        folds.setdefault(meta["fold"], {k: meta[k] for k in keep})
    meta = next(iter(main_sets.values())).meta if main_sets else read_split(split_path(directory, names[0]))[1]
    stats: dict = {
        "task": meta["task"],
        "seed": meta["seed"],
        "source": meta["source"]["source"],
        "domain": meta.get("domain", "sim"),
        "command": meta["command"],
        "pairs_total": meta["pairs_total"],
        "splits": splits,
    }
    if main_sets:
        every = concatenate([d.examples for d in main_sets.values()])
        ordered, unordered = _pair_histograms(every)
        stats["colour_pairs"] = dict(sorted(unordered.items()))
        stats["colour_pairs_ordered"] = dict(sorted(ordered.items()))
        stats["vocabulary"] = vocabulary(commands)
    stats["folds"] = {str(k): v for k, v in sorted(folds.items())}
    if check and main_sets:
        stats["label_check"] = _label_check(main_sets)
    return stats


def _label_check(main_sets: dict) -> dict:
    """:func:`check_labels` over train (five flips), dev and test, pooled."""
    totals = {"samples_checked": 0, "passed": 0, "grasp": 0, "place": 0, "poses": 0, "base": 0}
    failures: list[dict] = []
    for name, dataset in main_sets.items():
        flips = ("identity", *FLIPS) if name == "train" else ("identity",)
        result = check_labels(dataset, flips)
        n = result["samples_checked"]
        totals["samples_checked"] += n
        totals["passed"] += round(result["label_accuracy"] * n)
        totals["grasp"] += round(result["grasp_label_accuracy"] * n)
        totals["place"] += round(result["place_label_accuracy"] * n)
        totals["poses"] += round(result["pose_check_accuracy"] * dataset.base_size)
        totals["base"] += dataset.base_size
        failures += [{"split": name, **f} for f in result["failures"]]
    n = max(totals["samples_checked"], 1)
    return {
        "samples_checked": totals["samples_checked"],
        "label_accuracy": totals["passed"] / n,
        "grasp_label_accuracy": totals["grasp"] / n,
        "place_label_accuracy": totals["place"] / n,
        "pose_check_accuracy": totals["poses"] / max(totals["base"], 1),
        "failures": failures[:10],
    }
