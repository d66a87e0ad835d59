"""riccati-convex (14) and riccati-ml (13) on LQR-v0: recovery, noise, identifiability, support."""

import functools

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import least_squares

import ioc_envs
import methods
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError, Normalization, ProblemSpec, UnsupportedProblemError
from methods.riccati import RiccatiML, lq_model

ENV = "ioc_envs/LQR-v0"
SMALL = {"Q": ((2.0, 0.0), (0.0, 0.5)), "R": ((1.0,),)}
# three states, two inputs, diagonal Q and R: the gain (6 entries) over-determines the 4 free weights
WIDE = {"A": ((1.0, 0.1, 0.0), (0.0, 1.0, 0.1), (0.0, 0.0, 0.9)), "B": ((0.0, 0.0), (0.1, 0.0), (0.0, 0.2)),
        "Q": ((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 0.5)), "R": ((1.0, 0.0), (0.0, 0.5))}


@pytest.mark.parametrize("kwargs", [SMALL, WIDE], ids=["2x1", "3x2"])
@pytest.mark.parametrize("name", ["riccati-convex", "riccati-ml"])
def test_recovers_true_weights_from_noise_free_data(name, kwargs):
    spec, truth = ioc_envs.spec(ENV, **kwargs), ioc_envs.truth(ENV, **kwargs)
    result = methods.make(name).fit(spec, ioc_envs.demonstrations(ENV, 3, seed=0, **kwargs))
    assert result.status == "optimal"
    assert parameter_error(result.theta, truth["theta"]) < 1e-6
    np.testing.assert_allclose(result.params["Q"], truth["Q"], atol=1e-8)
    np.testing.assert_allclose(result.params["R"], truth["R"], atol=1e-8)
    assert np.trace(result.params["R"]) == pytest.approx(1.0)  # the trace normalisation
    if name == "riccati-convex":
        assert result.diagnostics["polished"] and result.diagnostics["residual_1"] < 1e-10
    assert result.data_used["transitions"] == 3 * spec.horizon


def test_sdp_with_an_active_semidefinite_constraint():
    """Q = diag(1, 0) sits on the boundary of Q >= 0: no exact polish, the SDP itself is accurate."""
    kwargs = {"Q": ((1.0, 0.0), (0.0, 0.0))}
    spec, truth = ioc_envs.spec(ENV, **kwargs), ioc_envs.truth(ENV, **kwargs)["theta"]
    result = methods.make("riccati-convex").fit(spec, ioc_envs.demonstrations(ENV, 3, seed=0, **kwargs))
    assert result.status == "optimal" and not result.diagnostics["polished"]
    assert parameter_error(result.theta, truth) < 1e-6  # Clarabel's tolerance (1e-8), with margin
    assert np.linalg.eigvalsh(result.params["Q"]).min() >= -1e-9
    # the learned weights give the true gain (scipy's DARE on both sides)
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    learned = np.r_[np.diag(result.params["Q"]), np.diag(result.params["R"])]
    np.testing.assert_allclose(dare_gain(A, B, learned), dare_gain(A, B, truth), atol=1e-6)


def test_plan_and_policy_follow_the_learned_gain():
    spec, expert = ioc_envs.spec(ENV, **SMALL), ioc_envs.expert(ENV, **SMALL)
    result = methods.make("riccati-convex").fit(spec, ioc_envs.demonstrations(ENV, 2, seed=1, **SMALL))
    x0 = np.array([0.7, -1.3])
    np.testing.assert_allclose(result.plan(x0), expert.plan(x0).inputs, atol=1e-10)
    # the gain of the true weights by scipy's DARE (Q = diag(2, 0.5), R = 1), not by the env
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    K = dare_gain(A, B, np.array([2.0, 0.5, 1.0]))
    np.testing.assert_allclose(result.params["K"], K, atol=1e-10)
    action, _ = result.policy.predict(np.array([[0.7, -1.3], [1.0, 0.0]]))
    np.testing.assert_allclose(action, np.array([[0.7, -1.3], [1.0, 0.0]]) @ K.T, atol=1e-10)
    x, rollout = x0, []
    for _ in range(spec.horizon):
        rollout.append(K @ x)
        x = A @ x + B @ rollout[-1]
    np.testing.assert_allclose(result.plan(x0), rollout, atol=1e-10)
    with pytest.raises(DataError, match="x0 must be 2 finite numbers"):  # the rollout of every policy result
        result.plan([0.7, np.nan])


