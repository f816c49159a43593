"""Fuzzing the library's inputs and loaders (issue 27, point 7): commands, pixels and angles, cards and
checkpoint files, results paths, Bisk records. The property (``tests/fuzz.py``): a bad input is one line
of the stage's own error, and an input that turns out valid gives a valid result, never a wrong one."""

from __future__ import annotations

import gzip
import json
import math
import string
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import assume, given
from hypothesis import strategies as st

from lgm_lite.provenance import REPO_ROOT
from lgm_lite.world.colors import COLOR_NAMES
from tests.fuzz import check_one_line, examples, tried

CHECKPOINTS = REPO_ROOT / "data" / "checkpoints"
NORMAL = {"allow_subnormal": False}
"""Floats without subnormals: a library this process loads sets flush-to-zero, and hypothesis then refuses them."""
FLOATS = st.floats(**NORMAL)

# -- commands --------------------------------------------------------------------------------------------------
NOT_COLOURS = ("purple", "magenta", "teal", "pink", "crimson", "black", "white", "gold", "redd", "bleu", "gren")
"""Colour-like words: some lgm_lite has no block of (purple is a block colour; most are not), some typos."""
FILLERS = ("put", "the", "block", "cube", "on", "onto", "top", "of", "next", "to", "beside", "left", "right",
           "move", "stack", "place", "a", "it", "and", "then", "please", "not", "one", "row", "line", "up", ",", ".")
WORD = st.one_of(st.sampled_from(COLOR_NAMES + NOT_COLOURS + FILLERS),
                 st.text(alphabet=string.ascii_letters + "'-", min_size=1, max_size=12))  # fmt: skip
COMMANDS = st.one_of(
    st.lists(WORD, max_size=30).map(" ".join),  # command-like word salad
    st.text(max_size=300),  # any text: unicode, control characters, surrogates
    st.text(alphabet=string.ascii_lowercase + " ", min_size=2000, max_size=20_000),  # far too long
)
SCENES = st.lists(st.sampled_from(COLOR_NAMES), min_size=1, max_size=len(COLOR_NAMES), unique=True)


@examples(6)
@given(command=COMMANDS, scene=SCENES)
def test_commands_read_or_refused_in_one_line(command, scene):
    """Any text against any scene: a reading whose two colours the command names and the scene holds, or one
    line of :class:`GuideError`."""
    from lgm_lite.guide.commands import GuideError, read_in_scene

    tried("commands (free-form text, guide.read_in_scene)", (command, scene))
    try:
        reading = read_in_scene(command, scene)
    except GuideError as exc:
        check_one_line(str(exc), f"read_in_scene({command[:60]!r})")
        return
    assert reading.task in ("stacks", "rows")
    assert reading.a != reading.b and {reading.a, reading.b} <= set(scene)
    assert {reading.a, reading.b} <= {m.colour for m in reading.mentions}, "a colour the command does not name"


# -- pixels and angles -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def world():
    from lgm_lite.world import BlockWorld

    w = BlockWorld(seed=0, num_blocks=4)
    yield w
    w.close()


def _bad_pixels(size: int):
    off = st.one_of(st.integers(max_value=-1), st.integers(min_value=size))
    whole = st.integers(0, size - 1)
    return st.one_of(
        st.tuples(off, whole), st.tuples(whole, off), st.tuples(off, off),
        st.tuples(FLOATS.filter(lambda v: not float(v).is_integer()), whole),
        st.tuples(whole, st.one_of(st.none(), st.text(max_size=5), st.booleans(), st.just(float("nan")))),
        st.lists(whole, max_size=6).filter(lambda v: len(v) != 2),  # a pixel is two numbers
        st.lists(whole, min_size=500, max_size=5000),  # a long one: the message must stay short
        st.one_of(st.none(), st.text(max_size=20), st.integers(), st.dictionaries(st.text(max_size=3), whole)),
    )  # fmt: skip


BAD_ANGLES = st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.none(), st.text(max_size=10),
                       st.booleans(), st.lists(FLOATS, max_size=3), st.complex_numbers(**NORMAL))  # fmt: skip


