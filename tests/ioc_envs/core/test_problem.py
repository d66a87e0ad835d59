"""ProblemSpec: construction, classification, data helpers and validation, own systems."""

import dataclasses

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import DataError, Normalization, ProblemSpec, SpecError, Trajectory

ENV = "ioc_envs/ConstrainedLQ-v0"


def double_integrator(x, u):
    return ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0])


def quadratic_stage(x, u):
    return ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2)


def own_spec(**overrides):
    kwargs = dict(name="own", n_x=2, n_u=1, horizon=15, dynamics=double_integrator,
                  stage_features=quadratic_stage, param_names=("q1", "q2", "r"),
                  normalization=Normalization.fix("r"), input_bounds=([-2.0], [2.0]))
    kwargs.update(overrides)
    return ProblemSpec.from_stage_cost(**kwargs)


def test_spec_exposes_no_truth():
    spec = ioc_envs.spec(ENV)
    assert spec.param_names == ("theta1", "theta2", "theta3", "theta4")
    assert spec.normalization.fixed_parameter == "theta4"
    assert (spec.n_x, spec.n_u, spec.horizon, spec.obs_dim) == (2, 1, 11, 4)
    assert not any("theta" == f or "truth" in f for f in vars(spec))


def test_problem_classes_are_derived_from_the_symbols():
    assert ioc_envs.spec(ENV).properties == {"linear-dynamics", "quadratic-cost", "linear-constraints",
                                             "box-constraints"}
    assert ioc_envs.spec(ENV, system="nonlinear").properties == {"linear-constraints", "box-constraints"}
    assert own_spec().properties == {"linear-dynamics", "quadratic-cost", "linear-constraints",
                                     "box-constraints", "stage-cost"}
    # a nonsmooth |u| term is not quadratic even though its Hessian is zero almost everywhere
    nonsmooth = own_spec(stage_features=lambda x, u: ca.vertcat(x[0] ** 2, ca.fabs(u[0]), u[0] ** 2),
                         param_names=("q", "r1", "r"))
    assert "quadratic-cost" not in nonsmooth.properties


def test_trajectory_round_trip():
    spec = ioc_envs.spec(ENV)
    states, inputs = np.random.default_rng(0).standard_normal((12, 2)), np.linspace(-1, 1, 11)[:, None]
    traj = spec.trajectory(states, inputs)
    assert isinstance(traj, Trajectory) and traj.obs.shape == (12, 4) and traj.acts.shape == (11, 1)
    np.testing.assert_array_equal(spec.states(traj), states)
    np.testing.assert_array_equal(spec.inputs(traj), inputs)
    np.testing.assert_array_equal(traj.obs[1:, 2], inputs[:, 0])   # previous input
    np.testing.assert_allclose(traj.obs[:, 3], np.arange(12) / 11)  # elapsed time


@pytest.mark.parametrize(("states", "inputs"), [
    (np.zeros((12, 3)), np.zeros((11, 1))),
    (np.zeros((12, 2)), np.zeros((10, 1))),
    (np.zeros((12, 2)), np.zeros((11, 2))),
    (np.full((12, 2), np.nan), np.zeros((11, 1))),
    (np.zeros((12, 2)), np.full((11, 1), np.inf)),
    (np.zeros((1, 2)), np.zeros((0, 1))),
    ("abc", np.zeros((11, 1))),
])
def test_trajectory_rejects_bad_arrays(states, inputs):
    with pytest.raises(DataError):
        ioc_envs.spec(ENV).trajectory(states, inputs)


def test_unpack_validates_demonstrations():
    lin, nonlin = ioc_envs.spec(ENV), ioc_envs.spec(ENV, system="nonlinear")
    demos = ioc_envs.demonstrations(ENV, 2, seed=0, sigma_u=0.1)
    assert len(lin.unpack(demos, exact_horizon=True)) == 2
    with pytest.raises(DataError, match="non-empty"):
        lin.unpack([])
    with pytest.raises(DataError, match="problem"):
        nonlin.unpack(demos)  # tagged with the linear problem
    untagged = [Trajectory(obs=d.obs, acts=d.acts, infos=None, terminal=True) for d in demos]
    with pytest.raises(DataError, match="dynamics"):
        nonlin.unpack(untagged)  # (1 - u^2) x2 differs from the linear system
    assert len(nonlin.unpack(untagged, dynamics_tol=None)) == 2
    short = Trajectory(obs=demos[0].obs[:6], acts=demos[0].acts[:5], infos=None, terminal=True)
    with pytest.raises(DataError, match="exactly 11"):
        lin.unpack([short], exact_horizon=True)
    with pytest.raises(DataError, match="columns"):
        lin.unpack([Trajectory(obs=np.zeros((12, 3)), acts=np.zeros((11, 1)), infos=None, terminal=True)])
    with pytest.raises(DataError, match="Trajectory"):
        lin.unpack([(np.zeros((12, 2)), np.zeros((11, 1)))])
    bad = Trajectory(obs=demos[0].obs.copy(), acts=demos[0].acts.copy(), infos=None, terminal=True)
    bad.acts[3] = np.nan
    with pytest.raises(DataError, match="demonstration 0: .*finite"):
        lin.unpack([bad])


