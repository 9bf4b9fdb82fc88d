"""Shared fixtures: robots are loaded once per session (URDF parsing costs milliseconds each)."""

import numpy as np
import pytest

from avoidman_ros.core.robots import load_robot

#: Seed 000 Fig.5: 0.25 m planar 4-link arm with the hand at (0.6, 0.3).
FIG5_CONFIGURATION = np.array([1.396, -0.524, -0.631, -1.153])


@pytest.fixture(scope="session")
def planar4():
    return load_robot("planar4_025")


@pytest.fixture(scope="session")
def planar4_long():
    return load_robot("planar4_100")


@pytest.fixture(scope="session")
def planar7():
    return load_robot("planar7_025")


@pytest.fixture(scope="session")
def pa10():
    return load_robot("pa10")


def random_configurations(robot, count, seed):
    """Uniform configurations inside the joint limits (planar arms: within ±pi)."""
    rng = np.random.default_rng(seed)
    lower = np.maximum(robot.lower_limits_rad, -np.pi)
    upper = np.minimum(robot.upper_limits_rad, np.pi)
    return rng.uniform(lower, upper, size=(count, robot.nq))
