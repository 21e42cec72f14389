"""The batched Levenberg-Marquardt of robotom.lm."""

import numpy as np

from robotom.controller import layer_sizes, n_params
from robotom.lm import LMConfig, lm_iterate
from robotom.placement import decode, random_placements
from robotom.prediction import prediction_error
from robotom.rollout import onestep_residuals, rollout
from robotom.worlds import make_world


def test_lm_solves_a_least_squares_problem_per_row():
    # Rosenbrock as residuals: minimum at (1, 1), from several starts at once.
    def residuals(p):
        return np.stack([10 * (p[:, 1] - p[:, 0] ** 2), 1 - p[:, 0]], axis=1)

    start = np.array([[-1.2, 1.0], [2.0, -1.0], [0.0, 0.0]])
    p, damping, cost = lm_iterate(start, np.full(3, 1e-3), residuals, 100)
    np.testing.assert_allclose(p, 1.0, atol=1e-6)
    assert np.all(cost < 1e-10)


def test_lm_never_increases_the_cost_and_tolerates_nan():
    def residuals(p):
        r = np.stack([np.sin(3 * p[:, 0]) + p[:, 1], p[:, 0] * p[:, 1] - 0.5], axis=1)
        r[p[:, 0] > 5] = np.nan  # a region where the model blows up
        return r

    costs = []
    lm_iterate(np.array([[4.9, 2.0]]), np.ones(1), residuals, 30, callback=lambda p, c: costs.append(c[0]))
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    assert np.isfinite(costs[-1])


def test_a_singular_or_overflowing_system_rejects_the_step_and_the_other_rows_go_on():
    # Three rows fitted side by side. Row 0's Jacobian says its second parameter
    # does nothing (with no ridge its normal equations are singular); row 1's
    # overflows when squared (an unstable model's exact tangents grow without
    # bound along a long free run); row 2's is right. No error: the bad rows
    # keep their parameters and their damping grows, and row 2 is fitted.
    def residuals(p):
        return np.stack([p[:, 0] - 1.0, 3.0 * (p[:, 0] - 2.0) + p[:, 1]], axis=1)

    def jacobian(p):
        jac = np.zeros((p.shape[0], 2, 2))
        jac[:, 0, 0], jac[:, 1, 0], jac[:, 1, 1] = 1.0, 3.0, 1.0
        jac[0, :, 1] = 0.0
        jac[1] = 1e200
        return residuals(p), jac

    start = np.zeros((3, 2))
    p, damping, cost = lm_iterate(start, np.full(3, 1e-3), residuals, 20, LMConfig(ridge=0.0), jacobian_fn=jacobian)
    np.testing.assert_array_equal(p[:2], start[:2])
    assert np.all(damping[:2] > 1e-3)
    np.testing.assert_allclose(p[2], [1.0, 3.0], atol=1e-8)
    assert cost[2] < 1e-16


def test_lm_on_one_step_residuals_recovers_a_network_actor():
    # The observer's problem in miniature: a car network's trajectories on
    # six lights; LM from random starts fits its one-step residuals, and the
    # best fit predicts the actor's free-running paths on new lights.
    world = make_world("car")
    rng = np.random.default_rng(0)
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs)
    actor = rng.normal(0, 2.0, n_params(layers))
    bank = decode(world, random_placements(world, 6, rng))
    traj = rollout(world, actor[None], layers, bank)[0]

    def residuals(p):
        return onestep_residuals(world, p, layers, bank, traj).reshape(p.shape[0], -1)

    start = rng.uniform(-1, 1, (4, actor.size))
    before = (residuals(start) ** 2).sum(axis=1)
    p, _, cost = lm_iterate(start, np.full(4, LMConfig().init_damping), residuals, 150)
    assert cost.min() < 1e-6 * before.min()
    held = decode(world, random_placements(world, 10, rng))
    actual = rollout(world, actor[None], layers, held)[0]
    best = p[np.argmin(cost)]
    assert prediction_error(rollout(world, best[None], layers, held)[0], actual).mean() < 0.5  # cm
