"""`make demo`: bring up the simulated head (lockstep) and show it answering an open-loop pulse."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from gaze_control.bringup import Suite
from gaze_control.pulse import main as pulse_main


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", action="append", type=Path, required=True, metavar="FILE")
    options = parser.parse_args(argv)
    suite = Suite([path.resolve() for path in options.params], lockstep=True)
    suite.start()
    print(f"demo: simulated head up ({', '.join(c.name for c in suite.children)}, lockstep); "
          "pulse of +2 A (pan) and -2 A (tilt) for 50 ms from t = 20 ms:", flush=True)
    try:
        status = pulse_main(["gaze-pulse"])
    finally:
        codes = suite.stop()
    print("demo: stopped " + ", ".join(f"{name} (exit {code})" for name, code in codes.items()))
    return status or max(codes.values(), default=0)


if __name__ == "__main__":
    sys.exit(main())
