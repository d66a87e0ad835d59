"""gail / airl / bc / dagger: learning on a small budget, env steps, seeding, support rules."""

import pathlib
import subprocess
import sys

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
import methods
from baselines.imitation_adapters import ExpertPolicy, PolicyResult, policy_rollout, to_imitation
from eval.evaluate import evaluate
from eval.metrics import closed_loop_costs
from eval.tasks import Task
from ioc_envs import (ConfigError, DataError, Expert, Normalization, ProblemSpec, Trajectory, TrajectoryWithRew,
                      UnsupportedProblemError)
from ioc_envs.data.trajectory import as_trajectory
from tests.eval import references

ENV = "ioc_envs/ConstrainedLQ-v0"
NAMES = ["gail", "airl", "bc", "dagger"]
#: the default budgets (they learn ConstrainedLQ-v0 from 5 demonstrations in seconds)
BUDGET = {"gail": {}, "airl": {}, "bc": {}, "dagger": {"rounds": 4}}
#: tiny budgets for the seeding checks (one or two rounds)
TINY = {
    "gail": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2},
    "airl": {"total_timesteps": 256, "n_steps": 32, "n_epochs": 2},
    "bc": {"n_epochs": 5},
    "dagger": {"rounds": 2, "episodes_per_round": 2, "n_envs": 2, "bc_batches_per_round": 5},
}


def fit(name, budget, spec, demos, system="linear", **kwargs):
    """Fit ``name`` on its budget; DAgger queries the exact expert as its oracle."""
    oracle = {"oracle": ioc_envs.expert(ENV, system=system)} if name == "dagger" else {}
    return methods.make(name, **budget[name]).fit(spec, demos, **oracle, **kwargs)


def env_cost(act, x0s, system="linear"):
    """Mean true cost of closed-loop rollouts of act(obs) in the env from x0s."""
    return float(np.mean(closed_loop_costs(gym.make(ENV, system=system), act, x0s)))


def numpy_costs(act, x0s, system="linear") -> np.ndarray:
    """True costs of closed-loop rollouts of act(obs) from x0s, on (P2-18a/b) written in numpy."""
    return np.array([references.di_closed_loop(x0, act, system=system)[1] for x0 in x0s])


def optimal_costs(x0s, system="linear") -> np.ndarray:
    """The optimum of (P2-2) from each state: BVLS for the linear system, the exact expert for the
    nonlinear one (its NLP optimum is checked in tests/ioc_envs)."""
    if system == "linear":
        return np.array([references.di_cost(x0, references.di_plan(x0)) for x0 in x0s])
    return np.array([ioc_envs.expert(ENV, system=system).plan(x0).cost for x0 in x0s])


#: a closed loop costs at least the optimum of (P2-2) from its state; both are exact to round-off
#: (1e-10 relative with margin), so a learned policy below it would be an error of the evaluation
OPTIMALITY_RTOL = 1e-10
#: SB3 policies compute in float32: observations equal to float64 round-off give actions equal to
#: float32 round-off (eps 6e-8), and costs quadratic in them agree to ~1e-7 relative (1e-6 with margin)
FLOAT32_RTOL = 1e-6


def reference_costs(system="linear"):
    """Per-state true costs of the references, by hand: the optimum, the zero input (what an untrained
    policy does: SB3 initialises its action layer with gain 0.01) and uniform random inputs."""
    x0s = ioc_envs.initial_states(ENV, 20, seed=123, system=system)
    rng = np.random.default_rng(0)
    return x0s, {
        "random": numpy_costs(lambda obs: rng.uniform(-1.0, 1.0, 1), x0s, system),
        "zero": numpy_costs(lambda obs: np.zeros(1), x0s, system),
        "expert": optimal_costs(x0s, system),
    }


def check_orderings(cost, ref):
    """expert <= learned (per state, optimality) and learned < untrained < random (means)."""
    assert np.all(cost >= ref["expert"] * (1 - OPTIMALITY_RTOL)), (cost, ref["expert"])
    assert ref["expert"].mean() < cost.mean() < ref["zero"].mean() < ref["random"].mean(), (cost.mean(), ref)


@pytest.fixture(scope="module")
def fitted():
    spec, demos = ioc_envs.spec(ENV), ioc_envs.demonstrations(ENV, 5, seed=0)
    return {name: fit(name, BUDGET, spec, demos, seed=0) for name in NAMES}


@pytest.fixture(scope="module")
def reference_states():
    return reference_costs()


