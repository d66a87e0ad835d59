"""ManipulationChain-v0: the spec, the exact expert of (P1-2), corrections, the env rules."""

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.core.shooting import kkt_residual
from ioc_envs.envs.manipulation.chain_env import PARAM_NAMES
from ioc_envs.envs.manipulation.kinematics import forward, pose_error

ENV = "ioc_envs/ManipulationChain-v0"
SHORT = {"horizon": 5}
#: the stated drift of hand and handle apart under (P1-16) over the first 1.2 s of a correction
DRIFT_M, DRIFT_RAD = 0.05, 0.15


@pytest.fixture(scope="module")
def params():
    return ioc_envs.params(ENV, demo_seconds=1.2, **SHORT)


@pytest.fixture(scope="module")
def corrections(params):
    """Three recorded corrections of subject 1 (noise-free expert) and their initial states."""
    x0s = ioc_envs.initial_states(ENV, 3, seed=0, demo_seconds=1.2, **SHORT)
    expert = params.expert()
    return x0s, [expert.record(x0) for x0 in x0s]


def test_spec_is_the_p1_family_without_truth_or_constraints(params):
    spec = params.spec()
    assert (spec.n_x, spec.n_u, spec.obs_dim, spec.dt) == (8, 4, 12, 0.0185)
    assert spec.param_names == PARAM_NAMES and spec.n_params == 13
    assert dict(spec.normalization.weights) == {"R11": 1.0, "R22": 1.0, "R33": 1.0, "R44": 1.0}
    assert [label for label, _ in spec.psd_blocks] == ["Q", "R"]
    assert spec.input_bounds is None and spec.state_bounds is None and spec.constraints is None
    kwargs = dict(spec.env_kwargs)
    assert not set(kwargs) & set(params.truth_fields) and kwargs["subject"] == 1
    truth = params.truth()
    assert np.isclose(np.trace(truth["R"]), 1.0) and spec.inadmissibility(truth["theta"]) is None


def test_features_times_theta_are_the_stage_cost(params):
    spec, rng = params.spec(), np.random.default_rng(0)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 4)
    phi = ca.Function("phi", [x, u], [spec.stage_features(x, u)])
    Q, R, y = np.array(params.Q), np.array(params.R), np.array(params.target)
    for _ in range(5):
        xs, us = rng.standard_normal(8), rng.standard_normal(4)
        d = xs[4:6] - y
        by_hand = d @ Q @ d + us @ R @ us                           # (S x - y_s)'Q(S x - y_s) + u'Ru
        assert np.isclose(float(params.true_theta() @ np.asarray(phi(xs, us)).ravel()), by_hand, rtol=1e-12)
        assert np.isclose(params.stage_costs(xs[None], us[None])[0], by_hand, rtol=1e-12)


def independent_correction(params, x0, steps):
    """The lifted problem written again with Opti/IPOPT (not the code under test, except the
    dynamics of :mod:`.dynamics`, tested on their own): inputs u_0..u_{N-1}, u_{-1} = 0, the
    angle limits on x_h(1..N), |u| <= v, |u_k - u_{k-1}| <= Ts a, sum of stage costs."""
    model, opti = params.model(), ca.Opti()
    X, U = opti.variable(8, steps + 1), opti.variable(4, steps)
    opti.subject_to(X[:, 0] == x0)
    ang, v, a = np.array(params.angle_limits), np.array(params.velocity_limits), np.array(params.acceleration_limits)
    cost = 0
    for k in range(steps):
        opti.subject_to(X[:, k + 1] == model.casadi_dynamics(X[:, k], U[:, k]))
        prev = U[:, k - 1] if k else ca.DM.zeros(4)
        opti.subject_to(opti.bounded(-a * params.dt, U[:, k] - prev, a * params.dt))
        opti.subject_to(opti.bounded(-v, U[:, k], v))
        opti.subject_to(opti.bounded(ang[:, 0], X[:4, k + 1], ang[:, 1]))
        d = X[4:6, k] - np.array(params.target)
        cost += ca.bilin(ca.DM(np.array(params.Q)), d, d) + ca.bilin(ca.DM(np.array(params.R)), U[:, k], U[:, k])
    opti.minimize(cost / np.array(params.Q).max())
    opti.set_initial(X, np.tile(x0, (steps + 1, 1)).T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12, "max_iter": 3000})
    return np.asarray(opti.solve().value(U)).T


