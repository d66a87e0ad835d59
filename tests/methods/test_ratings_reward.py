"""ratings-reward (P3 §3-§4): the reward program (P3-5), the steady-state model (P3-7), the control law (P3-6)."""

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import DataError, Ratings, UnsupportedProblemError
from methods.ratings_reward import RatingsPolicy, fit_reward

SPEC = "ioc_envs/GaitSettings-v0"
N_PER_PHASE = 6


def quadratic_reward_data(n, seed=0, noise=0.0):
    """Ratings from a known concave quadratic reward per phase (terciles -> ratings 1, 2, 3)."""
    rng = np.random.default_rng(seed)
    truth = []
    for _ in range(4):
        a = rng.standard_normal((N_PER_PHASE, N_PER_PHASE))
        truth.append((-(a @ a.T / N_PER_PHASE + 0.3 * np.eye(N_PER_PHASE)), rng.standard_normal(N_PER_PHASE)))
    x = rng.standard_normal((n, 4 * N_PER_PHASE))
    blocks = np.split(x, 4, axis=1)
    reward = np.stack([0.5 * np.einsum("ij,jk,ik->i", xj, W, xj) + xj @ w for xj, (W, w) in zip(blocks, truth)], 1)
    reward += noise * rng.standard_normal(reward.shape)
    cuts = np.quantile(reward, [1 / 3, 2 / 3], axis=0)
    labels = 1 + (reward > cuts[0]).astype(int) + (reward > cuts[1]).astype(int)
    spec = ioc_envs.spec(SPEC)
    lo, hi = spec.state_bounds
    settings = lo + rng.uniform(0, 1, (n, 7)) * (hi - lo)
    return Ratings(x, labels, ["therapist-1"] * n, settings), reward


def learned_rewards(result, features):
    x = (features - result.params["feature_mean"]) / result.params["feature_std"]
    out = []
    for j, phase in enumerate(("HS", "MS", "TO", "SW")):
        xj = x[:, j * N_PER_PHASE:(j + 1) * N_PER_PHASE]
        W, w, b = result.params[f"W_{phase}"], result.params[f"w_{phase}"], result.params[f"b_{phase}"]
        out.append(np.array([0.5 * v @ W @ v + w @ v + b for v in xj]))
    return np.stack(out, 1)


def good_bad_accuracy(reward, good):
    """(P3-9), written out: the share of (good, bad) pairs ordered correctly."""
    pairs = correct = 0
    for i in np.flatnonzero(good):
        for j in np.flatnonzero(~good):
            pairs += 1
            correct += reward[i] > reward[j]
    return correct / pairs


@pytest.fixture(scope="module")
def binary_fit():
    data, _ = quadratic_reward_data(700)
    train = data.select(np.arange(500))
    return data, methods.make("ratings-reward", features="all", scale=2).fit(ioc_envs.spec(SPEC), train, seed=0)


def test_the_reward_hessians_are_negative_definite(binary_fit):
    _, result = binary_fit
    assert result.status == "optimal"
    for phase in ("HS", "MS", "TO", "SW"):
        eig = np.linalg.eigvalsh(result.params[f"W_{phase}"])
        assert eig.max() <= -0.999e-3                     # W <= -margin I (P3-5f)
    assert result.data_used["ratings"] == 2000 and result.data_used["rated_samples"] == 500


def test_binary_ratings_of_a_known_quadratic_reward_recover_its_ranking(binary_fit):
    """P3-9 on 200 held-out samples, noise-free ratings: at least 95 % of the good/bad pairs ordered."""
    data, result = binary_fit
    held_out = np.arange(500, 700)
    reward = learned_rewards(result, data.features[held_out])
    for j in range(4):
        good = data.labels[held_out, j] == 3
        assert good_bad_accuracy(reward[:, j], good) >= 0.95


