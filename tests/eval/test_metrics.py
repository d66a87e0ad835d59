"""Metrics: P2-19, the scale-invariant parameter error, constraint precision and recall."""

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
import methods
from eval.metrics import (
    NO_CONTINUATION,
    behaviour,
    closed_loop_costs,
    constraint_identification,
    input_error,
    normalized_input_errors,
    parameter_error,
)
from ioc_envs import DataError, SolveError
from ioc_envs.core.constraints import EllipsoidConstraint, LinearConstraint, input_bounds
from ioc_envs.envs.lqr import ACTION_LIMIT
from methods import FittedResult
from tests.eval import references

ENV = "ioc_envs/ConstrainedLQ-v0"


def test_input_error_p2_19():
    assert input_error([3.0, 4.0], [3.0, 4.0]) == 0.0
    assert input_error([0.0, 0.0], [3.0, 4.0]) == 1.0
    assert input_error([3.0, 5.0], [3.0, 4.0]) == pytest.approx(0.2)
    with pytest.raises(DataError):
        input_error([1.0], [1.0, 2.0])
    with pytest.raises(DataError):
        input_error([1.0], [0.0])


def test_parameter_error_is_scale_invariant():
    theta = np.array([1.0, 2.0, 3.0])
    assert parameter_error(5 * theta, theta) == pytest.approx(0.0, abs=1e-15)
    assert parameter_error(np.zeros(3), theta) == 1.0
    # c = <a, t>/<a, a>: for a = (1, 0, 0), c = 1 and the error is ||(0, 2, 3)|| / ||t||
    assert parameter_error([1.0, 0.0, 0.0], theta) == pytest.approx(np.sqrt(13 / 14))
    with pytest.raises(DataError):
        parameter_error([np.nan, 1.0, 1.0], theta)


def test_normalized_input_errors_against_expert():
    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    x0s = ioc_envs.initial_states(ENV, 6, seed=3)
    exact = FittedResult("exact", spec, {"theta": 2 * np.ones(4)}, "optimal")  # a scaled truth
    np.testing.assert_allclose(normalized_input_errors(exact, expert, x0s), 0, atol=1e-12)
    only_inputs = FittedResult("zero", spec, {"theta": np.r_[0.0, 0.0, 0.0, 1.0]}, "optimal")
    np.testing.assert_allclose(normalized_input_errors(only_inputs, expert, x0s), 1.0)  # V_hat = 0
    nonconvex = FittedResult("bad", spec, {"theta": np.r_[-1.0, 0.0, 0.0, 1.0]}, "optimal")
    assert np.isinf(normalized_input_errors(nonconvex, expert, x0s)).all()  # failures score worst, never NaN
    with pytest.raises(SolveError):
        normalized_input_errors(FittedResult("f", spec, {}, "failed"), expert, x0s)


def test_noise_degrades_kkt_relaxed():
    """P2 Fig. 2's trend for Method 1: the median P2-19 error grows with the noise level."""
    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    x0s = ioc_envs.initial_states(ENV, 5, seed=99)
    medians = []
    for sigma in (0.0, 1e-3, 1e-2):
        errors = [np.median(normalized_input_errors(methods.make("kkt-relaxed").fit(
            spec, ioc_envs.demonstrations(ENV, 1, seed=t, sigma_u=sigma, sigma_x0=sigma)), expert, x0s))
            for t in range(15)]
        medians.append(np.median(errors))
    assert medians[0] < 1e-10 < medians[1] < medians[2]


def test_closed_loop_costs_are_the_true_costs_of_the_episodes():
    """Against theta' phi of P2 §6.1 on (P2-18a), written again in numpy (tests.eval.references)."""
    theta, x0s = (2.0, 1.0, 0.5, 1.0), np.array([[1.0, 0.0], [-0.5, 2.0]])
    params, env = ioc_envs.params(ENV, theta=theta), gym.make(ENV, theta=theta)
    expected = [references.di_cost(x0, np.full(11, 0.3), theta) for x0 in x0s]
    np.testing.assert_allclose(closed_loop_costs(env, lambda obs: np.array([0.3]), x0s), expected, rtol=1e-12)
    # the exact feedback expert in closed loop costs the optimum of (P2-2), solved again by BVLS
    # (two exact solutions of a strictly convex QP: agreement to round-off, 1e-10 with margin)
    optimum = [references.di_cost(x0, references.di_plan(x0, theta), theta) for x0 in x0s]
    np.testing.assert_allclose(closed_loop_costs(env, params.expert().act, x0s), optimum, rtol=1e-10)


