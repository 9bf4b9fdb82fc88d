"""Tests of the imaginary-manipulator planner (core/planner.py).

Reference values are computed here independently of the module: closed-form peaks of synthetic
fitness functions, exhaustive enumeration of layered sequences, grid searches of AMSIP built
from the core AmsipEvaluator directly, and a greedy reachable baseline for the offline planner.
"""

import copy
import itertools
import math

import numba
import numpy as np
import pytest

from avoidman_ros.core import planner as planner_module
from avoidman_ros.core.amsip import AmsipEvaluator
from avoidman_ros.core.geometry import Box, Sphere
from avoidman_ros.core.ik import PlanarRedundancy
from avoidman_ros.core.planner import (
    GeneticAlgorithmSettings,
    ImaginaryManipulatorPlanner,
    OneStepGeneticAlgorithm,
    PathPlanner,
    PlannedPath,
    compute_reachable_sequence,
    make_redundancy_parametrization,
)
from avoidman_ros.core.potential import FirasPotential, ObstaclePotential
from avoidman_ros.core.robot import HandTarget
from avoidman_ros.core.robots import load_robot

FIG5_CONFIGURATION = np.array([1.396, -0.524, -0.631, -1.153])  # seed 000 Fig.5, hand ≈ (0.6, 0.3)
FIRAS = FirasPotential(gain=1e-4, influence_distance_m=0.05)
OBSTACLE = Sphere(np.array([0.2, 0.3, 0.0]), 0.05)


# -- helpers --------------------------------------------------------------------------------------


def gaussians(centres, amplitudes, sigma):
    """Sum of isotropic Gaussians; returns a GA fitness function (all feasible)."""
    centres = np.asarray(centres, dtype=float)
    amplitudes = np.asarray(amplitudes, dtype=float)

    def fitness(parameters, branches):
        squared = np.sum((parameters[:, None, :] - centres[None]) ** 2, axis=-1)
        values = np.exp(-squared / (2.0 * sigma**2)) @ amplitudes
        return values, np.ones(parameters.shape[0], dtype=bool)

    return fitness


def make_ga(seed=0, **overrides):
    options = dict(
        parameter_lower=np.array([-5.0, -5.0]),
        parameter_upper=np.array([5.0, 5.0]),
        branch_count=1,
        population_size=64,
        mutation_rate=0.3,
        mutation_scale=0.03,
        crossover_rate=0.6,
        niche_radius=1.0,
        peak_count=5,
        elite_count=8,
        periodic=False,
        rng=np.random.default_rng(seed),
    )
    options.update(overrides)
    return OneStepGeneticAlgorithm(**options)


def independent_evaluator(robot, obstacles, firas=FIRAS):
    potential = ObstaclePotential(obstacles, firas, robot.link_radius_m, range(1, robot.nq))
    return AmsipEvaluator(robot, potential)


def planar_parametrization(robot):
    return PlanarRedundancy(robot.link_lengths_m, robot.lower_limits_rad, robot.upper_limits_rad)


def planar_branch(q):
    """Branch of PlanarRedundancy (0: q_n >= 0, 1: q_n < 0), from the joint angle directly."""
    return 0 if q[-1] >= 0.0 else 1


def hand_path_transition_clear(robot, evaluator, start, end, start_xy, end_xy, samples, max_step_rad=math.inf):
    """The motion start → end with the hand on the chord start_xy → end_xy, joints 1, 2 linear and
    joints 3, 4 by IK on start's branch, one sample at a time: feasible and contact-free at the
    interior samples k/(M+1), and no joint moving more than ``max_step_rad`` between samples."""
    ik = planar_parametrization(robot)
    previous = start
    for k in range(1, samples + 2):
        fraction = k / (samples + 1.0)
        hand = np.asarray(start_xy) + fraction * (np.asarray(end_xy) - np.asarray(start_xy))
        parameters = start[:2] + fraction * (end[:2] - start[:2])
        if k == samples + 1:
            return bool(np.max(np.abs(end - previous)) <= max_step_rad)
        q, feasible, _ = ik.compute_configuration(hand, parameters, planar_branch(start), start + fraction * (end - start))
        if not feasible or not evaluator.compute_batch(q[None]).min_clearance_m[0] > 0.0:
            return False
        if np.max(np.abs(q - previous)) > max_step_rad:
            return False
        previous = q
    return True


def assert_within_limits(robot, q):
    assert np.all(q >= robot.lower_limits_rad - 1e-12) and np.all(q <= robot.upper_limits_rad + 1e-12)


@pytest.fixture(scope="module")
def planar_robot():
    return load_robot("planar4_025")


@pytest.fixture(scope="module")
def pa10_robot():
    return load_robot("pa10")


@pytest.fixture(scope="module")
def fig5_on_target(planar_robot):
    """Fig.5 configuration adjusted by IK so the hand is exactly at (0.6, 0.3)."""
    ik = planar_parametrization(planar_robot)
    q, feasible, _ = ik.compute_configuration(np.array([0.6, 0.3]), FIG5_CONFIGURATION[:2], 1, FIG5_CONFIGURATION)
    assert feasible
    return q


# ==============================================================================================
# Genetic algorithm on synthetic functions
# ==============================================================================================

CENTRES = np.array([[-2.0, -2.0], [2.0, 1.5], [-1.5, 2.5]])
AMPLITUDES = np.array([1.0, 0.8, 0.6])
SIGMA = 0.5


def test_ga_finds_global_peak_and_keeps_several():
    ga = make_ga(seed=3)
    fitness = gaussians(CENTRES, AMPLITUDES, SIGMA)
    peaks = ga.evolve(fitness, generations=60)
    assert ga.generation == 60
    # The Gaussians are ≥ 4 σ·√2 apart, so the global maximum is c1 with value 1 (to 1e-15).
    best = peaks[0]
    assert np.linalg.norm(best.parameters - CENTRES[0]) < 0.05
    assert best.fitness > 0.995 and best.amsip == best.fitness and best.configuration is None
    # Niching: a second peak survives at c2 (0.8), distinct from the first.
    assert len(peaks) >= 2
    near_second = [p for p in peaks if np.linalg.norm(p.parameters - CENTRES[1]) < 0.1]
    assert near_second and near_second[0].fitness > 0.79
    fitness_values = [p.fitness for p in peaks]
    assert fitness_values == sorted(fitness_values, reverse=True)
    for a, b in itertools.combinations(peaks, 2):
        assert np.linalg.norm(a.parameters - b.parameters) > 1.0  # niche radius


def test_ga_evolve_runs_exactly_the_requested_generations():
    ga = make_ga(seed=1)
    calls = []

    def fitness(parameters, branches):
        calls.append(parameters.shape)
        return gaussians(CENTRES, AMPLITUDES, SIGMA)(parameters, branches)

    ga.evolve(fitness, generations=1)
    ga.evolve(fitness, generations=4)
    assert len(calls) == 5 and all(shape == (64, 2) for shape in calls)
    assert ga.generation == 5


def test_ga_is_deterministic_for_a_seed():
    fitness = gaussians(CENTRES, AMPLITUDES, SIGMA)
    runs = []
    for seed in (7, 7, 8):
        ga = make_ga(seed=seed)
        peaks = ga.evolve(fitness, generations=20)
        runs.append((np.array([p.parameters for p in peaks]), ga.parameters.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][1], runs[2][1])


def test_ga_tracks_a_moving_peak_one_generation_per_step():
    ga = make_ga(seed=5)
    velocity = np.array([0.02, 0.012])  # per step: the whole landscape translates slowly
    errors = []
    for step in range(160):
        centres = CENTRES + step * velocity
        peaks = ga.evolve(gaussians(centres, AMPLITUDES, SIGMA), generations=1)
        if step >= 30:
            errors.append(np.linalg.norm(peaks[0].parameters - centres[0]))
    # Without tracking the error would grow to 3.7; 0.33 would lose the global peak (S < 0.8).
    assert max(errors) < 0.3
    assert np.mean(errors) < 0.1


def test_ga_switches_to_a_rising_second_peak_thanks_to_niching():
    """000 Fig.9: peaks grow and vanish over time; the kept niche takes over at once."""
    ga = make_ga(seed=2)
    switch_step = 60
    for step in range(100):
        # Peak 2 rises linearly from 0.5 to 1.5; it overtakes peak 1 (1.0) at step 50.
        amplitudes = np.array([1.0, 0.5 + step / 50.0 * 0.5, 0.6])
        peaks = ga.evolve(gaussians(CENTRES, amplitudes, SIGMA), generations=1)
        if step == 40:
            assert np.linalg.norm(peaks[0].parameters - CENTRES[0]) < 0.1
        if step >= switch_step:
            assert np.linalg.norm(peaks[0].parameters - CENTRES[1]) < 0.1


