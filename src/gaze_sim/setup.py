"""Setup of the gaze_sim package (colcon ament_python and pip)."""

from setuptools import find_packages, setup

PACKAGE = "gaze_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},  # PEP 561: the inline type hints are part of the package
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # PEP 561: type checkers do not read zipped packages
    description="Simulated pan-tilt motor/encoder driver: the plant of eq. (5) with saturation and quantisation.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={"console_scripts": ["gaze_sim = gaze_sim.node:main", "gaze_sim_heads = gaze_sim.heads:main"]},
)
