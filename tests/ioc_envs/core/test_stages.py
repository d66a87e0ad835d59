"""Stage derivatives, their condensation, and the split of features into h + D|c|."""

import casadi as ca
import numpy as np
import pytest

from ioc_envs import ProblemSpec, SpecError, UnsupportedProblemError
from ioc_envs.core.nonsmooth import split_abs
from ioc_envs.core.stages import condense, stage_functions


def test_split_rebuilds_the_features_and_shares_repeated_kinks():
    def phi(x, u):
        return ca.vertcat(x[0] ** 3 + ca.sin(x[1]), 3 * ca.fabs(u[0] - x[1]) + 2 * ca.fabs(u[0]), ca.fabs(u[0]), 0)

    split = split_abs(phi, 2, 1)
    np.testing.assert_array_equal(split.D, [[0, 0], [3, 2], [0, 1], [0, 0]])
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u = rng.standard_normal(2), rng.standard_normal(1)
        expected = [x[0] ** 3 + np.sin(x[1]), 3 * abs(u[0] - x[1]) + 2 * abs(u[0]), abs(u[0]), 0.0]
        rebuilt = np.asarray(split.smooth(x, u)).ravel() + split.D @ np.abs(np.asarray(split.kinks(x, u)).ravel())
        np.testing.assert_allclose(rebuilt, expected, rtol=1e-12)
    assert split_abs(lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2), 2, 1).n_kinks == 0


def test_split_refuses_state_dependent_weights_on_absolute_values():
    with pytest.raises(SpecError, match="linearly with constant coefficients"):
        split_abs(lambda x, u: ca.vertcat(x[0] * ca.fabs(u[0])), 2, 1)


def test_condensed_gradient_matches_casadi():
    spec = ProblemSpec.from_stage_cost(
        name="nl", n_x=2, n_u=1, horizon=12,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.1 * x[1], x[1] - 0.3 * ca.sin(x[0]) + 0.1 * u[0] * x[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[0] * x[1], x[1] ** 4, u[0] ** 2),
        param_names=("a", "b", "c", "d"))
    rng = np.random.default_rng(0)
    x0, inputs = rng.standard_normal(2), rng.standard_normal((12, 1))
    states = spec.rollout(x0, inputs)
    t = stage_functions(spec).evaluate(states, inputs)
    fx, fu = t.feature_gradients(np.zeros(t.c.shape, dtype=bool))
    G = condense(t.A, t.B, fx.transpose(0, 2, 1), fu.transpose(0, 2, 1), np.zeros((2, 4)))
    j_phi = np.asarray(spec.condensed.kkt_terms(inputs.ravel(), x0)[0])
    np.testing.assert_allclose(G, j_phi.T, atol=1e-12)


def test_stage_functions_need_stage_features():
    spec = ProblemSpec(name="traj", n_x=1, n_u=1, horizon=3, dynamics=lambda x, u: x + u,
                       features=lambda X, U: ca.vertcat(ca.sumsqr(U)), param_names=("r",))
    with pytest.raises(UnsupportedProblemError, match="stage_features"):
        stage_functions(spec)
