"""P2 Method 1 (kkt-relaxed): recovery, active bounds, several demos, failure modes."""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import least_squares

import ioc_envs
import methods
from eval.metrics import parameter_error
from ioc_envs import Normalization, ProblemSpec, UnsupportedProblemError

ENV = "ioc_envs/ConstrainedLQ-v0"
SATURATING = [np.array([4.0, 0.5]), np.array([-3.0, -2.5]), np.array([-4.0, 0.0])]


def expert_demos(system, x0s, theta=(1.0, 1.0, 1.0, 1.0)):
    spec, expert = ioc_envs.spec(ENV, system=system, theta=theta), ioc_envs.expert(ENV, system=system, theta=theta)
    return spec, [spec.trajectory(p.states, p.inputs) for p in map(expert.plan, x0s)]


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_recovers_theta_from_noise_free_demonstrations(system):
    spec = ioc_envs.spec(ENV, system=system)
    demos = ioc_envs.demonstrations(ENV, 4, seed=0, system=system)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert result.status == "optimal" and result.ok
    assert parameter_error(result.theta, np.ones(4)) < 1e-6
    assert result.theta[3] == 1.0  # the normalisation of P2 §6.1
    assert result.diagnostics["residual_norm"] < 1e-7
    assert result.data_used == {"demonstrations": 4, "transitions": 44, "env_steps": 0}


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_recovers_theta_with_active_input_bounds(system):
    theta = (2.0, 0.5, 3.0, 1.0)
    spec, demos = expert_demos(system, SATURATING, theta)
    assert all(np.abs(spec.inputs(d)).max() == 1.0 for d in demos)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert result.ok and result.diagnostics["positive_multipliers"] > 0
    assert parameter_error(result.theta, theta) < 1e-6
    # the same data under a spec that omits the bound give a biased estimate
    unbounded = dataclasses.replace(spec, name="no-bounds", input_bounds=None)
    relabelled = [unbounded.trajectory(spec.states(d), spec.inputs(d)) for d in demos]
    biased = methods.make("kkt-relaxed").fit(unbounded, relabelled)
    assert biased.diagnostics["active_constraints"] == 0
    assert parameter_error(biased.theta, theta) > 1e-2


def test_single_demonstration_and_plan():
    spec, demos = expert_demos("linear", [np.array([1.0, -0.5])], theta=(3.0, 1.0, 0.2, 1.0))
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert parameter_error(result.theta, (3.0, 1.0, 0.2, 1.0)) < 1e-6
    x0 = np.array([0.3, 1.2])
    np.testing.assert_allclose(result.plan(x0),
                               ioc_envs.expert(ENV, theta=(3.0, 1.0, 0.2, 1.0)).plan(x0).inputs, atol=1e-8)


def test_noise_violating_the_bounds_keeps_constraints_active():
    spec = ioc_envs.spec(ENV)
    demos = ioc_envs.demonstrations(ENV, 30, seed=2, sigma_u=0.2)
    n_violating = sum(int((np.abs(spec.inputs(d)) >= 1).sum()) for d in demos)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert n_violating > 0 and result.diagnostics["active_constraints"] == n_violating
    assert result.ok and np.all(result.theta >= 0)


def test_saturated_demonstration_is_ill_posed():
    """Only the last input is free (it never saturates: v_N = v_{N-1} theta3/(theta3+theta4)),
    so the stationarity equations determine theta3 but not theta1, theta2."""
    spec, demos = expert_demos("linear", [np.array([0.0, 20.0])])
    assert np.all(np.abs(spec.inputs(demos[0])[:-1]) == 1.0)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert result.status == "ill_posed" and not result.ok
    with pytest.raises(ioc_envs.SolveError):
        result.plan(np.zeros(2))


def test_unbounded_parameters_and_general_normalisation():
    """A user spec with a signed cross-term weight and trace-type normalisation q + r = 2."""
    def stage(x, u):
        return ca.vertcat(x[0] ** 2, x[0] * x[1], x[1] ** 2, u[0] ** 2)

    spec = ProblemSpec.from_stage_cost(
        name="cross", n_x=2, n_u=1, horizon=12, dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]),
        stage_features=stage, param_names=("q11", "q12", "q22", "r"), param_lower=(0, -np.inf, 0, 0),
        normalization=Normalization((("q12", 1.0), ("r", 1.0)), 2.0))
    theta = np.array([2.0, -0.5, 1.0, 2.5])  # q12 + r = 2
    demos = [spec.trajectory(p.states, p.inputs) for p in
             (spec.ocp.solve(theta, x0) for x0 in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.5]))]
    result = methods.make("kkt-relaxed").fit(spec, demos)
    np.testing.assert_allclose(result.theta, theta, atol=1e-8)


def cross_spec(psd_blocks=(("Q", (("q11", "q12"), ("q12", "q22"))),)):
    """A user spec with a signed cross-term weight q12 (features x1^2, x1 x2, x2^2, u^2) and a PSD block."""
    def stage(x, u):
        return ca.vertcat(x[0] ** 2, 2 * x[0] * x[1], x[1] ** 2, u[0] ** 2)

    return ProblemSpec.from_stage_cost(
        name=f"cross{len(psd_blocks)}", n_x=2, n_u=1, horizon=12,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]), stage_features=stage,
        param_names=("q11", "q12", "q22", "r"), param_lower=(0, -np.inf, 0, 0), normalization=Normalization.fix("r"),
        psd_blocks=psd_blocks)


