"""Product of exponentials and body Jacobians against closed forms and finite differences."""

import casadi as ca
import numpy as np
import pytest

from ioc_envs.envs.manipulation import kinematics as kin
from ioc_envs.envs.manipulation.dynamics import ArmGeometry
from ioc_envs.errors import SpecError


def _random_chain(rng, n=4) -> kin.Chain:
    twists = [kin.revolute_twist(rng.standard_normal(3), rng.standard_normal(3)) for _ in range(n)]
    home = np.eye(4)
    home[:3, :3] = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    if np.linalg.det(home[:3, :3]) < 0:
        home[:3, 0] *= -1
    home[:3, 3] = rng.standard_normal(3)
    return kin.Chain(tuple(map(tuple, twists)), tuple(map(tuple, home)))


def _fd_body_twists(chain, theta, h=1e-6):
    g_inv = np.linalg.inv(kin.forward(chain, theta))
    cols = []
    for e in np.eye(chain.n_joints):
        dg = (kin.forward(chain, theta + h * e) - kin.forward(chain, theta - h * e)) / (2 * h)
        cols.append(kin.vee(g_inv @ dg))
    return np.column_stack(cols)


def test_arm_forward_kinematics_matches_closed_forms():
    geom = ArmGeometry(shoulder=(0.0, -0.2, 0.0), upper_arm=0.3, forearm=0.33)
    arm, s = geom.chain(), np.array(geom.shoulder)
    reach = geom.upper_arm + geom.forearm
    np.testing.assert_allclose(kin.forward(arm, np.zeros(4))[:3, 3], s - [0, 0, reach], atol=1e-15)
    t = 0.7
    # flexion swings the straight arm forward in the sagittal plane, abduction outward (to -y)
    np.testing.assert_allclose(kin.forward(arm, [t, 0, 0, 0])[:3, 3], s + reach * np.array([np.sin(t), 0, -np.cos(t)]),
                               atol=1e-14)
    np.testing.assert_allclose(kin.forward(arm, [0, t, 0, 0])[:3, 3], s + reach * np.array([0, -np.sin(t), -np.cos(t)]),
                               atol=1e-14)
    # the elbow moves the forearm about the elbow; rotation about the hanging arm moves nothing
    elbow = s - [0, 0, geom.upper_arm]
    np.testing.assert_allclose(kin.forward(arm, [0, 0, 0, t])[:3, 3],
                               elbow + geom.forearm * np.array([np.sin(t), 0, -np.cos(t)]), atol=1e-14)
    np.testing.assert_allclose(kin.forward(arm, [0, 0, t, 0])[:3, 3], s - [0, 0, reach], atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_body_jacobian_is_the_derivative_of_the_forward_kinematics(seed):
    rng = np.random.default_rng(seed)
    chain, theta = _random_chain(rng), rng.uniform(-np.pi, np.pi, 4)
    np.testing.assert_allclose(kin.body_jacobian(chain, theta), _fd_body_twists(chain, theta), atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1])
def test_jacobian_derivative_lie_brackets_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    chain, theta, h = _random_chain(rng), rng.uniform(-np.pi, np.pi, 4), 1e-6
    fd = np.stack([(kin.body_jacobian(chain, theta + h * e) - kin.body_jacobian(chain, theta - h * e)) / (2 * h)
                   for e in np.eye(4)], axis=2)
    np.testing.assert_allclose(kin.body_jacobian_derivative(chain, theta), fd, atol=1e-8)


def test_casadi_and_numpy_share_one_definition():
    rng = np.random.default_rng(3)
    chain, theta = _random_chain(rng), rng.uniform(-np.pi, np.pi, 4)
    q = ca.SX.sym("q", 4)
    fn = ca.Function("k", [q], [kin.forward(chain, q, kin.CASADI), kin.body_jacobian(chain, q, kin.CASADI)])
    g, J = (np.asarray(v) for v in fn(theta))
    np.testing.assert_allclose(g, kin.forward(chain, theta), atol=1e-14)
    np.testing.assert_allclose(J, kin.body_jacobian(chain, theta), atol=1e-14)


def test_bad_twists_and_frames_raise():
    with pytest.raises(SpecError, match="non-zero"):
        kin.revolute_twist((0, 0, 0), (0, 0, 0))
    with pytest.raises(SpecError, match="3-vector"):
        kin.revolute_twist((0, 0, np.nan), (0, 0, 0))
    with pytest.raises(SpecError, match="unit revolute"):
        kin.Chain(((0, 0, 1, 0, 0, 1),), tuple(map(tuple, np.eye(4))))
    with pytest.raises(SpecError, match="homogeneous"):
        kin.Chain((tuple(kin.revolute_twist((0, 0, 1), (0, 0, 0))),), tuple(map(tuple, 2 * np.eye(4))))
