"""Motion-capture recordings: reactive part after 1.4 s, measurement noise, the smoothing filter."""

import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError
from ioc_envs.envs.manipulation.recording import REACTIVE_START, kalman_random_walk, reactive_offsets

ENV = "ioc_envs/ManipulationChain-v0"


def unscented_random_walk(y, sigma_m, sigma_p, kappa=2.0):
    """A scalar unscented Kalman filter (Julier & Uhlmann) with the static process model x+ = x + w
    and the measurement y = x + v, written from its definition: sigma points, transform, update."""
    x, P, out = y[0], sigma_m ** 2, [y[0]]
    n = 1
    weights = np.array([kappa / (n + kappa), 0.5 / (n + kappa), 0.5 / (n + kappa)])
    for obs in y[1:]:
        spread = np.sqrt((n + kappa) * P)
        points = np.array([x, x + spread, x - spread])          # propagate through x+ = x: unchanged
        x_pred = weights @ points
        P_pred = weights @ (points - x_pred) ** 2 + sigma_p ** 2
        spread = np.sqrt((n + kappa) * P_pred)
        points = np.array([x_pred, x_pred + spread, x_pred - spread])
        y_pred = weights @ points                                # measurement model y = x
        P_yy = weights @ (points - y_pred) ** 2 + sigma_m ** 2
        P_xy = weights @ ((points - x_pred) * (points - y_pred))
        gain = P_xy / P_yy
        x, P = x_pred + gain * (obs - y_pred), P_pred - gain * P_yy * gain
        out.append(x)
    return np.array(out)


def test_the_filter_is_the_unscented_filter_of_the_static_model():
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.standard_normal(200)) * 0.01 + 0.003 * rng.standard_normal(200)
    np.testing.assert_allclose(kalman_random_walk(y[:, None], 0.003, 0.002)[:, 0],
                               unscented_random_walk(y, 0.003, 0.002), atol=1e-14)


def test_reactive_part_starts_at_1_4_s():
    t = np.arange(120) * 0.0185
    delta = reactive_offsets(t, np.eye(4)[:2], np.random.default_rng(0))
    assert np.all(delta[t <= REACTIVE_START] == 0) and np.abs(delta[t > REACTIVE_START + 0.1]).max() > 1e-3
    assert np.all(delta[:, 2:] == 0)                          # along the given directions only


@pytest.fixture(scope="module")
def recorded():
    kw = {"horizon": 5}
    mocap = ioc_envs.demonstrations(ENV, 1, seed=0, recording="mocap", **kw)[0]
    clean = ioc_envs.demonstrations(ENV, 1, seed=0, **kw)[0]
    return ioc_envs.params(ENV, **kw), mocap, clean


def test_recordings_follow_the_dynamics_and_deviate_mostly_after_the_reactive_start(recorded):
    p, mocap, clean = recorded
    spec = p.spec()
    (X, U), = spec.unpack([mocap])                              # a trajectory of the spec (dynamics checked)
    Xc = spec.states(clean)
    np.testing.assert_allclose(U, np.diff(X[:, :4], axis=0) / p.dt, atol=1e-9)   # finite differences of angles
    t = np.arange(len(X)) * p.dt
    early = np.sqrt(np.mean((X[t < 1.2] - Xc[t < 1.2]) ** 2))
    late = np.sqrt(np.mean((X[t > REACTIVE_START + 0.2] - Xc[t > REACTIVE_START + 0.2]) ** 2))
    assert early < np.radians(1.0) and late > 3 * early


def test_mocap_refuses_the_other_noise_model():
    with pytest.raises(ConfigError, match="own noise model"):
        ioc_envs.demonstrations(ENV, 1, seed=0, recording="mocap", sigma_u=0.1, horizon=5)
    with pytest.raises(ConfigError, match="recording"):
        ioc_envs.params(ENV, recording="video")
