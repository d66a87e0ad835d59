"""Gait metrics of P3 §5 (P3-8, P3-9, P3-10, Cases 1-3) against the definitions written out."""

import numpy as np

from eval.metrics import adaptation_cases, good_bad_accuracy, pairwise_reward_differences, steady_state_errors


def test_pairwise_reward_differences_are_the_double_means_of_p3_8():
    rng = np.random.default_rng(0)
    rewards, ratings = rng.standard_normal(30), rng.integers(1, 4, 30)
    got = pairwise_reward_differences(rewards, ratings)
    for (n, m), value in got.items():
        pairs = [rewards[i] - rewards[j] for i in range(30) for j in range(30) if ratings[i] == n and ratings[j] == m]
        assert np.isclose(value, np.mean(pairs))
    assert set(got) == {(3, 2), (3, 1), (2, 1)}
    # perfect rewards (P3-8: "then the difference is n - m")
    perfect = pairwise_reward_differences(ratings.astype(float), ratings)
    assert perfect == {(3, 2): 1.0, (3, 1): 2.0, (2, 1): 1.0}


def test_good_bad_accuracy_counts_ordered_pairs():
    rewards = np.array([3.0, 1.0, 2.0, 0.0])
    good = np.array([True, True, False, False])
    # pairs (good, bad): (3,2) (3,0) (1,2) (1,0) -> 3 of 4 ordered
    assert good_bad_accuracy(rewards, good) == 0.75
    assert np.isnan(good_bad_accuracy(rewards, np.ones(4, bool)))


def test_steady_state_errors_are_mean_absolute_errors_per_setting():
    np.testing.assert_allclose(steady_state_errors([[0.1, 0.5], [0.3, 0.5]], [[0.0, 0.4], [0.0, 0.7]]), [0.2, 0.15])


def test_cases_of_p3_5_1():
    steps = np.array([0.1, 0.1])
    deviations = np.array([[0.3, 0.0], [0.3, 0.0], [0.0, -0.2], [0.1, 0.3], [0.0, 0.0], [0.0, 0.0]])
    #           setting 0 up (case 1), setting 0 down (case 2), stop (case 3), setting 0 up for a setting-1 deviation
    #           (case 3), at the IPG: stop, setting 1 up
    actions = [1, 2, 0, 1, 0, 3]
    c = adaptation_cases(actions, deviations, steps)
    np.testing.assert_allclose(c["case1"], [0.5, 0.0])
    np.testing.assert_allclose(c["case2"], [0.5, 0.0])
    np.testing.assert_allclose(c["case3"], [0.0, 1.0])
    assert c["no_adaptation"] == 0.5
    np.testing.assert_allclose(c["overall"], [0.25, 0.25, 0.5])
