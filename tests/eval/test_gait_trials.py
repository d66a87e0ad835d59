"""The agents of Table P3-7's closed loop: the therapists' heuristic rules (Table P3-6) and random adaptation."""

import numpy as np
import pytest

from eval.gait_trials import RandomAdaptation, TherapistRules
from ioc_envs import ConfigError
from ioc_envs.envs.gait.settings import LOWER, SETTING_NAMES
from ioc_envs.envs.gait_settings import adaptation

MIDDLE = np.array([41.0, 3.0, 60.0, 3.0, 1.8, 0.45, 25.0])
NOT_PHYSIOLOGICAL = {"ratings": np.array([3, 2, 3, 3]), "settings": MIDDLE}


def moved(action):
    """(setting name, +1/-1) of a discrete action, decoded by the env."""
    change = adaptation(action)
    k = int(np.flatnonzero(change)[0])
    return SETTING_NAMES[k], int(np.sign(change[k]))


def test_the_rules_apply_table_p3_6_setting_after_setting():
    """Scenario 9 (Table P3-6): hip ROM down, hip offset up, speed up, then again from the start."""
    agent = TherapistRules()
    agent.begin(9)
    moves = [moved(agent.act(None, NOT_PHYSIOLOGICAL)) for _ in range(4)]
    assert moves == [("hip_rom", -1), ("hip_offset", +1), ("speed", +1), ("hip_rom", -1)]


def test_the_rules_skip_a_setting_at_its_limit_and_stop_at_a_physiological_rating():
    agent = TherapistRules()
    agent.begin(4)                                   # hip ROM down, hip offset down
    at_limit = {"ratings": np.array([1, 2, 3, 3]), "settings": np.r_[LOWER[0], MIDDLE[1:]]}
    assert [moved(agent.act(None, at_limit)) for _ in range(2)] == [("hip_offset", -1)] * 2
    assert agent.act(None, {"ratings": np.array([1, 1, 1, 1]), "settings": LOWER}) == 0   # nothing left to do
    assert agent.act(None, {"ratings": np.array([3, 3, 3, 3]), "settings": MIDDLE}) == 0  # physiological: stop
    with pytest.raises(ConfigError, match="scenario"):
        agent.begin(None)


def test_random_adaptation_is_seeded_and_draws_every_option():
    a, b = RandomAdaptation(5), RandomAdaptation(5)
    first = [a.act(None, {}) for _ in range(600)]
    assert first == [b.act(None, {}) for _ in range(600)]
    counts = np.bincount(first, minlength=15)
    assert len(counts) == 15 and counts.min() > 0    # each of the 15 options (P3 §5), about 40 times


def test_the_bayesian_agent_takes_the_move_of_largest_upper_confidence_bound():
    """GP-UCB: the posterior of scikit-learn's GP with the same fixed kernel, and its argmax among the moves."""
    gp = pytest.importorskip("sklearn.gaussian_process")
    kernels = pytest.importorskip("sklearn.gaussian_process.kernels")
    from eval.gait_trials import BayesianAdaptation
    from ioc_envs.envs.gait.settings import normalise

    agent = BayesianAdaptation()
    agent.begin(1)
    trial = [(MIDDLE, [2, 2, 3, 2]), (MIDDLE + [3, 0, 0, 0, 0, 0, 0], [3, 2, 3, 2]),
             (MIDDLE + [3, 0, 3, 0, 0, 0, 0], [3, 3, 3, 2])]
    for settings, ratings in trial:
        action = agent.act(None, {"settings": settings, "ratings": np.array(ratings)})
    x = normalise(np.array([s for s, _ in trial]))
    y = np.array([sum(r) for _, r in trial], dtype=float)
    model = gp.GaussianProcessRegressor(kernels.ConstantKernel(9.0, "fixed") * kernels.RBF(0.15, "fixed")
                                        + kernels.WhiteKernel(1.0, "fixed"), optimizer=None).fit(x, y - y.mean())
    last = trial[-1][0]
    moves = [(a, last + adaptation(a)) for a in range(1, 15)]
    candidates = normalise(np.array([s for _, s in moves]))
    mean, std = model.predict(candidates, return_std=True)
    # scikit-learn's std includes the white noise of a new observation; the agent's is of the latent sum
    latent = np.sqrt(np.maximum(std ** 2 - 1.0, 0.0))
    ours_mean, ours_std = agent.posterior(candidates)
    np.testing.assert_allclose(ours_mean, mean + y.mean(), atol=1e-9)
    np.testing.assert_allclose(ours_std, latent, atol=1e-6)
    assert action == moves[int(np.argmax(mean + 2.0 * latent))][0]
    assert agent.act(None, {"settings": last, "ratings": np.array([3, 3, 3, 3])}) == 0
