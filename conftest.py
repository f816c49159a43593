"""Test configuration (at the root, so it also applies to `pytest notebooks/...`): the quick run level,
and the gate for the items that need the real Bisk data (``tests/bisk_data.py``: they skip without it,
and fail instead when ``LGM_REQUIRE_BISK`` is set, as CI does when it has the data).

Setting ``LGM_QUICK`` here also reaches the notebooks that nbmake executes,
because their kernels inherit this process's environment.
"""

import os

os.environ.setdefault("LGM_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

pytest_plugins = ["tests.bisk_data"]
