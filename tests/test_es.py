"""The Section 3.1 evolution strategy, checked against its formulas."""

import math

import numpy as np
import pytest

from robotom.es import ESConfig, ESState, SelfAdaptiveES, state_from_arrays, state_to_arrays


def test_initialisation_is_the_papers():
    es = SelfAdaptiveES(22)
    s = es.init(np.random.default_rng(0))
    assert s.weights.shape == (20, 22)
    assert s.weights.min() >= -0.2 and s.weights.max() <= 0.2
    assert s.weights.min() < -0.18 and s.weights.max() > 0.18  # uniform over the whole range
    assert np.all(s.sigmas == 0.05)


@pytest.mark.parametrize("n_w", [6, 22, 100])
def test_tau_is_one_over_sqrt_two_sqrt_nw(n_w):
    assert SelfAdaptiveES(n_w).tau == pytest.approx(1 / math.sqrt(2 * math.sqrt(n_w)))


def test_mutation_statistics_follow_section_3_1():
    n_w = 30
    es = SelfAdaptiveES(n_w, ESConfig(population=2000))
    rng = np.random.default_rng(1)
    state = es.init(rng)
    sig0 = np.exp(rng.normal(-3, 0.5, state.sigmas.shape))  # heterogeneous step sizes
    state = ESState(state.weights, sig0, state.fitness)
    off = es.ask(state, rng)
    # sigma' = sigma exp(tau N(0,1)): log ratio is N(0, tau^2), independent per weight.
    log_ratio = np.log(off.sigmas / sig0).ravel()
    assert log_ratio.mean() == pytest.approx(0, abs=0.01)
    assert log_ratio.std() == pytest.approx(es.tau, rel=0.02)
    # w' = w + sigma' N(0,1): standardised steps are N(0, 1) and use the *new* sigma.
    z = ((off.weights - state.weights) / off.sigmas).ravel()
    assert z.mean() == pytest.approx(0, abs=0.01)
    assert z.std() == pytest.approx(1, rel=0.01)
    assert abs(np.corrcoef(z, log_ratio)[0, 1]) < 0.01
    zs = ((off.weights - state.weights) / sig0).ravel()
    assert zs.std() > 1.01  # with the old sigma the spread would be inflated


def test_selection_keeps_the_best_p_of_parents_and_offspring():
    es = SelfAdaptiveES(3, ESConfig(population=4))
    rng = np.random.default_rng(2)
    state = es.evaluate(es.init(rng), lambda w: np.array([4.0, 1.0, 6.0, 3.0]))
    off = es.ask(state, rng)
    new = es.tell(state, off, np.array([2.0, np.nan, 5.0, 0.5]))
    assert list(new.fitness) == [0.5, 1.0, 2.0, 3.0]
    np.testing.assert_array_equal(new.weights[0], off.weights[3])
    np.testing.assert_array_equal(new.sigmas[2], off.sigmas[0])
    assert new.generation == 1


def test_es_minimises_a_sphere_and_is_reproducible():
    es = SelfAdaptiveES(5)

    def sphere(w):
        return ((w - 1.0) ** 2).sum(axis=1)

    a = es.run(es.init(np.random.default_rng(3)), sphere, 300, np.random.default_rng(4))
    b = es.run(es.init(np.random.default_rng(3)), sphere, 300, np.random.default_rng(4))
    assert a.fitness.min() < 1e-3 < sphere(es.init(np.random.default_rng(3)).weights).min()
    np.testing.assert_array_equal(a.weights, b.weights)


def test_state_round_trips_through_arrays():
    es = SelfAdaptiveES(4)
    s = es.evaluate(es.init(np.random.default_rng(5)), lambda w: w.sum(axis=1))
    t = state_from_arrays(state_to_arrays(s, "x_"), "x_")
    np.testing.assert_array_equal(s.weights, t.weights)
    np.testing.assert_array_equal(s.fitness, t.fitness)
    assert t.generation == s.generation
