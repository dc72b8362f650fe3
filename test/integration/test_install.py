"""A plain `pip install` of gaze_control into a fresh environment: the suite's parameter files come along.

The tools then find them in the environment's share directory.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import CONFIG, REPO

# What the ROS wheels set when they re-exec this interpreter: not for a child of another environment.
_OURS = ("LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "PYTHONPATH", "GAZE_CONFIG_DIR")


def test_a_pip_install_puts_the_config_in_share_and_the_tools_find_it(tmp_path: Path) -> None:
    # From a copy of the sources: pip builds in the source tree and leaves build/ behind.
    source = tmp_path / "source"
    for part in ("src/gaze_msgs_py", "src/gaze_control", "config"):
        shutil.copytree(REPO / part, source / part, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps",
         str(source / "src" / "gaze_msgs_py"), str(source / "src" / "gaze_control")],
        capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr[-3000:]
    share = venv / "share" / "gaze_control" / "config"
    assert sorted(p.name for p in share.glob("*.yaml")) == sorted(p.name for p in CONFIG.glob("*.yaml"))
    environment = {key: value for key, value in os.environ.items() if key not in _OURS}
    found = subprocess.run(
        [str(python), "-c", "import gaze_control.tools.config_files as c; print(c.__file__); print(c.config_dir())"],
        capture_output=True, text=True, cwd=tmp_path, env=environment, timeout=60)
    assert found.returncode == 0, found.stderr[-3000:]
    module, directory = found.stdout.split()
    assert Path(module).is_relative_to(venv) and Path(directory) == share
