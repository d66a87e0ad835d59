"""Recovery of a synthetic driver's Q, R from 30 min of its drive (issue 16, Tests; the findings in
:mod:`methods.kalman_inverse.estimators`, "Recovery from the synthetic drivers").

Driver 3 of Table P4-3 is the one whose drive stays inside the driver model (no input reaches the
vehicle's limits).  Its inputs follow the model: the maximiser of the driver's own conditional
likelihood :math:`\\sum_k\\log p(u_k|K_ke_k, \\Sigma_k)` (P4-8), written here with scipy and the
package's data path (:func:`~methods.kalman_inverse.data.step_data`), lies within four standard
errors (observed information) of the truth in every parameter.  The thesis' likelihood (P4-11)
adds the slack term :math:`\\log p(v_k|0, R)`, which a driver of (P4-8) does not satisfy (its
slack is the closed loop's, not N(0, R)), so Variant I (ML, priors off) recovers only
:math:`q_{11}`; and Variant II's :math:`\\Gamma` at the nominal state has no centerline row, so
its :math:`r_{11}` goes to the floor whenever :math:`\\hat E_{11} \\ge \\hat V_{11} + \\hat W_{11}`.
"""

import numpy as np
import pytest
from scipy.optimize import minimize

import ioc_envs
import methods
from ioc_envs.envs.driving.drivers import DRIVERS, kalman_gain
from ioc_envs.envs.driving.vehicle import INPUT_LIMITS
from methods.kalman_inverse.constraints import EPS_LAMBDA
from methods.kalman_inverse.data import nominal_jacobian, step_data

ENV = "ioc_envs/DrivingTrack-v0"
TRUE = DRIVERS["driver3"]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def drive():
    return ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", minutes=30.0)[0]


def _matrices(x):
    """(q11, q22, r11, r22, r23, r33) -> Q, R of the traffic-free requirements (r12 = r13 = 0)."""
    return np.diag(x[:2]), np.array([[x[2], 0, 0], [0, x[3], x[4]], [0, x[4], x[5]]])


def _conditional_loglik(x, u, e, J) -> float:
    Q, R = _matrices(x)
    if min(np.linalg.eigvalsh(Q).min(), np.linalg.eigvalsh(R).min()) <= 0:
        return -np.inf
    _, K, Sigma = kalman_gain(J, Q, R)
    r = u - np.einsum("kab,kb->ka", K, e)
    chol = np.linalg.cholesky(Sigma)
    z = np.linalg.solve(chol, r[..., None])[..., 0]
    return float(-0.5 * np.sum(z ** 2) - np.log(np.diagonal(chol, axis1=1, axis2=2)).sum()
                 - len(u) * np.log(2 * np.pi))


def test_driver3_stays_inside_the_model(drive):
    assert drive.steps == 3600
    assert np.all(np.abs(drive.inputs) < np.asarray(INPUT_LIMITS))        # never clipped


def test_driver3_inputs_follow_the_driver_model(drive):
    data = step_data([drive], TRUE.theta, reduced=True)
    truth = np.array([TRUE.Q[0, 0], TRUE.Q[1, 1], TRUE.R[0, 0], TRUE.R[1, 1], TRUE.R[1, 2], TRUE.R[2, 2]])
    scale = np.abs(truth)

    def negative(y):
        return -_conditional_loglik(y * scale, data.u, data.e, data.J) / data.count

    fit = minimize(negative, np.full(6, 1.1), method="Nelder-Mead",
                   options={"maxiter": 4000, "xatol": 1e-8, "fatol": 1e-12})
    x = fit.x * scale
    h = 1e-4 * scale
    hess = np.zeros((6, 6))
    for i in range(6):
        for j in range(i, 6):
            di, dj = np.eye(6)[i] * h[i], np.eye(6)[j] * h[j]
            hess[i, j] = hess[j, i] = sum(sign * _conditional_loglik(x + a + b, data.u, data.e, data.J)
                                          for sign, a, b in ((1, di, dj), (-1, di, -dj), (-1, -di, dj),
                                                             (1, -di, -dj))) / (4 * h[i] * h[j])
    standard_error = np.sqrt(np.diag(np.linalg.inv(-hess)))
    assert fit.success
    assert np.all(np.abs(x - truth) <= 4 * standard_error), (x, truth, standard_error)
    # the stated tolerances at 30 min (about three standard errors of 3600 samples)
    tolerance = np.array([0.08, 0.1, 0.08, 0.2, 1.0, 0.3]) * scale
    assert np.all(np.abs(x - truth) <= tolerance), (x, truth)
    assert np.all(3 * standard_error <= 1.2 * tolerance)


def test_variant_i_recovers_q11_and_variant_ii_floors_r11(drive):
    spec = ioc_envs.spec(ENV)
    fit_i = methods.make("kalman-inverse-i", common_prior=False, structural_prior=False).fit(spec, [drive])
    assert fit_i.ok
    assert fit_i.params["Q"][0, 0] == pytest.approx(TRUE.Q[0, 0], rel=0.08)  # ~3 standard errors of 30 min
    # Variant II: Gamma at the nominal state has no centerline row (on the centerline d h^l / dx = 0) ...
    theta = TRUE.theta
    assert np.all(nominal_jacobian(drive, theta)[0] == 0)
    data = step_data([drive], theta)
    E11, V11, W11 = (np.mean(x[:, 0] ** 2) for x in (data.e, data.v, data.w))
    assert E11 > V11 + W11                         # ... so the likelihood grows without bound as r11 -> 0
    fit_ii = methods.make("kalman-inverse-ii", common_prior=False, structural_prior=False, solver="newton").fit(
        spec, [drive])
    assert fit_ii.params["R"][0, 0] == pytest.approx(EPS_LAMBDA, abs=1e-9)