@pytest.mark.parametrize(("overrides", "message"), [
    ({"n_x": 0}, "n_x"),
    ({"horizon": 2.5}, "horizon"),
    ({"param_names": ("q1", "q1", "r")}, "unique"),
    ({"param_names": ("q1", "q2"), "normalization": Normalization.fix("q1")}, "entries"),
    ({"normalization": Normalization.fix("nope")}, "unknown parameters"),
    ({"input_bounds": ([1.0], [-1.0])}, "lower <= upper"),
    ({"input_bounds": ([1.0, 2.0], [3.0, 4.0])}, "length-1"),
    ({"dynamics": lambda x, u: ca.vertcat(x[0])}, "dynamics must return 2"),
    ({"dynamics": lambda x, u: np.linalg.inv(x)}, "could not be evaluated"),
    ({"param_lower": (0.0, 0.0)}, "param_lower"),
    ({"dt": -1.0}, "dt"),
])
def test_malformed_specs_fail_at_construction(overrides, message):
    with pytest.raises(SpecError, match=message):
        own_spec(**overrides)


def lq_form(**overrides):
    """The stage form of ConstrainedLQ-v0 (linear), with changes."""
    from ioc_envs.envs import constrained_lq as lq

    kwargs = dict(n_x=4, dynamics=lq.lifted_dynamics(lq.linear_dynamics), stage_features=lq.lifted_stage_features,
                  lift=lq.lift, lift_initial=lq.lift_initial)
    kwargs.update(overrides)
    return ioc_envs.StageForm(**kwargs)


def test_the_lifted_spec_inherits_names_bounds_and_constraints():
    bounded = dataclasses.replace(ioc_envs.spec(ENV), state_bounds=([-np.inf, -0.6], [np.inf, 0.6]),
                                  constraints=lambda x, u: ca.vertcat(x[0] + u[0] - 3.0))
    lifted = bounded.lifted_spec
    assert lifted.stage_features is not None and "stage-cost" not in bounded.properties
    for field in ("param_names", "normalization", "param_lower", "horizon", "n_u", "dt", "psd_blocks"):
        assert getattr(lifted, field) == getattr(bounded, field)
    np.testing.assert_array_equal(lifted.input_bounds, bounded.input_bounds)
    np.testing.assert_array_equal(lifted.state_bounds[1], [np.inf, 0.6, np.inf, np.inf])
    assert lifted.condensed.constraint_labels == bounded.condensed.constraint_labels
    v, x0 = np.linspace(-1, 1, 11), np.array([0.3, -0.2])
    np.testing.assert_allclose(np.asarray(lifted.condensed.g(v, bounded.stage_form.lift_state(x0))),
                               np.asarray(bounded.condensed.g(v, x0)))
    assert own_spec().lifted_spec is None


@pytest.mark.parametrize(("change", "message"), [
    ({"n_x": 1, "dynamics": lambda x, u: x + u,
      "stage_features": lambda x, u: ca.vertcat(x[0] ** 2, x[0], u[0], u[0] ** 2)}, "extends"),
    # the increment penalised at k = 0 too (no indicator): not the objective of P2 §6.1
    ({"stage_features": lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, (u[0] - x[2]) ** 2, u[0] ** 2)},
     "stage features differ"),
    ({"stage_features": lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2)}, "stage_features must return 4"),
    ({"lift": lambda X, U: np.column_stack([X, np.r_[U[:, 0], 0.0], np.r_[0.0, np.ones(len(U))]])},
     "lifted states differ"),
    ({"lift": lambda X, U: np.column_stack([2 * X, np.r_[0.0, U[:, 0]], np.r_[0.0, np.ones(len(U))]])},
     "original states"),
    ({"lift": lambda X, U: X}, "lift returned shape"),
    ({"lift_initial": lambda x0: x0}, "lift_initial returned shape"),
])
def test_malformed_stage_forms_fail_at_construction(change, message):
    with pytest.raises(SpecError, match=message):
        dataclasses.replace(ioc_envs.spec(ENV), stage_form=lq_form(**change))