def dare_gain(A, B, theta):
    """The LQR gain of diagonal weights Q = diag(theta[:n_x]), R = diag(theta[n_x:]) by scipy's DARE."""
    n_x = len(A)
    Q, R = np.diag(theta[:n_x]), np.diag(theta[n_x:])
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def test_noisy_inputs_ml_is_the_maximum_likelihood_estimate():
    """sigma_u = 0.01, 10 closed-loop demonstrations of 40 steps.  (13) is least squares of the inputs
    over the gains K(theta) of the family: the same estimate is computed here by scipy's
    Levenberg–Marquardt on u_k - K(theta) x_k with K from scipy's DARE (trace(R) = 1 eliminates r2).
    Its distance to the truth is bounded by the noise: the linearised estimate has covariance
    sigma^2 (J' (I kron X'X) J)^-1 (J = d vec K / d eta by central differences of the DARE gain), and
    the error must stay within 4 of its standard deviations (RMS norm)."""
    spec, truth = ioc_envs.spec(ENV, **WIDE), ioc_envs.truth(ENV, **WIDE)["theta"]
    demos = ioc_envs.demonstrations(ENV, 10, seed=3, sigma_u=0.01, **WIDE)
    convex, ml = methods.make("riccati-convex").fit(spec, demos), methods.make("riccati-ml").fit(spec, demos)
    random_start = methods.make("riccati-ml", init="random").fit(spec, demos, seed=5)
    assert ml.ok and random_start.ok
    np.testing.assert_allclose(random_start.theta, ml.theta, atol=1e-6)  # same optimum from elsewhere

    A, B = np.array(WIDE["A"]), np.array(WIDE["B"])
    X = np.vstack([spec.states(d)[:-1] for d in demos])
    U = np.vstack([spec.inputs(d) for d in demos])
    E = np.vstack([np.eye(4), [0.0, 0.0, 0.0, -1.0]])      # theta = E eta + (0, 0, 0, 0, 1): r1 + r2 = 1
    offset = np.r_[0.0, 0.0, 0.0, 0.0, 1.0]

    def residuals(eta):
        return (U - X @ dare_gain(A, B, E @ eta + offset).T).ravel()

    reference = least_squares(residuals, truth[:4], method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    np.testing.assert_allclose(ml.theta, E @ reference.x + offset, atol=1e-6)

    def input_residual(K):
        return np.sqrt(sum(((spec.inputs(d) - spec.states(d)[:-1] @ K.T) ** 2).sum() for d in demos))

    assert ml.diagnostics["input_residual"] == pytest.approx(input_residual(ml.params["K"]))
    assert input_residual(ml.params["K"]) <= input_residual(convex.params["K"]) + 1e-12
    assert input_residual(ml.params["K"]) <= input_residual(dare_gain(A, B, truth)) + 1e-12

    h = 1e-6
    J = np.column_stack([(dare_gain(A, B, truth + h * e) - dare_gain(A, B, truth - h * e)).ravel() / (2 * h)
                         for e in E.T])                        # rows: vec K row-major, u_i = K_i. x
    fisher = J.T @ np.kron(np.eye(2), X.T @ X) @ J / 0.01 ** 2
    rms = np.sqrt(np.trace(E @ np.linalg.inv(fisher) @ E.T)) / np.linalg.norm(truth)
    assert parameter_error(ml.theta, truth) < 4 * rms
    assert parameter_error(convex.theta, truth) < 1e-2


def test_gain_jacobian_matches_finite_differences():
    spec = ioc_envs.spec(ENV, **WIDE)
    demos = spec.unpack(ioc_envs.demonstrations(ENV, 2, seed=0, sigma_u=0.05, **WIDE))
    X, U = np.vstack([x[:-1] for x, _ in demos]), np.vstack([u for _, u in demos])
    theta0, E, _ = methods.normalised.normalised_parametrisation(spec, allow_bounded=True)
    objective = functools.partial(RiccatiML()._objective, spec, lq_model(spec), X, U, np.ones(2), theta0, E)
    eta = np.array([0.8, 1.9, 0.4, 0.6])
    value, grad, _ = objective(eta)
    fd = [(objective(eta + 1e-6 * e)[0] - objective(eta - 1e-6 * e)[0]) / 2e-6 for e in np.eye(4)]
    np.testing.assert_allclose(grad, fd, rtol=1e-5)


def test_full_weights_from_a_single_input_gain_are_ill_posed():
    kwargs = {"structure": "full", "Q": ((2.0, 0.3), (0.3, 0.5))}
    spec = ioc_envs.spec(ENV, **kwargs)
    result = methods.make("riccati-convex").fit(spec, ioc_envs.demonstrations(ENV, 3, seed=0, **kwargs))
    assert result.status == "ill_posed" and not result.ok
    with pytest.raises(ioc_envs.SolveError):
        result.plan(np.zeros(2))


def test_states_that_do_not_span_the_space_are_ill_posed():
    spec = ioc_envs.spec(ENV)
    zero = spec.trajectory(np.zeros((41, 2)), np.zeros((40, 1)))
    for name in ("riccati-convex", "riccati-ml"):
        assert methods.make(name).fit(spec, [zero]).status == "ill_posed"


def test_unsupported_problems():
    with pytest.raises(UnsupportedProblemError, match="stage-cost"):
        methods.make("riccati-convex").fit(ioc_envs.spec("ioc_envs/ConstrainedLQ-v0"),
                                           ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 1, seed=0))
    base = {"name": "bounded-lqr", "n_x": 1, "n_u": 1, "horizon": 5, "dynamics": lambda x, u: x + u,
            "param_names": ("q", "r"), "normalization": Normalization.fix("r"), "param_lower": (0.0, 0.0)}
    bounded = ProblemSpec.from_stage_cost(stage_features=lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2),
                                          input_bounds=([-1.0], [1.0]), **base)
    assert "constraints" in methods.get("riccati-ml").unsupported_reason(bounded)
    cross = ProblemSpec.from_stage_cost(stage_features=lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2 + x[0] * u[0]),
                                        **base)
    assert "cross terms" in methods.get("riccati-convex").unsupported_reason(cross)
    affine = ProblemSpec.from_stage_cost(stage_features=lambda x, u: ca.vertcat(x[0] ** 2 + x[0], u[0] ** 2), **base)
    assert "quadratic forms" in methods.get("riccati-convex").unsupported_reason(affine)
    assert methods.get("riccati-convex").supports(ioc_envs.spec(ENV))


def test_bad_input_and_config():
    spec = ioc_envs.spec(ENV)
    with pytest.raises(DataError, match="non-empty"):
        methods.make("riccati-ml").fit(spec, [])
    demo = ioc_envs.demonstrations(ENV, 1, seed=0)[0]
    demo.obs[3, 0] = np.inf
    with pytest.raises(DataError, match="finite"):
        methods.make("riccati-convex").fit(spec, [demo])
    for name, config in [("riccati-convex", {"sigma1": 0.0}), ("riccati-convex", {"eps_p": -1.0}),
                         ("riccati-ml", {"init": "zero"}), ("riccati-ml", {"input_std": (-1.0,)})]:
        with pytest.raises(ConfigError):
            methods.make(name, **config)
    with pytest.raises(ConfigError, match="entries"):
        methods.make("riccati-ml", input_std=(1.0, 2.0)).fit(spec, ioc_envs.demonstrations(ENV, 1, seed=0))