def test_psd_blocks_do_not_change_an_admissible_optimum():
    """Noisy demonstrations whose unconstrained (P2-6a) optimum has Q > 0: the PSD-constrained
    fit returns exactly the bounded least-squares solution of the same data without the block."""
    spec, free = cross_spec(), cross_spec(psd_blocks=())
    theta, rng = np.array([2.0, -0.5, 1.0, 1.0]), np.random.default_rng(0)
    demos = []
    for x0 in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.5]):
        U = spec.ocp.solve(theta, x0).inputs + 0.01 * rng.standard_normal((spec.horizon, 1))
        demos.append(spec.trajectory(spec.rollout(x0, U), U))
    constrained = methods.make("kkt-relaxed").fit(spec, demos)
    unconstrained = methods.make("kkt-relaxed").fit(free, [free.trajectory(spec.states(d), spec.inputs(d)) for d in demos])
    assert constrained.status == unconstrained.status == "optimal"
    assert np.linalg.eigvalsh(spec.psd_matrices(unconstrained.theta)["Q"]).min() > 0.1
    assert 1e-3 < parameter_error(unconstrained.theta, theta) < 0.1        # the noise moved it
    np.testing.assert_array_equal(constrained.theta, unconstrained.theta)
    assert not constrained.diagnostics["semidefinite_program"]


def test_psd_blocks_are_imposed_on_pendulum_and_match_a_factored_formulation():
    """On Pendulum-v0 (2 default demonstrations) the bounded least squares gives an indefinite Q;
    the semidefinite (P2-6a) returns an admissible θ, which scipy's least squares on the
    factorisation Q = L L^T (r >= 0, from several starts) does not improve on."""
    env = "ioc_envs/Pendulum-v0"
    spec, demos = ioc_envs.spec(env), ioc_envs.demonstrations(env, 2, seed=0)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    assert result.status == "optimal" and spec.inadmissibility(result.theta) is None
    assert result.diagnostics["semidefinite_program"] and spec.condensed.n_g == 0   # no multipliers
    J = np.vstack([np.asarray(spec.condensed.kkt_terms(spec.inputs(d).ravel(), spec.states(d)[0])[0]).T
                   for d in demos])                                                # stationarity: J θ

    def theta_of(z):  # (L11, L21, L22, r) -> (Q11, Q12, Q22, r, R = 1)
        L = np.array([[z[0], 0.0], [z[1], z[2]]])
        Q = L @ L.T
        return np.array([Q[0, 0], Q[0, 1], Q[1, 1], z[3], 1.0])

    starts = np.random.default_rng(1).uniform(0.1, 4.0, (20, 4))
    fits = [least_squares(lambda z: J @ theta_of(z), z0, bounds=([-np.inf] * 3 + [0.0], np.inf),
                          xtol=1e-15, ftol=1e-15, gtol=1e-15) for z0 in starts]
    best = min(fits, key=lambda f: f.cost)
    assert np.linalg.norm(J @ result.theta) <= np.linalg.norm(J @ theta_of(best.x)) * (1 + 1e-6)
    # the minimum is flat along the boundary: θ agrees to the interior-point solver's accuracy
    np.testing.assert_allclose(result.theta, theta_of(best.x), rtol=1e-3, atol=1e-6)
    assert np.linalg.eigvalsh(spec.psd_matrices(result.theta)["Q"]).min() < 1e-5 * result.theta[0]  # on the boundary


def test_requires_a_normalisation():
    spec = ProblemSpec(name="no-norm", n_x=1, n_u=1, horizon=3, dynamics=lambda x, u: x + u,
                       features=lambda X, U: ca.vertcat(ca.sumsqr(X), ca.sumsqr(U)), param_names=("q", "r"))
    demo = spec.trajectory(np.array([[1.0], [0.5], [0.2], [0.1]]), np.array([[-0.5], [-0.3], [-0.1]]))
    with pytest.raises(UnsupportedProblemError, match="has no normalisation"):
        methods.make("kkt-relaxed").fit(spec, [demo])


@pytest.mark.parametrize("name", ["kkt-relaxed", "kkt-ml", "kkt-ml-x0", "shortest-path"])
@pytest.mark.parametrize("normalization, message", [
    (None, "has no normalisation"),
    (Normalization((("theta3", 1.0), ("theta4", 1.0))), "involves only bounded parameters")])
def test_support_needs_a_normalisation_that_can_be_eliminated(name, normalization, message):
    """``supports`` says so before ``fit`` does any work (the methods use normalised_parametrisation)."""
    base = ioc_envs.spec(ENV)
    spec = dataclasses.replace(base, name="odd-normalisation", normalization=normalization)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0)[0]
    demo = spec.trajectory(base.states(demo), base.inputs(demo))
    cls = methods.get(name)
    assert not cls.supports(spec) and message in cls.unsupported_reason(spec)
    with pytest.raises(UnsupportedProblemError, match=message):
        methods.make(name).fit(spec, [demo])


@pytest.mark.parametrize("config", [{"active_tol": "x"}, {"rank_tol": -1.0}, {"active_tol": True}])
def test_bad_config(config):
    with pytest.raises(ioc_envs.ConfigError):
        methods.make("kkt-relaxed", **config)
