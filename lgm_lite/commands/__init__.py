"""Template commands and the mask dataset (paper §4.1, §4.3): the data the masker of §3 learns from.

Successful grasp-and-place pairs are recorded from agent trajectories in the
simulated world, annotated with a template command ("stack the red block on
the blue block", "move the red block next to the blue block") and given
reference masks ``M^grasp``, ``M^place`` and state maps ``S^grasp``, ``S^place``
(Eq. (1)-(2)) from the simulator's state. The stage's modules:

* :mod:`~lgm_lite.commands.templates`: the templates, parsing, vocabulary;
* :mod:`~lgm_lite.commands.recording`: pairs from SPOT-Q or the exploring oracle;
* :mod:`~lgm_lite.commands.targets`: masks and state maps from block poses;
* :mod:`~lgm_lite.commands.directions` and :mod:`~lgm_lite.commands.augment`: the four flips, direction words, noise;
* :mod:`~lgm_lite.commands.splits`: 80/10/10 splits, compositional folds, random controls;
* :mod:`~lgm_lite.commands.storage` and :mod:`~lgm_lite.commands.dataset`: deterministic files, the torch Dataset;
* :mod:`~lgm_lite.commands.labels`: the label check against the simulator's state;
* :mod:`~lgm_lite.commands.build`: ``build_dataset``, ``ensure_dataset``, ``dataset_stats``;
* :mod:`~lgm_lite.commands.cli` (``python -m lgm_lite commands build|stats``) and
  :mod:`~lgm_lite.commands.plots` (notebook 03's figures).

Importing this package imports neither PyBullet's world nor torch until they are used.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "TEMPLATES": "templates",
    "TASKS": "templates",
    "make_command": "templates",
    "parse_command": "templates",
    "FLIPS": "directions",
    "VARIANTS": "directions",
    "flip_direction_words": "directions",
    "ExplorationNoise": "recording",
    "Pair": "recording",
    "record_pairs": "recording",
    "DatasetError": "storage",
    "CommandDataset": "dataset",
    "load_split": "dataset",
    "split_names": "dataset",
    "check_labels": "labels",
    "PAPER_PAIRS": "build",
    "build_dataset": "build",
    "dataset_stats": "build",
    "ensure_dataset": "build",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(f"lgm_lite.commands.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'lgm_lite.commands' has no attribute {name!r}")
