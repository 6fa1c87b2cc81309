import sys

from quadsafe_ros.cli import main

sys.exit(main())