def test_ga_periodic_tracks_a_peak_across_the_wrap():
    ga = make_ga(
        seed=4,
        parameter_lower=np.array([-np.pi]),
        parameter_upper=np.array([np.pi]),
        niche_radius=0.3,
        periodic=True,
    )
    errors = []
    for step in range(120):
        mu = np.pi - 0.6 + 0.01 * step  # crosses +π at step 60

        def fitness(parameters, branches, mu=mu):
            return np.exp(8.0 * (np.cos(parameters[:, 0] - mu) - 1.0)), np.ones(parameters.shape[0], bool)

        peaks = ga.evolve(fitness, generations=1)
        assert np.all(ga.parameters >= -np.pi) and np.all(ga.parameters <= np.pi)
        if step >= 25:
            wrapped = np.angle(np.exp(1j * (peaks[0].parameters[0] - mu)))
            errors.append(abs(wrapped))
    assert max(errors) < 0.05


def test_ga_branches_are_separate_niches_and_the_best_branch_wins():
    centre = np.array([1.0, -1.0])
    amplitude = np.array([0.5, 0.7, 1.0, 0.4])

    def fitness(parameters, branches):
        values = amplitude[branches] * np.exp(-np.sum((parameters - centre) ** 2, axis=-1) / 0.5)
        return values, np.ones(parameters.shape[0], bool)

    ga = make_ga(seed=6, branch_count=4, branch_mutation_rate=0.1)
    peaks = ga.evolve(fitness, generations=60)
    assert peaks[0].branch == 2
    assert np.linalg.norm(peaks[0].parameters - centre) < 0.05
    # The same location in other branches is a different niche: it survives as a peak.
    others = {p.branch for p in peaks if np.linalg.norm(p.parameters - centre) < 0.2}
    assert len(others) >= 2


def test_ga_infeasible_individuals_are_never_peaks():
    def fitness(parameters, branches):
        # Highest values at x < 0, but only x > 0 is feasible; the feasible optimum is (0.5, 0).
        values = np.exp(-np.sum((parameters - np.array([-1.0, 0.0])) ** 2, axis=-1))
        values = values + 0.5 * np.exp(-np.sum((parameters - np.array([0.5, 0.0])) ** 2, axis=-1) / 0.1)
        return values, parameters[:, 0] > 0.0

    ga = make_ga(seed=9)
    peaks = ga.evolve(fitness, generations=50)
    assert peaks and all(p.parameters[0] > 0.0 for p in peaks)
    assert np.linalg.norm(peaks[0].parameters - np.array([0.5, 0.0])) < 0.1


def test_clearing_winners_by_hand():
    ga = make_ga(niche_radius=0.5)
    parameters = np.array([[0.0, 0.0], [0.1, 0.0], [3.0, 0.0], [0.05, 0.0], [3.2, 0.0]])
    branches = np.array([0, 0, 0, 1, 0])
    fitness = np.array([1.0, 0.9, 0.5, 0.2, 0.7])
    feasible = np.array([True, True, True, True, True])
    winners, ranks = ga.compute_clearing(parameters, branches, fitness, feasible)
    # 0 clears 1 (same branch, 0.1 away); 4 (0.7) clears 2 (0.2 away); 3 is another branch.
    assert winners.tolist() == [0, 4, 3]
    assert ranks[winners].tolist() == [0, 1, 2]
    # Feasibility first: an infeasible winner ranks below a feasible cleared individual.
    feasible[0] = False
    winners, ranks = ga.compute_clearing(parameters, branches, fitness, feasible)
    assert winners[:3].tolist() == [1, 4, 3] and ranks[0] == 4


def test_periodic_distance_wraps():
    ga = make_ga(parameter_lower=np.array([-np.pi]), parameter_upper=np.array([np.pi]), periodic=True)
    distances = ga.compute_distances(np.array([[-3.1], [3.1], [0.0]]), np.zeros(3, dtype=int))
    assert distances[0, 1] == pytest.approx(2 * np.pi - 6.2, abs=1e-12)
    assert distances[0, 2] == pytest.approx(3.1, abs=1e-12)


def brute_force_distance(a, b, width, periodic):
    """Niche distance of two parameter vectors by hand (math, one gene at a time)."""
    total = 0.0
    for x, y, w in zip(a, b, width):
        gap = abs(float(x) - float(y))
        if periodic:
            gap = math.fmod(gap, w)
            gap = min(gap, w - gap)
        total += gap * gap
    return math.sqrt(total)


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("d", [1, 2, 3])
def test_compiled_niche_distances_equal_a_brute_force_double_loop(periodic, d):
    rng = np.random.default_rng(d + 10 * periodic)
    lower, upper = -np.pi * np.ones(d), np.pi * np.ones(d)
    ga = make_ga(parameter_lower=lower, parameter_upper=upper, periodic=periodic, branch_count=3)
    parameters = rng.uniform(lower, upper, size=(40, d))
    parameters[5] = parameters[4]  # a zero distance
    if not periodic:
        parameters[7] = rng.uniform(3 * lower, 3 * upper)  # outside the bounds: no wrapping applies
    branches = rng.integers(0, 3, size=40)
    distances = ga.compute_distances(parameters, branches)
    width = upper - lower
    for i in range(40):
        for j in range(40):
            if branches[i] != branches[j]:
                assert distances[i, j] == np.inf
            else:
                expected = brute_force_distance(parameters[i], parameters[j], width, periodic)
                assert distances[i, j] == pytest.approx(expected, rel=1e-15, abs=1e-15)
    # Parameters a whole number of widths apart are the same point on the circle.
    if periodic:
        shifted = ga.compute_distances(np.stack([parameters[0], parameters[0] + 2 * width]), np.zeros(2, dtype=int))
        assert shifted[0, 1] == pytest.approx(0.0, abs=1e-12)


def brute_force_clearing(parameters, branches, fitness, feasible, radius, width, periodic):
    """Clearing with capacity 1 and ranks by the textbook definition (Pétrowski 1996), in Python."""
    fitness = [-math.inf if math.isnan(f) else float(f) for f in fitness]
    count = len(fitness)
    order = sorted(range(count), key=lambda i: (not feasible[i], -fitness[i]))  # stable
    winners, cleared = [], set()
    for index in order:
        if index in cleared:
            continue
        winners.append(index)
        for other in range(count):
            same_niche = branches[other] == branches[index]
            if same_niche and brute_force_distance(parameters[index], parameters[other], width, periodic) <= radius:
                cleared.add(other)
    is_winner = set(winners)
    rank_order = sorted(range(count), key=lambda i: (not feasible[i], i not in is_winner, -fitness[i]))
    ranks = [0] * count
    for rank, index in enumerate(rank_order):
        ranks[index] = rank
    return winners, ranks


