"""GaitSettings-v0 (issue 15, items 2-3): subjects, therapists, scenarios, the env's episode and info."""

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError
from ioc_envs.envs.gait.anthropometry import Body
from ioc_envs.envs.gait.observed import describe
from ioc_envs.envs.gait.plant import GaitPlant
from ioc_envs.envs.gait.scenarios import SCENARIOS, observations, scenario_settings
from ioc_envs.envs.gait.session import physiological_walk
from ioc_envs.envs.gait.settings import LOWER, STEPS, UPPER
from ioc_envs.envs.gait.subjects import TEST_BODIES, TRAINING_BODIES, subject, subject_names
from ioc_envs.envs.gait.therapists import THERAPISTS, TOLERANCES, deviations
from ioc_envs.envs.gait_settings import N_ACTIONS, adaptation

ENV = "ioc_envs/GaitSettings-v0"
OPTIONS = {"subject": "test-03", "therapist": "therapist-1", "scenario": 1}


def test_the_subjects_have_the_bodies_of_the_study():
    """P3 §4.2: 16 training subjects of 158-193 cm and 52-93 kg; Table P3-7's ten test bodies."""
    heights, weights = np.array(TRAINING_BODIES).T
    assert len(TRAINING_BODIES) == 16 and heights.min() == 158 and heights.max() == 193
    assert weights.min() == 52 and weights.max() == 93
    assert TEST_BODIES[1] == (195, 100) and len(subject_names("test")) == 10
    assert subject("test-02").body == Body(195, 100)
    with pytest.raises(ConfigError, match="unknown subject"):
        subject("test-11")


def test_physiological_settings_lie_on_the_grid_and_differ_between_subjects():
    settings = np.array([subject(n).physiological for n in subject_names("test")[:4]])
    assert (settings >= LOWER).all() and (settings <= UPPER).all()
    grid = (settings - LOWER) / STEPS
    np.testing.assert_allclose(grid, np.round(grid), atol=1e-9)
    assert len({tuple(s) for s in settings}) == len(settings)


def test_therapists_rate_by_their_thresholds_and_the_second_is_stricter():
    t1, t2 = THERAPISTS["therapist-1"], THERAPISTS["therapist-2"]
    np.testing.assert_array_equal(t1.rate([0.0, 0.5, 2.0, 10.0], None), [3, 3, 2, 1])
    np.testing.assert_array_equal(t2.rate([0.9, 0.9, 3.6, 3.6], None), [2, 2, 1, 1])
    np.testing.assert_array_equal(t1.rate([0.9, 0.9, 3.6, 3.6], None), [3, 3, 2, 2])
    # rater noise: a deviation at a threshold is rated on either side about half the time
    ratings = np.array([t1.rate([1.0] * 4, np.random.default_rng(i)) for i in range(500)])
    assert 0.4 < (ratings == 3).mean() < 0.6
    assert t2.strap < t1.strap      # the second therapist straps more loosely (P3 §6.3)


def test_the_physiological_walk_deviates_by_nothing_and_a_far_setting_by_a_lot():
    ref = physiological_walk("test-03")
    np.testing.assert_array_equal(deviations(ref, ref), np.zeros(4))
    s = subject("test-03").physiological.copy()
    s[0] -= 12
    far = describe(subject("test-03").plant().walk(s))
    assert deviations(far, ref).max() > 4.0


@pytest.mark.parametrize("number", [1, 2, 4])
def test_each_scenario_produces_its_observation(number):
    """Table P3-6: the initial settings show the scenario's observation on a freshly built plant."""
    settings, found_by = scenario_settings("test-03", number)
    walk = GaitPlant(subject("test-03").body).walk(settings)
    assert set(SCENARIOS[number - 1].observations) <= set(observations(describe(walk), physiological_walk("test-03")))
    grid = (settings - LOWER) / STEPS
    np.testing.assert_allclose(grid, np.round(grid), atol=1e-9)
    if found_by == "rule":          # moved against the therapists' rule, only in the rule's settings
        moved = {k for k in range(7) if settings[k] != subject("test-03").physiological[k]}
        assert moved == {k for k, _ in SCENARIOS[number - 1].rule}
    with pytest.raises(ConfigError, match="scenario"):
        scenario_settings("test-03", 11)


