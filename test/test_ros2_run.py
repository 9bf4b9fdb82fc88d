"""The package as ``colcon build`` installs it, and its nodes as ``ros2 run`` finds and starts them.

A session fixture copies the package sources into a fresh workspace ``ws/src/avoidman_ros`` and
builds it with colcon (colcon-core + colcon-ros, pinned in requirements.txt) using this
interpreter: colcon-ros' ``ament_python`` task runs ``setup.py install`` with ``--install-scripts``
from setup.cfg (``lib/avoidman_ros``) into colcon's default *isolated* layout
``install/avoidman_ros``. The build runs without network (in a private network namespace when
root) and installs no dependencies (``--single-version-externally-managed``; setup.py requires
only setuptools).

The tests then use the environment ``install/setup.sh`` produces (the POSIX twin of
``setup.bash``: it prepends ``install/avoidman_ros`` to ``AMENT_PREFIX_PATH`` and its
site-packages to ``PYTHONPATH``) and:

* resolve every node executable exactly as ``ros2 run`` does (ros2run.api.get_executable_path:
  ``get_package_prefix`` from ament_index_python, then the executable files below
  ``<prefix>/lib/<package>``) in a subprocess;
* check the installed copy is the one imported (not the source tree or an editable install) and
  finds its scenarios through the ament index share directory;
* start ``camera_window`` from its resolved path (as ``ros2 run`` execs it) in a private network
  namespace, wait through the ROS graph until it is up with its ``/camera/targets`` publisher,
  and stop it with SIGINT.

ros2cli is not on PyPI, so ``ros2 run`` itself is replaced by the same lookup code.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from netns import PrivateNetwork

from avoidman_ros.ros_environment import ensure_ament_prefix_path, node_environment

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "avoidman_ros"
#: What colcon needs of the source tree (docs, tests, bags, scripts are not part of the package).
SOURCE_FILES = ("package.xml", "setup.py", "setup.cfg")
SOURCE_DIRECTORIES = ("resource", "avoidman_ros", "config")
#: The node console scripts of setup.py that ``ros2 run avoidman_ros <name>`` must find.
NODE_EXECUTABLES = (
    "simulator",
    "camera_window",
    "planner",
    "controller",
    "recorder",
    "player",
    "episode_container",
)
BUILD_TIMEOUT_S = 300.0
#: How long camera_window may take to show up in the ROS graph with its topics (imports, scenario,
#: discovery, and the compiled kernels: the install tree has no numba cache, so its first node
#: compiles them; 26 s were not enough on a slow, contended VM). Only a failing run waits it out.
GRAPH_TIMEOUT_S = 120.0
SHUTDOWN_TIMEOUT_S = 10.0

#: ros2run.api.get_executable_path / ros2pkg.api.get_prefix_path (ros2cli, Jazzy), verbatim logic.
RESOLVER_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    from ament_index_python.packages import (
        PackageNotFoundError, get_package_prefix, get_package_share_directory)

    package, names = sys.argv[1], sys.argv[2:]
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as error:
        print(json.dumps({"error": f"package not found: {error}"}))
        sys.exit(0)
    executables = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, "lib", package)):
        dirnames[:] = sorted(d for d in dirnames if d[0] != ".")
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                executables.append(path)
    resolved = {}
    for name in names:
        matches = [path for path in executables if os.path.basename(path) == name]
        resolved[name] = matches
    print(json.dumps({
        "prefix": prefix,
        "share": get_package_share_directory(package),
        "resolved": resolved,
        "AMENT_PREFIX_PATH": os.environ.get("AMENT_PREFIX_PATH"),
    }))
    """
)

#: Run with the interpreter of the installed scripts: where does the package come from?
IMPORT_SCRIPT = textwrap.dedent(
    """
    import json
    from importlib.metadata import distribution
    import avoidman_ros
    from avoidman_ros.core.scenario import find_config_directory, list_scenario_names
    print(json.dumps({
        "module": avoidman_ros.__file__,
        "distribution": str(distribution("avoidman-ros").locate_file("")),
        "config": str(find_config_directory()),
        "scenarios": list_scenario_names(),
    }))
    """
)