@examples(8)
@given(data=st.data())
def test_pixels_and_angles_refused_and_world_unchanged(world, data):
    """Grasps and places at pixels off the image or with angles that are not finite numbers: one line of
    :class:`WorldError`, and the world exactly as it was (no physics ran)."""
    from lgm_lite.world.errors import WorldError

    size = world.workspace.pixels
    primitive = data.draw(st.sampled_from(("grasp", "place")), "primitive")
    if data.draw(st.booleans(), "bad pixel"):
        angles = st.one_of(st.floats(-7, 7, **NORMAL), BAD_ANGLES)
        pixel, angle = data.draw(_bad_pixels(size), "pixel"), data.draw(angles)
    else:
        pixel, angle = (data.draw(st.integers(0, size - 1)), data.draw(st.integers(0, size - 1))), data.draw(BAD_ANGLES)
    tried(f"pixels and angles (BlockWorld.{primitive})", (primitive, pixel, angle))
    before = (world.sim_steps, world.snapshot())
    with pytest.raises(WorldError) as caught:
        getattr(world, primitive)(pixel, angle)
    check_one_line(str(caught.value), f"{primitive}({str(pixel)[:60]}, {str(angle)[:30]})")
    assert (world.sim_steps, world.snapshot()) == before, "a refused action changed the world"


# -- cards and checkpoint files --------------------------------------------------------------------------------
def _load_reader(path):
    from lgm_lite.guide.reader import load_reader

    reader = load_reader(path)
    return reader.heads, reader.card


def _loaders():
    """Each fuzzed kind's loader (giving the network and its card) and its error class."""
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.masker.model import MaskerError, load_masker
    from lgm_lite.spotq.checkpoint import CheckpointError, load_checkpoint

    return {"masker_unet": (load_masker, MaskerError), "spotq_stack": (load_checkpoint, CheckpointError),
            "command_reader": (_load_reader, GuideError)}  # fmt: skip


@pytest.fixture(scope="module")
def shipped():
    """Each fuzzed kind's shipped tensors and card (read through the checked loader)."""
    from lgm_lite.checkpoints import read_checkpoint
    from lgm_lite.guide.commands import GuideError
    from lgm_lite.guide.reader import check_reader_card, reader_card_schema
    from lgm_lite.masker.model import CARD as MASKER_CARD
    from lgm_lite.masker.model import MaskerError, check_masker_card
    from lgm_lite.spotq.checkpoint import CARD as SPOTQ_CARD
    from lgm_lite.spotq.checkpoint import CheckpointError, check_spotq_card

    return {
        "masker_unet": read_checkpoint(CHECKPOINTS / "masker_unet", "masker", MaskerError, "", MASKER_CARD,
                                       check_masker_card),
        "spotq_stack": read_checkpoint(CHECKPOINTS / "spotq_stack", "spotq", CheckpointError, "", SPOTQ_CARD,
                                       check_spotq_card),
        "command_reader": read_checkpoint(CHECKPOINTS / "command_reader", "command_reader", GuideError, "",
                                          reader_card_schema(), check_reader_card),
    }  # fmt: skip


JUNK = st.one_of(st.none(), st.booleans(), st.integers(), FLOATS, st.text(max_size=40),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
                 st.sampled_from((10**30, -1, 0, 4097)), st.text(min_size=200, max_size=2000))  # fmt: skip