# ---------------------------------------------------------------------- constraint identification
PENDULUM_BOUNDS = input_bounds(2, 1, -5.0, 5.0)   # u0 <= 5, u0 >= -5 (P1 §3)


def _saturating_behaviour(upper=5.0, lower=-1.5):
    """One trajectory whose inputs touch ``upper`` and go down to ``lower``."""
    inputs = np.r_[np.full(5, upper), np.linspace(upper, lower, 10)][:, None]
    return [(np.zeros((len(inputs) + 1, 2)), inputs)]


def upper(value):
    """The identified constraint u0 <= value on (x0, x1, u0)."""
    return input_bounds(2, 1, -np.inf, value)


def lower(value):
    """The identified constraint u0 >= value on (x0, x1, u0)."""
    return input_bounds(2, 1, value, np.inf)


def test_active_upper_bound_identified_gives_full_precision_and_recall():
    """P1 §3.2 before 0.96 s: u <= 5 is active and identified; the lower bound is never active."""
    scores = constraint_identification(upper(5), PENDULUM_BOUNDS, _saturating_behaviour())
    assert (scores.precision, scores.recall) == (1.0, 1.0)
    assert scores.truth == ("u0 <= 5",) and scores.true_positives == ("u0 <= 5",)   # u0 >= -5 excluded


def test_spurious_candidates_lower_precision_and_misses_lower_recall():
    behaviour = _saturating_behaviour()
    spurious = constraint_identification(upper(5) + lower(-1.5), PENDULUM_BOUNDS, behaviour)
    assert (spurious.precision, spurious.recall) == (0.5, 1.0)   # the tight lower candidate is no true bound
    missed = constraint_identification(lower(-1.5), PENDULUM_BOUNDS, behaviour)
    assert (missed.precision, missed.recall) == (0.0, 0.0)
    nothing = constraint_identification((), PENDULUM_BOUNDS, behaviour)
    assert (nothing.precision, nothing.recall) == (1.0, 0.0)      # no false discovery, one miss
    around = EllipsoidConstraint("ellipsoid", ((0.0, 0.0, 0.2),), (0.0,))          # |u| <= 5 as an ellipsoid
    ellipsoid = constraint_identification((around,), PENDULUM_BOUNDS, behaviour)
    assert (ellipsoid.precision, ellipsoid.recall) == (0.0, 0.0)                   # not a half-space: no match


def test_inactive_true_constraints_are_not_in_the_truth_set():
    """P1 §3.2 after 0.96 s: g_u < 5, Lambda_1 = 0 is correct; identifying u <= g_u is a false discovery."""
    behaviour = _saturating_behaviour(upper=4.2)
    none = constraint_identification((), PENDULUM_BOUNDS, behaviour)
    assert none.truth == () and (none.precision, none.recall) == (1.0, 1.0)
    wrong = constraint_identification(upper(4.2), PENDULUM_BOUNDS, behaviour)
    assert (wrong.precision, wrong.recall) == (0.0, 1.0)


def test_matching_tolerates_noise_of_the_bound_but_not_another_bound():
    behaviour = _saturating_behaviour()
    noisy = constraint_identification(upper(5.0025), PENDULUM_BOUNDS, behaviour)
    assert noisy.precision == noisy.recall == 1.0
    other = constraint_identification(upper(4), PENDULUM_BOUNDS, behaviour)
    assert other.precision == other.recall == 0.0
    scaled = constraint_identification([LinearConstraint("2 u0 <= 10", (0, 0, 2), 10)], PENDULUM_BOUNDS, behaviour)
    assert scaled.precision == scaled.recall == 1.0                 # the same half-space
    with pytest.raises(DataError):
        constraint_identification(upper(5), PENDULUM_BOUNDS, [])


def test_a_box_that_is_no_constraint_clips_but_counts_no_violation():
    # LQR-v0's wide action box exists for RL libraries; ConstrainedLQ-v0's |u| <= 1 is a true bound
    for env_id, counted in (("ioc_envs/LQR-v0", ()), (ENV, ("u0 <= 1",))):
        env = gym.make(env_id)
        x0 = np.zeros(ioc_envs.spec(env_id).n_x)
        run = behaviour(env, lambda obs: [2 * ACTION_LIMIT], x0)
        assert run.violations == counted
        np.testing.assert_array_equal(run.inputs[:, 0], env.action_space.high[0])   # clipped either way


