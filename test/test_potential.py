"""FIRAS potential (Khatib 003) and joint-limit barrier, against closed forms and finite differences."""

import numpy as np
import pytest

from avoidman_ros.core.geometry import Box, Capsule, Cylinder, HalfSpace, Sphere
from avoidman_ros.core.potential import FirasPotential, JointLimitBarrier, ObstaclePotential, compute_link_clearances
from conftest import random_configurations


def test_firas_value_and_derivative_closed_form():
    firas = FirasPotential(gain=2.0, influence_distance_m=0.5)
    rho = np.array([0.1, 0.25, 0.5, 0.7])
    expected = 0.5 * 2.0 * (1 / rho - 1 / 0.5) ** 2 * (rho <= 0.5)
    value, derivative = firas.compute_value_and_derivative(rho)
    np.testing.assert_allclose(value, expected, rtol=1e-14)
    # 003 eq.23: |F| = eta (1/rho - 1/rho0) / rho^2
    np.testing.assert_allclose(derivative, -2.0 * (1 / rho - 2.0) / rho**2 * (rho <= 0.5), rtol=1e-14)


def test_firas_continues_linearly_below_the_floor():
    firas = FirasPotential(gain=1.0, influence_distance_m=0.2, floor_distance_m=0.01)
    at_floor, slope = firas.compute_value_and_derivative(np.array([0.01]))
    inside = firas.compute_value(np.array([0.0, -0.05]))
    np.testing.assert_allclose(inside, at_floor + slope * (np.array([0.0, -0.05]) - 0.01), rtol=1e-14)
    assert np.all(np.isfinite(inside)) and inside[1] > inside[0] > at_floor[0]


def test_firas_rejects_bad_parameters():
    with pytest.raises(ValueError, match="influence_distance_m must be > 0"):
        FirasPotential(gain=1.0, influence_distance_m=0.0)
    with pytest.raises(ValueError, match="gain must be >= 0"):
        FirasPotential(gain=-1.0, influence_distance_m=0.1)


def test_link_clearance_hand_computed(planar4_long):
    # Stretched arm along +x (links 1..4 on the x axis), a sphere above link 2 at x = 1.5.
    state = planar4_long.compute_chain_state(np.zeros((1, 4)))
    sphere = Sphere(np.array([1.5, 0.5, 0.0]), 0.2)
    clearances = compute_link_clearances(state, [sphere], link_radius_m=0.05, link_indices=[1, 2, 3])
    # link 1 spans x in [0, 1]: closest point (1, 0) at distance sqrt(0.25 + 0.25) - 0.2 - 0.05
    np.testing.assert_allclose(clearances.clearance_m[0, :, 0], [np.sqrt(0.5) - 0.25, 0.5 - 0.25, np.sqrt(0.5) - 0.25], atol=1e-9)
    np.testing.assert_allclose(clearances.segment_fraction[0, 1, 0], 0.5, atol=1e-9)
    np.testing.assert_allclose(clearances.gradient[0, 1, 0], [0.0, -1.0, 0.0], atol=1e-9)


OBSTACLES = (
    Box(np.array([0.35, 0.45, 0.0]), np.array([0.06, 0.05, 0.3])),
    Sphere(np.array([0.1, 0.3, 0.0]), 0.05),
    Cylinder(np.array([0.45, 0.1, 0.0]), 0.04, 0.3),
    Capsule(np.array([-0.2, 0.2, -0.1]), np.array([-0.1, 0.25, 0.1]), 0.03),
    HalfSpace(np.array([0.0, 1.0, 0.0]), -0.3),
)


@pytest.mark.parametrize("name", ["planar4_025", "pa10"])
def test_potential_gradient_against_finite_differences(name, request):
    from avoidman_ros.core.robots import load_robot

    robot = load_robot(name)
    obstacles = OBSTACLES if name == "planar4_025" else (
        Box(np.array([0.4, 0.2, 0.6]), np.array([0.08, 0.1, 0.05])),
        Sphere(np.array([0.2, -0.35, 0.8]), 0.08),
        Cylinder(np.array([-0.3, 0.3, 0.5]), 0.05, 0.2),
    )
    influence = 0.25 if name == "planar4_025" else 0.4
    potential = ObstaclePotential(obstacles, FirasPotential(1e-3, influence), robot.link_radius_m, range(1, robot.nq))
    step = 1e-7
    checked = 0
    for q in random_configurations(robot, 200, seed=20):
        state = robot.compute_chain_state(q[None])
        clearances = potential.compute_clearances(state)
        rho = clearances.clearance_m
        # Finite differences need a smooth neighbourhood: skip contact and near-tie cases.
        if np.any(rho < 0.02) or not np.any(rho < influence):
            continue
        gradient = potential.compute_potential_gradient(clearances, robot.kinematics.compute_link_point_jacobians(state))[0]
        numeric = np.empty(robot.nq)
        for j in range(robot.nq):
            dq = np.zeros(robot.nq)
            dq[j] = step
            plus = potential.compute_potential(potential.compute_clearances(robot.compute_chain_state((q + dq)[None])))[0]
            minus = potential.compute_potential(potential.compute_clearances(robot.compute_chain_state((q - dq)[None])))[0]
            numeric[j] = (plus - minus) / (2 * step)
        np.testing.assert_allclose(gradient, numeric, rtol=1e-4, atol=1e-7)
        checked += 1
        if checked == 10:
            break
    assert checked == 10


def test_potential_is_non_positive_and_zero_far_away(planar4):
    potential = ObstaclePotential(OBSTACLES, FirasPotential(1e-3, 0.05), planar4.link_radius_m, [1, 2, 3])
    configurations = random_configurations(planar4, 100, seed=21)
    values = potential.compute_potential(potential.compute_clearances(planar4.compute_chain_state(configurations)))
    assert np.all(values <= 0.0)
    far = ObstaclePotential((Sphere(np.array([10.0, 10.0, 0.0]), 0.1),), FirasPotential(1e-3, 0.05), 0.02, [1, 2, 3])
    assert far.compute_potential(far.compute_clearances(planar4.compute_chain_state(configurations))).max() == 0.0


def test_joint_limit_barrier_closed_form_and_gradient():
    barrier = JointLimitBarrier(np.array([-1.0, -2.0]), np.array([1.0, 2.0]), gain=0.5, influence_rad=0.3)
    q = np.array([[-0.9, 1.85]])
    value, gradient = barrier.compute_value_and_gradient(q)
    lower_margin, upper_margin = 0.1, 0.15
    expected = -(0.5 * 0.5 * (1 / lower_margin - 1 / 0.3) ** 2 + 0.5 * 0.5 * (1 / upper_margin - 1 / 0.3) ** 2)
    assert value[0] == pytest.approx(expected)
    # 003: Gamma_i = eta (1/rho - 1/rho0) / rho^2, pushing away from each bound.
    np.testing.assert_allclose(gradient[0], [0.5 * (1 / 0.1 - 1 / 0.3) / 0.01, -0.5 * (1 / 0.15 - 1 / 0.3) / 0.15**2])
    step = 1e-7
    for j in range(2):
        dq = np.zeros((1, 2))
        dq[0, j] = step
        numeric = (barrier.compute_value(q + dq) - barrier.compute_value(q - dq)) / (2 * step)
        assert gradient[0, j] == pytest.approx(numeric[0], rel=1e-5)
    assert barrier.compute_value(np.zeros((1, 2)))[0] == 0.0
