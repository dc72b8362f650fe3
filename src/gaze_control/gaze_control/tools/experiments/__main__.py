"""`python -m gaze_control.tools.experiments`: gaze-experiment."""

import sys

from gaze_control.tools.experiments.cli import main

sys.exit(main())