def test_driving_profile_of_a_drive_along_the_first_straight():
    """Closed form: on the straight at 0.4 m left of the right lane's centerline, 12 m/s, wheels
    straight, every entered bin holds (12, 0.4, 0) and only the bins of the first 180 m are entered."""
    from eval.metrics import PROFILE_BINS, driving_profile
    from ioc_envs.envs.driving.track import oval

    track = oval()
    progress = np.linspace(0.0, 180.0, 200)
    points, heading = track.point(progress, track.lane_offset(0) + 0.4)
    states = np.column_stack([points, heading, np.full(200, 12.0), np.zeros(200)])
    profile = driving_profile(track, states)
    entered = np.isfinite(profile).all(axis=1)
    assert entered.sum() == int(180.0 / (track.length / PROFILE_BINS)) + 1
    np.testing.assert_allclose(profile[entered], np.tile([12.0, 0.4, 0.0], (entered.sum(), 1)), atol=1e-9)


def test_profile_error_closed_form_and_stalls():
    from eval.metrics import profile_error

    driver = np.tile([10.0, 0.2, 1.0], (40, 1))
    planner = driver + np.array([1.0, 0.36, 0.5])              # 1/10, 1/10, 1/10 of the scales below
    assert profile_error(planner, driver, (10.0, 3.6, 5.0)) == pytest.approx(0.1)
    planner[:, 2] += np.where(np.arange(40) % 2 == 0, 1.0, -1.0)   # a_y off by 1.5 / 0.5 alternately
    assert profile_error(planner, driver, (10.0, 3.6, 5.0)) == pytest.approx((0.1 + 0.1 + np.sqrt(1.25) / 5) / 3)
    stalled = planner.copy()
    stalled[19:] = np.nan                                         # entered 19 of the driver's 40 bins
    assert profile_error(stalled, driver, (10.0, 3.6, 5.0)) == np.inf
    stalled[19] = planner[19]
    assert np.isfinite(profile_error(stalled, driver, (10.0, 3.6, 5.0)))
    with pytest.raises(DataError, match="shape"):
        profile_error(planner[:10], driver, (10.0, 3.6, 5.0))


def test_an_end_state_without_feasible_continuation_is_a_violation_never_rewarded():
    """ManipulationChain-v0 in the acceleration form clips a(k) to |a| <= a_max but not the velocity
    u(k) = u(k-1) + Ts a(k): 8 steps at a_max on the shoulder end at 8 * 0.0185 * 8 = 1.184 rad/s,
    beyond v_max + Ts a_max = 1.048 (subject 1), where no input meets both limits (+inf cost-to-go)."""
    env_id, kw = "ioc_envs/ManipulationChain-v0", {"horizon": 8, "form": "acceleration"}
    params, env = ioc_envs.params(env_id, **kw), gym.make(env_id, **kw)
    x0 = ioc_envs.initial_states(env_id, 1, seed=0, **kw)[0]
    run = behaviour(env, lambda obs: [100.0, 0.0, 0.0, 0.0], x0,
                    true_constraints=params.constraints_to_identify(), cost_to_go=params.cost_to_go)
    assert run.states[-1, 8] == pytest.approx(8 * 0.0185 * 8.0, rel=1e-12)
    assert run.cost_to_go == np.inf and run.total_cost == np.inf
    assert set(run.violations) == {"u0 <= 8", "x8 <= 0.9", NO_CONTINUATION}


def test_a_state_constraint_is_checked_at_the_end_state_too():
    """7 steps at a_max = 8 on subject 1's shoulder end at u(6) = 7 * 0.0185 * 8 = 1.036 rad/s > v_max = 0.9,
    which only the end state z_7 = (x_7, u(6)) holds (u(5) = 0.888 is within); no request is clipped."""
    env_id, kw = "ioc_envs/ManipulationChain-v0", {"horizon": 7, "form": "acceleration"}
    params, env = ioc_envs.params(env_id, **kw), gym.make(env_id, **kw)
    x0 = ioc_envs.initial_states(env_id, 1, seed=0, **kw)[0]
    run = behaviour(env, lambda obs: [8.0, 0.0, 0.0, 0.0], x0, true_constraints=params.constraints_to_identify())
    assert run.states[-2, 8] == pytest.approx(6 * 0.0185 * 8.0, rel=1e-12) and 6 * 0.0185 * 8.0 < 0.9
    assert run.states[-1, 8] == pytest.approx(7 * 0.0185 * 8.0, rel=1e-12) and 7 * 0.0185 * 8.0 > 0.9
    assert run.violations == ("x8 <= 0.9",)
    at_rest = behaviour(env, lambda obs: [0.0, 0.0, 0.0, 0.0], x0, true_constraints=params.constraints_to_identify())
    assert at_rest.violations == ()
