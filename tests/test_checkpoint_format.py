"""One checkpoint, one file, one rename (issue 27, point 3), and the weights checked on load (point 4).

The card lives in the safetensors metadata; the ``.json`` beside it is a copy that loading reads only
for legacy files. A crash or two writers can never make a load pair weights with another write's card.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from lgm_lite import checkpoints
from lgm_lite.checkpoints import Field, check_fit, read_checkpoint, write_checkpoint
from lgm_lite.provenance import CHECKPOINTS_DIR
from lgm_lite.spotq.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from lgm_lite.spotq.network import QNet

KIND = "probe"
SCHEMA = {"step": Field("integer", required=True, low=0)}


class ProbeError(ValueError):
    pass


def pair(step: int) -> tuple[dict[str, torch.Tensor], dict]:
    """Tensors and a card that say the same step, so a load can tell whether they come from one write."""
    return {"w": torch.full((64, 64), float(step)), "b": torch.full((8,), float(step))}, {"kind": KIND, "step": step}


def write(step: int, path: Path) -> Path:
    tensors, card = pair(step)
    return write_checkpoint(tensors, path, card)


def read(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    return read_checkpoint(path, KIND, ProbeError, "probe", SCHEMA)


def assert_one_pair(path: Path) -> int:
    tensors, card = read(path)
    assert all(torch.all(t == card["step"]) for t in tensors.values()), "weights and card of different writes"
    return card["step"]


def one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_the_card_is_inside_the_file_and_the_json_beside_it_is_a_copy(tmp_path):
    tensors, card = pair(3)
    path = write_checkpoint(tensors, tmp_path / "c", card)
    assert path == tmp_path / "c.safetensors"
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata()
    assert metadata["kind"] == KIND and json.loads(metadata["card"]) == card
    assert json.loads(path.with_suffix(".json").read_text()) == card
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "c.safetensors"], "no temporary file is left"
    path.with_suffix(".json").unlink()
    assert read(path)[1] == card, "the copy is not needed to load"


def test_the_embedded_card_wins_over_a_stale_json_copy(tmp_path):
    path = write(5, tmp_path / "c")
    path.with_suffix(".json").write_text(json.dumps({"kind": KIND, "step": 4}))
    assert assert_one_pair(path) == 5
    path.with_suffix(".json").write_text("[not json")
    assert assert_one_pair(path) == 5


def test_a_legacy_file_without_an_embedded_card_takes_the_json_beside_it(tmp_path):
    tensors, card = pair(2)
    path = tmp_path / "old.safetensors"
    save_file(tensors, str(path), metadata={"kind": KIND})
    path.with_suffix(".json").write_text(json.dumps(card))
    assert assert_one_pair(path) == 2
    path.with_suffix(".json").unlink()
    with pytest.raises(ProbeError) as exc:
        read(path)
    assert "old.json is missing; expected it embedded in old.safetensors or beside it" in one_line(exc)
    path.with_suffix(".json").write_text("{oops")
    with pytest.raises(ProbeError) as exc:
        read(path)
    assert "old.json is not valid JSON" in one_line(exc)


def test_a_file_of_another_kind_is_named_before_its_card_is_read(tmp_path):
    tensors, _ = pair(1)
    path = tmp_path / "m.safetensors"
    save_file(tensors, str(path), metadata={"kind": "masker"})
    with pytest.raises(ProbeError) as exc:
        read(path)
    assert "is a \"masker\" checkpoint; expected a 'probe' one" in one_line(exc)


@pytest.mark.parametrize("name", sorted(p.name for p in CHECKPOINTS_DIR.glob("*.safetensors")))
def test_every_shipped_checkpoint_still_loads(name):
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import CARD, MaskerError, check_masker_card, load_masker
    from lgm_lite.masker.model import KIND as MASKER
    from lgm_lite.spotq.checkpoint import CARD as SPOTQ_CARD

    path = CHECKPOINTS_DIR / name
    with safe_open(str(path), framework="pt") as handle:
        kind = (handle.metadata() or {})["kind"]
    if kind == "spotq":
        net, card = load_checkpoint(path)
        assert card["task"] in name and net.config == card["config"]
        read_checkpoint(path, "spotq", CheckpointError, "spotq train", SPOTQ_CARD)
    elif kind == MASKER:
        tensors, card = read_checkpoint(path, MASKER, MaskerError, "masker train", CARD, check_masker_card)
        assert tensors and card["model"] in name.replace("tfmr", "transformer")
        if card["embed"] == "learned":  # building a contextual masker loads MiniLM: its card and weights suffice
            masker, _ = load_masker(path)
            assert masker.model_name == card["model"]
    else:
        assert read_checkpoint(path, kind, GuideError, "commands reader")[0]


LEGACY_SHIPPED = ("spotq_row.safetensors", "spotq_stack.safetensors")
"""Shipped files left as written before the digest: the SPOT-Q policies whose file digest the recorded datasets
and the shifted fine-tunes name (``commands/sources.py``, ``init_sha256``); rewriting them would orphan those."""


@pytest.mark.parametrize("name", sorted(p.name for p in CHECKPOINTS_DIR.glob("*.safetensors")))
def test_every_shipped_checkpoint_is_sealed_so_a_changed_weight_is_refused(name, tmp_path):
    from safetensors.torch import save_file

    path = CHECKPOINTS_DIR / name
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata() or {}
        tensors = {k: handle.get_tensor(k) for k in handle.keys()}  # noqa: SIM118 (a safetensors handle, no dict)
    if name in LEGACY_SHIPPED:
        assert "sha256" not in metadata
        return
    assert "card" in metadata and "sha256" in metadata, f"{name} has no digest"
    first = sorted(k for k, v in tensors.items() if v.is_floating_point())[0]
    copy = tmp_path / name
    save_file({**tensors, first: tensors[first] * 4}, str(copy), metadata=metadata)  # the sealed card, weights x4
    with pytest.raises(Exception, match="does not match the sha256 it was written with"):
        read_checkpoint(copy, metadata["kind"], ValueError, "")


def test_a_failed_rename_leaves_the_old_pair_and_no_temporary_file(tmp_path, monkeypatch):
    path = write(1, tmp_path / "c")

    def crash(src, dst):
        raise OSError("simulated crash before the rename")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="simulated crash"):
        write(2, path)
    monkeypatch.undo()
    assert assert_one_pair(path) == 1
    assert json.loads(path.with_suffix(".json").read_text())["step"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "c.safetensors"]


def test_a_crash_between_the_file_and_its_json_copy_still_loads_one_pair(tmp_path, monkeypatch):
    path = write(1, tmp_path / "c")
    real = os.replace

    def crash_on_the_copy(src, dst):
        if str(dst).endswith(".json"):
            raise OSError("simulated crash after the weights")
        real(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_the_copy)
    with pytest.raises(OSError, match="simulated crash"):
        write(2, path)
    monkeypatch.undo()
    assert json.loads(path.with_suffix(".json").read_text())["step"] == 1, "the copy is stale"
    assert assert_one_pair(path) == 2, "the load takes the file's own card, not the stale copy"


def test_a_reader_never_sees_a_part_written_file(tmp_path, monkeypatch):
    """At the one rename, the temporary file is already a whole pair and the name still gives the old one."""
    path = write(1, tmp_path / "c")
    real = os.replace
    seen = []

    def look_then_rename(src, dst):
        if str(dst).endswith(".safetensors"):
            assert Path(src).parent == path.parent and Path(src).name.startswith(".c.safetensors.")
            with safe_open(str(src), framework="pt") as handle:
                seen.append(("temporary", json.loads(handle.metadata()["card"])["step"]))
            seen.append(("before", assert_one_pair(path)))
        real(src, dst)
        if str(dst).endswith(".safetensors"):
            seen.append(("after", assert_one_pair(path)))

    monkeypatch.setattr(os, "replace", look_then_rename)
    write(2, path)
    assert seen == [("temporary", 2), ("before", 1), ("after", 2)]


def test_two_writers_never_collide_and_the_file_is_always_one_writers_pair(tmp_path):
    path = tmp_path / "c.safetensors"
    write(0, path)
    errors: list[BaseException] = []
    loads: list[int] = []
    stop = threading.Event()

    def writer(first: int) -> None:
        try:
            for step in range(first, first + 40):
                write(step, path)
        except BaseException as exc:  # noqa: BLE001 - the test reports any failure of a writer
            errors.append(exc)

    def reader() -> None:
        while not stop.is_set():
            try:
                loads.append(assert_one_pair(path))
            except BaseException as exc:  # noqa: BLE001
                errors.append(exc)
                return

    threads = [threading.Thread(target=writer, args=(first,)) for first in (1000, 2000)]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stop.set()
    watcher.join()
    assert not errors, errors[0]
    assert assert_one_pair(path) in (1039, 2039), "the last rename wins whole"
    assert loads, "the reader loaded while the writers wrote"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "c.safetensors"]


def test_truncated_or_garbage_files_get_one_line(tmp_path):
    path = write(1, tmp_path / "c")
    data = path.read_bytes()
    for cut in (0, 7, 40, len(data) - 1):
        path.write_bytes(data[:cut])
        with pytest.raises(ProbeError) as exc:
            read(path)
        assert "is corrupt or truncated" in one_line(exc) and "expected safetensors" in str(exc.value)
    with pytest.raises(ProbeError) as exc:
        read(tmp_path / "absent")
    assert "does not exist; expected a .safetensors file from `probe`" in one_line(exc)


def test_an_embedded_card_that_is_not_json_or_not_an_object_is_one_line(tmp_path):
    tensors, _ = pair(1)
    path = tmp_path / "c.safetensors"
    for text, message in (("{oops", "(embedded) is not valid JSON"),
                          ("[1, 2]", "(embedded): card is [1, 2]; expected a JSON object"),
                          ('{"kind": "probe"}', "(embedded): field 'step' is missing; expected an integer >= 0"),
                          ('{"step": 1}', "field 'kind' is missing; expected 'probe'")):  # fmt: skip
        save_file(tensors, str(path), metadata={"card": text})
        with pytest.raises(ProbeError) as exc:
            read(path)
        assert message in one_line(exc)


@pytest.mark.parametrize("value, what", [(float("nan"), "1 NaN and 0 inf"), (float("inf"), "0 NaN and 1 inf"),
                                         (float("-inf"), "0 NaN and 1 inf")])  # fmt: skip
def test_weights_with_nan_or_inf_are_refused_naming_the_first_tensor(tmp_path, value, what):
    tensors, card = pair(1)
    tensors["b"][3] = value
    tensors["w"][0, 0] = value
    path = write_checkpoint(tensors, tmp_path / "c", card)
    with pytest.raises(ProbeError) as exc:
        read(path)
    assert f"tensor 'b' holds {what} values; expected finite weights" in one_line(exc)


def test_nan_weights_in_a_spotq_checkpoint_are_refused(tmp_path):
    net = QNet(width=8)
    with torch.no_grad():
        net.head.weight[0, 0, 0, 0] = float("nan")
    path = save_checkpoint(net, tmp_path / "p", {"task": "stack"})
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert "tensor 'head.weight' holds 1 NaN" in one_line(exc)


def test_check_fit_names_the_first_missing_unexpected_or_misshaped_tensor():
    want = {"a": torch.zeros(2, 3), "b": torch.zeros(4)}
    cases = (({"b": torch.zeros(4)}, "lacks tensor 'a' (1 missing)"),
             ({**want, "z": torch.zeros(1), "y": torch.zeros(1)}, "has unexpected tensor 'y' (2 in all)"),
             ({"a": torch.zeros(3, 2), "b": torch.zeros(5)}, "tensor 'a' has shape (3, 2); expected (2, 3) for"))
    for state, message in cases:
        with pytest.raises(ProbeError) as exc:
            check_fit(state, want, "c.safetensors", ProbeError, "net")
        assert message in one_line(exc)
    check_fit(want, want, "c.safetensors", ProbeError, "net")


def test_a_spotq_card_whose_config_does_not_fit_the_weights_names_the_tensor_and_both_shapes(tmp_path):
    small, big = QNet(width=8).state_dict(), QNet(width=12).state_dict()
    card = {"kind": "spotq", "task": "stack", "config": {"width": 12, "in_channels": 4}}
    path = write_checkpoint(small, tmp_path / "p", card)  # a card that lies about the weights
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    first = next(iter(big))
    assert (f"tensor {first!r} has shape {tuple(small[first].shape)}; expected {tuple(big[first].shape)} for the "
            "QNet") in one_line(exc)  # fmt: skip
    path = write_checkpoint({**small, "spare": torch.zeros(1)}, tmp_path / "q", {**card, "config": {"width": 8}})
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert "field 'config.in_channels' is missing; expected an integer from 1 to 64" in one_line(exc)
    path = write_checkpoint({**small, "spare": torch.zeros(1)}, tmp_path / "q", {**card, "config": QNet(8).config})
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert "has unexpected tensor 'spare' (1 in all)" in one_line(exc)
    path = write_checkpoint({k: v for k, v in small.items() if k != first}, tmp_path / "r",
                            {**card, "config": QNet(8).config})  # fmt: skip
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(path)
    assert f"lacks tensor {first!r} (1 missing)" in one_line(exc)


def test_long_paths_and_values_are_shortened_in_messages(tmp_path):
    deep = tmp_path / ("d" * 200) / ("e" * 200)
    with pytest.raises(ProbeError) as exc:
        read(deep / "c")
    assert len(one_line(exc)) < 250 and str(exc.value).count("...") == 1
    assert checkpoints.shorten("x" * 500) == json.dumps("x" * 500)[:77] + "..."
    assert checkpoints.shorten([1, 2]) == "[1, 2]" and checkpoints.shorten(None) == "null"