@pytest.mark.parametrize("seed", range(8))
def test_compiled_clearing_equals_a_pure_python_clearing(seed):
    rng = np.random.default_rng(300 + seed)
    periodic = seed % 2 == 1
    lower, upper = np.array([-np.pi, -np.pi]), np.array([np.pi, np.pi])
    ga = make_ga(parameter_lower=lower, parameter_upper=upper, periodic=periodic, branch_count=2, niche_radius=0.6)
    count = 64
    # Clusters (so that niches clear several individuals), exact fitness ties, NaN and infeasible.
    centres = rng.uniform(lower, upper, size=(5, 2))
    parameters = centres[rng.integers(0, 5, size=count)] + rng.normal(0.0, 0.3, size=(count, 2))
    parameters = lower + np.mod(parameters - lower, upper - lower)
    branches = rng.integers(0, 2, size=count)
    fitness = np.round(rng.normal(size=count), 1)
    fitness[rng.integers(0, count, size=3)] = np.nan
    feasible = rng.random(count) < 0.8
    winners, ranks = ga.compute_clearing(parameters, branches, fitness, feasible)
    expected_winners, expected_ranks = brute_force_clearing(
        parameters, branches, fitness, feasible, 0.6, upper - lower, periodic
    )
    assert winners.tolist() == expected_winners
    assert ranks.tolist() == expected_ranks


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("branch_count", [1, 3])
def test_compiled_breeding_follows_the_operators_draw_for_draw(periodic, branch_count):
    """Offspring equal the GA operators written out in Python with the generator's own calls."""
    lower, upper = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
    ga = make_ga(
        parameter_lower=lower, parameter_upper=upper, periodic=periodic, branch_count=branch_count,
        niche_radius=0.4, mutation_scale=0.3, rng=np.random.default_rng(7),
    )
    s = ga.settings
    rng = np.random.default_rng(8)
    fitness, feasible = rng.normal(size=64), rng.random(64) < 0.9
    parameters, branches = ga.parameters.copy(), ga.branches.copy()
    winners, ranks = ga.compute_clearing(parameters, branches, fitness, feasible)
    elites = winners[feasible[winners]][: s.elite_count]
    twin = np.random.Generator(np.random.PCG64())
    twin.bit_generator.state = copy.deepcopy(ga.rng.bit_generator.state)
    ga.advance(fitness, feasible)

    offspring = 64 - elites.size - s.immigrant_count
    contenders = twin.integers(0, 64, size=(2, offspring, s.tournament_size))
    blend = twin.uniform(-s.blend_alpha, 1.0 + s.blend_alpha, size=(offspring, 2))
    crossing_draw = twin.random(offspring)
    mutate_draw = twin.random((offspring, 2))
    forced = twin.integers(0, 2, size=offspring)
    noise = twin.normal(0.0, 1.0, size=(offspring, 2))
    if branch_count > 1:
        jump_draw, shift = twin.random(offspring), twin.integers(1, branch_count, size=offspring)
    immigrants = twin.uniform(lower, upper, size=(s.immigrant_count, 2))
    immigrant_branches = twin.integers(0, branch_count, size=s.immigrant_count)
    width = (upper - lower).tolist()
    children, child_branches = [], []
    for c in range(offspring):
        a, b = (min(contenders[side, c], key=lambda i: ranks[i]) for side in range(2))
        difference = [float(parameters[b, k] - parameters[a, k]) for k in range(2)]
        if periodic:
            difference = [g - w * round(g / w) for g, w in zip(difference, width)]
        mates = branches[a] == branches[b] and math.sqrt(sum(g * g for g in difference)) <= 3.0 * 0.4
        crossing = crossing_draw[c] < s.crossover_rate and mates
        mutate = [mutate_draw[c, k] < s.mutation_rate for k in range(2)]
        if not crossing and not any(mutate):
            mutate[forced[c]] = True
        child = []
        for k in range(2):
            value = float(parameters[a, k]) + (blend[c, k] if crossing else 0.0) * difference[k]
            value += noise[c, k] * (s.mutation_scale * width[k]) if mutate[k] else 0.0
            if periodic:
                value = lower[k] + (value - lower[k]) % width[k]
            else:
                value = min(max(value, lower[k]), upper[k])
            child.append(value)
        children.append(child)
        branch = int(branches[a])
        if branch_count > 1 and jump_draw[c] < s.branch_mutation_rate:
            branch = (branch + int(shift[c])) % branch_count
        child_branches.append(branch)
    expected = np.concatenate([parameters[elites], np.array(children), immigrants])
    np.testing.assert_array_equal(ga.parameters, expected)
    np.testing.assert_array_equal(ga.branches, np.concatenate([branches[elites], child_branches, immigrant_branches]))
    assert twin.random() == ga.rng.random()  # the same number of draws


@numba.njit
def compiled_draws(core, head, count):
    """Draws through the planner's PCG64 kernels, in the order of numpy_draws below."""
    integers = np.empty(count, dtype=np.int64)
    doubles = np.empty(count)
    shifted = np.empty(count, dtype=np.int64)
    normals = np.empty(count)
    single = np.empty(count, dtype=np.int64)
    for i in range(count):
        integers[i] = planner_module._next_bounded(core, head, 0, 64)
    for i in range(count):
        doubles[i] = planner_module._next_double(core)
    for i in range(count):
        shifted[i] = planner_module._next_bounded(core, head, 1, 8)
    for i in range(count):
        normals[i] = planner_module._next_standard_normal(core)
    for i in range(count):
        single[i] = planner_module._next_bounded(core, head, 0, 1)  # one value: draws nothing
    return integers, doubles, shifted, normals, single


@pytest.mark.parametrize("seed", range(6))
def test_compiled_pcg64_draws_equal_numpy_generator_draws(seed):
    """The kernels' PCG64 stream is numpy's: integers (with the buffered half), doubles, normals."""
    generator, twin = np.random.default_rng(seed), np.random.default_rng(seed)
    if seed % 2:  # an odd number of 32-bit draws leaves a buffered half in the state
        generator.integers(0, 5, size=3)
        twin.integers(0, 5, size=3)
    core, head = planner_module._pcg64_state_views(generator)
    count = 20000 if seed == 0 else 500  # 20000 normals reach the ziggurat's tail and wedges
    drawn = compiled_draws(core, head, count)
    expected = (
        twin.integers(0, 64, size=count),
        twin.random(count),
        twin.integers(1, 8, size=count),
        twin.standard_normal(count),
        twin.integers(0, 1, size=count),
    )
    for got, want in zip(drawn, expected):
        np.testing.assert_array_equal(got, want)
    # The generator's state moved exactly as the twin's (both 64- and 32-bit streams).
    assert generator.integers(0, 2**31, size=3).tolist() == twin.integers(0, 2**31, size=3).tolist()
    assert generator.random() == twin.random()


def test_a_copied_ga_draws_from_its_own_generator():
    ga = make_ga(seed=12)
    fitness = gaussians(CENTRES, AMPLITUDES, SIGMA)
    ga.evolve(fitness, generations=2)
    twin = copy.deepcopy(ga)
    ga.evolve(fitness, generations=3)
    assert not np.array_equal(twin.parameters, ga.parameters)
    twin.evolve(fitness, generations=3)  # the same generations from the same (copied) state
    np.testing.assert_array_equal(twin.parameters, ga.parameters)
    np.testing.assert_array_equal(twin.branches, ga.branches)
    assert twin.rng.random() == ga.rng.random()  # the copy's generator itself has advanced


def test_ga_needs_a_pcg64_generator():
    with pytest.raises(TypeError, match="PCG64"):
        make_ga(rng=np.random.Generator(np.random.MT19937(0)))


def test_evaluator_is_reused_for_equal_obstacles_and_rebuilt_for_changed_ones(planar_robot):
    planner = make_planar_planner(planar_robot)
    box = Box(center_m=np.array([0.5, 1.0, 0.0]), half_extents_m=np.array([0.2, 0.3, 0.5]))
    first = planner.compute_evaluator([box])
    same_values = Box(center_m=box.center_m.copy(), half_extents_m=box.half_extents_m.copy())
    assert planner.compute_evaluator([same_values]) is first  # e.g. decoded again from a message
    moved = Box(center_m=np.array([0.5, 1.0 + 1e-12, 0.0]), half_extents_m=box.half_extents_m.copy())
    rebuilt = planner.compute_evaluator([moved])
    assert rebuilt is not first
    assert rebuilt.obstacle_potential.obstacles[0] is moved
    assert planner.compute_evaluator([moved, box]) is not rebuilt


def test_inject_replaces_unevaluated_individuals_and_is_evaluated_next():
    ga = make_ga(seed=11)
    fitness = gaussians(CENTRES, AMPLITUDES, SIGMA)
    ga.evolve(fitness, generations=2)
    elites_before = ga.parameters[: ga.settings.elite_count].copy()
    slots = ga.inject(CENTRES[:1], np.array([0]))
    assert slots.shape == (1,) and slots[0] >= ga.settings.elite_count  # elites are kept
    np.testing.assert_array_equal(ga.parameters[slots[0]], CENTRES[0])
    np.testing.assert_array_equal(ga.parameters[: ga.settings.elite_count], elites_before)
    peaks = ga.evolve(fitness, generations=1)
    np.testing.assert_array_equal(peaks[0].parameters, CENTRES[0])  # the exact optimum
    assert peaks[0].fitness == pytest.approx(1.0, abs=1e-12)


def test_ga_settings_validation():
    with pytest.raises(ValueError, match="elite_count"):
        GeneticAlgorithmSettings(population_size=8, elite_count=6, immigrant_count=2)
    with pytest.raises(ValueError, match="mutation_rate"):
        GeneticAlgorithmSettings(mutation_rate=1.5)
    with pytest.raises(ValueError, match="parameter_upper"):
        make_ga(parameter_upper=np.array([5.0, -5.0]))


# ==============================================================================================
# Reachability DP (000 §II, Fig. 2)
# ==============================================================================================


