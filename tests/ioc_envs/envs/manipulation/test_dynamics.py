"""(P1-16) and its derivatives (3), (4), (7), (8) against CasADi autodiff and finite differences."""

import casadi as ca
import numpy as np
import pytest

from ioc_envs.envs.manipulation.dynamics import RANK_TOL, ArmGeometry, ChainModel, ObjectGeometry, pinv_derivative
from ioc_envs.envs.manipulation.kinematics import body_jacobian, forward, pose_error
from ioc_envs.errors import ConfigError, DataError

POSTURE, OBJECT = np.array([0.4, 0.2, 0.3, 1.5]), np.array([0.5, -1.2, 0.0, 0.0])


@pytest.fixture(scope="module")
def model() -> ChainModel:
    return ChainModel.build(ArmGeometry(), ObjectGeometry(), POSTURE, OBJECT)


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return np.r_[POSTURE, OBJECT] + rng.uniform(-0.3, 0.3, (n, 8)), rng.standard_normal((n, 4))


def test_handle_frame_is_the_grip_frame_at_the_nominal_posture(model):
    x = np.r_[POSTURE, OBJECT]
    flange = model.flange(x)
    assert np.allclose(flange[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)     # level, yaw pi
    assert max(model.closure_error(x, flange)) < 1e-12


def test_pinv_derivative_matches_finite_differences_and_autodiff():
    rng = np.random.default_rng(0)
    A, h = rng.standard_normal((6, 4)), 1e-6
    D = pinv_derivative(A)
    fd = np.zeros_like(D)
    for k in range(6):
        for col in range(4):
            E = np.zeros((6, 4))
            E[k, col] = h
            fd[:, :, k, col] = (np.linalg.pinv(A + E) - np.linalg.pinv(A - E)) / (2 * h)
    np.testing.assert_allclose(D, fd, atol=1e-7)
    S = ca.SX.sym("A", 6, 4)
    P = ca.solve(S.T @ S, S.T)                                 # (A'A)^-1 A', differentiated by CasADi
    jac = np.asarray(ca.Function("j", [S], [ca.jacobian(ca.vec(P), ca.vec(S))])(A))
    # CasADi vectorises column-major: vec(P)[i + 4 j] = P_ij, vec(A)[k + 6 l] = A_kl
    i, j, k, col = np.ix_(range(4), range(6), range(6), range(4))
    np.testing.assert_allclose(jac[i + 4 * j, k + 6 * col], D, atol=1e-10)


def test_step_matches_the_casadi_dynamics(model):
    X, U = ca.SX.sym("x", 8), ca.SX.sym("u", 4)
    f = ca.Function("f", [X, U], [model.casadi_dynamics(X, U)])
    for x, u in zip(*_states(5, 1)):
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), model.step(x, u), atol=1e-13)
        # the object joints follow the least-squares solution of J_o xo_dot = J_h u (P1-14, P1-15)
        J_o, J_h = body_jacobian(model.obj, x[4:]), body_jacobian(model.arm, x[:4])
        lsq = np.linalg.lstsq(J_o, J_h @ u, rcond=None)[0]
        np.testing.assert_allclose((model.step(x, u)[4:] - x[4:]) / model.dt, lsq, atol=1e-12)


def test_jacobians_match_autodiff_and_finite_differences(model):
    X, U = ca.SX.sym("x", 8), ca.SX.sym("u", 4)
    f = model.casadi_dynamics(X, U)
    auto = ca.Function("d", [X, U], [ca.jacobian(f, X), ca.jacobian(f, U)])
    h = 1e-6
    for x, u in zip(*_states(5, 2)):
        A, B = model.jacobians(x, u)
        A_ad, B_ad = (np.asarray(v) for v in auto(x, u))
        np.testing.assert_allclose(A, A_ad, atol=1e-11)
        np.testing.assert_allclose(B, B_ad, atol=1e-12)
        fd = np.column_stack([(model.step(x + h * e, u) - model.step(x - h * e, u)) / (2 * h) for e in np.eye(8)])
        np.testing.assert_allclose(A, fd, atol=1e-8)
        # the structure of the addendum: identity on x_h, f_h and f_o only in the object rows
        np.testing.assert_array_equal(A[:4], np.eye(8)[:4])


def test_rank_loss_is_detected(model):
    stretched = np.r_[POSTURE, 0.5, 0.0, 0.0, 0.1]     # joints 2, 3 at 0: three parallel axes in one plane
    assert model.rank_margin(stretched[4:]) < RANK_TOL
    with pytest.raises(DataError, match="loses column rank"):
        model.step(stretched, np.ones(4))
    with pytest.raises(DataError, match="loses column rank"):
        model.jacobians(stretched, np.ones(4))
    assert model.rank_margin(OBJECT) > 1e-2


def test_flange_closes_the_chain_anywhere(model):
    x = _states(1, 3)[0][0]
    flange = model.flange(x)
    g_h, g_o = forward(model.arm, x[:4]), flange @ forward(model.obj, x[4:])
    assert max(pose_error(g_h, g_o)) < 1e-12


def test_bad_input_raises(model):
    with pytest.raises(DataError, match="8 finite"):
        model.step(np.full(8, np.nan), np.zeros(4))
    with pytest.raises(ConfigError, match="upper_arm"):
        ArmGeometry(upper_arm=-0.3)
    with pytest.raises(ConfigError, match="3 lengths"):
        ObjectGeometry(links=(0.2, 0.2))
