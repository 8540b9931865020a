"""mls: one ament_python package. `colcon build` on a full ROS 2 Jazzy install, or `pip install -e .`
in a plain virtual environment (what ./dev does). Versions are pinned in requirements.txt."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mls"

# Node executables (`ros2 run mls <name>`) and the `mls` command.
NODES = {
    "mls": "mls.cli:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["mls", "mls.*", "mls_sim", "mls_sim.*", "mls_driver", "mls_driver.*",
                                    "mls_fusion", "mls_fusion.*", "mls_georef", "mls_georef.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + PACKAGE + "/config/fields", glob("config/fields/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
    ],
    install_requires=["numpy", "scipy", "pyserial", "rosbags", "mcap", "PyYAML", "pymap3d", "pyproj",
                      "laspy", "matplotlib", "psutil"],
    python_requires=">=3.11,<3.14",
    zip_safe=True,
    maintainer="mls developers",
    description="Backpack MLS acquisition and georeferencing on ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in NODES.items()]},
)
