"""Where the suite's parameter files are: `config/` of a repository checkout, or the installed share dir.

setup.py installs `config/*.yaml` to `<prefix>/share/gaze_control/config` (a venv, `pip install
--user`, a colcon install space); in a checkout, or an editable install of one, they are the
repository's `config/`. `GAZE_CONFIG_DIR` overrides both.
"""

from __future__ import annotations

import os
import site
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from gaze_msgs_py.errors import GazeError

ENVIRONMENT = "GAZE_CONFIG_DIR"
SHARE = Path("share") / "gaze_control" / "config"
MARKERS = ("suite.yaml", "head_3c.yaml")  # what makes a directory the suite's config


class ConfigNotFound(GazeError):
    """No directory with the suite's parameter files; the message lists where it looked."""


def _is_config(directory: Path) -> bool:
    return all((directory / name).is_file() for name in MARKERS)


def candidates(module: Path, prefixes: Iterable[Path]) -> list[Path]:
    """Where to look, in order: `config/` beside each ancestor of `module`, then each prefix's share dir.

    An ancestor with `config/` is a checkout's root; one with `share/gaze_control/config` is the
    prefix the package was installed into (the module lives in its lib/.../site-packages).
    """
    found: list[Path] = []
    for ancestor in module.resolve().parents:
        found += [ancestor / "config", ancestor / SHARE]
    found += [Path(prefix) / SHARE for prefix in prefixes]
    return list(dict.fromkeys(found))


def config_dir(*, module: Path = Path(__file__), prefixes: Sequence[Path] | None = None,
               environment: dict[str, str] | None = None) -> Path:
    """The directory of the suite's parameter files (ConfigNotFound, naming where it looked, if none)."""
    environment = dict(os.environ) if environment is None else environment
    if ENVIRONMENT in environment:
        chosen = Path(environment[ENVIRONMENT])
        if not _is_config(chosen):
            raise ConfigNotFound(f"{ENVIRONMENT}={chosen}: no {' and '.join(MARKERS)} there")
        return chosen
    if prefixes is None:
        prefixes = [Path(sys.prefix), Path(site.getuserbase())]
    looked = candidates(module, prefixes)
    for directory in looked:
        if _is_config(directory):
            return directory
    raise ConfigNotFound(
        f"no directory with the suite's parameter files ({', '.join(MARKERS)}); "
        f"looked in {', '.join(map(str, looked))}. "
        f"Install the package (its config goes to <prefix>/{SHARE}), set {ENVIRONMENT}, or pass the files "
        "explicitly (--params)")


def config_file(name: str) -> Path:
    """A parameter file of the suite by name, e.g. `suite.yaml`, `head_3c.yaml`."""
    path = config_dir() / name
    if not path.is_file():
        raise ConfigNotFound(f"{path}: no such parameter file of the suite")
    return path
