"""Algorithm P4-1: Corollary 1 (sample covariances are the ML solution for purely stochastic
inputs) and recovery of a driver's Q, R from data of the model as data grow."""

import numpy as np
import pytest

from ioc_envs.envs.driving.drivers import COMMON, DRIVERS
from methods.kalman_inverse.constraints import CovarianceSet, q_set, r_set
from methods.kalman_inverse.likelihood import grad_time_varying, loglik_time_varying
from methods.kalman_inverse.projected_gradient import curvature_preconditioner, projected_gradient_ascent
from methods.kalman_inverse.statistics import SampleCovariances
from tests.methods.kalman_inverse.model_data import model_data

TRUE = DRIVERS["driver1"]


def _fit(u, v, w, e, J, sets):
    stats = SampleCovariances.batch(u, v, w, e)
    return projected_gradient_ascent(lambda Q, R: loglik_time_varying(Q, R, J, stats, e),
                                     lambda Q, R: grad_time_varying(Q, R, J, stats, e), COMMON.Q, COMMON.R, *sets,
                                     precondition=curvature_preconditioner(len(u)), max_iter=2000)


@pytest.mark.parametrize("scale", [True, False], ids=["fisher", "euclidean"])
def test_corollary_1_sample_covariances_are_the_ml_solution(scale):
    """u_k = sigma_k (J_k = 0): the ascent ends at Q = (1/T) sum u u', R = (1/T) sum v v'."""
    Q, R = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([[1.0, 0.2, 0, 0], [0.2, 2.0, 0, 0], [0, 0, 1.5, 0.4],
                                                        [0, 0, 0.4, 1.0]])
    u, v, w, e, J = model_data(Q, R, 400, seed=1, J=np.zeros((400, 4, 2)))
    assert np.allclose(w, e)
    free = (CovarianceSet(np.ones((2, 2), bool), 1e-9), CovarianceSet(np.ones((4, 4), bool), 1e-9))
    stats = SampleCovariances.batch(u, v, w, e)
    start = (np.eye(2), np.eye(4))
    result = projected_gradient_ascent(lambda A, B: loglik_time_varying(A, B, J, stats, e),
                                       lambda A, B: grad_time_varying(A, B, J, stats, e), *start, *free,
                                       precondition=curvature_preconditioner(400) if scale else None,
                                       max_iter=20000)
    assert result.converged
    assert np.allclose(result.Q, u.T @ u / 400, rtol=1e-4, atol=1e-6)
    assert np.allclose(result.R, v.T @ v / 400, rtol=1e-4, atol=1e-6)


def test_recovery_improves_with_data():
    errors = []
    for T in (200, 2000):
        result = _fit(*model_data(TRUE.Q, TRUE.R, T, seed=5), (q_set(), r_set()))
        assert result.converged
        errors.append((np.linalg.norm(result.Q - TRUE.Q) / np.linalg.norm(TRUE.Q),
                       np.linalg.norm(result.R - TRUE.R) / np.linalg.norm(TRUE.R)))
    assert errors[1][0] < errors[0][0] and errors[1][1] < errors[0][1]
    assert errors[1][0] < 0.1 and errors[1][1] < 0.1      # about 1/sqrt(T) * a few
