"""The forward-mode Jacobian kernels agree with differences of the NumPy reference, and LM uses them."""

import dataclasses

import numpy as np
import pytest

from robotom.controller import layer_sizes, n_params
from robotom.errors import RobotomError
from robotom.lm import LMConfig, cost, lm_iterate
from robotom.rollout import onestep_residuals, rollout
from robotom.strategies.base import Bank, Problem
from robotom.strategies.lm import onestep_jacobian_fn, onestep_residual_fn
from robotom.strategies.oe import output_jacobian_fn, output_residual_fn
from robotom.tangents import (
    onestep_jacobian,
    onestep_jacobian_reference,
    rollout_jacobian,
    rollout_jacobian_reference,
)
from robotom.worlds import CarWorld, Scene, make_world

KERNEL_WORLDS = ("car", "car-trap", "epuck")
# Stated tolerance: the largest gap between the kernel's Jacobian and central
# differences (step 1e-6 relative) of the reference, relative to the largest
# entry. Central differences err by O(h^2) and by rounding, O(1e-16 / h);
# measured at most 4e-10 relative over 20 steps for every world and class
# (in absolute terms 2e-8 cm per unit of weight, against entries up to 80).
REL_TOL = 1e-7
STEPS = 20  # short paths: differences of a long free run amplify rounding where paths part


