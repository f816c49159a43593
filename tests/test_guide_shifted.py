"""App. B.4: guided trials and the demo through the shifted (simulated) camera, with the checkpoints shipped for it."""

from __future__ import annotations

import json

import pytest

from lgm_lite.guide.agent import shipped_spotq
from lgm_lite.guide.maskers import shipped_masker
from lgm_lite.masker.model import MaskerError
from lgm_lite.world.domain import LABEL, domain_label
from tests.cli_helpers import run_main


def test_the_domain_picks_the_shipped_checkpoints():
    assert shipped_spotq("rows").name == "spotq_row.safetensors"
    assert shipped_spotq("rows", "shifted").name == "spotq_row_shifted.safetensors"
    assert shipped_spotq("stacks", "shifted").name == "spotq_stack_shifted.safetensors"
    assert shipped_masker("transformer").name == "masker_transformer_language.safetensors"
    assert shipped_masker("transformer", "shifted").name == "masker_transformer_shifted.safetensors"
    for task in ("rows", "stacks"):
        assert shipped_spotq(task, "shifted").is_file()
    assert shipped_masker("transformer", "shifted").is_file()


def test_a_model_with_no_shifted_checkpoint_is_refused_in_one_line():
    with pytest.raises(MaskerError, match=r"no unet masker is shipped for the shifted domain.*--masker PATH"):
        shipped_masker("unet", "shifted")


def test_guide_shifted_unet_without_a_masker_exits_2_naming_what_there_is(capsys):
    code, _, err = run_main(["guide", "--task", "rows", "--model", "unet", "--domain", "shifted", "--trials", "1",
                             "--no-progress"], capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "no unet masker is shipped for the shifted domain" in err[0], err


def test_results_name_the_shifted_camera_as_simulated():
    assert domain_label("sim") == domain_label(None) == "sim"
    assert domain_label("shifted") == LABEL and "simulated" in LABEL


def test_guide_trials_in_the_shifted_domain_record_it_and_its_checkpoints(tmp_path, capsys):
    results = tmp_path / "t.json"
    code, out, _ = run_main(["guide", "trials", "--task", "stacks", "--model", "transformer", "--domain", "shifted",
                             "--trials", "1", "--seed", "1001", "--json", "--no-progress", "--results", str(results)],
                            capsys)  # fmt: skip
    assert code == 0
    metrics = json.loads(out.strip().splitlines()[-1])
    assert metrics["domain"] == LABEL and metrics["trials"] == 1
    record = json.loads(results.read_text())["metrics"]
    assert record["checkpoints"] == {"spotq": "data/checkpoints/spotq_stack_shifted.safetensors",
                                     "masker": "data/checkpoints/masker_transformer_shifted.safetensors"}  # fmt: skip


def test_the_demo_builds_in_the_shifted_domain_and_writes_its_record(tmp_path, capsys):
    out_dir, results = tmp_path / "lgm_out", tmp_path / "demo.json"
    code, out, _ = run_main(["demo", "--order", "green,yellow", "--model", "reference", "--domain", "shifted",
                             "--seed", "7", "--out", str(out_dir), "--json", "--results", str(results)],
                            capsys)  # fmt: skip
    assert code == 0, out
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["domain"] == LABEL and summary["goal"] == ["green", "yellow"]
    assert (out_dir / "replay.html").is_file() and (out_dir / "final.png").is_file()
    record = json.loads(results.read_text())
    assert record["metrics"]["domain"] == LABEL and record["seed"] == 7


def test_the_b4_table_reads_the_results_files_and_judges_each_bar(tmp_path):
    from lgm_lite.viz.domains import guided_transfer_markdown

    def record(success: float, causes: dict) -> str:
        metrics = {"task_success": success, "trials": 100, "mean_actions": 7.0, "failure_causes": causes}
        return json.dumps({"metrics": metrics, "git_commit": "abcdef1234567"})

    (tmp_path / "guide_shifted_stacks_transformer.json").write_text(record(0.81, {"toppled": 19, "timeout": 0}))
    (tmp_path / "guide_shifted_rows_transformer.json").write_text(record(0.84, {"timeout": 16}))
    table = guided_transfer_markdown(tmp_path)
    stacks, rows = (next(line for line in table.splitlines() if line.startswith(f"| {t} | TFMR, shifted"))
                    for t in ("stacks", "rows"))  # fmt: skip
    assert "0.81 (100 trials" in stacks and "≥ 0.80: met" in stacks and "toppled 19" in stacks
    assert "timeout 0" not in stacks and "| stacks | TFMR, simulation camera (Table 2) | not run |" in table
    assert "≥ 0.85: not met" in rows and "timeout 16" in rows and "superseded" not in table
    assert "demo" not in table
    demo = {"success": False, "failure": "toppled", "goal": ["green", "yellow"], "seed": 7, "actions": 9,
            "final_stack": ["green"]}  # fmt: skip
    (tmp_path / "demo_shifted.json").write_text(json.dumps({"metrics": demo, "git_commit": "1234567abcdef"}))
    assert "not built (toppled) in 9 actions" in guided_transfer_markdown(tmp_path)
