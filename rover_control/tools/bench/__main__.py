"""``python -m rover_control.tools.bench <name>`` is ``rover_bench <name>``."""

import sys

from rover_control.tools.bench.cli import main

sys.exit(main())
