"""`python -m gaze_control.tools.bench`."""

import sys

from gaze_control.tools.bench.cli import main

sys.exit(main())