def policy_cost(result, x0s, system="linear") -> np.ndarray:
    """Per-state costs of the learned policy, in the env and by hand (they must agree)."""
    act = lambda obs: result.policy.predict(obs, deterministic=True)[0]
    cost = numpy_costs(act, x0s, system)
    np.testing.assert_allclose(closed_loop_costs(gym.make(ENV, system=system), act, x0s), cost, rtol=FLOAT32_RTOL)
    return cost


@pytest.mark.parametrize("name", NAMES)
def test_learned_policy_beats_random_and_untrained(name, fitted, reference_states):
    x0s, ref = reference_states
    result = fitted[name]
    assert isinstance(result, PolicyResult) and result.ok and result.params == {}
    check_orderings(policy_cost(result, x0s), ref)


def test_env_steps_are_the_transitions_taken(fitted):
    for name in ("gail", "airl"):
        rounds = 8192 // (128 * 4)
        assert fitted[name].diagnostics["rounds"] == rounds
        assert fitted[name].data_used["env_steps"] == rounds * 128 * 4
    assert fitted["dagger"].data_used["env_steps"] == 4 * 8 * 11  # rounds x episodes x horizon
    assert fitted["bc"].data_used["env_steps"] == 0
    for result in fitted.values():
        assert result.data_used["demonstrations"] == 5 and result.data_used["transitions"] == 55


def test_plan_is_the_closed_loop_input_sequence(fitted):
    spec, x0 = ioc_envs.spec(ENV), np.array([1.5, -0.5])
    states, inputs = policy_rollout(spec, fitted["bc"].policy, x0)
    np.testing.assert_array_equal(fitted["bc"].plan(x0), inputs)
    np.testing.assert_allclose(states, references.di_rollout(x0, inputs), rtol=1e-14, atol=1e-14)   # (P2-18a)
    act = lambda obs: fitted["bc"].policy.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(references.di_closed_loop(x0, act)[0], inputs.ravel(), rtol=FLOAT32_RTOL,
                               atol=FLOAT32_RTOL)                                         # the env's loop
    with pytest.raises(DataError, match="x0"):
        fitted["bc"].plan([np.nan, 0.0])


def transitions(spec, pairs):
    """(obs, acts, next_obs, dones) of trajectories given as (x0, inputs) pairs."""
    trajs = [spec.observe(spec.rollout(x0, u), u) for x0, u in pairs]
    acts = np.concatenate([u for _, u in pairs])
    return (np.concatenate([t[:-1] for t in trajs]), acts, np.concatenate([t[1:] for t in trajs]),
            np.zeros(len(acts), dtype=bool))


def test_learned_rewards_prefer_expert_transitions(fitted):
    """GAIL's -log(1 - D) and AIRL's g rank the expert's inputs above perturbed ones."""
    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    plans = [expert.plan(x0) for x0 in ioc_envs.initial_states(ENV, 20, seed=5)]
    rng = np.random.default_rng(0)
    demonstrated = transitions(spec, [(p.states[0], p.inputs) for p in plans])
    perturbed = transitions(spec, [(p.states[0], np.clip(p.inputs + rng.choice([-0.5, 0.5], p.inputs.shape), -1, 1))
                                   for p in plans])
    for name in ("gail", "airl"):
        net = fitted[name].reward_net
        expert_reward, other_reward = net.predict(*demonstrated), net.predict(*perturbed)
        assert np.isfinite(expert_reward).all() and expert_reward.mean() > other_reward.mean(), name
    assert fitted["bc"].reward_net is None and fitted["dagger"].reward_net is None


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_fit(name):
    spec, demos = ioc_envs.spec(ENV), ioc_envs.demonstrations(ENV, 3, seed=1)
    obs = np.concatenate([d.obs for d in ioc_envs.demonstrations(ENV, 4, seed=2)])
    first, again, other = (fit(name, TINY, spec, demos, seed=s) for s in (3, 3, 4))
    act = {key: r.policy.predict(obs, deterministic=True)[0] for key, r in (("a", first), ("b", again), ("c", other))}
    np.testing.assert_array_equal(act["a"], act["b"])
    assert not np.array_equal(act["a"], act["c"])
    assert first.data_used == again.data_used and first.diagnostics == again.diagnostics


@pytest.mark.parametrize("name", ["bc", "dagger"])
def test_nonlinear_system(name):
    x0s, ref = reference_costs("nonlinear")
    spec, demos = ioc_envs.spec(ENV, system="nonlinear"), ioc_envs.demonstrations(ENV, 5, seed=0, system="nonlinear")
    budget = {"bc": {"n_epochs": 300}, "dagger": {"rounds": 3, "episodes_per_round": 4, "bc_batches_per_round": 100}}
    result = fit(name, budget, spec, demos, "nonlinear", seed=0)
    assert result.ok
    check_orderings(policy_cost(result, x0s, "nonlinear"), ref)


