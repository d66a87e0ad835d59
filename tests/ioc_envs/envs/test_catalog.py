"""The functional interface of ioc_envs: demonstrators of every built-in env."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import DEMONSTRATORS, ConfigError

# cheap configurations of every env (the pendulum on a short window and tail)
ENVS = [("ioc_envs/ConstrainedLQ-v0", {}), ("ioc_envs/LQR-v0", {"horizon": 15}),
        ("ioc_envs/Pendulum-v0", {"horizon": 60, "tail_seconds": 5.0, "initial_spread": 0.3})]


@pytest.mark.parametrize("env_id, kwargs", ENVS)
def test_misspecified_demonstrations_differ_from_the_expert_on_the_same_draws(env_id, kwargs):
    spec = ioc_envs.spec(env_id, **kwargs)
    exact = ioc_envs.demonstrations(env_id, 2, seed=5, **kwargs)
    default = ioc_envs.demonstrations(env_id, 2, seed=5, demonstrator="exact", **kwargs)
    mis = ioc_envs.demonstrations(env_id, 2, seed=5, demonstrator="misspecified", **kwargs)
    again = ioc_envs.demonstrations(env_id, 2, seed=5, demonstrator="misspecified", **kwargs)
    for e, d, m, a in zip(exact, default, mis, again):
        np.testing.assert_array_equal(e.acts, d.acts)                      # "exact" is the default
        np.testing.assert_array_equal(m.obs, a.obs)                        # reproducible per seed
        np.testing.assert_array_equal(spec.states(m)[0], spec.states(e)[0])  # same z(0)
        distance = np.linalg.norm(m.acts - e.acts) / np.linalg.norm(e.acts)
        assert 1e-3 < distance < 0.5                                       # measurably, not wildly off
    spec.unpack(mis)   # the recorded states follow the spec's dynamics


@pytest.mark.parametrize("env_id, kwargs", ENVS)
def test_unknown_demonstrators_name_the_valid_ones(env_id, kwargs):
    assert DEMONSTRATORS == ("exact", "misspecified")
    with pytest.raises(ConfigError, match="valid: \\['exact', 'misspecified'\\]"):
        ioc_envs.demonstrations(env_id, 1, seed=0, demonstrator="human", **kwargs)


def test_constraints_to_identify_are_the_ones_the_spec_does_not_state():
    assert ioc_envs.params("ioc_envs/ConstrainedLQ-v0").constraints_to_identify() == ()   # |u| <= 1 is known
    assert ioc_envs.params("ioc_envs/LQR-v0").constraints_to_identify() == ()
    learned = ioc_envs.params("ioc_envs/Pendulum-v0").constraints_to_identify()
    assert [c.label for c in learned] == ["u0 <= 5", "u0 >= -5"]
    assert ioc_envs.params("ioc_envs/Pendulum-v0", known_constraints=True).constraints_to_identify() == ()


@pytest.mark.parametrize("env_id, truth_a, truth_b", [
    ("ioc_envs/LQR-v0", {}, {"Q": ((2.0, 0.0), (0.0, 3.0))}),
    ("ioc_envs/ConstrainedLQ-v0", {}, {"theta": (2.0, 1.0, 0.5, 1.0)}),
    ("ioc_envs/Pendulum-v0", {}, {"Q": ((1.0, 0.0), (0.0, 1.0)), "r": 0.0, "u_max": 4.0}),
])
def test_specs_of_params_differing_only_in_the_truth_are_one_object(env_id, truth_a, truth_b):
    a, b = ioc_envs.params(env_id, **truth_a), ioc_envs.params(env_id, **truth_b)
    assert a != b and a.spec() is b.spec()
    assert not np.array_equal(a.true_theta(), b.true_theta())


def test_a_known_torque_bound_belongs_to_the_pendulum_family():
    env = "ioc_envs/Pendulum-v0"
    five, four = ioc_envs.params(env, known_constraints=True), ioc_envs.params(env, known_constraints=True, u_max=4.0)
    assert five.spec() is not four.spec() and four.spec().input_bounds[1][0] == 4.0
    assert ioc_envs.params(env, u_max=4.0).true_spec() is four.spec()
    assert ioc_envs.params(env).true_spec() is five.spec()


def test_a_demonstrator_without_a_feedback_policy_says_so():
    demonstrator = ioc_envs.params("ioc_envs/ConstrainedLQ-v0").demonstrator("misspecified")
    with pytest.raises(ConfigError, match="no feedback policy"):
        demonstrator.policy(np.zeros(2))
    lqr = ioc_envs.params("ioc_envs/LQR-v0").demonstrator("misspecified")
    plan = lqr.record(np.array([1.0, -0.5]))     # the closed loop of its policy
    np.testing.assert_allclose(plan.inputs[0], lqr.policy(np.array([1.0, -0.5])), atol=1e-10)


def _stated_constraints(spec) -> tuple[str, ...]:
    """The constraints a spec states, in the words of :class:`ioc_envs.EnvInfo`, read off the spec."""
    words = []
    if spec.input_bounds is not None and np.isfinite(np.asarray(spec.input_bounds, dtype=float)).any():
        words.append("input bounds")
    if spec.state_bounds is not None:
        words.append("state bounds")
    if spec.constraints is not None:
        words.append("stage constraints g(x, u) <= 0")
    return tuple(words)


@pytest.mark.parametrize("env_id", ioc_envs.env_ids())
def test_every_declaration_states_what_its_default_spec_and_params_say(env_id):
    info, spec, params = ioc_envs.env_info(env_id), ioc_envs.spec(env_id), ioc_envs.params(env_id)
    assert info.id == env_id == params.env_id and ioc_envs.env_info(env_id.split("/")[1]) is info
    assert (info.n_x, info.n_u, info.horizon) == (spec.n_x, spec.n_u, spec.horizon)
    assert info.param_names == tuple(spec.param_names) and info.description == spec.description
    assert info.properties == spec.properties and info.constraints == _stated_constraints(spec)
    assert info.data_kinds == params.data_kinds
    assert info.params == f"{type(params).__module__}:{type(params).__qualname__}"
    assert gym.spec(env_id).entry_point == info.entry_point


def test_an_unknown_env_id_has_no_declaration():
    with pytest.raises(ioc_envs.UnknownNameError, match="available"):
        ioc_envs.env_info("NoSuchEnv-v0")


def test_import_loads_no_solver_stack_and_the_lazy_names_resolve():
    code = ("import sys, ioc_envs\n"
            "print(sorted(m for m in ('casadi', 'scipy.optimize', 'mujoco', 'torch') if m in sys.modules))\n"
            "from ioc_envs import OptimalControlProblem\n"
            "from ioc_envs.core.ocp import OptimalControlProblem as ocp\n"
            "print(OptimalControlProblem is ocp, 'OptimalControlProblem' in dir(ioc_envs))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "True True"]
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ioc_envs.nope  # noqa: B018
