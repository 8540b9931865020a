"""mls: one ament_python package. `colcon build` on a full ROS 2 Jazzy install, or `pip install -e .`
in a plain virtual environment (what ./dev does). Versions are pinned in requirements.txt."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mls"

# The `mls` command and every node executable (`ros2 run mls <name>_node`); mls/graph.py lists the
# nodes, and test/test_graph.py checks that these entries match it.
NODES = {
    "mls": "mls.cli:main",
    "bridge_node": "mls_driver.bridge.node:main",
    "hokuyo_node": "mls_driver.hokuyo.node:main",
    "gnss_node": "mls_driver.gnss.node:main",
    "fusion_node": "mls_fusion.node:main",
    "georef_node": "mls_georef.node:main",
    "recorder_node": "mls.record:main",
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
