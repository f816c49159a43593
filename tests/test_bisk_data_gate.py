"""The gate for the items that need the real Bisk data (tests/bisk_data.py): run when it is here, skip with
the loader's advice when it is not, fail with one line when it is not and ``LGM_REQUIRE_BISK`` is set."""

from __future__ import annotations

import json

import pytest

from lgm_lite.bisk.loader import FILES
from tests.bisk_data import BISK_NOTEBOOKS, bisk_data_gate

pytest_plugins = ["pytester"]
NOTEBOOK = sorted(BISK_NOTEBOOKS)[0]
"""One of the gated notebooks, the same in every process (a set's order of strings changes with the hash seed)."""


@pytest.fixture
def no_data(tmp_path, monkeypatch):
    """No files anywhere the loader looks: an empty cache, and ``LGM_BISK_DIR`` and ``LGM_REQUIRE_BISK`` unset."""
    monkeypatch.setenv("LGM_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LGM_BISK_DIR", raising=False)
    monkeypatch.delenv("LGM_REQUIRE_BISK", raising=False)
    return tmp_path


def test_absent_data_gives_a_skip_reason_that_says_where_to_put_it(no_data, monkeypatch):
    reason = bisk_data_gate()
    for needle in ("LGM_BISK_DIR", str(no_data / "cache" / "bisk"), *FILES.values(), "GroundedLanguage"):
        assert needle in reason
    monkeypatch.setenv("LGM_BISK_DIR", str(no_data / "empty"))
    assert f"LGM_BISK_DIR='{no_data / 'empty'}' lacks trainset_v2.json.gz" in bisk_data_gate()
    monkeypatch.setenv("LGM_REQUIRE_BISK", "0")
    assert bisk_data_gate(), "0 does not require the data"


def test_absent_data_fails_in_one_line_when_required(no_data, monkeypatch):
    monkeypatch.setenv("LGM_REQUIRE_BISK", "1")
    with pytest.raises(pytest.fail.Exception) as info:
        bisk_data_gate()
    message = str(info.value)
    assert message.startswith("LGM_REQUIRE_BISK=1, so this may not skip: ") and "\n" not in message
    assert "LGM_BISK_DIR" in message and not info.value.pytrace


def test_present_data_runs_without_downloading(no_data, monkeypatch):
    folder = no_data / "bisk"
    folder.mkdir()
    for name in FILES.values():
        (folder / name).write_bytes(b"")  # the gate only looks for the files; reading them is the tests' business
    monkeypatch.setenv("LGM_BISK_DIR", str(folder))
    monkeypatch.setenv("LGM_REQUIRE_BISK", "1")
    assert bisk_data_gate() is None
    monkeypatch.delenv("LGM_BISK_DIR")
    monkeypatch.setenv("LGM_CACHE", str(no_data))  # the cache's bisk folder is the same one
    assert bisk_data_gate() is None


def write_items(pytester: pytest.Pytester) -> None:
    """A marked test, an unmarked one and a notebook named like the Bisk notebook (never executed here)."""
    pytester.makepyfile(
        test_items="""
        import pytest

        @pytest.mark.bisk_data
        def test_needs_data():
            pass

        def test_synthetic():
            pass
    """
    )
    notebook = {"cells": [], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    pytester.path.joinpath(NOTEBOOK).write_text(json.dumps(notebook))


def test_marked_tests_and_the_bisk_notebook_skip_with_the_reason(no_data, pytester):
    write_items(pytester)
    result = pytester.runpytest_inprocess("-p", "tests.bisk_data", "--nbmake", "-rs", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, skipped=2)
    for item in ("test_items.py:*", NOTEBOOK):  # each skip names its item and how to get the data
        result.stdout.fnmatch_lines([f"SKIPPED [[]1[]] {item}: no Bisk data *set LGM_BISK_DIR to it*"])


def test_marked_tests_and_the_bisk_notebook_fail_when_the_data_is_required(no_data, pytester, monkeypatch):
    write_items(pytester)
    monkeypatch.setenv("LGM_REQUIRE_BISK", "1")
    result = pytester.runpytest_inprocess("-p", "tests.bisk_data", "--nbmake", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1, errors=2)
    assert result.ret != 0
    failures = [line for line in result.stdout.lines if line.startswith("LGM_REQUIRE_BISK=1, so this may not skip: ")]
    assert len(failures) == 2 and "Traceback" not in result.stdout.str()