def test_actions_are_the_15_adaptations_of_p3():
    changes = np.array([adaptation(a) for a in range(N_ACTIONS)])
    assert not changes[0].any()
    np.testing.assert_allclose(np.abs(changes[1:]).sum(axis=0), 2 * STEPS)
    assert changes[1][0] == 3.0 and changes[2][0] == -3.0 and changes[14][6] == -5.0
    for bad in (15, -1, 2.5, np.array([1, 2])):
        with pytest.raises(DataError, match="integers 0..14"):
            adaptation(bad)


def test_an_episode_reports_ratings_consumed_and_rewards_the_rating_change():
    env = gym.make(ENV, max_adaptations=2)
    obs, info = env.reset(seed=0, options=OPTIONS)
    assert obs.shape == (55,) and env.observation_space.contains(obs)
    assert info["ratings_consumed"] == 4 and info["scenario"] == 1 and 4 <= info["rating_sum"] <= 12
    np.testing.assert_allclose(obs[48:], (info["settings"] - LOWER) / (UPPER - LOWER))
    total = info["rating_sum"]
    obs, reward, terminated, truncated, info2 = env.step(5)         # knee ROM up (Table P3-6, scenario 1)
    assert reward == info2["rating_sum"] - total and info2["ratings_consumed"] == 8
    np.testing.assert_allclose(info2["action"], [0, 0, 3, 0, 0, 0, 0])
    assert not terminated and not truncated
    *_, truncated = env.step(5)[:4]
    assert truncated
    obs, _ = env.reset(seed=0, options=OPTIONS)
    obs, reward, terminated, truncated, info = env.step(0)
    assert terminated and reward == 0.0 and info["ratings_consumed"] == 4
    with pytest.raises(RuntimeError, match="over"):
        env.step(1)


def test_same_seed_same_episode_and_options_are_checked():
    a = gym.make(ENV).reset(seed=7, options=OPTIONS)[0]
    b = gym.make(ENV).reset(seed=7, options=OPTIONS)[0]
    c = gym.make(ENV).reset(seed=8, options=OPTIONS)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    env = gym.make(ENV)
    with pytest.raises(ConfigError, match="unknown option"):
        env.reset(seed=0, options={"patient": "x"})
    with pytest.raises(DataError, match="ranges"):
        env.reset(seed=0, options={"subject": "test-03", "initial_settings": [80, 3, 60, 3, 2, 0.4, 20]})
    with pytest.raises(ConfigError, match="subjects"):
        gym.make(ENV, subjects="patients")


def test_the_spec_states_settings_dynamics_and_step_bounds():
    spec = ioc_envs.spec(ENV)
    assert (spec.n_x, spec.n_u, spec.horizon) == (7, 7, 20)
    np.testing.assert_allclose(spec.input_bounds[1], STEPS)
    np.testing.assert_allclose(spec.state_bounds[0], LOWER)
    assert ioc_envs.params(ENV).data_kinds == ("ratings",)
    with pytest.raises(ConfigError, match="ratings, not demonstrations"):
        ioc_envs.expert(ENV)


@pytest.mark.slow
def test_large_steps_and_an_early_heel_strike_need_opposite_hip_settings():
    """Why scenario 9 is not produced (scenarios' docstring): on test-05 a larger hip ROM lengthens the step and
    lifts the heel in terminal swing; a hip offset towards extension lowers the heel and shortens the step."""
    s, ref = subject("test-05"), physiological_walk("test-05")

    def deviation(k, change):
        settings = s.physiological.copy()
        settings[k] += change
        walked = describe(s.plant().walk(settings))
        return {d: (walked[d] - ref[d]) / TOLERANCES[d] for d in ("step", "heel_strike")}

    rom, extension = deviation(0, +12.0), deviation(1, -3.0)
    assert rom["step"] > 1.0 and rom["heel_strike"] > 0.0            # large steps, heel higher (later)
    assert extension["heel_strike"] < 0.0 and extension["step"] < -1.0   # heel lower, short steps
    # the heel meets the belt about one tolerance below its physiological terminal-swing height
    assert ref["heel_strike"] < 2.2 * TOLERANCES["heel_strike"]
