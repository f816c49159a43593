"""Errors and progress stay short (issue 27, points 5 and 6).

* :func:`lgm_lite.cli_support.shorten` shows a long value by its start, its end and its length, and the
  command line's errors use it: a 10,000-character command, colour list, choice or number comes back
  in a line of a few hundred characters at most.
* ``--no-progress`` silences every bar, the text encoder's ``Loading weights`` included.
* ``bisk eval`` checks its checkpoint card and its data before it loads MiniLM.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lgm_lite.cli_support import error_line, progress_bars, short_line, shorten
from tests.cli_helpers import run_main

REPO = Path(__file__).resolve().parents[1]
LONG = "put the red block on the blue block " * 278  # 10,008 characters, more than MiniLM can read
FAR = "please fly me to the moon and back, and then " * 8  # 360 characters the reader reads and refuses
LINE = 300


# -- shorten ------------------------------------------------------------------------------------------------------
def test_shorten_leaves_a_short_value_as_repr_shows_it():
    assert shorten("red") == "'red'"
    assert shorten("it's") == '"it\'s"'
    assert shorten(12) == "12" and shorten(None) == "None"
    assert shorten("x" * 78) == repr("x" * 78)  # 80 with its quotes: still whole


@pytest.mark.parametrize("value", ["a" * 10_000, LONG, "\x00\n" * 3000, "\U0001f600" * 500, "é" * 81])
def test_shorten_keeps_the_start_the_end_and_the_length_of_a_long_text(value):
    shown = shorten(value)
    suffix = f" ({len(value)} characters)"
    assert len(shown) <= 80 and shown.endswith(suffix), shown
    body = shown[: -len(suffix)]
    assert "..." in body and body.startswith(repr(value)[:6]) and body.endswith(repr(value)[-6:]), body


def test_shorten_shows_other_values_by_their_repr():
    shown = shorten(list(range(5000)))
    assert shown.startswith("[0, 1, 2") and "4999]" in shown and len(shown) <= 80


def test_shorten_takes_another_limit():
    assert len(shorten("b" * 1000, limit=40)) <= 40 and "(1000 characters)" in shorten("b" * 1000, limit=40)


def test_short_line_shortens_long_quoted_values_and_nothing_else():
    message = f"argument --model: invalid choice: {'z' * 10_000!r} (choose from 'unet', 'transformer')"
    line = short_line(message)
    assert len(line) < 200 and line.endswith("(choose from 'unet', 'transformer')")
    assert "(10000 characters)" in line
    prose = "the checkpoint's card names " + "w" * 200 + " and the world's colours"
    assert short_line(prose) == prose  # apostrophes inside words quote nothing


def test_short_line_keeps_the_start_and_end_of_a_long_unquoted_line():
    line = short_line("unrecognized arguments: " + " ".join(["abc"] * 3000) + "; expected none")
    assert len(line) <= LINE and line.startswith("unrecognized arguments: abc") and line.endswith("expected none")


def test_error_line_is_the_first_line_shortened():
    assert error_line(ValueError(f"bad {'q' * 500!r}\nmore detail")).startswith("bad 'qqq")
    assert "\n" not in error_line(ValueError("one\ntwo")) and error_line(KeyError()) == "KeyError"


# -- the command line: a 10k-character value gives a short line ---------------------------------------------------
@pytest.mark.parametrize(
    "argv, needle",
    [
        (["reader", "read", "--no-progress", LONG], "the command 'put the red block"),
        (["reader", "read", "--no-progress", LONG], "is too long (2226 word pieces); expected at most 512"),
        (["guide", "--no-progress", "--model", "reference", "--command", LONG], "is too long"),
        (["guide", "run", "--no-progress", "--model", "reference", LONG], "is too long"),
        (["reader", "read", "--no-progress", FAR], "cannot carry out 'please fly me to the moon"),
        (["guide", "--no-progress", "--model", "reference", "--command", FAR],
         "cannot carry out 'please fly me to the moon"),
        (["guide", "--model", "reference", "--colors", "r" * 10_000, "--command", "stack the red block on the blue"],
         "(10000 characters)"),
        (["guide", "--model", "m" * 10_000], "invalid choice"),
        (["world", "bench", "--seed", "1" * 10_000], "is not a usable seed"),
        (["world", "bench", "--trials", "-" + "9" * 3000], "is too small"),
        (["masker", "train", "--model", "unet", "--train-on", "rows", "--out", "x", "--dropout", "d" * 10_000],
         "is not a finite number"),
        (["bisk", "grid", "--only", "c" * 10_000, "--results", "{tmp}/t7.json"], "unknown cell"),
        (["commands", "stats", "--data", "p" * 10_000, "q" * 10_000], "two dataset folders"),
        (["world", "bench", "--results", "/" + "r" * 10_000], "(10001 characters)"),
    ],
)
def test_a_ten_thousand_character_value_gives_one_short_line(argv, needle, tmp_path, capsys):
    code, _, err = run_main([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert code == 2 and len(err) == 1, err[:3]
    assert needle in err[0] and len(err[0]) <= LINE, err[0][:400]


# -- --no-progress silences every bar ----------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:Cannot enable progress bars")  # Hugging Face's download bars: not ours to enable
def test_progress_bars_off_silences_transformers_bars_and_puts_them_back(capsys):
    from transformers.utils import logging as hf_logging

    hf_logging.enable_progress_bar()
    with progress_bars(False):
        assert os.environ["HF_HUB_DISABLE_PROGRESS_BARS"] == "1" and os.environ["TQDM_DISABLE"] == "1"
        for _ in hf_logging.tqdm(range(3), desc="Loading weights"):
            pass
    assert "Loading weights" not in capsys.readouterr().err
    assert hf_logging.is_progress_bar_enabled() and "TQDM_DISABLE" not in os.environ
    for _ in hf_logging.tqdm(range(3), desc="Loading weights"):
        pass
    assert "Loading weights" in capsys.readouterr().err  # outside the block the bar is drawn, so the test can fail


def test_no_progress_prints_no_bar_not_even_minilms(tmp_path):
    results = tmp_path / "g.json"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    env.pop("HF_HUB_DISABLE_PROGRESS_BARS", None)
    env.pop("TQDM_DISABLE", None)
    proc = subprocess.run([sys.executable, "-m", "lgm_lite", "guide", "--model", "reference", "--seed", "1001",
                           "--command", "stack the brown block on the red block", "--json", "--no-progress",
                           "--results", str(results)], env=env, capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Loading weights" not in proc.stderr and "%|" not in proc.stderr and "\r" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip() and "pybullet build time" not in line]
    assert lines == [f"wrote {results}"], proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["commands"][0]["done"]


# -- bisk eval: the card and the data before MiniLM --------------------------------------------------------------
def fake_checkpoint(folder: Path, card: dict) -> Path:
    """A checkpoint whose card is ``card`` (inside the file, as every checkpoint is written); its one tensor is
    never read when the data is refused first."""
    import torch

    from lgm_lite.checkpoints import write_checkpoint

    write_checkpoint({"unused": torch.zeros(1)}, folder / "ck", card)
    return folder / "ck"


@pytest.fixture
def no_model(monkeypatch):
    """Loading a masker (and so MiniLM) fails the test."""
    import lgm_lite.masker.embeddings
    import lgm_lite.masker.model

    def loaded(*args, **kwargs):
        raise AssertionError("a model loaded before the data was checked")

    monkeypatch.setattr(lgm_lite.masker.embeddings.MiniLM, "__init__", loaded)
    monkeypatch.setattr(lgm_lite.masker.model, "load_masker", loaded)


def test_bisk_eval_checks_its_data_before_it_loads_minilm(tmp_path, capsys, no_model):
    card = {"kind": "masker", "model": "transformer", "embed": "static",
            "bisk_run": {"model": "transformer", "embed": "static", "input": "state", "patch": 4,
                         "reconstruction": True, "feasible": False, "recipe": "paper"}}  # fmt: skip
    checkpoint = fake_checkpoint(tmp_path, card)
    code, out, err = run_main(["bisk", "eval", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "none"),
                               "--no-progress"], capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "lacks" in err[0] and "none" in err[0], err
    assert out == ""


def test_bisk_eval_refuses_a_checkpoint_not_trained_on_bisk_before_the_data(tmp_path, capsys, no_model):
    checkpoint = fake_checkpoint(tmp_path, {"kind": "masker", "model": "unet", "embed": "learned",
                                            "vocabulary": ["<pad>", "<unk>", "block"]})  # fmt: skip
    code, _, err = run_main(["bisk", "eval", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "none")],
                            capsys)  # fmt: skip
    assert code == 2 and len(err) == 1 and "was not trained on the Bisk data" in err[0], err
