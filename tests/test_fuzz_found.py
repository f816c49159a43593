"""One test per bug the fuzzing of tests/test_fuzz_cli.py and tests/test_fuzz_inputs.py found (issue 27), so that
each stays fixed whatever the generated inputs of a run happen to be."""

from __future__ import annotations

import gzip
import json

import pytest

from lgm_lite.provenance import REPO_ROOT
from tests.cli_helpers import run_main

CHECKPOINTS = REPO_ROOT / "data" / "checkpoints"


@pytest.mark.parametrize("argv, needle", [
    (["world", "bench", "--results="], "argument --results: '' is empty; expected a value"),
    (["reproduce", "--out", "", "--dry-run"], "argument --out: '' is empty"),
    (["reader", "train", "--out", "x", "--count=--"], "argument --count: '--' is not a value"),
    (["masker", "table1", "--only", "nobody!"], "--only 'nobody!' is not a run of masker table1"),
    (["masker", "efficiency", "--only", "nobody!"], "is not a run of masker efficiency"),
    (["reproduce", "--out", "/etc/passwd/x", "--dry-run"], "--out /etc/passwd/x cannot be made"),  # a dry run too
])  # fmt: skip
def test_values_that_used_to_run_the_verb_with_its_defaults_are_refused(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    before = {p: p.stat().st_mtime_ns for p in (REPO_ROOT / "data" / "results").glob("*.json")}
    code, _, err = run_main(argv, capsys)
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert {p: p.stat().st_mtime_ns for p in (REPO_ROOT / "data" / "results").glob("*.json")} == before


@pytest.mark.parametrize("verb", [
    ["commands", "build", "--task", "rows", "--seed", "0", "--source", "oracle", "--pairs", "2", "--out"],
    ["masker", "train", "--model", "unet", "--train-on", "rows", "--out"],
    ["reader", "train", "--out"],
    ["demo", "--out"],
])  # fmt: skip
def test_an_output_under_a_regular_file_is_refused_before_any_work(capsys, tmp_path, verb):
    (tmp_path / "file.txt").write_text("a file")
    code, _, err = run_main([*verb, str(tmp_path / "file.txt" / "sub"), "--no-progress"], capsys)
    assert code == 2 and len(err) == 1 and "is a file" in err[0], err


def _masker_file(tmp_path, edit) -> object:
    from lgm_lite.checkpoints import encode, read_checkpoint
    from lgm_lite.masker.model import CARD, MaskerError, check_masker_card

    state, card = read_checkpoint(CHECKPOINTS / "masker_unet", "masker", MaskerError, "", CARD, check_masker_card)
    card = json.loads(json.dumps(card))
    edit(card)
    path = tmp_path / "m.safetensors"
    path.write_bytes(encode(state, card))
    return path


def test_a_card_asking_for_a_huge_network_is_refused_by_its_shapes_alone(tmp_path):
    import resource

    from lgm_lite.masker.model import MaskerError, load_masker

    path = _masker_file(tmp_path, lambda c: c["shape"].update(width=4096))  # a 20+ GB UNet, were it built
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(MaskerError, match=r"has shape \(16, 4, 3, 3\); expected \(4096, 4, 3, 3\)"):
        load_masker(path)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 500_000  # KiB: no network was built
    with pytest.raises(MaskerError, match="field 'shape.levels' is 4096; expected an integer from 1 to 32"):
        load_masker(_masker_file(tmp_path, lambda c: c["shape"].update(levels=4096)))


def test_nan_anywhere_in_a_card_is_refused(tmp_path):
    from lgm_lite.masker.model import MaskerError, load_masker

    path = _masker_file(tmp_path, lambda c: c["train_config"].update(minutes=float("nan")))
    with pytest.raises(MaskerError, match=r"field 'train_config.minutes' is nan; expected a finite number"):
        load_masker(path)


def test_a_bisk_value_thousands_of_characters_long_is_shortened(tmp_path):
    from lgm_lite.bisk.loader import BiskError, read_file

    path = tmp_path / "b.json.gz"
    with gzip.open(path, "wt") as fh:
        fh.write(json.dumps({"filename": "f", "side_length": "0" * 5000, "states": [[[0, 0, 0]]],
                             "rotations": [[[0, 0, 0, 1]]], "notes": []}) + "\n")  # fmt: skip
    with pytest.raises(BiskError) as caught:
        read_file(path)
    assert len(str(caught.value)) < 300 and "characters)" in str(caught.value)


def test_a_results_name_too_long_for_the_file_system_makes_no_folder(tmp_path):
    from lgm_lite.provenance import ResultsPathError, claim_results

    with pytest.raises(ResultsPathError, match="is too long for the file system"):
        claim_results(tmp_path / "new" / ("x" * 300) / "r.json")
    with pytest.raises(ResultsPathError, match="with its lock file's"):
        claim_results(tmp_path / "new" / ("y" * 252 + ".json"))
    assert list(tmp_path.iterdir()) == []
