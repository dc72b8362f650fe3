"""Setup of the gaze_msgs_py package (colcon ament_python and pip)."""

from setuptools import find_packages, setup

PACKAGE = "gaze_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "fastdds_profiles.xml"]},  # py.typed: PEP 561; the DDS profile (discovery.py)
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # PEP 561: type checkers do not read zipped packages
    description="Wire contract of the gaze head: topic names, message types, QoS, conversions and validation.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={"console_scripts": []},
)
