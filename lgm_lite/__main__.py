"""``python -m lgm_lite``: see :mod:`lgm_lite.cli`."""

import sys

from lgm_lite.cli import main

sys.exit(main())
