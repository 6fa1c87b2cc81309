"""``python -m quadsafe_ros.cli ...``: the same as ``quadsafe ...`` and ``python -m quadsafe_ros ...``."""

import sys

from quadsafe_ros.cli import main

sys.exit(main())
