"""The misspecified demonstrator of ManipulationChain-v0: minimum-jerk reaches onto the target."""

import numpy as np

import ioc_envs
from ioc_envs.envs.manipulation.reaching import REACH_SECONDS, minimum_jerk

ENV = "ioc_envs/ManipulationChain-v0"


def test_minimum_jerk_profile_is_the_quintic_from_rest_to_rest():
    x = minimum_jerk(np.zeros(1), np.ones(1), 200, 100)[:, 0]
    s = np.arange(101) / 100
    np.testing.assert_allclose(x[:101], 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, atol=1e-15)
    assert np.all(x[100:] == 1.0) and np.isclose(x[50], 0.5)                   # symmetric, then at rest


def test_reacher_ends_on_target_and_its_data_follow_the_dynamics():
    p = ioc_envs.params(ENV, horizon=5, demo_seconds=1.5)
    reacher = p.misspecified_demonstrator()
    x0 = ioc_envs.initial_states(ENV, 1, seed=0, horizon=5)[0]
    plan = reacher.record(x0)
    reach = int(round(REACH_SECONDS / p.dt))
    np.testing.assert_allclose(plan.states[reach:, 4:6], np.tile(p.target, (len(plan.states) - reach, 1)), atol=1e-9)
    assert np.all(plan.inputs[reach:] == 0) and np.allclose(plan.inputs[0], plan.inputs[0] * 0, atol=1e-2)
    assert np.isclose(plan.cost, p.stage_costs(plan.states, plan.inputs).sum())
    demos = ioc_envs.demonstrations(ENV, 1, seed=0, demonstrator="misspecified", horizon=5, demo_seconds=1.5)
    states, inputs = p.spec().unpack(demos)[0]
    np.testing.assert_allclose(inputs, plan.inputs, atol=0)
    # outside the model class: the optimal correction from the same state differs
    optimal = p.expert().record(x0)
    assert np.abs(optimal.inputs[:10] - plan.inputs[:10]).max() > 0.1