def test_three_ratings_order_the_rewards_of_noisy_ratings():
    """(P3-8) on held-out noisy ratings: the mean reward differences of ratings 3-1, 3-2, 2-1 are positive."""
    data, _ = quadratic_reward_data(600, seed=1, noise=0.5)
    train = data.select(np.arange(450))
    result = methods.make("ratings-reward", features="all", scale=3).fit(ioc_envs.spec(SPEC), train, seed=0)
    held_out = np.arange(450, 600)
    reward = learned_rewards(result, data.features[held_out])
    for j in range(4):
        labels = data.labels[held_out, j]
        mean = {k: reward[labels == k, j].mean() for k in (1, 2, 3)}
        assert mean[3] > mean[2] > mean[1]


def test_the_reward_program_has_the_same_optimum_with_a_second_solver():
    """(P3-5) on one phase: Clarabel's W, w, b give the objective SCS reaches independently."""
    import cvxpy as cp

    data, _ = quadratic_reward_data(120, seed=2)
    raw = data.features[:, :N_PER_PHASE]
    x = (raw - raw.mean(0)) / raw.std(0)
    labels, lam, margin = data.labels[:, 0], 0.1, 1e-3
    W, w, b, status = fit_reward(x, labels, 3, lam, margin)

    def objective(W, w, b):
        r = 0.5 * np.einsum("ij,jk,ik->i", x, W, x) + x @ w + b
        hinge = sum(np.maximum(0, 1 - np.where(labels > l + 0.5, 1, -1) * (r - l - 0.5)).sum() for l in (1, 2))
        return hinge + lam * (np.abs(W).sum() + np.abs(w).sum())

    Wv, wv, bv = cp.Variable((N_PER_PHASE, N_PER_PHASE), symmetric=True), cp.Variable(N_PER_PHASE), cp.Variable()
    r = cp.hstack([0.5 * cp.sum(cp.multiply(np.outer(xi, xi), Wv))
                   for xi in x]) + x @ wv + bv
    hinge = sum(cp.sum(cp.pos(1 - cp.multiply(np.where(labels > l + 0.5, 1.0, -1.0), r - l - 0.5))) for l in (1, 2))
    problem = cp.Problem(cp.Minimize(hinge + lam * (cp.sum(cp.abs(Wv)) + cp.norm1(wv))),
                         [Wv << -margin * np.eye(N_PER_PHASE)])
    problem.solve(solver="SCS", eps=1e-8, max_iters=50000)
    assert status == "optimal"
    assert objective(W, w, b) == pytest.approx(problem.value, rel=1e-4, abs=1e-4)


def test_the_steady_state_model_is_least_squares_for_a_small_weight():
    """(P3-7) with lambda_2 -> 0: numpy's least squares of s on [x, 1]."""
    data, _ = quadratic_reward_data(300, seed=3)
    result = methods.make("ratings-reward", features="all", lam_steady=1e-8).fit(ioc_envs.spec(SPEC), data, seed=0)
    x = (data.features - data.features.mean(0)) / data.features.std(0)
    lo, hi = ioc_envs.spec(SPEC).state_bounds
    s = (data.settings - lo) / (hi - lo)
    coef = np.linalg.lstsq(np.c_[x, np.ones(len(x))], s, rcond=None)[0]
    np.testing.assert_allclose(result.params["M"], coef[:-1].T, atol=1e-5)
    np.testing.assert_allclose(result.params["m"], coef[-1], atol=1e-5)


def test_the_control_law_selects_one_setting_and_stops_within_beta():
    """(P3-6) and the selection of P3 §4.4 on a hand-made model: one phase, two settings."""
    W, w = [-np.eye(2)], [np.array([1.0, 0.0])]
    M, m = np.array([[0.5, 0.0], [0.0, 0.2]]), np.array([0.1, 0.3])
    policy = RatingsPolicy(W, w, M, m, np.zeros(2), np.ones(2), np.arange(2), alpha=1.0, beta=0.05)
    x, s = np.array([0.2, 0.4]), np.array([0.3, 0.3])
    # by hand: Wx + w = (0.8, -0.4); alpha (Wx + w) + x = (1.0, 0.0); M (.) + m - s = (0.3, 0.0)
    np.testing.assert_allclose(policy.adaptation(x, s), [0.3, 0.0], atol=1e-12)
    assert policy.action(x, s) == 1                           # setting 0 up
    assert policy.action(x, s + np.array([0.4, 0.0])) == 2    # setting 0 down
    assert policy.action(x, np.array([0.58, 0.3])) == 0       # |ds| = 0.02 <= beta: stop
    action, _ = policy.predict(np.r_[x, s])
    assert action == 1