def test_expert_policy_is_the_exact_expert_in_closed_loop():
    expert, x0s = ioc_envs.expert(ENV), ioc_envs.initial_states(ENV, 3, seed=0)
    env = gym.make(ENV)
    oracle = ExpertPolicy(env.observation_space, env.action_space, expert)
    cost = env_cost(lambda obs: oracle.predict(obs)[0], x0s)
    assert cost == pytest.approx(optimal_costs(x0s).mean(), rel=OPTIMALITY_RTOL)   # the optimum by BVLS
    plan = expert.plan(x0s[0])
    obs = ioc_envs.spec(ENV).observe(plan.states, plan.inputs)[:-1]  # a batch, as the venv passes it
    np.testing.assert_allclose(oracle.predict(obs)[0], plan.inputs, atol=1e-9)


def own_spec():
    return ProblemSpec.from_stage_cost(
        name="own-integrator", n_x=2, n_u=1, horizon=12, dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2), param_names=("q1", "q2", "r"),
        normalization=Normalization.fix("r"), input_bounds=([-2.0], [2.0]), observe_previous_input=True, observe_time=True)


def test_hand_built_spec_bc_fits_interactive_methods_refuse():
    spec = own_spec()
    expert = Expert(spec, np.array([1.0, 0.5, 0.1]))
    x0s = np.random.default_rng(0).standard_normal((6, 2))
    demos = [spec.trajectory(p.states, p.inputs) for p in map(expert.plan, x0s)]
    result = methods.make("bc", n_epochs=200).fit(spec, demos, seed=0)
    held_out = np.array([0.8, -0.4])
    error = np.linalg.norm(result.plan(held_out) - expert.plan(held_out).inputs) / np.linalg.norm(expert.plan(held_out).inputs)
    assert result.ok and error < 1.0          # better than the zero plan, whose P2-19 error is exactly 1
    for name in ("gail", "airl", "dagger"):
        assert not methods.get(name).supports(spec)
        oracle = {"oracle": expert} if name == "dagger" else {}
        with pytest.raises(UnsupportedProblemError, match="env"):
            methods.make(name).fit(spec, demos, **oracle)


def test_dagger_needs_the_expert_of_the_problem_as_its_oracle():
    assert methods.get("dagger").interactive and not methods.get("gail").interactive
    spec, demos = ioc_envs.spec(ENV), ioc_envs.demonstrations(ENV, 1, seed=0)
    with pytest.raises(ConfigError, match="oracle"):
        methods.make("dagger").fit(spec, demos)
    with pytest.raises(ConfigError, match="unknown config"):          # never a config keyword
        methods.make("dagger", expert=ioc_envs.expert(ENV))
    with pytest.raises(ConfigError, match="not interactive"):
        methods.make("bc").fit(spec, demos, oracle=ioc_envs.expert(ENV))
    with pytest.raises(DataError, match="oracle is for"):
        methods.make("dagger").fit(spec, demos, oracle=ioc_envs.expert(ENV, system="nonlinear"))


@pytest.mark.parametrize(("name", "config"), [
    ("gail", {"total_timesteps": 100}),          # less than one PPO rollout
    ("airl", {"batch_size": 100}),               # does not divide n_steps * n_envs
    ("gail", {"gamma": 1.5}),
    ("airl", {"reward_hidden": (0,)}),
    ("bc", {"n_epochs": 0}),
    ("bc", {"learning_rate": -1.0}),
    ("bc", {"net_arch": (32, "x")}),
    ("dagger", {"rounds": 0}),
])
def test_bad_config_is_rejected(name, config):
    if name == "dagger":
        config = {**config, "expert": ioc_envs.expert(ENV)}
    with pytest.raises(ConfigError):
        methods.make(name, **config)


def test_trajectories_cross_the_boundary_both_ways():
    from imitation.data import types as imitation_types

    demo, plain = ioc_envs.demonstrations(ENV, 1, seed=0, rewards=True)[0], ioc_envs.demonstrations(ENV, 1, seed=0)[0]
    theirs, theirs_plain = to_imitation(demo), to_imitation(plain)
    assert type(theirs) is imitation_types.TrajectoryWithRew and type(theirs_plain) is imitation_types.Trajectory
    np.testing.assert_array_equal(theirs.rews, demo.rews)
    assert theirs == imitation_types.TrajectoryWithRew(obs=demo.obs, acts=demo.acts, infos=demo.infos,
                                                       terminal=True, rews=demo.rews)
    assert type(as_trajectory(theirs)) is TrajectoryWithRew and as_trajectory(theirs) == demo
    assert type(as_trajectory(theirs_plain)) is Trajectory and as_trajectory(theirs_plain) == plain
    # an estimator fits imitation's trajectories as it fits ioc_envs' own: same seed, same policy
    spec = ioc_envs.spec(ENV)
    x0 = ioc_envs.initial_states(ENV, 1, seed=3)[0]
    ours = fit("bc", TINY, spec, [plain], seed=0)
    mine = fit("bc", TINY, spec, [theirs_plain], seed=0)
    np.testing.assert_array_equal(ours.plan(x0), mine.plan(x0))


