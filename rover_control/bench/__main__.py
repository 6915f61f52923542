"""``python -m rover_control.bench <name>`` is ``rover_bench <name>``."""

import sys

from rover_control.bench.cli import main

sys.exit(main())