def test_dp_rejects_a_best_first_node_that_leads_into_collision():
    root = np.zeros(2)
    # Level 0: A (best, S = 10) and B (S = 1). Level 1: A' follows only A but collides (S < 0);
    # B' follows only B. Steps of 1 rad per joint.
    levels = [np.array([[0.5, 0.0], [-0.5, 0.0]]), np.array([[1.0, 0.0], [-1.0, 0.0]])]
    scores = [np.array([10.0, 1.0]), np.array([-1.0, 1.0])]
    sequence = compute_reachable_sequence(root, levels, scores, np.array([1.0, 1.0]))
    assert sequence.indices == (1, 1) and sequence.depth == 2 and sequence.total_score == 2.0
    # Same, with A' collision-free but out of reach within the speed limit.
    levels[1][0] = [2.0, 0.0]
    scores[1][0] = 50.0
    sequence = compute_reachable_sequence(root, levels, scores, np.array([1.0, 1.0]))
    assert sequence.indices == (1, 1)
    # Per-joint limits: A' 0.8 rad away in joint 2 only, but joint 2 may move 0.5 rad.
    levels[1][0] = [0.5, 0.8]
    sequence = compute_reachable_sequence(root, levels, scores, np.array([1.0, 0.5]))
    assert sequence.indices == (1, 1)
    # With a large enough joint-2 step A → A' becomes the best sequence.
    sequence = compute_reachable_sequence(root, levels, scores, np.array([1.0, 1.0]))
    assert sequence.indices == (0, 0) and sequence.total_score == 60.0


def test_dp_prefers_the_deepest_sequence_then_the_best_total():
    root = np.zeros(1)
    levels = [np.array([[0.5], [-0.5]]), np.array([[-1.0]]), np.array([[-1.5]])]
    scores = [np.array([100.0, 0.1]), np.array([0.1]), np.array([0.1])]
    sequence = compute_reachable_sequence(root, levels, scores, np.array([0.6]))
    assert sequence.indices == (1, 0, 0) and sequence.depth == 3
    # Nothing reachable at level 0: depth 0.
    sequence = compute_reachable_sequence(root, levels, scores, np.array([0.1]))
    assert sequence.depth == 0 and sequence.indices == () and sequence.total_score == -np.inf
    # A level-1 dead end: depth 1, the best level-0 node.
    sequence = compute_reachable_sequence(root, [levels[0], np.array([[5.0]])], scores[:2], np.array([0.6]))
    assert sequence.depth == 1 and sequence.indices == (0,)