def test_import_methods_stays_light():
    code = ("import sys, methods; methods.names(); "
            "print(any(m in sys.modules for m in ('stable_baselines3', 'baselines.imitation_adapters')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=pathlib.Path(__file__).parents[2])
    assert out.stdout.strip() == "False"


def lqr_rollout(policy, x0, K, P, horizon):
    """A policy in closed loop on LQR-v0's x+ = Ax + Bu (the double integrator, Q = I, R = 1) in numpy:
    its true cost over the horizon and sum_k d_k' (R + B'PB) d_k of its deviations d_k = u_k - K x_k.

    For any inputs, J_T + x_T'Px_T - x_0'Px_0 = sum_k d_k'(R + B'PB) d_k (complete the square in the
    Riccati equation): the regret of a behaviour with the optimal cost-to-go in closed form.
    """
    A, B = references.A_DI, references.B_DI[:, None]
    x, cost, excess = np.asarray(x0, dtype=float), 0.0, 0.0
    for _ in range(horizon):
        u = np.ravel(policy(x)).astype(float)
        d = u - K @ x
        excess += float(d @ (np.eye(1) + B.T @ P @ B) @ d)
        cost += float(x @ x + u @ u)
        x = A @ x + B @ u
    return cost, excess, x


def test_unbounded_lqr_bc_and_dagger_fit_adversarial_methods_refuse():
    """LQR-v0: time-invariant expert u = Kx as DAgger's oracle; PPO needs bounded actions.

    The regret of the evaluation (with the optimal cost-to-go x'Px of an infinite-horizon env) is the
    closed form sum_k d_k'(R + B'PB)d_k / x_0'Px_0 along the policy's own rollout, K and P by scipy."""
    lqr = "ioc_envs/LQR-v0"
    spec, expert = ioc_envs.spec(lqr), ioc_envs.expert(lqr)
    demos, x0s = ioc_envs.demonstrations(lqr, 3, seed=0), ioc_envs.initial_states(lqr, 10, seed=1)
    K, P = references.dare(references.A_DI, references.B_DI[:, None], np.eye(2), np.eye(1))
    np.testing.assert_allclose(expert.gain, K, rtol=1e-12)
    env = gym.make(lqr)
    expert_cost = closed_loop_costs(env, expert.act, x0s)
    for x0, cost in zip(x0s, expert_cost):
        by_hand, excess, end = lqr_rollout(lambda x: K @ x, x0, K, P, spec.horizon)
        assert excess == 0.0 and cost == pytest.approx(by_hand, rel=1e-12)
        assert cost + end @ P @ end == pytest.approx(x0 @ P @ x0, rel=1e-12)          # Bellman: V*(x0)
    task = Task(name="t-lqr-imitation", env_id=lqr, heldout=10, heldout_seed=1)
    np.testing.assert_array_equal(task.heldout_states(), x0s)
    zero = np.array([lqr_rollout(lambda x: np.zeros(1), x0, K, P, spec.horizon)[1] / (x0 @ P @ x0) for x0 in x0s])
    for name, config, oracle in (("bc", {"n_epochs": 100}, {}),
                                 ("dagger", {"rounds": 2, "bc_batches_per_round": 100}, {"oracle": expert})):
        result = methods.make(name, **config).fit(spec, demos, seed=0, **oracle)
        assert result.ok
        act = lambda obs, policy=result.policy: policy.predict(obs, deterministic=True)[0]
        regret = np.array([lqr_rollout(act, x0, K, P, spec.horizon)[1] / (x0 @ P @ x0) for x0 in x0s])
        _, details = evaluate(result, task)
        # the deviations d_k are ~1e-2 of the inputs, so float32 round-off of the inputs (FLOAT32_RTOL)
        # is amplified ~100-fold in sum d'Md
        np.testing.assert_allclose(details["regret"], regret, rtol=100 * FLOAT32_RTOL)
        # orderings: a policy that is not u = Kx everywhere is worse than the expert, better than untrained
        assert np.all(regret > 0) and np.all(regret < zero), (name, regret, zero)
    for name in ("gail", "airl"):
        with pytest.raises(UnsupportedProblemError, match="finite input bounds"):
            methods.make(name).fit(spec, demos)
