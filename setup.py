"""ament_python package avoidman_ros.

install_requires stays at setuptools (as in ros2/demos) so ``colcon build`` on a machine with
ROS 2 Jazzy from apt never tries to fetch the PyPI ROS wheels; a pip venv installs the pinned
dependencies from requirements.txt.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "avoidman_ros"

CONSOLE_SCRIPTS = [
    # Tools for a person at a terminal.
    "avoidman-inspect = avoidman_ros.cli.inspect:main",
    "avoidman-run = avoidman_ros.cli.run:main",
    "avoidman-launch = avoidman_ros.cli.launch:main",
    "avoidman-bench = avoidman_ros.cli.bench:main",
    "avoidman-analyze = avoidman_ros.cli.analyze:main",
    "avoidman-experiments = avoidman_ros.cli.experiments:main",
    # Nodes, found by `ros2 run avoidman_ros <name>` in lib/avoidman_ros (setup.cfg).
    "simulator = avoidman_ros.nodes.simulator:main",
    "camera_window = avoidman_ros.nodes.camera_window:main",
    "planner = avoidman_ros.nodes.planner:main",
    "controller = avoidman_ros.nodes.controller:main",
    "recorder = avoidman_ros.nodes.recorder:main",
    "player = avoidman_ros.nodes.player:main",
    "foxglove_bridge = avoidman_ros.nodes.foxglove_bridge:main",
    # camera_window, planner, controller and simulator composed in one process.
    "episode_container = avoidman_ros.nodes.episode_container:main",
]

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE_NAME: ["urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE_NAME + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + PACKAGE_NAME + "/config/experiments", glob("config/experiments/*.yaml")),
        ("share/" + PACKAGE_NAME + "/urdf", glob("avoidman_ros/urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="avoidman_ros developers",
    maintainer_email="dev@avoidman.local",
    description="Avoidance-manipulability preview and predictive control of redundant manipulators",
    license="Apache-2.0",
    tests_require=["pytest"],
    # Optional: the peer of `avoidman-bench --peer pink` (pink's differential IK and two QP
    # solvers).
    extras_require={"peer": ["pin-pink>=3.1", "quadprog", "daqp"]},
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
