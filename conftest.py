"""Test configuration (at the root, so it also applies to `pytest notebooks/...`): the quick run level,
and the gate for the items that need the real Bisk data (``tests/bisk_data.py``: they skip without it,
and fail instead when ``LGM_REQUIRE_BISK`` is set, as CI does when it has the data).

It also holds the fixtures that several test modules share.

Setting ``LGM_QUICK`` here also reaches the notebooks that nbmake executes,
because their kernels inherit this process's environment.
"""

import os

import pytest

os.environ.setdefault("LGM_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

pytest_plugins = ["tests.bisk_data", "tests.fuzz"]


@pytest.fixture(scope="session")
def oracle_commands(tmp_path_factory):
    """A tiny ``commands build`` per task (16 oracle pairs, seed 0) in DIR/rows and DIR/stacks, built once."""
    from lgm_lite.commands.build import build_dataset

    root = tmp_path_factory.mktemp("commands")
    for task in ("rows", "stacks"):
        build_dataset(task, root / task, seed=0, pairs=16, source="oracle", progress=False)
    return root


@pytest.fixture(autouse=True)
def _close_figures():
    """Close every matplotlib figure a test left open, so that a whole run never holds more than one test's."""
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