def test_stage_form_must_be_a_stage_form():
    from ioc_envs.envs import constrained_lq as lq

    with pytest.raises(SpecError, match="must be a StageForm"):
        dataclasses.replace(ioc_envs.spec(ENV), stage_form=(4, lq.lift, lq.lift_initial))


def test_features_xor_stage_features():
    with pytest.raises(SpecError, match="exactly one"):
        ProblemSpec(name="x", n_x=1, n_u=1, horizon=3, dynamics=lambda x, u: x + u, param_names=("a",))


def test_normalization():
    norm = Normalization.unit_sum(["a", "c"], 2.0)
    np.testing.assert_allclose(norm.apply(np.array([1.0, 5.0, 3.0]), ["a", "b", "c"]), [0.5, 2.5, 1.5])
    with pytest.raises(DataError):
        norm.apply(np.array([-1.0, 0.0, 0.0]), ["a", "b", "c"])
    with pytest.raises(SpecError):
        Normalization.fix("a", 0.0)


def test_own_system_with_state_bounds_and_stage_constraints_uses_the_nlp_and_is_optimal():
    """A user spec with a general constraint g(x, u) <= 0 and a state bound (NLP backend)."""
    spec = own_spec(constraints=lambda x, u: ca.vertcat(x[1] + u[0] - 2.0),
                    state_bounds=([-np.inf, -1.0], [np.inf, 1.0]))
    assert spec.ocp.backend == "nlp" and "box-constraints" not in spec.properties
    assert spec.condensed.n_g == 15 * 2 + 15 + 15 * 2
    theta, x0 = np.array([10.0, 0.1, 1.0]), np.array([-10.0, 0.0])
    free = own_spec().ocp.solve(theta, x0)  # without them both would be violated
    assert free.states[1:, 1].max() > 2.0 and (free.states[:-1, 1] + free.inputs[:, 0]).max() > 2.0
    plan = spec.ocp.solve(theta, x0)
    assert spec.ocp.kkt_residual(theta, x0, plan.inputs) < 1e-8
    # the same convex QP written again for cvxpy/Clarabel: sum_k 10 x1^2 + 0.1 x2^2 + u^2 over k < 15,
    # |u| <= 2, x2 + u <= 2 at k < 15, |x2| <= 1 at k = 1..15
    import cvxpy as cp
    z, v = cp.Variable((16, 2)), cp.Variable(15)
    cons = [z[0] == x0, cp.abs(v) <= 2, z[:15, 1] + v <= 2, cp.abs(z[1:, 1]) <= 1]
    cons += [z[k + 1] == cp.hstack([z[k, 0] + 0.1 * z[k, 1], z[k, 1] + 0.1 * v[k]]) for k in range(15)]
    cost = 10.0 * cp.sum_squares(z[:15, 0]) + 0.1 * cp.sum_squares(z[:15, 1]) + cp.sum_squares(v)
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    np.testing.assert_allclose(plan.inputs.ravel(), v.value, atol=1e-6)
    assert plan.states[1:, 1].max() == pytest.approx(1.0, abs=1e-12)
    assert (plan.states[:-1, 1] + plan.inputs[:, 0]).max() == pytest.approx(2.0, abs=1e-12)
    active = [spec.condensed.constraint_labels[i] for i in np.flatnonzero(plan.active)]
    assert any(label.startswith("x1[") for label in active) and any(label.startswith("g0[") for label in active)


def test_nonconvex_parameters_raise_solve_error():
    with pytest.raises(ioc_envs.SolveError):
        ioc_envs.spec(ENV).ocp.solve([-1.0, 0.0, 0.0, 1.0], [1.0, 0.0])
    with pytest.raises(DataError):
        ioc_envs.spec(ENV).ocp.solve([1.0, 1.0, 1.0], [1.0, 0.0])
    with pytest.raises(DataError):
        ioc_envs.spec(ENV).ocp.solve([1.0, 1.0, 1.0, 1.0], [np.nan, 0.0])


