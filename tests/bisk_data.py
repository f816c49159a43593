"""Whether the tests and notebooks that read the real Bisk et al. data run, skip or fail (a pytest plugin).

The data has no licence to redistribute, so it is never committed: a fresh clone has none. The items that
need it (tests marked ``@pytest.mark.bisk_data`` and the notebooks in :data:`BISK_NOTEBOOKS`) then skip,
with the loader's advice on where to put the files as the reason. CI sets ``LGM_REQUIRE_BISK=1`` when it
has the data (``.ci/run``), and with that set a missing folder fails those items with one line instead,
so they cannot skip there unnoticed.

:func:`bisk_data_gate` is the one decision; the root ``conftest.py`` loads this module as a plugin.
"""

from __future__ import annotations

import os

import pytest

from lgm_lite.bisk.loader import BiskError, bisk_dir

REQUIRE_VAR = "LGM_REQUIRE_BISK"
MARKER = "bisk_data"
BISK_NOTEBOOKS = frozenset({"07_bisk_blocks.ipynb", "07_bisk_blocks_solutions.ipynb"})
"""Notebooks (by file name) that read the real data: notebook 07 and its worked exercises."""


def missing_reason() -> str | None:
    """None when the loader finds the three files (``LGM_BISK_DIR``, else the cache), without downloading;
    otherwise why not and how to get them (the loader's one line)."""
    try:
        bisk_dir(download_missing=False)
    except BiskError as exc:
        return f"no Bisk data (never committed: it has no licence to redistribute): {exc}"
    return None


def required() -> bool:
    """Whether ``LGM_REQUIRE_BISK`` asks for the data (set, and not empty or ``0``)."""
    return os.environ.get(REQUIRE_VAR, "").strip() not in ("", "0")


def bisk_data_gate() -> str | None:
    """The decision for an item that needs the data: None to run it, or the reason to skip it.

    Fails (one line, no traceback) when the data is missing and ``LGM_REQUIRE_BISK`` is set.
    """
    reason = missing_reason()
    if reason is not None and required():
        pytest.fail(f"{REQUIRE_VAR}={os.environ[REQUIRE_VAR]}, so this may not skip: {reason}", pytrace=False)
    return reason


def needs_bisk_data(item: pytest.Item) -> bool:
    return item.get_closest_marker(MARKER) is not None or item.path.name in BISK_NOTEBOOKS


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", f"{MARKER}: needs the real Bisk et al. data; skips without it ({REQUIRE_VAR})")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Skip the items that need the data when it is absent (the reason shows at each item), unless it is
    required, when :func:`pytest_runtest_setup` fails them instead."""
    gated = [item for item in items if needs_bisk_data(item)]
    if not gated or required():
        return
    reason = bisk_data_gate()
    if reason is not None:
        for item in gated:
            item.add_marker(pytest.mark.skip(reason=reason))


def pytest_runtest_setup(item: pytest.Item) -> None:
    if needs_bisk_data(item):
        reason = bisk_data_gate()
        if reason is not None:
            pytest.skip(reason)
