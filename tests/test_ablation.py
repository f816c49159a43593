"""lgm_lite.guide.ablation on small fake results files: rows, changes, paired scene counts, missing files."""

from __future__ import annotations

import json

import pytest

from lgm_lite.guide import ablation


def write(folder, name: str, wins: list[bool], without: list[str], causes: dict[str, int] | None = None) -> None:
    trials = [{"seed": i, "success": w} for i, w in enumerate(wins)]
    metrics = {"trials": len(wins), "task_success": sum(wins) / len(wins), "color_success": 1.0,
               "mean_actions": 6.0, "failure_causes": causes or {}, "without": without,
               "per_trial": trials}  # fmt: skip
    record = {"metrics": metrics, "command": "fake", "seed": 0, "git_commit": "0" * 40, "wall_seconds": 1.0,
              "machine": "test", "created": "2026-01-01T00:00:00+00:00"}  # fmt: skip
    (folder / name).write_text(json.dumps(record))


@pytest.fixture
def results(tmp_path):
    write(tmp_path, "table2_stacks_transformer.json", [True, True, True, False], [], {"toppled": 1})
    write(tmp_path, "ablation_stacks_transformer_without_inner-face.json", [True, False, False, True],
          ["inner-face"], {"toppled": 2})  # fmt: skip
    return tmp_path


def test_rows_change_and_paired_counts(results):
    rows, missing = ablation.ablation_rows(results, models=("transformer",), tasks=("stacks",))
    assert [r.rule for r in rows] == ["none", "inner-face"]
    base, off = rows
    assert base.change is None and base.main_failure == "toppled 1"
    assert off.task_success == 0.5 and off.change == pytest.approx(-0.25)
    assert (off.lost, off.gained) == (2, 1)
    assert off.main_failure == "toppled 2"
    assert [m["file"].split("/")[-1] for m in missing] == ["ablation_stacks_transformer_without_revisit-memory.json"]
    assert "--without revisit-memory --results data/results/ablation_stacks_transformer_without_revisit-memory.json" \
        in missing[0]["command"]  # fmt: skip


def test_missing_everything_is_listed_not_raised(tmp_path):
    rows, missing = ablation.ablation_rows(tmp_path)
    assert rows == []
    # 2 models x (stacks: baseline + 2 rules, rows: baseline + 3 rules)
    assert len(missing) == 2 * (3 + 4)
    assert "no ablation run" in ablation.ablation_reading(rows).lower()
    assert "Not run yet (14 file(s))" in ablation.ablation_markdown(rows, missing)


def test_a_file_run_without_another_rule_is_refused(tmp_path):
    write(tmp_path, "table2_rows_reference.json", [True], [])
    write(tmp_path, "ablation_rows_reference_without_row-room.json", [True], ["inner-face"])
    with pytest.raises(ValueError, match="without_row-room.json was run without"):
        ablation.ablation_rows(tmp_path, models=("reference",), tasks=("rows",))


def test_markdown_figure_and_reading(results):
    rows, missing = ablation.ablation_rows(results, models=("transformer",), tasks=("stacks",))
    text = ablation.ablation_markdown(rows, missing)
    assert "| TFMR | stacks | inner-face | 4 | 50% | -25 pts | 2 / 1 | toppled 2 |" in text
    reading = ablation.ablation_reading(rows)
    assert "without inner-face 50% (-25 pts" in reading
    fig = ablation.ablation_figure(rows)
    assert len(fig.axes) == 1
    heights = sorted(round(p.get_height()) for p in fig.axes[0].patches)
    assert heights == [50]  # one bar (inner-face off); revisit-memory is "not run", the baseline a line
    assert any(t.get_text() == "not run" for t in fig.axes[0].texts)


def test_ceiling_rows(tmp_path):
    write(tmp_path, "table2_stacks_reference.json", [True, True], [])
    write(tmp_path, "table2_stacks_transformer.json", [True, False], [], {"timeout": 1})
    rows = ablation.ceiling_rows(tmp_path, models=("transformer", "unet"), tasks=("stacks",))
    assert rows[0]["gap"] == pytest.approx(-0.5) and rows[0]["main_failure"] == "timeout 1"
    assert rows[1]["task_success"] is None and rows[1]["gap"] is None
    assert "not run" in ablation.ceiling_markdown(rows)


def test_bad_rule_is_named():
    with pytest.raises(ValueError, match="unknown fusion rule 'memory'"):
        ablation.ablation_path("stacks", "transformer", "memory")
