"""The tuners as values (tuning/tuners.py), with no simulation: CMA-ES against pycma on standard test
functions, purity (a step changes nothing it is given), bounds, and the candidate pool of tune.py."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from tecvp_jax.tuning import tune, tune_checkpoint, tuners


def sphere(x):
    return np.sum(x ** 2, axis=-1)


def rosenbrock(x):
    return np.sum(100.0 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1.0 - x[..., :-1]) ** 2, axis=-1)


def ours_to_target(f, x0, sigma, population, seed, bounds=None, target=1e-8, max_generations=3000):
    """Evaluations our CMA-ES needs to reach f < target (None if it does not)."""
    low, high = bounds if bounds is not None else (None, None)
    cma = tuners.make_cmaes(tuners.CmaesSettings(population, sigma, seed, low, high))
    state = cma.init(x0)
    for generation in range(1, max_generations + 1):
        x = cma.ask(state)
        values = f(x)
        state = cma.step(state, tuners.Fitness(values, np.zeros(len(x), np.int64)))
        if state.best.objective < target:
            return generation * population, state
    return None, state


def pycma_to_target(f, x0, sigma, population, seed, target=1e-8):
    import cma

    es = cma.CMAEvolutionStrategy(list(x0), sigma, {"popsize": population, "seed": seed, "verbose": -9,
                                                    "ftarget": target, "tolfun": 0, "tolx": 0, "tolfunhist": 0,
                                                    "maxfevals": 10**6})
    while not es.stop() and es.result.fbest >= target:
        points = es.ask()
        es.tell(points, [float(f(np.asarray(p))) for p in points])
    return es.result.evaluations if es.result.fbest < target else None


@pytest.mark.parametrize("name", ["sphere", "rosenbrock"])
def test_cmaes_reaches_the_target_in_as_many_evaluations_as_pycma(name):
    """8-d sphere from x = 1 and Rosenbrock from x = 0, the default population of 10 (4 + 3 ln 8), sigma 0.5:
    both implementations reach f < 1e-8 on every seed, with median evaluations within a factor 1.5 (they share
    the algorithm and its constants, not the random numbers)."""
    f, x0 = {"sphere": (sphere, np.ones(8)), "rosenbrock": (rosenbrock, np.zeros(8))}[name]
    ours, theirs = [], []
    for seed in (1, 2, 3, 4, 5):
        ours.append(ours_to_target(f, x0, 0.5, 10, seed)[0])
        theirs.append(pycma_to_target(f, x0, 0.5, 10, seed))
    assert None not in ours and None not in theirs, (ours, theirs)
    ratio = np.median(ours) / np.median(theirs)
    assert 1 / 1.5 < ratio < 1.5, (ours, theirs)
    if name == "rosenbrock":  # the minimum is at x = 1, far from the start
        _, state = ours_to_target(f, x0, 0.5, 10, 1)
        assert np.allclose(state.best.theta, 1.0, atol=1e-3)


def test_cmaes_with_bounds_keeps_its_points_and_mean_inside_and_finds_the_constrained_minimum():
    """The sphere centred at 2 with the box [-1, 1]^4: the constrained minimum is the corner x = 1."""
    low, high = np.full(4, -1.0), np.full(4, 1.0)
    cma = tuners.make_cmaes(tuners.CmaesSettings(8, 0.5, 0, low, high))
    state = cma.init(np.zeros(4))
    for _ in range(150):
        x = cma.ask(state)
        assert np.all(x >= low) and np.all(x <= high)
        state = cma.step(state, tuners.Fitness(sphere(x - 2.0), np.zeros(len(x), np.int64)))
        assert np.all(state.mean >= low - 1e-12) and np.all(state.mean <= high + 1e-12)
        assert np.isfinite(state.sigma) and np.all(np.isfinite(state.cov))
    assert np.allclose(state.best.theta, 1.0, atol=1e-6)


def test_cmaes_ranks_the_status_before_the_objective():
    """A point with a worse status never enters the recombination ahead of an ok one (1e3 x the status)."""
    values = tuners.cmaes_values(tuners.Fitness(np.array([0.1, 5.0, np.nan]), np.array([1, 0, 0])))
    assert list(np.argsort(values)) == [1, 0, 2]


@pytest.mark.parametrize("make", ["es", "cmaes"])
def test_a_step_is_pure_and_deterministic(make):
    """ask and step change nothing they are given, and the same state and fitness give the same state."""
    low, high = np.full(3, -4.0), np.full(3, 4.0)
    if make == "es":
        tuner = tuners.make_es(tuners.EsSettings(tune.make_optimizer(tune.config.Optimizer(), 4), 6, 0.3, 0.5, 4,
                                                 "centered_ranks", True, 7, low, high))
    else:
        tuner = tuners.make_cmaes(tuners.CmaesSettings(7, 0.3, 7, low, high))
    state = tuner.init(np.array([0.5, -0.5, 1.0]))
    for _ in range(3):
        x = tuner.ask(state)
        copies = [np.array(leaf, copy=True) for leaf in tuners.leaves(state)]
        fitness = tuners.Fitness(sphere(x), np.zeros(len(x), np.int64))
        one, two = tuner.step(state, fitness), tuner.step(state, fitness)
        for a, b in zip(tuners.leaves(state), copies):
            assert np.array_equal(a, b, equal_nan=True)  # the old state is untouched
        for a, b in zip(tuners.leaves(one), tuners.leaves(two)):
            assert np.array_equal(a, b, equal_nan=True)
        assert np.array_equal(tuner.ask(state), x)
        state = one
    assert state.iteration == 3 and state.best.objective <= sphere(np.array([0.5, -0.5, 1.0]))


def test_es_backtracks_to_the_best_point_when_the_centre_falls():
    """A centre whose status is worse than the best point's: the next centre is the best point, with fresh
    optimizer moments (adam's first moment zero again)."""
    tuner = tuners.make_es(tuners.EsSettings(tune.make_optimizer(tune.config.Optimizer(), 4), 2, 0.3, 1.0, 4,
                                             "centered_ranks", True, 0, np.full(2, -4.0), np.full(2, 4.0)))
    state = tuner.init(np.zeros(2))
    first = tuner.ask(state)
    state = tuner.step(state, tuners.Fitness(np.array([1.0, 0.5, 2.0]), np.zeros(3, np.int64)))
    assert np.array_equal(state.best.theta, first[1]) and not np.array_equal(state.theta, first[1])
    state = tuner.step(state, tuners.Fitness(np.array([3.0, 4.0, 5.0]), np.array([2, 2, 2])))  # everything fell
    assert np.array_equal(state.theta, first[1]) and state.best.iteration == 1
    assert not np.any(np.asarray(state.opt_state[0].mu))


def test_the_pool_keeps_the_best_distinct_points_status_first():
    pool = tune_checkpoint.empty_pool(1)
    pool = tune_checkpoint.pooled(pool, np.array([[0.0], [1.0], [2.0]]), tuners.Fitness(np.array([3.0, 1.0, 0.5]),
                                                                           np.array([0, 0, 1])), 1, 3)
    pool = tune_checkpoint.pooled(pool, np.array([[1.0], [4.0]]), tuners.Fitness(np.array([1.0, np.nan]), np.array([0, 0])), 2, 3)
    assert pool.thetas[:, 0].tolist() == [1.0, 0.0, 4.0]  # the copy of [1.0] is not kept twice; nan before status 1
    assert pool.iteration.tolist() == [1, 1, 2]


def test_es_backtrack_keeps_the_learning_rate_schedule_where_the_step_started():
    """With a decaying learning rate, a backtracking step keeps the schedule's count of the state it started
    from (the first ES's rule, which the committed tune histories were made with): the step that backtracks
    does not advance the schedule, a step that does not backtrack advances it by one."""
    import optax

    spec = tune.config.Optimizer(name="adam", learning_rate=0.4, decay_to=0.5)
    tuner = tuners.make_es(tuners.EsSettings(tune.make_optimizer(spec, 10), 2, 0.3, 1.0, 10,
                                             "centered_ranks", True, 0, np.full(2, -4.0), np.full(2, 4.0)))

    def count(state):
        found = [x for x in jax.tree.leaves(state.opt_state, is_leaf=lambda x: isinstance(x, optax.ScaleByScheduleState))
                 if isinstance(x, optax.ScaleByScheduleState)]
        assert len(found) == 1
        return int(found[0].count)

    state = tuner.init(np.zeros(2))
    state = tuner.step(state, tuners.Fitness(np.array([1.0, 0.5, 2.0]), np.zeros(3, np.int64)))
    assert count(state) == 1
    state = tuner.step(state, tuners.Fitness(np.array([3.0, 4.0, 5.0]), np.array([2, 2, 2])))  # backtracks
    assert count(state) == 1