def test_only_settings_problems_and_ratings_with_settings_are_accepted():
    est = methods.make("ratings-reward", features="all")
    data, _ = quadratic_reward_data(50)
    with pytest.raises(DataError, match="kinematic features need"):
        methods.make("ratings-reward").fit(ioc_envs.spec(SPEC), data)
    lq = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")
    assert not est.supports(lq) and "settings" in est.unsupported_reason(lq)
    with pytest.raises(UnsupportedProblemError, match="settings"):
        est.fit(lq, data)
    no_settings = Ratings(data.features, data.labels, data.raters)
    with pytest.raises(DataError, match="settings"):
        est.fit(ioc_envs.spec(SPEC), no_settings)
    with pytest.raises(DataError, match="Ratings container"):
        est.fit(ioc_envs.spec(SPEC), [np.zeros(3)])
    with pytest.raises(ioc_envs.ConfigError, match="scale"):
        methods.make("ratings-reward", features="all", scale=4)


@pytest.mark.slow
@pytest.mark.xfail(reason="issue 15 open: the control law reaches a physiological gait in 12 of 26 trials on test-03, "
                          "-05, -08 (APT 5.6), not in all: the subjects' individual physiological settings are "
                          "invisible to a population model (measurements in methods/ratings_reward.py)",
                   strict=False)
def test_the_closed_loop_reaches_a_physiological_gait():
    """P3 §6 / Table P3-7: trained on training subjects' ratings (S = 2), no data of the test subject."""
    from ioc_envs.envs.gait.collection import collect_ratings
    from ioc_envs.envs.gait.scenarios import available

    data = collect_ratings(seed=0)
    result = methods.make("ratings-reward", scale=2).fit(ioc_envs.spec(SPEC), data, seed=0)
    env = gym.make(SPEC)
    adaptations, reached = [], []
    for name in ("test-03", "test-05", "test-08"):
        for scenario in available(name):
            obs, info = env.reset(seed=scenario, options={"subject": name, "scenario": scenario})
            done = False
            while not done and not info["physiological"]:
                action, _ = result.policy.predict(obs)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            reached.append(info["physiological"])
            adaptations.append(info["adaptations"])
    assert np.mean(reached) == 1.0 and np.median(adaptations) < 10


def test_without_the_definiteness_constraint_the_reward_may_be_indefinite():
    """The baseline of item 5: (P3-5) without (P3-5f) on ratings of a saddle reward finds a positive curvature."""
    rng = np.random.default_rng(4)
    x = rng.standard_normal((150, 4 * N_PER_PHASE))
    saddle = x[:, 0] ** 2 - x[:, 1] ** 2
    labels = np.repeat((1 + (saddle > np.median(saddle)).astype(int))[:, None], 4, axis=1)
    data = Ratings(x, labels, ["t"] * 150, ioc_envs.spec(SPEC).state_bounds[0] + np.zeros((150, 7)), scale=2)
    free = methods.make("ratings-reward", features="all", concave=False).fit(ioc_envs.spec(SPEC), data, seed=0)
    concave = methods.make("ratings-reward", features="all").fit(ioc_envs.spec(SPEC), data, seed=0)
    assert np.linalg.eigvalsh(free.params["W_HS"]).max() > 0.1
    assert np.linalg.eigvalsh(concave.params["W_HS"]).max() <= -0.999e-3