@pytest.mark.parametrize("seed", range(12))
def test_dp_matches_exhaustive_enumeration(seed):
    rng = np.random.default_rng(seed)
    n, counts = 3, [5, 6, 4, 5]
    root = np.zeros(n)
    levels = [rng.uniform(-1.5, 1.5, size=(k, n)) * (i + 1) / 2 for i, k in enumerate(counts)]
    scores = [rng.uniform(-0.5, 2.0, size=k) for k in counts]
    steps = rng.uniform(0.8, 1.6, size=(len(counts), n))
    sequence = compute_reachable_sequence(root, levels, scores, steps)

    best_depth, best_total = 0, -np.inf
    for depth in range(1, len(counts) + 1):
        for choice in itertools.product(*[range(k) for k in counts[:depth]]):
            previous, total, ok = root, 0.0, True
            for level, index in enumerate(choice):
                node = levels[level][index]
                if scores[level][index] < 0 or np.any(np.abs(node - previous) > steps[level]):
                    ok = False
                    break
                total += scores[level][index]
                previous = node
            if ok and (depth > best_depth or (depth == best_depth and total > best_total)):
                best_depth, best_total = depth, total
    assert sequence.depth == best_depth
    if best_depth:
        assert sequence.total_score == pytest.approx(best_total, abs=1e-12)
        recomputed = sum(scores[level][index] for level, index in enumerate(sequence.indices))
        assert recomputed == pytest.approx(best_total, abs=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_dp_ties_and_branch_labels_match_exhaustive_enumeration(seed):
    """Exact ties (scores in quarters) go to the lowest final node, then the lowest predecessors."""
    rng = np.random.default_rng(400 + seed)
    n, counts = 2, [4, 5, 3, 4]
    root = np.zeros(n)
    levels = [rng.uniform(-1.0, 1.0, size=(k, n)) * (i + 1) / 2 for i, k in enumerate(counts)]
    scores = [rng.integers(-1, 5, size=k) / 4.0 for k in counts]
    labels = [np.array([0])] + [rng.integers(0, 2, size=k) for k in counts]
    steps = rng.uniform(0.7, 1.4, size=(len(counts), n))
    sequence = compute_reachable_sequence(
        root, levels, scores, steps, root_branch=0, level_branches=[np.asarray(b) for b in labels[1:]]
    )
    best = None  # (depth, total, reversed indices) maximising depth, total, then minimising indices
    for depth in range(1, len(counts) + 1):
        for choice in itertools.product(*[range(k) for k in counts[:depth]]):
            previous, label, total, ok = root, 0, 0.0, True
            for level, index in enumerate(choice):
                node = levels[level][index]
                ok = scores[level][index] >= 0 and labels[level + 1][index] == label
                ok = ok and bool(np.all(np.abs(node - previous) <= steps[level]))
                if not ok:
                    break
                total, previous, label = total + scores[level][index], node, labels[level + 1][index]
            key = (depth, total, tuple(-i for i in reversed(choice)))
            if ok and (best is None or key > best):
                best = key
    if best is None:
        assert sequence.depth == 0
    else:
        assert (sequence.depth, sequence.total_score) == best[:2]
        assert sequence.indices == tuple(-i for i in reversed(best[2]))


@pytest.mark.parametrize("seed", range(4))
def test_dp_hashed_transitions_match_dense(seed):
    """Large levels go through the spatial hash; it must give the same sequence as all pairs."""
    rng = np.random.default_rng(100 + seed)
    n, counts = 4, [700, 800, 600, 750]
    root = np.zeros(n)
    levels = [rng.uniform(-2.0, 2.0, size=(k, n)) * min(1.0, 0.4 * (i + 1)) for i, k in enumerate(counts)]
    # Quantised scores create exact ties, which both paths must break the same way.
    scores = [np.round(rng.uniform(-0.3, 1.0, size=k), 1) for k in counts]
    steps = np.array([0.6, 0.5, 0.8, 0.7])
    hashed = compute_reachable_sequence(root, levels, scores, steps, hash_joint_count=2)
    dense = compute_reachable_sequence(root, levels, scores, steps, hash_joint_count=0)
    assert hashed.depth == dense.depth == len(counts)
    assert hashed.indices == dense.indices
    assert hashed.total_score == dense.total_score


def edge_passes(seed, level, start, end):
    """A deterministic pseudo-random edge test (≈ 40 % fail), a function of the edge alone."""
    key = np.concatenate([[seed, level], np.round(start, 9), np.round(end, 9)])
    return (hash(key.tobytes()) % 5) >= 2


def enumerate_best(root, levels, scores, steps, passes, branches=None):
    """Exhaustive (deepest, best total) over all sequences, with an edge predicate."""
    best_depth, best_total = 0, -np.inf
    counts = [len(level) for level in levels]
    for depth in range(1, len(levels) + 1):
        for choice in itertools.product(*[range(k) for k in counts[:depth]]):
            previous, previous_branch, total, ok = root, None if branches is None else branches[0], 0.0, True
            for level, index in enumerate(choice):
                node = levels[level][index]
                if (
                    scores[level][index] < 0
                    or np.any(np.abs(node - previous) > steps[level])
                    or (branches is not None and branches[level + 1][index] != previous_branch)
                    or not passes(level, previous, node)
                ):
                    ok = False
                    break
                total += scores[level][index]
                previous = node
                previous_branch = None if branches is None else branches[level + 1][index]
            if ok and (depth > best_depth or (depth == best_depth and total > best_total)):
                best_depth, best_total = depth, total
    return best_depth, best_total


@pytest.mark.parametrize("seed", range(12))
def test_dp_lazy_transition_checks_match_exhaustive_enumeration(seed):
    """Lazy edge checks give the optimum over the passable edges, checking only a few of them."""
    rng = np.random.default_rng(200 + seed)
    n, counts = 3, [5, 6, 4, 5]
    root = np.zeros(n)
    levels = [rng.uniform(-1.5, 1.5, size=(k, n)) * (i + 1) / 2 for i, k in enumerate(counts)]
    scores = [rng.uniform(-0.5, 2.0, size=k) for k in counts]
    steps = rng.uniform(0.8, 1.6, size=(len(counts), n))
    calls = []

    def check(levels, starts, ends):
        calls.append(starts.shape[0])
        return np.array([edge_passes(seed, level, a, b) for level, a, b in zip(levels, starts, ends)])

    sequence = compute_reachable_sequence(root, levels, scores, steps, transition_check=check)
    best_depth, best_total = enumerate_best(root, levels, scores, steps, lambda i, a, b: edge_passes(seed, i, a, b))
    assert sequence.depth == best_depth
    assert sequence.checked_transitions == sum(calls) and not sequence.budget_exhausted
    previous = root
    for level, index in enumerate(sequence.indices):  # the chosen edges all pass
        assert edge_passes(seed, level, previous, levels[level][index])
        previous = levels[level][index]
    if best_depth:
        assert sequence.total_score == pytest.approx(best_total, abs=1e-12)
    # Each edge is checked at most once: at most 5 from the root + 5·6 + 6·4 + 4·5 pairs.
    assert sequence.checked_transitions <= 5 + 30 + 24 + 20

    # IK branch labels: an edge must keep the branch; same optimum as the enumeration.
    branches = [np.array([0])] + [rng.integers(0, 2, size=k) for k in counts]
    labelled = compute_reachable_sequence(
        root, levels, scores, steps, transition_check=check, root_branch=0, level_branches=branches[1:]
    )
    depth, total = enumerate_best(root, levels, scores, steps, lambda i, a, b: edge_passes(seed, i, a, b), branches)
    assert labelled.depth == depth
    if depth:
        assert labelled.total_score == pytest.approx(total, abs=1e-12)
        assert all(branches[level + 1][index] == 0 for level, index in enumerate(labelled.indices))


def test_dp_transition_budget_returns_a_checked_sequence():
    rng = np.random.default_rng(7)
    n, counts = 3, [8, 8, 8]
    root = np.zeros(n)
    levels = [rng.uniform(-1.0, 1.0, size=(k, n)) for k in counts]
    scores = [rng.uniform(0.0, 2.0, size=k) for k in counts]
    steps = np.full(n, 10.0)  # everything within reach: only the edge test matters

    def check(levels, starts, ends):
        return np.array([edge_passes(1, level, a, b) for level, a, b in zip(levels, starts, ends)])

    full = compute_reachable_sequence(root, levels, scores, steps, transition_check=check)
    for budget in (1, 3, 6, 10):
        limited = compute_reachable_sequence(
            root, levels, scores, steps, transition_check=check, max_transition_checks=budget
        )
        assert limited.checked_transitions <= budget
        if limited.budget_exhausted:
            assert (limited.depth, limited.total_score) <= (full.depth, full.total_score)
        previous = root
        for level, index in enumerate(limited.indices):
            assert edge_passes(1, level, previous, levels[level][index])
            previous = levels[level][index]
        total = sum(scores[level][index] for level, index in enumerate(limited.indices))
        assert limited.total_score == pytest.approx(total if limited.indices else -np.inf)
    assert compute_reachable_sequence(
        root, levels, scores, steps, transition_check=check, max_transition_checks=10**6
    ) == full


@pytest.mark.parametrize("seed", range(3))
def test_dp_hashed_transitions_with_checks_and_branches_match_dense(seed):
    rng = np.random.default_rng(300 + seed)
    n, counts = 4, [700, 800, 600, 750]
    root = np.zeros(n)
    levels = [rng.uniform(-2.0, 2.0, size=(k, n)) * min(1.0, 0.4 * (i + 1)) for i, k in enumerate(counts)]
    scores = [np.round(rng.uniform(-0.3, 1.0, size=k), 1) for k in counts]
    branches = [rng.integers(0, 2, size=k) for k in counts]
    steps = np.array([0.6, 0.5, 0.8, 0.7])

    rejected = 0
    for side in (-1.0, 1.0):

        def check(levels, starts, ends, side=side):  # vectorised: a "wall" at q_0 = ∓0.1
            return side * 0.5 * (starts[:, 0] + ends[:, 0]) > 0.1

        options = dict(transition_check=check, root_branch=0, level_branches=branches)
        hashed = compute_reachable_sequence(root, levels, scores, steps, hash_joint_count=2, **options)
        dense = compute_reachable_sequence(root, levels, scores, steps, hash_joint_count=0, **options)
        assert hashed.depth == dense.depth == len(counts)
        assert hashed.total_score == dense.total_score
        rejected += hashed.rejected_transitions
        previous = root
        for level, index in enumerate(hashed.indices):
            assert branches[level][index] == 0 and check([level], previous[None], levels[level][index][None])[0]
            previous = levels[level][index]
    assert rejected > 0  # every first edge fails one of the two walls: the checks mattered


def test_transition_through_an_obstacle_is_rejected_and_a_detour_chosen(planar_robot):
    """a and b put the hand at the same point and are collision-free, but moving joints 1, 2
    straight from a to b with the hand held there sweeps link 2 through a small sphere; the
    detour through c clears it. The DP with the planner's transition check must go a → c → b."""
    ik = planar_parametrization(planar_robot)
    target = np.array([0.303, 0.115])
    a = ik.compute_configuration(target, [1.398, 0.187], 1)[0]
    b = ik.compute_configuration(target, [0.819, -0.433], 1, a)[0]
    c = ik.compute_configuration(target, [-1.0, 0.4], 1, a)[0]
    middle = ik.compute_configuration(target, [0.5 * (1.398 + 0.819), 0.5 * (0.187 - 0.433)], 1, 0.5 * (a + b))[0]
    angles = np.cumsum(middle)
    elbow = 0.25 * np.array([math.cos(angles[0]), math.sin(angles[0])])
    on_link_2 = elbow + 0.06 * np.array([math.cos(angles[1]), math.sin(angles[1])])
    detour_obstacle = Sphere(np.array([*on_link_2, 0.0]), 0.01)
    evaluator = independent_evaluator(planar_robot, (detour_obstacle,))
    assert np.all(evaluator.compute_batch(np.array([a, b, c])).min_clearance_m > 0.05)  # all three free
    samples = 9  # t̂ = 10 s every 1 s: 10 intervals, at most 1 rad each (1 rad/s)
    assert not hand_path_transition_clear(planar_robot, evaluator, a, b, target, target, samples)  # the direct move hits
    assert hand_path_transition_clear(planar_robot, evaluator, a, c, target, target, samples, 1.0)  # the detour is free
    assert hand_path_transition_clear(planar_robot, evaluator, c, b, target, target, samples, 1.0)

    planner = make_planar_planner(planar_robot, preview_time_s=10.0)
    positions = np.tile([*target, 0.0], (2, samples, 1))
    approaches = np.tile([0.0, 0.0, 1.0], (2, samples, 1))
    path = lambda levels: (positions[levels], approaches[levels])  # noqa: E731
    check = planner.make_transition_check(planner.compute_evaluator((detour_obstacle,)), path, np.full(2, 10.0))
    levels = [np.array([b, c]), np.array([b])]
    scores = [np.array([10.0, 1.0]), np.array([10.0])]
    steps = np.full(4, 5.0)  # the speed test passes every edge
    assert compute_reachable_sequence(a, levels, scores, steps).indices == (0, 0)  # speed only: a → b → b
    sequence = compute_reachable_sequence(a, levels, scores, steps, transition_check=check)
    assert sequence.indices == (1, 0) and sequence.total_score == 11.0  # a → c → b
    assert sequence.rejected_transitions >= 1
    # No check at all when disabled.
    assert make_planar_planner(planar_robot, check_transitions=False).make_transition_check(evaluator, path, [5.0]) is None
    # A clearance margin larger than the detour's: nothing reaches level 1 through c either.
    strict = make_planar_planner(planar_robot, preview_time_s=10.0, transition_clearance_m=1.0)
    strict_check = strict.make_transition_check(strict.compute_evaluator((detour_obstacle,)), path, np.full(2, 10.0))
    assert compute_reachable_sequence(a, levels, scores, steps, transition_check=strict_check).depth < 2


def test_a_peak_that_leads_only_into_a_collision_later_is_not_chosen():
    """000 Fig. 2: at t_1* two peaks, H (S = 10) and L (S = 5). Only H2 follows H and only L2
    follows L (joint steps of 1 allowed); at t_3* only H3 (S < 0: a collision) follows H2 and only
    L3 follows L2. Three previews must go L → L2 → L3; a single preview takes H."""
    root = np.zeros(1)
    level_1 = np.array([[1.0], [-1.0]])  # H, L
    level_2 = np.array([[2.0], [-2.0]])  # H2, L2
    level_3 = np.array([[3.0], [-3.0]])  # H3, L3
    scores = [np.array([10.0, 5.0]), np.array([1.0, 1.0]), np.array([-1.0, 1.0])]
    steps = np.ones(1)
    three = compute_reachable_sequence(root, [level_1, level_2, level_3], scores, steps)
    assert three.indices == (1, 1, 1) and three.depth == 3 and three.total_score == 7.0
    single = compute_reachable_sequence(root, [level_1], scores[:1], steps)
    assert single.indices == (0,) and single.total_score == 10.0
    # With H3 collision-free the best total goes through H again.
    repaired = compute_reachable_sequence(root, [level_1, level_2, level_3], [scores[0], scores[1], np.array([0.5, 1.0])], steps)
    assert repaired.indices == (0, 0, 0)


def test_path_planner_transitions_are_checked_and_collision_free(planar_robot, fig5_on_target):
    """The offline DP checks its edges by default (lazily: at least the chosen path's), every
    motion between consecutive samples of the path with the hand on the trajectory is
    collision-free, and turning the check off can only raise the total (it only removes edges)."""
    planner = PathPlanner(planar_robot, firas=FIRAS, sample_interval_s=0.5, grid_counts=36)
    assert planner.transition_samples == 4 and planner.branch_policy == "fixed"
    times = planner.compute_sample_times(0.0, 2.0)
    targets = [HandTarget.planar(0.6, 0.3)] * times.size
    path = planner.compute_path(times, targets, (OBSTACLE,), fig5_on_target)
    evaluator = independent_evaluator(planar_robot, (OBSTACLE,))
    for k in range(1, times.size):
        start, end = path.configurations[k - 1], path.configurations[k]
        assert planar_branch(end) == planar_branch(fig5_on_target)  # the fixed policy
        assert hand_path_transition_clear(planar_robot, evaluator, start, end, [0.6, 0.3], [0.6, 0.3], 4)
    assert planner.last_sequence.checked_transitions >= times.size - 1
    off = PathPlanner(planar_robot, firas=FIRAS, sample_interval_s=0.5, grid_counts=36, check_transitions=False)
    off_path = off.compute_path(times, targets, (OBSTACLE,), fig5_on_target)
    assert off.last_sequence.checked_transitions == 0
    assert off_path.total_amsip >= path.total_amsip - 1e-12  # the check can only remove edges


# ==============================================================================================
# ImaginaryManipulatorPlanner
# ==============================================================================================


def make_planar_planner(robot, **overrides):
    options = dict(
        parametrization=planar_parametrization(robot),
        firas=FIRAS,
        preview_count=3,
        preview_time_s=0.5,
        seed=0,
        settings=GeneticAlgorithmSettings(population_size=64, niche_radius=0.3, peak_count=5),
    )
    options.update(overrides)
    return ImaginaryManipulatorPlanner(robot, **options)


def planar_grid_maximum(robot, target_xy, obstacles, step_deg):
    """Grid search of S over (q1, q2) and both elbows, from the core modules directly.

    The grid is offset by half a step: exactly at q2 = 0 or ±π links 1 and 2 align, ¹M_2 loses
    rank and its "volume" jumps from an area to a length (core/avoidance.py), a measure-zero set
    of spurious maxima that no continuous search would (or should) find.
    """
    ik = planar_parametrization(robot)
    axis = np.deg2rad(np.arange(-180.0, 180.0, step_deg) + 0.5 * step_deg)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    parameters = np.tile(grid, (2, 1))
    branches = np.repeat([0, 1], grid.shape[0])
    solution = ik.compute_configurations(target_xy, parameters, branches)
    configurations = solution.configurations[solution.feasible]
    amsip = independent_evaluator(robot, obstacles).compute_batch(configurations).amsip
    best = int(np.argmax(amsip))
    return float(amsip[best]), parameters[solution.feasible][best]


def test_planar_planner_outputs_reach_targets_and_match_amsip(planar_robot, fig5_on_target):
    planner = make_planar_planner(planar_robot)
    targets = [HandTarget.planar(0.6, 0.3 + 0.02 * i) for i in range(3)]
    evaluator = independent_evaluator(planar_robot, (OBSTACLE,))
    q = fig5_on_target
    for period in range(30):
        output = planner.compute_plan(0.03 * period, q, targets, (OBSTACLE,))
        np.testing.assert_allclose(output.future_times_s, 0.03 * period + 0.5 * np.arange(1, 4))
        assert output.valid.all()
        recomputed = evaluator.compute_batch(output.configurations)
        np.testing.assert_allclose(output.amsip, recomputed.amsip, rtol=1e-12, atol=1e-12)
        assert np.all(output.amsip >= 0.0) and np.all(recomputed.min_clearance_m > 0.0)
        previous = q
        for i in range(3):
            hand, _ = planar_robot.compute_hand_pose(output.configurations[i])
            np.testing.assert_allclose(hand, targets[i].position_m, atol=1e-9)
            assert_within_limits(planar_robot, output.configurations[i])
            # Reachable: every joint within v_max * t_hat of the previous element, on the arm's
            # IK branch, and the motion from it with the hand on the path is collision-free
            # (no path samples given: the chord, every 0.5 s, so none inside t̂ = 0.5 s).
            step = 0.5 * planar_robot.velocity_limits_rad_s
            assert np.all(np.abs(output.configurations[i] - previous) <= step + 1e-12)
            assert planar_branch(output.configurations[i]) == planar_branch(q)
            previous = output.configurations[i]
        for i, peaks in enumerate(output.peaks):
            assert 1 <= len(peaks) <= 5
            configurations = np.array([p.configuration for p in peaks])
            np.testing.assert_allclose(
                [p.amsip for p in peaks], evaluator.compute_batch(configurations).amsip, rtol=1e-12, atol=1e-12
            )
            for peak in peaks:
                hand, _ = planar_robot.compute_hand_pose(peak.configuration)
                np.testing.assert_allclose(hand, targets[i].position_m, atol=1e-9)
                # The parameters are the first two joints (up to 2π).
                np.testing.assert_allclose(np.cos(peak.configuration[:2]), np.cos(peak.parameters), atol=1e-12)
                np.testing.assert_allclose(np.sin(peak.configuration[:2]), np.sin(peak.parameters), atol=1e-12)

    grid_best, _ = planar_grid_maximum(planar_robot, np.array([0.6, 0.3]), (OBSTACLE,), step_deg=2.0)
    best_peak = output.peaks[0][0].amsip
    assert best_peak >= 0.97 * grid_best
    assert best_peak <= 1.01 * grid_best  # a 2° grid is within 1 % of the true maximum here


def test_planner_uses_only_seen_obstacles(planar_robot, fig5_on_target):
    """What the camera has not seen is not used: the blind plan runs into the unseen obstacle."""
    unseen = Sphere(np.array([0.0, 0.25, 0.0]), 0.03)  # touches link 1 of the Fig.5 arm
    target = [HandTarget.planar(0.6, 0.3)] * 3
    blind = make_planar_planner(planar_robot, seed=1).compute_plan(0.0, fig5_on_target, target, (OBSTACLE,))
    assert blind.valid.all()
    np.testing.assert_allclose(
        blind.amsip, independent_evaluator(planar_robot, (OBSTACLE,)).compute_batch(blind.configurations).amsip
    )
    both = independent_evaluator(planar_robot, (OBSTACLE, unseen))
    assert np.all(both.compute_batch(blind.configurations).amsip < 0.0)
    # Once seen, S includes it: the peaks' S is the two-obstacle value, and the arm, already in
    # contact with nothing reachable that is collision-free, gets no valid q_d.
    seeing = make_planar_planner(planar_robot, seed=1).compute_plan(0.0, fig5_on_target, target, (OBSTACLE, unseen))
    assert not seeing.valid.any()
    for peaks in seeing.peaks:
        configurations = np.array([p.configuration for p in peaks])
        np.testing.assert_allclose([p.amsip for p in peaks], both.compute_batch(configurations).amsip, rtol=1e-12)


def test_planner_sequence_respects_tight_speed_limits(fig5_on_target):
    """Low speed limits: the far best peak is rejected, the sequence creeps within reach."""
    robot = load_robot("planar4_025", velocity_limits_rad_s=np.full(4, 0.2))
    planner = make_planar_planner(robot)
    step = 0.2 * 0.5
    target_xy = np.array([0.6, 0.3])
    targets = [HandTarget.planar(*target_xy)] * 3
    q = fig5_on_target
    for period in range(15):
        output = planner.compute_plan(0.03 * period, q, targets, (OBSTACLE,))
        assert output.valid.all()
        previous = q
        for i in range(3):
            assert np.all(np.abs(output.configurations[i] - previous) <= step + 1e-12)
            previous = output.configurations[i]
    best_peak = output.peaks[0][0]
    assert np.max(np.abs(best_peak.configuration - q)) > step  # the DP had to reject it
    assert output.amsip[0] < best_peak.amsip


@pytest.mark.parametrize("transition_check", [False, True])
def test_planner_peaks_mode_beats_every_reachable_peak_sequence(planar_robot, fig5_on_target, transition_check):
    """With the DP nodes = peaks (+ current), its total is ≥ any reachable sequence of peaks.

    Without the transition check (``check_transitions=False``, ``branch_policy="free"``)
    reachable is the speed test and S ≥ 0 alone. With the defaults, reachable also means on the
    arm's IK branch and a feasible, collision-free motion with the hand on the chord between
    consecutive targets (t̂ = 2.5 s sampled every 0.5 s: 4 interior samples), re-checked here
    independently; the planner must return a valid sequence whose transitions pass, at least as
    good as every such sequence of peaks.
    """
    options = {} if transition_check else dict(check_transitions=False, branch_policy="free")
    planner = make_planar_planner(
        planar_robot, preview_time_s=2.5, sequence_nodes="peaks", seed=3, max_transition_checks=None, **options
    )
    targets = [HandTarget.planar(0.6, 0.3 - 0.02 * i) for i in range(3)]
    step = 2.5 * planar_robot.velocity_limits_rad_s
    evaluator = independent_evaluator(planar_robot, (OBSTACLE,))
    q = fig5_on_target
    checked = speed_only = 0
    for period in range(20):
        output = planner.compute_plan(0.1 * period, q, targets, (OBSTACLE,))
        assert not planner.last_sequence.budget_exhausted
        assert output.valid.all()
        best_total = -np.inf
        hands = [[0.6, 0.3]] + [target.position_m[:2] for target in targets]
        for choice in itertools.product(*output.peaks):
            previous, total, ok, fast = q, 0.0, True, True
            for i, peak in enumerate(choice):
                if peak.amsip < 0 or np.any(np.abs(peak.configuration - previous) > step):
                    ok = fast = False
                    break
                if transition_check and (
                    planar_branch(peak.configuration) != planar_branch(q)
                    or not hand_path_transition_clear(
                        planar_robot, evaluator, previous, peak.configuration, hands[i], hands[i + 1], 4
                    )
                ):
                    ok = False
                total += peak.amsip
                previous = peak.configuration
            speed_only += fast
            if ok:
                best_total = max(best_total, total)
        if np.isfinite(best_total):
            checked += 1
            assert output.amsip.sum() >= best_total - 1e-12
        previous = q
        for i, configuration in enumerate(output.configurations):
            if transition_check:
                assert planar_branch(configuration) == planar_branch(q)
                assert hand_path_transition_clear(planar_robot, evaluator, previous, configuration, hands[i], hands[i + 1], 4)
            previous = configuration
    assert speed_only > 0
    if not transition_check:
        assert checked > 0


def test_planner_invisible_target_ends_the_sequence(planar_robot, fig5_on_target):
    planner = make_planar_planner(planar_robot)
    target = HandTarget.planar(0.6, 0.3)
    output = planner.compute_plan(0.0, fig5_on_target, [target, None, target], (OBSTACLE,))
    assert output.valid.tolist() == [True, False, False]
    assert output.peaks[1] == [] and len(output.peaks[2]) >= 1
    assert output.amsip[1] == -np.inf and output.amsip[2] == -np.inf
    np.testing.assert_array_equal(output.configurations[1], output.configurations[0])
    output = planner.compute_plan(0.03, fig5_on_target, [None, target, target], (OBSTACLE,))
    assert not output.valid.any()
    np.testing.assert_array_equal(output.configurations, np.tile(fig5_on_target, (3, 1)))
    with pytest.raises(ValueError, match="3 future targets"):
        planner.compute_plan(0.0, fig5_on_target, [target], ())


def test_planner_is_deterministic_for_a_seed(planar_robot, fig5_on_target):
    targets = [HandTarget.planar(0.6, 0.3)] * 3
    results = []
    for _ in range(2):
        planner = make_planar_planner(planar_robot, seed=42)
        for period in range(5):
            output = planner.compute_plan(0.03 * period, fig5_on_target, targets, (OBSTACLE,))
        results.append(output)
    np.testing.assert_array_equal(results[0].configurations, results[1].configurations)
    np.testing.assert_array_equal(results[0].amsip, results[1].amsip)


def test_pa10_planner_outputs_reach_the_5d_targets(pa10_robot):
    q = np.array([0.2, 0.5, 0.1, 1.2, 0.1, 0.8, 0.0])
    position, rotation = pa10_robot.compute_hand_pose(q)
    targets = [HandTarget(position + np.array([0.02 * i, 0.0, 0.0]), rotation[:, 2]) for i in range(1, 4)]
    obstacles = (Sphere(np.array([0.6, -0.3, 0.4]), 0.1),)
    firas = FirasPotential(1e-3, 0.1)
    planner = ImaginaryManipulatorPlanner(pa10_robot, firas=firas, preview_count=3, preview_time_s=0.6, seed=1)
    assert planner.parametrization.branch_count == 8
    evaluator = independent_evaluator(pa10_robot, obstacles, firas)
    for period in range(10):
        output = planner.compute_plan(0.03 * period, q, targets, obstacles)
    assert output.valid.all()
    np.testing.assert_allclose(output.amsip, evaluator.compute_batch(output.configurations).amsip, rtol=1e-12)
    previous = q
    for i in range(3):
        hand, hand_rotation = pa10_robot.compute_hand_pose(output.configurations[i])
        np.testing.assert_allclose(hand, targets[i].position_m, atol=1e-9)
        np.testing.assert_allclose(hand_rotation[:, 2], targets[i].approach, atol=1e-9)
        assert_within_limits(pa10_robot, output.configurations[i])
        assert np.all(np.abs(output.configurations[i] - previous) <= 0.6 * pa10_robot.velocity_limits_rad_s + 1e-12)
        previous = output.configurations[i]


def test_make_redundancy_parametrization_matches_robots(planar_robot, pa10_robot):
    planar = make_redundancy_parametrization(planar_robot)
    np.testing.assert_allclose(planar.link_lengths_m, 0.25)
    np.testing.assert_allclose(planar.upper_limits_rad, planar_robot.upper_limits_rad)
    pa10 = make_redundancy_parametrization(pa10_robot)
    q = np.array([0.3, -0.4, 0.5, 1.0, -0.2, 0.7, 0.1])
    position, rotation = pa10_robot.compute_hand_pose(q)
    ik_position, ik_rotation = pa10.compute_hand_poses(q[None])
    np.testing.assert_allclose(ik_position[0], position, atol=1e-9)
    np.testing.assert_allclose(ik_rotation[0][:, 2], rotation[:, 2], atol=1e-9)


# ==============================================================================================
# PathPlanner (p = ∞)
# ==============================================================================================


def test_planned_path_interpolation():
    path = PlannedPath(
        times_s=np.array([0.0, 1.0, 3.0, 4.0]),
        configurations=np.array([[0.0, 0.0], [1.0, -1.0], [2.0, 1.0], [2.0, 1.0]]),
        amsip=np.array([1.0, 2.0, 3.0, -np.inf]),
        valid=np.array([True, True, True, False]),
    )
    assert path.depth == 3 and path.total_amsip == 5.0
    np.testing.assert_allclose(path.compute_configuration(1.0), [1.0, -1.0])
    np.testing.assert_allclose(path.compute_configuration(2.0), [1.5, 0.0])
    np.testing.assert_allclose(path.compute_configuration(-1.0), [0.0, 0.0])
    np.testing.assert_allclose(path.compute_configuration(3.5), [2.0, 1.0])  # holds past the valid prefix
    np.testing.assert_allclose(path.compute_velocity(0.5), [1.0, -1.0])
    np.testing.assert_allclose(path.compute_velocity(1.0), [0.5, 1.0])
    np.testing.assert_allclose(path.compute_velocity(3.5), [0.0, 0.0])
    np.testing.assert_allclose(path.compute_velocity(-0.5), [0.0, 0.0])


def test_sample_times(planar_robot):
    planner = PathPlanner(planar_robot, firas=FIRAS, sample_interval_s=0.5, grid_counts=4)
    times = planner.compute_sample_times(0.0, 50.0)
    assert times.size == 101 and times[-1] == 50.0
    np.testing.assert_allclose(planner.compute_sample_times(0.0, 1.2), [0.0, 0.5, 1.0, 1.2])


def line_targets(times, start, end):
    fractions = (times - times[0]) / (times[-1] - times[0])
    return [HandTarget.planar(*(start + f * (end - start))) for f in fractions]


def test_path_planner_tiny_planar_case_is_reachable_safe_and_beats_greedy(planar_robot, fig5_on_target):
    grid = 36  # 10° steps
    planner = PathPlanner(
        planar_robot,
        parametrization=planar_parametrization(planar_robot),
        firas=FIRAS,
        sample_interval_s=0.5,
        grid_counts=grid,
        max_candidates=100000,  # no suppression: the greedy below sees the same candidates
    )
    times = planner.compute_sample_times(0.0, 4.0)
    targets = line_targets(times, np.array([0.6, 0.3]), np.array([0.45, 0.5]))
    path = planner.compute_path(times, targets, (OBSTACLE,), fig5_on_target)
    assert path.valid.all() and path.configurations.shape == (times.size, 4)
    np.testing.assert_array_equal(path.configurations[0], fig5_on_target)

    evaluator = independent_evaluator(planar_robot, (OBSTACLE,))
    recomputed = evaluator.compute_batch(path.configurations)
    np.testing.assert_allclose(path.amsip, recomputed.amsip, rtol=1e-12)
    assert np.all(recomputed.amsip[1:] >= 0.0) and np.all(recomputed.min_clearance_m > 0.0)
    steps = np.abs(np.diff(path.configurations, axis=0))
    assert np.all(steps <= 0.5 * planar_robot.velocity_limits_rad_s + 1e-12)
    for k, target in enumerate(targets):
        hand, _ = planar_robot.compute_hand_pose(path.configurations[k])
        np.testing.assert_allclose(hand, target.position_m, atol=1e-9)
        assert_within_limits(planar_robot, path.configurations[k])

    # Greedy baseline on independently built candidates: best reachable S at each step.
    ik = planar_parametrization(planar_robot)
    axis = -np.pi + (np.arange(grid) + 0.5) * 2.0 * np.pi / grid  # the planner's half-step offset grid
    cells = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    parameters, branches = np.tile(cells, (2, 1)), np.repeat([0, 1], cells.shape[0])
    q, greedy_total, greedy_steps = fig5_on_target, 0.0, 0
    upper_bound = 0.0
    for target in targets[1:]:
        solution = ik.compute_configurations(target.position_m[:2], parameters, branches, fig5_on_target)
        candidates = solution.configurations[solution.feasible]
        amsip = evaluator.compute_batch(candidates).amsip
        upper_bound += amsip.max()
        reachable = (amsip >= 0.0) & np.all(np.abs(candidates - q) <= 0.5 + 1e-12, axis=1)
        if not reachable.any():
            break
        best = np.flatnonzero(reachable)[np.argmax(amsip[reachable])]
        q, greedy_total, greedy_steps = candidates[best], greedy_total + amsip[best], greedy_steps + 1
    assert greedy_steps == len(targets) - 1
    assert path.total_amsip >= greedy_total - 1e-12
    assert path.total_amsip <= upper_bound + 1e-12


def test_path_planner_with_an_obstacle_that_appears(planar_robot, fig5_on_target):
    """A callable world: at t = 1 s an obstacle appears where the arm stands; the plan, knowing it
    in advance, has moved away by then."""
    appearing = Sphere(np.array([0.2, 0.44, 0.0]), 0.03)  # on the joint between links 2 and 3

    def world(time_s):
        return (appearing,) if time_s >= 1.0 else ()

    assert independent_evaluator(planar_robot, (appearing,)).compute_batch(fig5_on_target[None]).contact[0]
    planner = PathPlanner(planar_robot, firas=FIRAS, sample_interval_s=0.5, grid_counts=36)
    times = planner.compute_sample_times(0.0, 3.0)
    targets = [HandTarget.planar(0.6, 0.3)] * times.size
    path = planner.compute_path(times, targets, world, fig5_on_target)
    assert path.valid.all()
    for k, time_s in enumerate(times):
        batch = independent_evaluator(planar_robot, world(time_s)).compute_batch(path.configurations[k][None])
        assert batch.amsip[0] == pytest.approx(path.amsip[k], rel=1e-12)
        if time_s >= 1.0:
            assert batch.min_clearance_m[0] > 0.0
    assert np.all(np.abs(np.diff(path.configurations, axis=0)) <= 0.5 + 1e-12)

    # Greedy (best reachable S at each step, same candidates) takes the best first move, which
    # leads into the obstacle: at t = 1 s nothing collision-free is within reach any more.
    ik = planar_parametrization(planar_robot)
    axis = -np.pi + (np.arange(36) + 0.5) * 2.0 * np.pi / 36
    cells = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    parameters, branches = np.tile(cells, (2, 1)), np.repeat([0, 1], cells.shape[0])
    solution = ik.compute_configurations(np.array([0.6, 0.3]), parameters, branches, fig5_on_target)
    candidates = solution.configurations[solution.feasible]
    q, greedy_steps = fig5_on_target, 0
    for time_s in times[1:]:
        amsip = independent_evaluator(planar_robot, world(time_s)).compute_batch(candidates).amsip
        reachable = (amsip >= 0.0) & np.all(np.abs(candidates - q) <= 0.5 + 1e-12, axis=1)
        if not reachable.any():
            break
        q = candidates[np.flatnonzero(reachable)[np.argmax(amsip[reachable])]]
        greedy_steps += 1
    assert greedy_steps == 1


def test_path_planner_reports_a_dead_end(planar_robot, fig5_on_target):
    """Arm boxed in by the static obstacle (its S ≥ 0 region is a small island): an obstacle
    appearing inside that island leaves no reachable safe configuration; the valid prefix stops."""
    appearing = Sphere(np.array([0.2, 0.44, 0.0]), 0.03)

    def world(time_s):
        return (OBSTACLE, appearing) if time_s >= 1.0 else (OBSTACLE,)

    planner = PathPlanner(planar_robot, firas=FIRAS, sample_interval_s=0.5, grid_counts=36)
    times = planner.compute_sample_times(0.0, 2.0)
    path = planner.compute_path(times, [HandTarget.planar(0.6, 0.3)] * times.size, world, fig5_on_target)
    assert path.valid.tolist() == [True, True, False, False, False]
    assert np.all(path.amsip[2:] == -np.inf)
    np.testing.assert_array_equal(path.configurations[2:], np.tile(path.configurations[1], (3, 1)))
    np.testing.assert_allclose(path.compute_configuration(1.7), path.configurations[1])
    np.testing.assert_allclose(path.compute_velocity(1.7), 0.0)


def test_path_planner_pa10_arm_angle_grid(pa10_robot):
    q0 = np.array([0.2, 0.5, 0.1, 1.2, 0.1, 0.8, 0.0])
    position, rotation = pa10_robot.compute_hand_pose(q0)
    firas = FirasPotential(1e-3, 0.1)
    planner = PathPlanner(pa10_robot, firas=firas, sample_interval_s=0.5, grid_counts=72, max_candidates=300)
    times = planner.compute_sample_times(0.0, 2.0)
    targets = [HandTarget(position + np.array([0.0, 0.05 * t, 0.0]), rotation[:, 2]) for t in times]
    obstacles = (Sphere(np.array([0.6, -0.3, 0.4]), 0.1),)
    path = planner.compute_path(times, targets, obstacles, q0)
    assert path.valid.all()
    steps = np.abs(np.diff(path.configurations, axis=0))
    assert np.all(steps <= 0.5 * pa10_robot.velocity_limits_rad_s + 1e-12)
    for k, target in enumerate(targets):
        hand, hand_rotation = pa10_robot.compute_hand_pose(path.configurations[k])
        np.testing.assert_allclose(hand, target.position_m, atol=1e-9)
        np.testing.assert_allclose(hand_rotation[:, 2], target.approach, atol=1e-9)
        assert_within_limits(pa10_robot, path.configurations[k])
    recomputed = independent_evaluator(pa10_robot, obstacles, firas).compute_batch(path.configurations)
    np.testing.assert_allclose(path.amsip, recomputed.amsip, rtol=1e-12)