def test_expert_window_is_the_optimum_of_an_independent_formulation(params, corrections):
    x0 = corrections[0][0]
    steps = 40
    expert = params.expert()
    plan = params.true_spec().ocp.rest_solve(expert._theta, np.r_[x0, np.zeros(4)], steps)
    assert plan.status == "optimal"
    np.testing.assert_allclose(plan.inputs, independent_correction(params, x0, steps), atol=1e-6)
    # the KKT certificate of the lifted problem holds, and detects a perturbed plan
    assert kkt_residual(params.true_spec(), params.true_theta(), np.r_[x0, np.zeros(4)], plan.inputs) < 1e-8
    assert kkt_residual(params.true_spec(), params.true_theta(), np.r_[x0, np.zeros(4)], plan.inputs + 1e-4) > 1e-6


@pytest.mark.slow
def test_longer_tail_leaves_the_recorded_correction_unchanged(corrections):
    """(P1-2) approximated: 7 s of tail instead of the default 5 s change nothing recorded."""
    x0 = corrections[0][0]
    plans = [ioc_envs.params(ENV, demo_seconds=1.2, tail_seconds=t, **SHORT).expert().record(x0) for t in (5.0, 7.0)]
    np.testing.assert_allclose(plans[0].inputs, plans[1].inputs, atol=1e-8)


def test_corrections_obey_the_true_limits_and_close_the_chain(params, corrections):
    ang, v, a = np.array(params.angle_limits), np.array(params.velocity_limits), np.array(params.acceleration_limits)
    model = params.model()
    for x0, plan in zip(*corrections):
        X, U = plan.states, plan.inputs
        assert plan.status == "optimal" and U.shape == (65, 4) and np.array_equal(X[0], x0)
        np.testing.assert_allclose(X, params.spec().rollout(x0, U), atol=1e-9)
        assert (X[:, :4] >= ang[:, 0] - 1e-9).all() and (X[:, :4] <= ang[:, 1] + 1e-9).all()
        assert (np.abs(U) <= v + 1e-9).all()
        assert (np.abs(np.diff(np.vstack([np.zeros(4), U]), axis=0)) <= a * params.dt + 1e-9).all()
        # the correction: the reference error of object joints 1, 2 shrinks to a fraction
        err = np.abs(X[:, 4:6] - params.target).max(axis=1)
        assert err[-1] < 0.35 * err[0]
        flange = model.flange(x0)
        for x in X:
            dist, angle = model.closure_error(x, flange)
            assert dist < DRIFT_M and angle < DRIFT_RAD


#: the 5th correction of subject 2 (seed 2): the third shoulder velocity saturates after 7 steps at the
#: acceleration limit, and the 335-step window ends with a shoulder angle settling at its limit
SATURATING_START = (0.4720792509003633, 0.4482269849489117, -0.2962220666568389, 1.3661956128435784,
                    0.7350334351215242, -0.853526534576551, 0.004020109295398323, -1.2797701277073767)


def test_saturated_limits_are_polished_onto_their_bounds():
    """The polish of IPOPT's point frees the stages that only settle near a limit at once (it
    took one per active-set change and ran out of them: the rate limits of the recorded 1.2 s
    then sat 1e-9 to 1e-8 inside their bounds); every acceleration near its limit is on it."""
    p = ioc_envs.params(ENV, subject=2, demo_seconds=1.2, **SHORT)
    plan = p.expert().record(np.array(SATURATING_START))
    assert plan.status == "optimal"
    a = np.abs(np.diff(np.vstack([np.zeros(4), plan.inputs]), axis=0)) / p.dt
    gap = np.array(p.acceleration_limits) - a
    assert (gap > -1e-9).all() and (gap[:7, 2] <= 1e-12).all()
    assert not ((gap > 1e-12) & (gap < 1e-6)).any(), np.sort(gap[gap > 1e-12])[:5]


def test_initial_states_close_the_chain_on_a_level_flange(params):
    rng = np.random.default_rng(1)
    model, ang = params.model(), np.array(params.angle_limits)
    for _ in range(3):
        x0 = params.sample_initial_state(rng)
        flange = model.flange(x0)
        assert np.allclose(flange[2, :3], [0, 0, 1], atol=1e-9)             # level: vertical joint axes
        g_h, g_o = forward(model.arm, x0[:4]), flange @ forward(model.obj, x0[4:])
        assert max(pose_error(g_h, g_o)) < 1e-9
        err = np.abs(x0[4:6] - params.target)
        assert ((err >= 0.15 - 1e-12) & (err <= 0.35 + 1e-12)).all()
        assert ((ang[:, 0] <= x0[:4]) & (x0[:4] <= ang[:, 1])).all()


