"""Setup of the gaze_control package (colcon ament_python and pip)."""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = "gaze_control"
# The suite's parameter files live at the repository's top (config/); installed, they go to
# share/gaze_control/config, where gaze_control.tools.config_files finds them.
HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = sorted(os.path.relpath(path, HERE) for path in glob.glob(os.path.join(HERE, "..", "..", "config", "*.yaml")))

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},  # PEP 561: the inline type hints are part of the package
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", CONFIG),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # PEP 561: type checkers do not read zipped packages
    description="Estimators, hybrid adaptive controller, bring-up and experiments for the gaze head.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "gaze-bringup = gaze_control.tools.bringup:main",
            "gaze-pulse = gaze_control.tools.pulse:main",
            "parameter_estimator = gaze_control.nodes.parameter_estimator_node:main",
            "state_estimator = gaze_control.nodes.state_estimator_node:main",
            "gaze_controller = gaze_control.nodes.controller_node:main",
            "gaze_vision = gaze_control.nodes.vision_targets_node:main",
            "gaze-experiment = gaze_control.tools.experiments:main",
            "gaze-plot = gaze_control.tools.plot_cli:main",
            "gaze-bag = gaze_control.tools.bag_cli:main",
            "gaze-target = gaze_control.tools.target_cli:main",
            "gaze-estimate = gaze_control.tools.estimate_cli:main",
        ]
    },
)
