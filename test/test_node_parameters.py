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


#: run_node with factories that fail the ways a node being built fails on Ctrl-C (rclpy's SIGINT
#: handler shuts the context down first), and with a real failure.
INTERRUPTED_FACTORIES = """
import sys
import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from std_msgs.msg import String
from avoidman_ros.nodes.graph import run_node

def interrupted():
    raise KeyboardInterrupt

def context_shut_down():
    node = Node("being_built")
    rclpy.get_default_context().try_shutdown()  # what rclpy's SIGINT handler does
    node.create_publisher(String, "/late", 10)  # RCLError: the context is invalid

def compilation_cut_short():
    rclpy.get_default_context().try_shutdown()
    raise RuntimeError("no compiled object yet")  # numba, when the interrupt landed in a compilation

def broken():
    raise rclpy_implementation.RCLError("a real failure")

print(run_node("interrupted", interrupted, []), run_node("context_shut_down", context_shut_down, []),
      run_node("compilation_cut_short", compilation_cut_short, []), flush=True)
try:
    run_node("broken", broken, [])
except rclpy_implementation.RCLError as error:
    print("raised", error, flush=True)
"""


def test_ctrl_c_while_the_node_is_still_being_built_stops_it_cleanly():
    """A Ctrl-C that lands in the constructor (a cold start compiles its kernels for tens of
    seconds on a slow host) exits 0 like one while spinning; an RCLError with the context still
    up is a real failure and propagates."""
    with PrivateNetwork() as network:
        completed = network.run([sys.executable, "-c", INTERRUPTED_FACTORIES], capture_output=True, text=True,
                                timeout=120, env=node_environment(203))
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert completed.stdout.splitlines() == ["0 0 0", "raised a real failure"], completed.stdout + completed.stderr[-3000:]
    assert "Traceback" not in completed.stderr, completed.stderr[-3000:]
