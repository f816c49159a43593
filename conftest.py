"""Test configuration (at the root, so it also applies to `pytest notebooks/...`): the quick run level.

Setting ``LGM_QUICK`` here also reaches the notebooks that nbmake executes,
because their kernels inherit this process's environment.
"""

import os

os.environ.setdefault("LGM_QUICK", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