#: Waits through the ROS graph (no fixed sleeps) for a node and one of its publishers.
PROBE_SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    import rclpy
    from rclpy.node import NodeNameNonExistentError

    node_name, topic, timeout_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
    rclpy.init()
    probe = rclpy.create_node("ros2_run_probe")
    start = time.monotonic()
    names, publishers, seen_s = [], {}, None
    while time.monotonic() - start < timeout_s:
        names = probe.get_node_names()
        if node_name in names:
            if seen_s is None:
                seen_s = time.monotonic() - start
            try:
                publishers = dict(probe.get_publisher_names_and_types_by_node(node_name, "/"))
            except NodeNameNonExistentError:
                publishers = {}
            if topic in publishers:
                break
        # Waits on the probe's own entities: a bounded poll of the graph cache.
        rclpy.spin_once(probe, timeout_sec=0.05)
    print(json.dumps({"names": names, "publishers": publishers, "node_seen_s": seen_s,
                      "elapsed_s": time.monotonic() - start}))
    probe.destroy_node()
    rclpy.shutdown()
    sys.exit(0 if topic in publishers else 1)
    """
)


def _colcon_missing_reason() -> str:
    """'' when ``sys.executable -m colcon`` can build ament_python packages, else why not."""
    missing = [
        module
        for module in ("colcon", "colcon_core", "colcon_ros")
        if importlib.util.find_spec(module) is None
    ]
    if missing:
        return (
            f"colcon is not installed for {sys.executable} (missing {', '.join(missing)}); "
            "pip install -r requirements.txt installs colcon-core and colcon-ros"
        )
    return ""


def _underlay_prefix_path() -> str:
    """The ROS underlay (venv with ROS wheels, or a sourced ROS install) the workspace builds on."""
    value = ensure_ament_prefix_path()
    if not value:
        pytest.skip(
            "no ROS 2 underlay: AMENT_PREFIX_PATH unset and no ament index under sys.prefix"
        )
    return value


def _build_environment(root: Path, underlay: str) -> dict[str, str]:
    environment = dict(os.environ)
    # Chaining to another workspace (COLCON_PREFIX_PATH) or user configuration (~/.colcon)
    # would make the build depend on the machine.
    for name in (
        "COLCON_PREFIX_PATH",
        "COLCON_CURRENT_PREFIX",
        "COLCON_DEFAULTS_FILE",
        "COLCON_EXTENSION_BLOCKLIST",
    ):
        environment.pop(name, None)
    environment["COLCON_HOME"] = str(root / "colcon_home")
    environment["AMENT_PREFIX_PATH"] = underlay
    return environment


def _run_colcon(
    network: PrivateNetwork, root: Path, environment: dict[str, str], *arguments: str
) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "colcon", "--log-base", "log", *arguments]
    return network.run(
        argv, cwd=root, env=environment, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S
    )


def _colcon_failure(completed: subprocess.CompletedProcess, root: Path) -> str:
    text = (
        f"exit {completed.returncode}\n--- stdout\n{completed.stdout}"
        f"\n--- stderr\n{completed.stderr}"
    )
    colcon_log = root / "log" / "latest_build" / "logger_all.log"
    if colcon_log.is_file():
        text += f"\n--- {colcon_log}\n{colcon_log.read_text()[-8000:]}"
    return text


def _sourced_environment(setup_script: Path, base: dict[str, str]) -> dict[str, str]:
    """``base`` after ``. install/setup.sh`` (what a user's shell has before ``ros2 run``)."""
    dump = "import json, os; print(json.dumps(dict(os.environ)))"
    completed = subprocess.run(
        ["sh", "-c", '. "$1" && exec "$2" -c "$3"', "sh", str(setup_script), sys.executable, dump],
        env=base,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert completed.returncode == 0, f"sourcing {setup_script} failed:\n{completed.stderr}"
    return json.loads(completed.stdout)


@pytest.fixture(scope="session")
def workspace(tmp_path_factory):
    """The package built by colcon into a temporary workspace (once per session)."""
    reason = _colcon_missing_reason()
    if reason:
        pytest.skip(reason)
    underlay = _underlay_prefix_path()
    root = tmp_path_factory.mktemp("ros2_run_ws")
    source = root / "src" / PACKAGE
    source.mkdir(parents=True)
    for name in SOURCE_FILES:
        shutil.copy2(REPO_ROOT / name, source / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "bags", ".venv")
    for name in SOURCE_DIRECTORIES:
        shutil.copytree(REPO_ROOT / name, source / name, ignore=ignore)

    environment = _build_environment(root, underlay)
    with PrivateNetwork() as network:
        started = time.monotonic()
        built = _run_colcon(
            network,
            root,
            environment,
            "build",
            "--base-paths",
            "src",
            "--build-base",
            "build",
            "--install-base",
            "install",
            "--executor",
            "sequential",
            # setup.py's output into the captured stdout (shown when the build fails).
            "--event-handlers",
            "console_direct+",
        )
        build_seconds = time.monotonic() - started
        offline = network.isolated
    assert built.returncode == 0, _colcon_failure(built, root)

    install = root / "install"
    layout = (install / ".colcon_install_layout").read_text().strip()
    prefix = install / PACKAGE if layout == "isolated" else install
    base = dict(os.environ)
    base["AMENT_PREFIX_PATH"] = underlay
    for name in ("COLCON_PREFIX_PATH", "COLCON_CURRENT_PREFIX"):
        base.pop(name, None)
    sourced = _sourced_environment(install / "setup.sh", base)
    # Where colcon's Python build task installs packages below a prefix
    # (lib/pythonX.Y/site-packages).
    from colcon_core.python_install_path import get_python_install_path

    site_packages = get_python_install_path("purelib", {"base": str(prefix)})
    return SimpleNamespace(
        root=root,
        install=install,
        layout=layout,
        prefix=prefix,
        site_packages=site_packages,
        underlay=underlay,
        build_seconds=build_seconds,
        built_offline=offline,
        environment=sourced,
    )


def _run_in(workspace, argv, **kwargs) -> subprocess.CompletedProcess:
    """Run with the sourced workspace environment, away from the source tree (no cwd imports)."""
    return subprocess.run(
        argv,
        env=workspace.environment,
        cwd=workspace.root,
        capture_output=True,
        text=True,
        timeout=60,
        **kwargs,
    )


# -- the build ---------------------------------------------------------------------------------


def test_colcon_builds_an_isolated_ament_python_install(workspace, record_property):
    record_property("colcon_build_seconds", round(workspace.build_seconds, 2))
    record_property("colcon_build_offline", workspace.built_offline)
    print(
        f"colcon build: {workspace.build_seconds:.2f} s, layout {workspace.layout}, offline "
        f"{workspace.built_offline}"
    )
    # colcon-ros' ament_python task (build type from package.xml) added the hook that puts the
    # package on AMENT_PREFIX_PATH; a plain Python build would not.
    hook = workspace.prefix / "share" / PACKAGE / "hook" / "ament_prefix_path.dsv"
    assert hook.read_text().strip() == "prepend-non-duplicate;AMENT_PREFIX_PATH;"
    assert workspace.layout == "isolated"
    share = workspace.prefix / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").read_bytes() == (
        REPO_ROOT / "package.xml"
    ).read_bytes()
    for scenario in sorted((REPO_ROOT / "config" / "scenarios").glob("*.yaml")):
        assert (share / PACKAGE / "config" / "scenarios" / scenario.name).is_file(), scenario.name
    assert (share / PACKAGE / "config" / "scenarios" / "planar_af.yaml").is_file()
    assert (workspace.site_packages / PACKAGE / "__init__.py").is_file()
    # Nothing was built into or next to the source package.
    assert not list((workspace.root / "src" / PACKAGE).glob("*.egg-info"))


def test_setup_script_prepends_the_package_to_the_ament_and_python_paths(workspace):
    environment = workspace.environment
    assert environment["AMENT_PREFIX_PATH"] == os.pathsep.join(
        [str(workspace.prefix), workspace.underlay]
    )
    assert environment["PYTHONPATH"].split(os.pathsep)[0] == str(workspace.site_packages)


# -- ros2 run's lookup ---------------------------------------------------------------------------


def test_ros2_run_resolves_every_node_executable(workspace):
    completed = _run_in(
        workspace, [sys.executable, "-c", RESOLVER_SCRIPT, PACKAGE, *NODE_EXECUTABLES]
    )
    assert completed.returncode == 0, completed.stderr
    answer = json.loads(completed.stdout)
    assert "error" not in answer, answer
    assert Path(answer["prefix"]) == workspace.prefix
    assert Path(answer["share"]) == workspace.prefix / "share" / PACKAGE
    executable_directory = workspace.prefix / "lib" / PACKAGE
    for name in NODE_EXECUTABLES:
        matches = answer["resolved"][name]
        # ros2run: no match -> "No executable found", several -> MultipleExecutables.
        assert matches == [str(executable_directory / name)], (name, matches)
        path = Path(matches[0])
        assert path.is_file() and os.access(path, os.X_OK), path
        # ros2 run execs the file: its shebang must be this (venv) interpreter, which has rclpy.
        shebang = path.read_bytes().split(b"\n", 1)[0]
        assert shebang == b"#!" + os.fsencode(sys.executable), (name, shebang)


def test_installed_package_is_imported_and_finds_its_installed_config(workspace):
    completed = _run_in(workspace, [sys.executable, "-c", IMPORT_SCRIPT])
    assert completed.returncode == 0, completed.stderr
    answer = json.loads(completed.stdout)
    # Not the source tree (or an editable install of it): PYTHONPATH from setup.sh comes first.
    assert Path(answer["module"]) == workspace.site_packages / PACKAGE / "__init__.py", answer
    assert Path(answer["distribution"]) == workspace.site_packages, answer
    # core/scenario.py: no config/ next to site-packages, so the ament index share directory.
    assert Path(answer["config"]) == workspace.prefix / "share" / PACKAGE / "config", answer
    assert "planar_af" in answer["scenarios"]


# -- ros2 run avoidman_ros camera_window ---------------------------------------------------------


def test_ros2_run_camera_window_joins_the_graph_and_stops_on_sigint(workspace, tmp_path):
    executable = workspace.prefix / "lib" / PACKAGE / "camera_window"
    environment = node_environment(
        random.SystemRandom().randint(100, 200), base=workspace.environment
    )
    environment["PYTHONUNBUFFERED"] = "1"
    environment["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    probe_path = tmp_path / "probe.py"
    probe_path.write_text(PROBE_SCRIPT)
    node_out = open(tmp_path / "camera_window.out", "w")  # noqa: SIM115 (closed below)
    node_err = open(tmp_path / "camera_window.err", "w")  # noqa: SIM115

    def node_logs() -> str:
        node_out.flush()
        node_err.flush()
        return (
            f"--- camera_window stdout\n{(tmp_path / 'camera_window.out').read_text()}"
            f"\n--- camera_window stderr\n{(tmp_path / 'camera_window.err').read_text()}"
        )

    with PrivateNetwork() as network:
        node = network.popen(
            [executable, "--ros-args", "-p", "scenario:=planar_af", "-p", "mode:=local"],
            env=environment,
            cwd=tmp_path,
            stdout=node_out,
            stderr=node_err,
        )
        probe = network.popen(
            [sys.executable, probe_path, "camera_window", "/camera/targets", str(GRAPH_TIMEOUT_S)],
            env=environment,
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + GRAPH_TIMEOUT_S + 10.0
            while probe.poll() is None:
                if node.poll() is not None:
                    pytest.fail(
                        f"camera_window exited with {node.returncode} before the probe saw "
                        f"it\n{node_logs()}"
                    )
                if time.monotonic() > deadline:
                    pytest.fail(f"probe did not finish\n{node_logs()}")
                try:
                    probe.wait(timeout=0.1)
                except subprocess.TimeoutExpired:
                    pass
            probe_out, probe_err = probe.communicate()
            assert probe.returncode == 0, f"probe: {probe_out}\n{probe_err}\n{node_logs()}"
            graph = json.loads(probe_out)
            assert "camera_window" in graph["names"], graph
            assert graph["publishers"]["/camera/targets"] == ["nav_msgs/msg/Path"], graph

            node.send_signal(signal.SIGINT)
            try:
                returncode = node.wait(timeout=SHUTDOWN_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                pytest.fail(
                    f"camera_window did not exit within {SHUTDOWN_TIMEOUT_S} s of "
                    f"SIGINT\n{node_logs()}"
                )
            assert returncode == 0, node_logs()
        finally:
            for process in (probe, node):
                if process.poll() is None:
                    process.kill()
                    process.wait()
            node_out.close()
            node_err.close()
