"""lgm_lite: a notebook-first reproduction of Stengel-Eskin, Hundt et al. (CoRL 2021).

"Guiding Multi-Step Rearrangement Tasks with Natural Language Instructions".
"""

from __future__ import annotations

import os

__version__ = "0.1.0"

RUN_LEVELS = ("quick", "default", "full")


def run_level() -> str:
    """The run level: ``quick`` when ``LGM_QUICK=1`` (tests, CI), ``full`` when ``LGM_FULL=1``, else ``default``."""
    if os.environ.get("LGM_QUICK", "") not in ("", "0"):
        return "quick"
    if os.environ.get("LGM_FULL", "") not in ("", "0"):
        return "full"
    return "default"
