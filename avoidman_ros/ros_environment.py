"""Process environment for ROS 2: ament index location and loopback-only DDS settings.

A pip venv with the PyPI ROS 2 wheels installs the ament index under ``sys.prefix/share`` but
sets no ``AMENT_PREFIX_PATH`` (that is ``setup.bash``'s job in an apt install), so
``ament_index_python`` and the rmw loader would find nothing. :func:`ensure_ament_prefix_path`
fills that gap; console scripts call it before importing rclpy or message packages.

:func:`node_environment` builds the environment of a node process started by a test or the
launcher: discovery stays on the loopback interface and each run gets its own domain id, so
concurrent runs (and other machines on the network) never see each other's topics.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from pathlib import Path

#: Largest domain id for which Fast DDS can compute its UDP ports (7400 + 250 * id + offsets
#: must stay below 65536); ROS 2 documents 0..232 as the valid range on Linux.
MAX_DOMAIN_ID = 232


def _venv_prefix_with_ament_index() -> str | None:
    """``sys.prefix`` when it holds an ament index (pip venv with ROS wheels), else None."""
    if (Path(sys.prefix) / "share" / "ament_index").is_dir():
        return sys.prefix
    return None


def ensure_ament_prefix_path() -> str | None:
    """Set ``AMENT_PREFIX_PATH`` to ``sys.prefix`` when it is unset or empty and a venv index exists.

    An existing non-empty value is never changed: a sourced ROS installation (apt, colcon
    workspace) knows better than we do.

    Returns:
        The value of ``AMENT_PREFIX_PATH`` after the call (None if still unset).
    """
    current = os.environ.get("AMENT_PREFIX_PATH", "")
    if current:
        return current
    prefix = _venv_prefix_with_ament_index()
    if prefix is not None:
        os.environ["AMENT_PREFIX_PATH"] = prefix
    return os.environ.get("AMENT_PREFIX_PATH")


def node_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a ROS 2 node process confined to loopback discovery on one domain.

    Args:
        domain_id: ``ROS_DOMAIN_ID`` of the run, 0..232.
        base: Environment to start from (default: ``os.environ``).

    Returns:
        A new dict: ``base`` plus ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_DOMAIN_ID``
        and ``AMENT_PREFIX_PATH`` (kept if set, else ``sys.prefix`` when it has an ament index).

    Raises:
        ValueError: ``domain_id`` is not an integer in 0..232.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int):
        raise ValueError(f"ROS domain id must be an integer, got {domain_id!r}")
    if not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS domain id must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    environment = dict(os.environ if base is None else base)
    environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # ROS_LOCALHOST_ONLY is the pre-Jazzy switch; when both are set Jazzy warns and the old one
    # may win, so drop it rather than risk a contradicting value from the caller's shell.
    environment.pop("ROS_LOCALHOST_ONLY", None)
    # A static peers list would add non-loopback peers to discovery.
    environment.pop("ROS_STATIC_PEERS", None)
    environment["ROS_DOMAIN_ID"] = str(domain_id)
    if not environment.get("AMENT_PREFIX_PATH"):
        prefix = _venv_prefix_with_ament_index()
        if prefix is not None:
            environment["AMENT_PREFIX_PATH"] = prefix
    return environment
