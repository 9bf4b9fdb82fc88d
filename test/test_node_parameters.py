"""The example parameter file parses with rcl's own parser and names real node parameters."""

import subprocess
import sys
from pathlib import Path

from avoidman_ros.ros_environment import node_environment
from netns import PrivateNetwork

CONFIG = Path(__file__).resolve().parent.parent / "config" / "nodes.yaml"


def test_example_params_file_is_accepted_by_rcl():
    script = (
        "from avoidman_ros.ros_environment import ensure_ament_prefix_path; ensure_ament_prefix_path()\n"
        "import rclpy\n"
        f"rclpy.init(args=['--ros-args', '--params-file', {str(CONFIG)!r}])\n"
        "rclpy.shutdown()\n"
        "print('ok')\n"
    )
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == "ok"


def test_bad_node_parameter_exits_2_with_one_line():
    command = [sys.executable, "-m", "avoidman_ros.nodes.camera_window", "--ros-args", "-p", "scenario:=planar_af", "-p", "mode:=warp"]
    with PrivateNetwork() as network:
        completed = network.run(command, capture_output=True, text=True, timeout=60, env=node_environment(201))
    assert completed.returncode == 2
    assert completed.stderr.strip().splitlines()[-1] == "camera_window: error: parameter 'mode': unknown mode 'warp'; expected one of local, potential, single_preview, multi_preview, predictive1, predictive2, path_planning"
