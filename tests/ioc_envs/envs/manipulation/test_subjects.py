"""The three synthetic subjects: the features of Figure P1-4 and the constraint pattern of Table P1-1."""

import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError
from ioc_envs.envs.manipulation.chain_env import ManipulationChainParams
from ioc_envs.envs.manipulation.kinematics import body_jacobian
from ioc_envs.envs.manipulation.subjects import DEFAULT_TARGET, closure_directions, subject, weights_with_cheap_directions

ENV = "ioc_envs/ManipulationChain-v0"


def test_weights_follow_figure_p1_4():
    Qs = [np.array(subject(i).Q) for i in (1, 2, 3)]
    scales = [np.abs(Q).max() for Q in Qs]
    np.testing.assert_allclose(np.log10(scales), np.log10([2e-2, 2e-3, 2e-6]), atol=1e-12)   # about 1e-2, 1e-3, 1e-6
    for i in (1, 2, 3):
        R = np.array(subject(i).R)
        assert np.isclose(np.trace(R), 1.0) and np.isclose(R[3, 3], 0.2)                     # R44 = 0.2 for all
        assert np.linalg.eigvalsh(R).min() > 0 and np.linalg.eigvalsh(np.array(subject(i).Q)).min() > 0
    shoulder = np.array([np.diag(subject(i).R)[:3] for i in (1, 2, 3)])
    assert np.ptp(shoulder, axis=0).max() > 0.05                                  # R11..R33 differ between subjects


def test_cheap_directions_keep_the_chain_closed():
    sub = subject(2)
    V = closure_directions(sub.arm, sub.posture, np.r_[DEFAULT_TARGET, 0.0, 0.0])
    model = ManipulationChainParams(subject=2, horizon=2).model()
    J_h = body_jacobian(model.arm, np.array(sub.posture))
    J_o = body_jacobian(model.obj, np.r_[DEFAULT_TARGET, 0.0, 0.0])
    # J_h v is a twist the object makes exactly: J_o (J_o^+ J_h v) = J_h v
    np.testing.assert_allclose(J_o @ np.linalg.lstsq(J_o, J_h @ V.T, rcond=None)[0], J_h @ V.T, atol=1e-12)
    R = weights_with_cheap_directions((0.3, 0.2, 0.25), V, 1e-4)
    assert np.allclose(np.sort(np.linalg.eigvalsh(V @ R @ V.T)), np.linalg.eigvalsh(V @ R @ V.T)[0], rtol=1e-9)
    assert np.isclose(np.trace(R), 1.0) and np.isclose(R[3, 3], 0.2)


def test_unknown_subject_raises():
    with pytest.raises(ConfigError, match="subject"):
        subject(0)


def _active(p, plans):
    """Per constraint group (angle, velocity, acceleration) x (shoulder, elbow): corrections where a limit is active."""
    ang, v, a = np.array(p.angle_limits), np.array(p.velocity_limits), np.array(p.acceleration_limits)
    counts = np.zeros((3, 2), dtype=int)
    for plan in plans:
        X, U = plan.states, plan.inputs
        acc = np.diff(np.vstack([np.zeros(4), U]), axis=0) / p.dt
        hits = [((X[:, :4] <= ang[:, 0] + 1e-7) | (X[:, :4] >= ang[:, 1] - 1e-7)).any(axis=0),
                (np.abs(U) >= v - 1e-7).any(axis=0), (np.abs(acc) >= a - 1e-5).any(axis=0)]
        for g, hit in enumerate(hits):
            counts[g] += [hit[:3].any(), hit[3]]
    return counts


@pytest.mark.slow
@pytest.mark.parametrize("number", [1, 2, 3])
def test_shoulder_limits_are_active_and_elbow_limits_are_not(number):
    """Table P1-1's pattern on the 15 corrections of a subject (1.2 s each)."""
    p = ioc_envs.params(ENV, subject=number, horizon=5, demo_seconds=1.2)
    expert = p.expert()
    plans = [expert.record(x0) for x0 in ioc_envs.initial_states(ENV, 15, seed=number, subject=number, horizon=5)]
    counts = _active(p, plans)
    assert (counts[:, 0] > 0).all() and (counts[:, 1] == 0).all(), counts