@pytest.mark.parametrize("env_id", ioc_envs.env_ids())
def test_every_built_in_spec_names_its_env_without_the_truth(env_id):
    params = ioc_envs.params(env_id)
    spec, fields = params.spec(), {f.name for f in dataclasses.fields(params)}
    kwargs = dict(spec.env_kwargs)
    assert spec.env_id == env_id and set(params.truth_fields) <= fields
    assert set(kwargs) == fields - set(params.truth_fields)  # the family, never the truth
    if "demonstrations" not in params.data_kinds:
        return      # GaitSettings-v0 observes measured gait features, not the spec's state
    obs, _ = gym.make(spec.env_id, **kwargs).reset(seed=0, options={"initial_state": np.ones(spec.n_x)})
    # the spec's observation first; an env may append context (DrivingTrack-v0: track and traffic)
    np.testing.assert_array_equal(obs[:spec.obs_dim], spec.observation(np.ones(spec.n_x), np.zeros(spec.n_u), 0))


def test_env_reference_of_constrained_lq_and_hand_built_specs():
    spec = ioc_envs.spec(ENV, system="nonlinear", theta=(2.0, 1.0, 1.0, 1.0))
    assert dict(spec.env_kwargs) == {"system": "nonlinear", "horizon": 10, "u_max": 1.0}
    assert own_spec().env_id is None and own_spec().env_kwargs == ()
    with pytest.raises(SpecError, match="env_id"):
        own_spec(env_kwargs={"system": "linear"})


def test_parse_observation_inverts_observation():
    spec = ioc_envs.spec(ENV)
    x, u_prev, k = spec.parse_observation(spec.observation([0.3, -1.0], [0.5], 7))
    np.testing.assert_array_equal(x, [0.3, -1.0])
    np.testing.assert_array_equal(u_prev, [0.5])
    assert k == 7


def test_own_system_with_an_absolute_value_cost_uses_the_shooting_backend():
    """r|u| (P1 §3) is nonsmooth: spec.ocp solves its epigraph form, exact at u = 0."""
    import cvxpy as cp

    spec = own_spec(stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, ca.fabs(u[0]), u[0] ** 2),
                    param_names=("q1", "q2", "r1", "r"), horizon=30)
    assert spec.ocp.backend == "shooting"
    theta, x0 = np.array([1.0, 1.0, 0.5, 1.0]), np.array([2.0, 0.0])
    plan = spec.ocp.solve(theta, x0)
    assert spec.ocp.kkt_residual(theta, x0, plan.inputs) < 1e-8
    assert (plan.inputs == 0).sum() >= 3  # the dead zone of r|u| holds exactly
    z, v = cp.Variable((31, 2)), cp.Variable(30)
    cons = [z[0] == x0, cp.abs(v) <= 2] + [z[k + 1] == cp.hstack([z[k, 0] + 0.1 * z[k, 1], z[k, 1] + 0.1 * v[k]])
                                         for k in range(30)]
    cost = cp.sum_squares(z[:30, 0]) + cp.sum_squares(z[:30, 1]) + 0.5 * cp.norm1(v) + cp.sum_squares(v)
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    np.testing.assert_allclose(plan.inputs.ravel(), v.value, atol=1e-6)


def test_project_params_clips_bounds_and_psd_blocks():
    spec = ioc_envs.spec("ioc_envs/Pendulum-v0")               # (Q11, Q12, Q22, r, ...) with Q PSD, r >= 0
    names = spec.param_names
    theta = np.ones(spec.n_params)
    theta[names.index("Q12")] = 2.0                           # Q = [[1, 2], [2, 1]]: eigenvalues 3, -1
    theta[names.index("r")] = -7e-9                           # solver round-off below the bound r >= 0
    projected = spec.project_params(theta)
    Q = spec.psd_matrices(projected)["Q"]
    np.testing.assert_allclose(Q, [[1.5, 1.5], [1.5, 1.5]], atol=1e-12)   # the nearest PSD matrix
    assert projected[names.index("r")] == 0.0
    lower = spec.lower_bounds()
    others = [i for i, n in enumerate(names) if n not in ("Q11", "Q12", "Q22")]
    assert np.all(projected[others] >= lower[others])
    np.testing.assert_allclose(spec.project_params(projected), projected, atol=1e-12)   # admissible stays