def _paths(card: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a card's nested objects (lists are values, not walked)."""
    if not isinstance(card, dict):
        return []
    return [p for key, value in card.items() for p in ((*prefix, key), *_paths(value, (*prefix, key)))]


@st.composite
def _mutated(draw, card: dict):
    """``card`` with 1 to 3 edits: a value replaced by junk, a key deleted, an unknown key added; or not a card."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.one_of(st.lists(st.integers(), max_size=3), st.none(), st.text(max_size=20), st.integers()))
    card = json.loads(json.dumps(card))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(card)
        path = draw(st.sampled_from(paths)) if paths else ()
        *parents, key = path or ("kind",)
        holder = card
        for p in parents:
            holder = holder.get(p) if isinstance(holder, dict) else None
        if not isinstance(holder, dict):
            continue
        edit = draw(st.sampled_from(("replace", "delete", "add")))
        if edit == "replace":
            holder[key] = draw(JUNK)
        elif edit == "delete":
            holder.pop(key, None)
        else:
            holder[draw(st.text(min_size=1, max_size=12))] = draw(JUNK)
    return card


def _write(tensors: dict, card: object, path: Path) -> Path:
    """A checkpoint file as ``write_checkpoint`` writes one (embedded card, sealed), for any JSON ``card``."""
    from safetensors.torch import save

    from lgm_lite.checkpoints import digest

    text = json.dumps(card)
    kind = str(card.get("kind")) if isinstance(card, dict) else "masker"
    path.write_bytes(save(tensors, metadata={"kind": kind, "card": text, "sha256": digest(text, tensors)}))
    return path


@examples(6)
@given(data=st.data())
def test_cards_checked_against_their_schema(shipped, tmp_path_factory, data):
    """A card with fields replaced, removed or added: the network loads and its card is the one written, or
    one line of the loader's error naming what is wrong."""
    name = data.draw(st.sampled_from(sorted(shipped)), "kind")
    tensors, card = shipped[name]
    bad = data.draw(_mutated(card), "card")
    tried("cards (load_masker, spotq load_checkpoint, load_reader)", (name, bad))
    path = _write(tensors, bad, tmp_path_factory.mktemp("card") / f"{name}.safetensors")
    load, error = _loaders()[name]
    try:
        _, loaded = load(path)
    except error as exc:
        check_one_line(str(exc), f"{name} card {json.dumps(bad)[:80]}")
        return
    assert loaded == bad, "the card loaded is not the card written"


@examples(6)
@given(data=st.data())
def test_checkpoint_bytes_corrupted(shipped, tmp_path_factory, data):
    """A written checkpoint with bytes flipped, cut off or appended: one line of the loader's error, or the very
    card and tensors that were written (a flip in the header's padding changes nothing)."""
    from lgm_lite.checkpoints import encode

    name = data.draw(st.sampled_from(sorted(shipped)), "kind")
    tensors, card = shipped[name]
    blob = bytearray(encode(tensors, card))
    how = data.draw(st.sampled_from(("flip", "truncate", "append", "header")), "how")
    if how == "flip":
        for at in data.draw(st.lists(st.integers(0, len(blob) - 1), min_size=1, max_size=4), "at"):
            blob[at] ^= data.draw(st.integers(1, 255))
    elif how == "header":  # a flip where the card and shapes are: the first few kilobytes
        header = int.from_bytes(blob[:8], "little") + 8
        blob[data.draw(st.integers(0, header - 1))] ^= data.draw(st.integers(1, 255))
    elif how == "truncate":
        blob = blob[: data.draw(st.integers(0, len(blob) - 1))]
    else:
        blob += data.draw(st.binary(min_size=1, max_size=64))
    tried("checkpoint files (bytes flipped, truncated, appended)", (name, hash(bytes(blob))))
    path = tmp_path_factory.mktemp("bytes") / f"{name}.safetensors"
    path.write_bytes(bytes(blob))
    load, error = _loaders()[name]
    try:
        net, loaded = load(path)
    except error as exc:
        check_one_line(str(exc), f"{name} {how}")
        return
    assert loaded == card
    state = net.state_dict()
    assert all(torch.equal(state[k], tensors[k]) for k in tensors), "weights differ from those written"


# -- results paths ---------------------------------------------------------------------------------------------
PART = st.one_of(st.text(alphabet=string.ascii_letters + string.digits + "._- ", min_size=1, max_size=20),
                 st.text(min_size=1, max_size=8), st.text(alphabet="x", min_size=200, max_size=300),
                 st.sampled_from(("dir", "file.txt", "record.json", "list.json", "empty.json", "nul\0x")))  # fmt: skip


@pytest.fixture(scope="module")
def results_sandbox(tmp_path_factory):
    """A folder with a subfolder, a text file, a results record, a JSON list and an empty file in it."""
    from lgm_lite.provenance import results_record, write_results

    root = tmp_path_factory.mktemp("results")
    (root / "dir").mkdir()
    (root / "file.txt").write_text("not a folder\n")
    write_results(root / "record.json", results_record({"x": 1}, 0, 0.0))
    (root / "list.json").write_text("[1, 2]\n")
    (root / "empty.json").write_text("")
    return root


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.is_dir(), p.read_bytes() if p.is_file() else b"")
            for p in sorted(root.rglob("*")) if not p.name.startswith(".")}  # fmt: skip


