from setuptools import find_packages, setup

PACKAGE = "gaze_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Estimators, hybrid adaptive controller, bring-up and experiments for the gaze head.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={"console_scripts": ["gaze-bringup = gaze_control.bringup:main", "gaze-pulse = gaze_control.pulse:main"]},
)