def case(world, rng, lagged, p=3, k=3):
    """``lagged``: False (the plain network), True (lagged networks), "delay" (delayed networks,
    with delays away from whole steps, where the derivative is one-sided), "lag+delay", or "clip"
    and "clip+lag" (clipped networks: linear outputs clipped at [-1, 1])."""
    clipped = isinstance(lagged, str) and lagged.startswith("clip")
    layers = layer_sizes(world.n_inputs, (4,), world.n_outputs, "clip" if clipped else "arctan")
    if clipped:
        lagged = True if lagged == "clip+lag" else False
    params = rng.normal(0, 0.6, (p, n_params(layers)))
    if lagged is True or lagged == "lag+delay":
        params = np.c_[params, rng.uniform(0.2, 0.9, (p, 2))]
    if lagged in ("delay", "lag+delay"):
        params = np.c_[params, rng.integers(0, 4, p) + rng.uniform(0.1, 0.9, p)]
    ang = rng.uniform(0, 2 * np.pi, k)
    lights = rng.uniform(20, 60, k)[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    traps = rng.uniform(5, 30, k)[:, None] * np.c_[np.cos(ang + 0.4), np.sin(ang + 0.4)]
    starts = np.c_[rng.uniform(-5, 5, (k, 2)), rng.uniform(-np.pi, np.pi, k)]
    return layers, params, Scene.make(lights, traps, starts)


def assert_close(jac, ref):
    scale = np.abs(ref).max()
    assert scale > 0.1  # the parameters do move the paths
    assert np.abs(jac - ref).max() <= REL_TOL * scale


@pytest.mark.parametrize("lagged", [False, True, "delay", "lag+delay", "clip", "clip+lag"],
                         ids=["network", "lag", "delay", "lag+delay", "clip", "clip+lag"])
@pytest.mark.parametrize("name", KERNEL_WORLDS)
def test_rollout_jacobian_matches_differences_of_the_reference(name, lagged):
    world = make_world(name)
    layers, params, scene = case(world, np.random.default_rng(11), lagged)
    poses, jac = rollout_jacobian(world, params, layers, scene, STEPS)
    # the poses are the rollout kernel's, bit for bit: residual and Jacobian describe one path
    np.testing.assert_array_equal(poses, rollout(world, params, layers, scene, STEPS))
    assert jac.shape == (3, 3, STEPS + 1, 2, params.shape[1])
    assert np.all(jac[:, :, 0] == 0)  # the start does not depend on the model
    assert_close(jac, rollout_jacobian_reference(world, params, layers, scene, STEPS))


@pytest.mark.parametrize("lagged", [False, True, "delay", "lag+delay", "clip", "clip+lag"],
                         ids=["network", "lag", "delay", "lag+delay", "clip", "clip+lag"])
@pytest.mark.parametrize("name", KERNEL_WORLDS)
def test_onestep_jacobian_matches_differences_of_the_reference(name, lagged):
    world = make_world(name)
    rng = np.random.default_rng(12)
    layers, params, scene = case(world, rng, lagged)
    traj = rollout(world, params[:1], layers, scene, 30)[0] + rng.normal(0, 0.3, (3, 31, 3))
    res, jac = onestep_jacobian(world, params, layers, scene, traj)
    np.testing.assert_array_equal(res, onestep_residuals(world, params, layers, scene, traj))
    assert_close(jac, onestep_jacobian_reference(world, params, layers, scene, traj))


@dataclasses.dataclass(frozen=True)
class SlowCar(CarWorld):
    """A user's world with no kernel."""

    kernel_body = None


def test_a_world_without_kernels_has_no_exact_jacobian_and_lm_takes_differences():
    world = SlowCar()
    layers, params, scene = case(world, np.random.default_rng(1), False)
    assert rollout_jacobian(world, params, layers, scene) is None
    traj = rollout(world, params[:1], layers, scene)[0]
    assert onestep_jacobian(world, params, layers, scene, traj) is None
    from robotom.observer_config import ObserverConfig

    problem = Problem(world, tuple(layers), ObserverConfig(strategy="lm"))
    bank = Bank(scene, traj)
    assert onestep_jacobian_fn(problem, bank) is None
    assert output_jacobian_fn(problem, bank, 10) is None


def fit(jacobian: str, strategy: str):
    """LM from a perturbed start on one actor's exact paths, the one-step (lm) or free-running (oe) residuals."""
    from robotom.observer_config import ObserverConfig

    world = make_world("car")
    rng = np.random.default_rng(5)
    layers, params, scene = case(world, rng, False, p=1, k=4)
    traj = rollout(world, params, layers, scene)[0]
    config = ObserverConfig(strategy="lm", lm=LMConfig(jacobian=jacobian))
    problem, bank = Problem(world, tuple(layers), config), Bank(scene, traj)
    if strategy == "lm":
        residuals, jac = onestep_residual_fn(problem, bank), onestep_jacobian_fn(problem, bank)
    else:
        residuals, jac = output_residual_fn(problem, bank, 30), output_jacobian_fn(problem, bank, 30)
    start = params + rng.normal(0, 0.1, params.shape)
    rows = []  # parameter rows the residuals were evaluated at

    def counted(p):
        rows.append(p.shape[0])
        return residuals(p)

    before = cost(residuals(start))[0]
    return before, lm_iterate(start, np.array([1e-3]), counted, 60, config.lm, jacobian_fn=jac), sum(rows)


@pytest.mark.parametrize("strategy", ["lm", "oe"])
def test_lm_with_the_exact_jacobian_fits_as_well_as_with_differences(strategy):
    before, (_, _, c_fwd), rows_fwd = fit("forward", strategy)
    _, (_, _, c_fd), rows_fd = fit("differences", strategy)
    assert before > 1.0
    # both come close to the generating network: the cost falls by over five orders of magnitude
    assert c_fwd[0] < 1e-5 * before and c_fd[0] < 1e-5 * before
    assert c_fwd[0] <= 1.01 * c_fd[0]
    # without differences the residuals are evaluated only at the start and the trial steps
    n_trials = len(LMConfig().trial_factors)
    assert rows_fwd == 1 + 60 * n_trials
    assert rows_fd == 1 + 60 * (n_params((2, 4, 2)) + 1 + n_trials)


def test_an_unknown_jacobian_is_a_clear_error():
    with pytest.raises(RobotomError, match="unknown jacobian 'magic'.*forward, differences"):
        LMConfig(jacobian="magic")
