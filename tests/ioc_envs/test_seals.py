"""seals' env tests (``seals.testing.envs``) on every registered id.

``test_rollout_schema`` runs with ``steps_after_terminated=0``: stepping past truncation raises
by design (the action rule of :mod:`ioc_envs.envs.env_rules`), tested in ``test_step_after_the_end_raises``.
"""

import gymnasium as gym
import pytest
from seals.testing import envs as seals_envs

import ioc_envs
from ioc_envs.registration import ENVS

#: ids whose reset draws nothing: Pendulum-v0 starts at initial_state = (1.65, 0) with
#: initial_spread = 0 by default (P1 §3); DrivingTrack-v0 starts at v_nom on
#: the right lane's centerline at the start of a straight (P4 §9); the others draw x(0)
DETERMINISTIC_RESET = ["ioc_envs/DrivingTrack-v0", "ioc_envs/Pendulum-v0"]

#: keyword arguments that make an episode short enough to step through in a test
SHORT = {"ioc_envs/DrivingTrack-v0": {"minutes": 1.0}}

env = pytest.fixture(seals_envs.make_env_fixture(skip_fn=pytest.skip))
ids = pytest.mark.parametrize("env_name", sorted(ENVS))


#: seals' test_seed steps ten fixed random actions without looking at ``terminated``; an
#: episode of GaitSettings-v0 ends at the "stop" action (0), after which a step raises by
#: design.  Its seeding is tested on the plant (tests/ioc_envs/envs/gait/test_plant.py).
SEED_IDS = pytest.mark.parametrize("env_name", [
    pytest.param(e, marks=pytest.mark.skip(reason="terminates on its stop action; seeding tested on the plant"))
    if e == "ioc_envs/GaitSettings-v0" else e for e in sorted(ENVS)])


@SEED_IDS
def test_seed(env, env_name):
    seals_envs.test_seed(env, env_name, DETERMINISTIC_RESET)


@ids
def test_premature_step(env, env_name):
    seals_envs.test_premature_step(env, skip_fn=pytest.skip, raises_fn=pytest.raises)


@ids
def test_rollout_schema(env, env_name):
    seals_envs.test_rollout_schema(env, steps_after_terminated=0)


@ids
def test_step_after_the_end_raises(env_name):
    env = gym.make(env_name, **SHORT.get(env_name, {}))
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10_000):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    assert terminated or truncated
    with pytest.raises(RuntimeError, match="episode is over"):
        env.unwrapped.step(env.action_space.sample())