def test_demonstrations_are_trajectories_of_the_spec(params):
    demos = ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=0.3, **SHORT)
    spec = params.spec()
    (states, inputs), = spec.unpack(demos)
    assert states.shape == (17, 8) and inputs.shape == (16, 4)
    np.testing.assert_array_equal(demos[0].obs[1:, 8:], inputs)        # observations carry u(k-1)
    np.testing.assert_array_equal(demos[0].obs[0, 8:], np.zeros(4))


def test_env_steps_the_dynamics_clips_and_refuses_rank_loss(params):
    env = gym.make(ENV, **SHORT)
    obs, _ = env.reset(seed=0)
    x0 = obs[:8]
    big = np.array([5.0, -5.0, 0.1, 0.0])
    obs, reward, terminated, truncated, info = env.step(big)
    applied = np.clip(big, -np.array(params.velocity_limits), params.velocity_limits)
    np.testing.assert_array_equal(info["action"], applied)
    assert info["action_clipped"] and not terminated and not truncated
    np.testing.assert_allclose(obs[:8], params.model().step(x0, applied), atol=1e-12)
    np.testing.assert_array_equal(obs[8:], applied)
    assert np.isclose(reward, -params.stage_costs(x0[None], applied[None])[0])
    with pytest.raises(DataError):
        env.step(np.array([np.nan, 0, 0, 0]))
    stretched = np.r_[x0[:4], 0.5, 0.0, 0.0, 0.0]
    env.reset(options={"initial_state": stretched})
    with pytest.raises(DataError, match="rank"):
        env.step(np.zeros(4))


@pytest.mark.parametrize("kwargs", [{"subject": 4}, {"R": np.eye(4)}, {"Q": [[1.0, 2.0], [2.0, 1.0]]},
                                    {"angle_limits": ((1, 0),) * 4}, {"velocity_limits": (1, 1, 1, -1)},
                                    {"disturbance": (0.3, 0.1)}, {"horizon": 0}, {"mass": 1.0}])
def test_bad_parameters_raise_config_errors(kwargs):
    with pytest.raises(ConfigError):
        ioc_envs.params(ENV, **kwargs)


def test_acceleration_form_is_the_same_correction_in_other_coordinates():
    kw = {"demo_seconds": 0.3, **SHORT}
    vel, acc = ioc_envs.params(ENV, **kw), ioc_envs.params(ENV, form="acceleration", **kw)
    (x, u), = vel.spec().unpack(ioc_envs.demonstrations(ENV, 1, seed=0, **kw))
    (z, a), = acc.spec().unpack(ioc_envs.demonstrations(ENV, 1, seed=0, form="acceleration", **kw))
    assert acc.spec().n_x == 12 and acc.spec().obs_dim == 12
    np.testing.assert_allclose(z[:, :8], x, atol=1e-12)
    np.testing.assert_allclose(z[1:, 8:], u, atol=1e-12)                 # z_k holds u(k-1)
    np.testing.assert_array_equal(z[0, 8:], np.zeros(4))
    np.testing.assert_allclose(a, np.diff(np.vstack([np.zeros(4), u]), axis=0) / vel.dt, atol=1e-9)
    np.testing.assert_allclose(acc.stage_costs(z, a), vel.stage_costs(x, u), rtol=1e-10)
    # every true limit is a bound on one coordinate of [z; a], and the data obey them
    for c in acc.constraints_to_identify():
        assert np.count_nonzero(c.a) == 1 and c.values(z, a).max() <= 1e-9
    groups = acc.candidate_groups()
    assert groups["shoulder acceleration"] == (12, 13, 14) and groups["elbow velocity"] == (11,)
    assert "shoulder acceleration" not in vel.candidate_groups()
    env = gym.make(ENV, form="acceleration", **SHORT)
    obs, _ = env.reset(seed=0)
    obs, *_ , info = env.step(np.array([100.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(obs[8:], acc.dt * np.r_[acc.acceleration_limits[0], 0.0, 0.0, 0.0])
