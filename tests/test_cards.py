"""Cards checked against their kind's schema on load (issue 27, point 4): one line naming the field.

Each bad card is written the way a hand edit or a foreign tool would leave it: embedded in the file
(:func:`lgm_lite.checkpoints.write_checkpoint` without the save-time check), or as a legacy ``.json``.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from lgm_lite.checkpoints import Field, check_card, write_checkpoint
from lgm_lite.masker.embeddings import Vocabulary
from lgm_lite.masker.model import Masker, MaskerError, load_masker, save_masker
from lgm_lite.spotq.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from lgm_lite.spotq.network import QNet
from lgm_lite.spotq.train import TrainConfig

WORDS = ["stack", "the", "red", "block", "on", "blue"]


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and "Traceback" not in text and len(text) < 400, text
    return text


@pytest.fixture(scope="module")
def spotq_card() -> dict:
    return {"kind": "spotq", "task": "row", "config": {"width": 8, "in_channels": 4},
            "train_config": asdict(TrainConfig(task="row", actions=10, place_anchor="block")),
            "command": "python -m lgm_lite spotq train --task row", "seed": 0, "git_commit": "abc"}  # fmt: skip


@pytest.fixture(scope="module")
def spotq_state() -> dict[str, torch.Tensor]:
    return QNet(width=8).state_dict()


@pytest.fixture(scope="module")
def masker() -> Masker:
    return Masker("unet", "learned", Vocabulary(WORDS))


def sealed(kind: str, card: object, state: dict) -> dict:
    """The metadata ``write_checkpoint`` gives a file: the kind, the card (any JSON here) and their sha256."""
    from lgm_lite.checkpoints import digest

    text = json.dumps(card)
    return {"kind": kind, "card": text, "sha256": digest(text, state)}


def write_spotq(tmp_path: Path, state: dict, card: object, legacy: bool = False) -> Path:
    path = tmp_path / "p.safetensors"
    if legacy:
        save_file(state, str(path), metadata={"kind": "spotq"})
        path.with_suffix(".json").write_text(json.dumps(card))
    else:
        save_file(state, str(path), metadata=sealed("spotq", card, state))
    return path


def edited(card: dict, dotted: str, value: object) -> dict:
    """A deep copy of ``card`` with the field ``a.b`` set to ``value`` (or removed, for :data:`REMOVE`)."""
    out = json.loads(json.dumps(card))
    *parents, last = dotted.split(".")
    node = out
    for key in parents:
        node = node[key]
    if value is REMOVE:
        del node[last]
    else:
        node[last] = value
    return out


REMOVE = object()

SPOTQ_CASES = [
    ("config", None, "field 'config' is null; expected an object"),
    ("config", [8, 4], "field 'config' is [8, 4]; expected an object"),
    ("config", REMOVE, "field 'config' is missing; expected an object"),
    ("config.depth", 3, "field 'config' has unknown key 'depth'; expected only width, in_channels"),
    ("config.width", "8", "field 'config.width' is \"8\"; expected an integer from 1 to 256"),
    ("config.width", 8.0, "field 'config.width' is 8.0; expected an integer from 1 to 256"),
    ("config.width", True, "field 'config.width' is true; expected an integer from 1 to 256"),
    ("config.width", 10**9, "field 'config.width' is 1000000000; expected an integer from 1 to 256"),
    ("config.width", 10**400, "field 'config.width' is 1000000000000000"),
    ("config.in_channels", 0, "field 'config.in_channels' is 0; expected an integer from 1 to 64"),
    ("train_config", None, "field 'train_config' is null; expected an object"),
    ("train_config", "fast", "field 'train_config' is \"fast\"; expected an object"),
    ("train_config.lr", "1e-3", "field 'train_config.lr' is \"1e-3\"; expected a finite number >= 0"),
    ("train_config.lr", float("nan"), "field 'train_config.lr' is NaN; expected a finite number >= 0"),
    ("train_config.place_anchor", "hand",
     "field 'train_config.place_anchor' is \"hand\"; expected one of \"gripper\", \"block\""),
    ("train_config.blocks", [4, "8"], "field 'train_config.blocks[1]' is \"8\"; expected an integer from 1 to 8"),
    ("train_config.blocks", 4, "field 'train_config.blocks' is 4; expected a list, each an integer from 1 to 8"),
    ("train_config.task", "stack", "field 'train_config.task' is \"stack\"; expected \"row\", the card's task"),
    ("task", "towers", "field 'task' is \"towers\"; expected one of \"stack\", \"row\""),
    ("task", 5, "field 'task' is 5; expected one of \"stack\", \"row\""),
    ("task", REMOVE, "field 'task' is missing; expected one of \"stack\", \"row\""),
    ("seed", -1, "field 'seed' is -1; expected an integer >= 0"),
    ("git_commit", 123, "field 'git_commit' is 123; expected a string"),
    ("kind", "masker", "is a \"masker\" checkpoint; expected a 'spotq' one"),
    ("kind", "foo", "is a \"foo\" checkpoint; expected a 'spotq' one"),
    ("kind", REMOVE, "field 'kind' is missing; expected 'spotq'"),
]


@pytest.mark.parametrize("legacy", [False, True], ids=["embedded", "legacy"])
@pytest.mark.parametrize("dotted, value, message", SPOTQ_CASES, ids=[f"{c[0]}={c[1]!r}" for c in SPOTQ_CASES])
def test_a_bad_spotq_card_is_one_line_naming_the_field(tmp_path, spotq_card, spotq_state, legacy, dotted, value,
                                                       message):  # fmt: skip
    path = write_spotq(tmp_path, spotq_state, edited(spotq_card, dotted, value), legacy)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    text = one_line(exc)
    assert message in text
    if not dotted.startswith("kind"):
        assert text.startswith(f"checkpoint card {path if not legacy else path.with_suffix('.json')}")


@pytest.mark.parametrize("legacy", [False, True], ids=["embedded", "legacy"])
def test_a_card_that_is_not_an_object_is_one_line(tmp_path, spotq_state, legacy):
    for card, shown in (([1, 2], "[1, 2]"), ("spotq", "\"spotq\""), (None, "null"), (7, "7")):
        path = write_spotq(tmp_path, spotq_state, card, legacy)
        with pytest.raises(CheckpointError) as exc:
            load_checkpoint(path)
        assert f"card is {shown}; expected a JSON object" in one_line(exc)


def test_a_good_spotq_card_loads_and_a_bad_one_is_refused_before_it_is_written(tmp_path, spotq_card, spotq_state):
    net, card = load_checkpoint(write_spotq(tmp_path, spotq_state, spotq_card), task="row")
    assert card == spotq_card and net.config == {"width": 8, "in_channels": 4}
    extra = {**spotq_card, "notes": {"anything": [1, 2]}}
    assert load_checkpoint(write_spotq(tmp_path, spotq_state, extra))[1]["notes"] == {"anything": [1, 2]}
    with pytest.raises(CheckpointError) as exc:
        save_checkpoint(QNet(width=8), tmp_path / "new", {"task": "row", "train_config": None})
    assert "field 'train_config' is null; expected an object" in one_line(exc)
    assert not (tmp_path / "new.safetensors").exists()


def test_long_values_are_shortened(tmp_path, spotq_card, spotq_state):
    path = write_spotq(tmp_path, spotq_state, edited(spotq_card, "task", "t" * 10_000))
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert '"ttttt' in one_line(exc) and "..." in str(exc.value)


def test_the_spotq_constants_match_the_cli_and_the_world():
    from lgm_lite.spotq.checkpoint import PLACE_ANCHORS, TASKS, TRAIN_CONFIG
    from lgm_lite.spotq.cli import SPOTQ_TASKS
    from lgm_lite.world.primitives import PLACE_ANCHORS as WORLD_ANCHORS

    assert TASKS == SPOTQ_TASKS and PLACE_ANCHORS == WORLD_ANCHORS
    assert set(TRAIN_CONFIG) <= set(asdict(TrainConfig(task="row", actions=1)))


# -- masker cards -------------------------------------------------------------------------------------------
def write_masker(tmp_path: Path, masker: Masker, card: object, legacy: bool = False) -> Path:
    path = tmp_path / "m.safetensors"
    state = {k: v.contiguous() for k, v in masker.state_dict().items()}
    if legacy:
        save_file(state, str(path), metadata={"kind": "masker"})
        path.with_suffix(".json").write_text(json.dumps(card))
    else:
        save_file(state, str(path), metadata=sealed("masker", card, state))
    return path


MASKER_CASES = [
    ("model", "lstm", "field 'model' is \"lstm\"; expected one of \"transformer\", \"unet\""),
    ("model", REMOVE, "field 'model' is missing; expected one of \"transformer\", \"unet\""),
    ("embed", "glove", "field 'embed' is \"glove\"; expected one of \"learned\", \"static\", \"contextual\""),
    ("config", "huge", "field 'config' is \"huge\"; expected one of \"cpu\", \"paper\""),
    ("config", None, "field 'config' is null; expected one of \"cpu\", \"paper\""),
    ("shape", None, "field 'shape' is null; expected an object"),
    ("shape.depth", 3, "field 'shape' has unknown key 'depth'; expected only image_size, in_channels"),
    ("shape.width", "wide", "field 'shape.width' is \"wide\"; expected an integer from 1 to 4096"),
    ("shape.width", 10**6, "field 'shape.width' is 1000000; expected an integer from 1 to 4096"),
    ("shape.dropout", 1.5, "field 'shape.dropout' is 1.5; expected a finite number from 0 to 0.999"),
    ("vocabulary", None, "field 'vocabulary' is null; expected the word list of learned embeddings"),
    ("vocabulary", "words", "field 'vocabulary' is \"words\"; expected null or a list, each a string"),
    ("vocabulary", ["<pad>", "<unk>", "the", "red"], "expected <pad>, <unk>, then distinct words in sorted order"),
    ("vocabulary", ["<pad>", "<unk>", 3], "field 'vocabulary[2]' is 3; expected a string"),
    ("minilm_layer", 9, "field 'minilm_layer' is 9; expected an integer from 0 to 6"),
    ("tasks", "rows", "field 'tasks' is \"rows\"; expected a list, each a string"),
    ("step", -3, "field 'step' is -3; expected an integer >= 0"),
    ("train_config", None, "field 'train_config' is null; expected an object"),
    ("kind", "spotq", "is a \"spotq\" checkpoint; expected a 'masker' one"),
]


@pytest.mark.parametrize("legacy", [False, True], ids=["embedded", "legacy"])
@pytest.mark.parametrize("dotted, value, message", MASKER_CASES, ids=[f"{c[0]}={c[1]!r}" for c in MASKER_CASES])
def test_a_bad_masker_card_is_one_line_naming_the_field(tmp_path, masker, legacy, dotted, value, message):
    card = {**masker.card(), "train_config": {"model": "unet"}, "tasks": ["stacks"], "step": 3}
    path = write_masker(tmp_path, masker, edited(card, dotted, value), legacy)
    with pytest.raises(MaskerError) as exc:
        load_masker(path)
    assert message in one_line(exc)


@pytest.mark.parametrize("legacy", [False, True], ids=["embedded", "legacy"])
def test_a_masker_card_that_is_a_list_is_one_line(tmp_path, masker, legacy):
    path = write_masker(tmp_path, masker, [masker.card()], legacy)
    with pytest.raises(MaskerError) as exc:
        load_masker(path)
    assert "card is [{" in one_line(exc) and "...; expected a JSON object" in str(exc.value)


def test_a_masker_card_that_does_not_fit_its_weights_names_the_first_tensor_and_both_shapes(tmp_path, masker):
    card = edited(masker.card(), "shape.width", 8)
    path = write_masker(tmp_path, masker, card)
    with pytest.raises(MaskerError) as exc:
        load_masker(path)
    smaller = Masker("unet", "learned", Vocabulary(WORDS), shape=card["shape"]).state_dict()
    own = masker.state_dict()
    first = next(k for k in smaller if smaller[k].shape != own[k].shape)
    assert (f"tensor {first!r} has shape {tuple(own[first].shape)}; expected {tuple(smaller[first].shape)} for the "
            "unet masker its card describes") in one_line(exc)  # fmt: skip
    longer = edited(masker.card(), "vocabulary", ["<pad>", "<unk>", *sorted([*WORDS, "green"])])
    with pytest.raises(MaskerError) as exc:
        load_masker(write_masker(tmp_path, masker, longer))
    assert "tensor 'encoder.embed.weight' has shape (8, 64); expected (9, 64)" in one_line(exc)


def test_nan_masker_weights_are_refused_naming_the_tensor(tmp_path, masker):
    state = dict(masker.state_dict())
    first = sorted(k for k, v in state.items() if v.is_floating_point())[0]
    state[first] = torch.full_like(state[first], float("nan"))
    path = write_checkpoint(state, tmp_path / "m", masker.card())
    with pytest.raises(MaskerError) as exc:
        load_masker(path)
    assert f"tensor {first!r} holds {state[first].numel()} NaN and 0 inf values" in one_line(exc)


def test_a_good_masker_saves_and_loads_and_a_bad_card_is_not_written(tmp_path, masker):
    path = save_masker(masker, tmp_path / "m", {"epoch": 0, "step": 1, "notes": "kept"})
    loaded, card = load_masker(path)
    assert card["notes"] == "kept" and loaded.encoder.vocabulary.itos == masker.encoder.vocabulary.itos
    assert all(torch.equal(a, b) for a, b in zip(masker.state_dict().values(), loaded.state_dict().values()))
    with pytest.raises(MaskerError) as exc:
        save_masker(masker, tmp_path / "bad", {"step": "one"})
    assert "field 'step' is \"one\"; expected an integer >= 0" in one_line(exc)
    assert not (tmp_path / "bad.safetensors").exists()


def test_the_card_alone_comes_from_the_file_not_a_stale_copy(tmp_path, masker):
    from lgm_lite.masker.model import read_masker_card

    path = save_masker(masker, tmp_path / "m", {"step": 7})
    path.with_suffix(".json").write_text(json.dumps({**masker.card(), "step": 1}))
    assert read_masker_card(path)["step"] == 7
    legacy = write_masker(tmp_path, masker, {**masker.card(), "step": 2}, legacy=True)
    assert read_masker_card(legacy)["step"] == 2
    with pytest.raises(MaskerError) as exc:
        read_masker_card(write_masker(tmp_path, masker, edited(masker.card(), "model", "lstm")))
    assert "field 'model' is \"lstm\"" in one_line(exc)


def test_copying_a_masker_with_an_amended_card_keeps_weights_and_card_together(tmp_path, masker):
    from lgm_lite.masker.model import copy_masker, read_masker_card

    source = save_masker(masker, tmp_path / "run" / "m", {"step": 3})
    shipped = copy_masker(source, tmp_path / "ship" / "masker_unet", {"test": {"rows": {"ies": 0.5}}})
    assert read_masker_card(shipped)["test"] == {"rows": {"ies": 0.5}} and read_masker_card(shipped)["step"] == 3
    assert json.loads(shipped.with_suffix(".json").read_text())["test"] == {"rows": {"ies": 0.5}}
    loaded, _ = load_masker(shipped)
    assert all(torch.equal(a, b) for a, b in zip(masker.state_dict().values(), loaded.state_dict().values()))
    with pytest.raises(MaskerError) as exc:
        copy_masker(source, tmp_path / "ship" / "bad", {"test": [1]})
    assert "field 'test' is [1]; expected an object" in one_line(exc)


def test_check_card_on_its_own():
    fields = {"n": Field("integer", required=True, low=1, high=3), "s": Field("list", items=Field("string"))}
    assert check_card({"kind": "k", "n": 2, "s": ["a"]}, "k", fields)["n"] == 2
    assert check_card({"kind": "k", "n": 1, "x": 10**400}, "k", {**fields, "x": Field("number", low=0)})
    for card, message in (({"kind": "k", "n": 4}, "field 'n' is 4; expected an integer from 1 to 3"),
                          ({"kind": "k", "n": 1, "s": [None]}, "field 's[0]' is null; expected a string")):  # fmt: skip
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
            check_card(card, "k", fields)


# -- the command line: exit 2 and one line ---------------------------------------------------------------------
def run_main(capsys, *argv) -> tuple[int, list[str]]:
    from lgm_lite.cli import main

    try:
        status = main(list(argv))
    except SystemExit as exc:
        status = exc.code
    err = capsys.readouterr().err
    return status, [line for line in err.splitlines() if line.strip() and "pybullet" not in line]


def test_masker_eval_with_a_bad_card_exits_2_with_one_line(tmp_path, masker, capsys, oracle_commands):
    path = write_masker(tmp_path, masker, edited(masker.card(), "model", "lstm"))
    status, err = run_main(capsys, "masker", "eval", "--checkpoint", str(path), "--data", str(tmp_path))
    assert status == 2 and len(err) == 1 and err[0].startswith("error: ") and "field 'model'" in err[0]
    path = write_masker(tmp_path, masker, edited(masker.card(), "shape.width", 8))  # a card that passes its schema
    status, err = run_main(capsys, "masker", "eval", "--checkpoint", str(path), "--data", str(oracle_commands))
    assert status == 2 and len(err) == 1 and "has shape" in err[0]


def test_spotq_eval_with_a_bad_card_or_nan_weights_exits_2_with_one_line(tmp_path, spotq_card, spotq_state, capsys):
    path = write_spotq(tmp_path, spotq_state, edited(spotq_card, "config.depth", 1))
    status, err = run_main(capsys, "spotq", "eval", "--task", "row", "--checkpoint", str(path), "--trials", "1")
    assert status == 2 and len(err) == 1 and err[0].startswith("error: ") and "field 'config'" in err[0]
    nan = {k: (torch.full_like(v, float("nan")) if v.is_floating_point() else v) for k, v in spotq_state.items()}
    path = write_spotq(tmp_path, nan, spotq_card)
    status, err = run_main(capsys, "spotq", "eval", "--task", "row", "--checkpoint", str(path), "--trials", "1")
    assert status == 2 and len(err) == 1 and "NaN" in err[0]