@examples(4)
@given(parts=st.lists(PART, min_size=1, max_size=4), slash=st.booleans())
def test_results_paths_claimed_or_refused(results_sandbox, parts, slash):
    """Any path under a sandbox folder: claimed, and then a record written there reads back; or one line of
    :class:`ResultsPathError`, and nothing in the folder changed."""
    from lgm_lite.provenance import (
        ResultsPathError,
        claim_results,
        read_results,
        release_results,
        results_record,
        write_results,
    )

    text = str(results_sandbox) + "/" + "/".join(parts) + ("/" if slash else "")
    assume(".." not in Path(text).parts)  # never a path out of the sandbox
    tried("results paths (provenance.claim_results)", text)
    before = _snapshot(results_sandbox)
    try:
        path = claim_results(text)
    except ResultsPathError as exc:
        check_one_line(str(exc), f"claim_results({text[-80:]!r})")
        assert _snapshot(results_sandbox) == before, "a refused results path changed the folder"
        return
    try:
        write_results(path, results_record({"fuzz": 1}, 0, 0.0))
        assert read_results(path)["metrics"] == {"fuzz": 1}
    finally:
        release_results()
    path.unlink()  # the next example finds the sandbox as it was (what it claimed it could replace)
    if before.get(str(path.relative_to(results_sandbox))) is not None:
        path.write_bytes(before[str(path.relative_to(results_sandbox))][1])


# -- Bisk records ----------------------------------------------------------------------------------------------
def _bisk_record(rng_blocks: int = 3, states: int = 3) -> dict:
    positions = [[[0.1 * b, 0.0, 0.1 * s] for b in range(rng_blocks)] for s in range(states)]
    rotations = [[[0.0, 0.0, 0.0, 1.0] for _ in range(rng_blocks)] for _ in range(states)]
    return {"filename": "fuzz_0", "side_length": 0.1524, "states": positions, "rotations": rotations,
            "notes": [{"start": 0, "finish": 1, "type": "A0", "notes": ["move the block"]}]}  # fmt: skip


@examples(6)
@given(data=st.data())
def test_bisk_records_checked(tmp_path_factory, data):
    """A Bisk configuration with keys replaced, removed or added, or a line that is not one: the configuration
    read with every array the shape it should have, or one line of :class:`BiskError` naming file and line."""
    from lgm_lite.bisk.loader import MAX_BLOCKS, BiskError, read_file

    record = _bisk_record(data.draw(st.integers(1, MAX_BLOCKS)), data.draw(st.integers(2, 4)))
    line = data.draw(st.one_of(_mutated(record).map(json.dumps), st.text(max_size=50), st.just("[1,2]")), "line")
    good = json.dumps(_bisk_record())
    lines = data.draw(st.permutations([good, line]))
    tried("Bisk records (bisk.loader.read_file)", lines)
    path = tmp_path_factory.mktemp("bisk") / "fuzz.json.gz"
    with gzip.open(path, "wt", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    try:
        configs = read_file(path, "train")
    except BiskError as exc:
        check_one_line(str(exc), f"Bisk line {line[:80]!r}")
        assert "fuzz.json.gz" in str(exc), "the error does not name the file"
        return
    for config in configs:
        assert config.states.ndim == 3 and config.states.shape[2] == 3
        assert config.rotations.shape[:2] == config.states.shape[:2] and config.rotations.shape[2] == 4
        assert np.isfinite(config.states).all() and config.side_length > 0
        assert all(0 <= n.start < len(config.states) and 0 <= n.finish < len(config.states) for n in config.notes)


@examples(2)
@given(blob=st.binary(max_size=400), gzipped=st.booleans())
def test_bisk_files_that_are_not_gzip_json(tmp_path_factory, blob, gzipped):
    """Any bytes as a Bisk file, raw or gzipped: configurations, or one line of :class:`BiskError`."""
    from lgm_lite.bisk.loader import BiskError, read_file

    tried("Bisk files (random bytes)", (blob, gzipped))
    path = tmp_path_factory.mktemp("biskbytes") / "bytes.json.gz"
    path.write_bytes(gzip.compress(blob) if gzipped else blob)
    try:
        read_file(path, "dev")
    except BiskError as exc:
        check_one_line(str(exc), f"Bisk bytes {blob[:40]!r}")
