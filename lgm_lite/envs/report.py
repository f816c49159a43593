"""The environments' tables: ``envs check``'s match (docs/envs.md) and a few episodes beside Table 2 (notebook 05).

Every figure is read from a results file written by committed code: ``data/results/envs_match.json``
(``python -m lgm_lite envs check ...``) and Table 2's ``data/results/table2_{task}_transformer.json``
(``python -m lgm_lite guide --task T --model transformer --trials 100 --seed 0 ...``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from lgm_lite.provenance import RESULTS_DIR

MATCH_FILE = "envs_match"
"""``data/results/envs_match.json``."""


def _read(results_dir: Path, name: str) -> dict | None:
    path = Path(results_dir) / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def envs_match_markdown(results_dir: Path = RESULTS_DIR) -> str:
    """``envs check``'s figures per task: trials matched, both paths' success, ``check_env``, and the record."""
    record = _read(results_dir, MATCH_FILE)
    if record is None:
        return f"(not yet run: `python -m lgm_lite envs check --trials 10 --json --results {MATCH_FILE}.json`)"
    m = record["metrics"]
    lines = ["| task | trials matched | same actions | task success, guide | task success, env API | mean return (env) "
             "| check_env |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for task, t in m["tasks"].items():
        check = m.get("check_env", {}).get(task)
        shown = "-" if check is None else ("passed" if check["passed"] else "failed")
        lines.append(f"| {task} | {t['matched']}/{t['trials']} | {t['same_actions']}/{t['trials']} | "
                     f"{t['guide_success']:.0%} | {t['env_success']:.0%} | {t['env_mean_return']:.1f} | {shown} |")
    seeds = f"{m['seed']}-{m['seed'] + m['trials'] - 1}"
    lines += ["", f"Scene seeds {seeds}, model {m['model']}, {m['language']} commands; `{record['command']}`, commit "
              f"`{record['git_commit'][:12]}`, {record['machine']} (`data/results/{MATCH_FILE}.json`)."]  # fmt: skip
    return "\n".join(lines)


def table2_beside(task: str, played: Sequence[dict], results_dir: Path = RESULTS_DIR,
                  model: str = "transformer") -> str:  # fmt: skip
    """Episodes through the environment (:func:`lgm_lite.envs.match.env_trial`'s records) beside Table 2's trials
    of the same scene seeds (``table2_{task}_{model}.json``'s per-trial records)."""
    record = _read(results_dir, f"table2_{task}_{model}")
    shipped = {} if record is None else {t["seed"]: t for t in record["metrics"]["per_trial"]}
    lines = ["| scene seed | env: success | env: actions | env: return | Table 2: success | Table 2: actions |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for e in played:
        t = shipped.get(e["seed"])
        ours = f"| {e['seed']} | {e['success']} | {e['actions']} | {e['return']:.0f} |"
        lines.append(ours + (" - | - |" if t is None else f" {t['success']} | {t['actions']} |"))
    wins = sum(e["success"] for e in played)
    same = [shipped[e["seed"]]["success"] for e in played if e["seed"] in shipped]
    lines += ["", f"{task}: {wins}/{len(played)} built through the environment; Table 2's trials of these seeds: "
              + (f"{sum(same)}/{len(same)}" if same else "not in the results file")
              + (f" (all 100 seeds: {record['metrics']['task_success']:.0%}; commit `{record['git_commit'][:12]}`)."
                 if record else ".")]  # fmt: skip
    return "\n".join(lines)
