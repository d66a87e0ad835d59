"""The NLP backend of the forward solver against an independent solver (scipy's Levenberg–Marquardt
on the cost as a sum of squares, single shooting, the dynamics written again in numpy)."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from ioc_envs import SolveError
from ioc_envs.core.ocp import CERTIFICATE_TOL
from tests.systems import DT, HORIZON, damped_pendulum



def numpy_residuals(theta, x0, u):
    """The same objective written again in numpy as a sum of squares (independent of the CasADi symbols)."""
    x, out = np.array(x0, dtype=float), []
    for k in range(HORIZON):
        out += [np.sqrt(theta[0]) * (x[0] - np.pi), np.sqrt(theta[1]) * x[1], np.sqrt(theta[2]) * u[k]]
        x = np.array([x[0] + DT * x[1], x[1] + DT * 3.0 * (u[k] - 10.0 * np.sin(x[0]) - 0.1 * x[1])])
    return np.array(out + [np.sqrt(theta[0]) * (x[0] - np.pi), np.sqrt(theta[1]) * x[1]])


@pytest.mark.parametrize("theta", [(10.0, 1.0, 0.001), (1e4, 1e3, 1.0)])
@pytest.mark.parametrize("x1", [0.0, 0.5, 1.0])
def test_swing_up_plans_are_certified_optima_whatever_ipopt_says(theta, x1):
    # IPOPT ends some of these with Search_Direction_Becomes_Too_Small; the polished point is
    # accepted only with a KKT certificate, and it is the minimiser an independent solver finds
    spec, theta, x0 = damped_pendulum(), np.array(theta), np.array([x1, 0.0])
    plan = spec.ocp.solve(theta, x0)
    assert plan.status in ("optimal", "optimal_inaccurate")
    assert spec.ocp.relative_kkt_residual(theta, x0, plan.inputs) <= CERTIFICATE_TOL
    ref = least_squares(lambda u: numpy_residuals(theta, x0, u), plan.inputs.ravel() * 0.9, method="lm",
                        jac="3-point", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.sum(numpy_residuals(theta, x0, plan.inputs.ravel()) ** 2) <= 2 * ref.cost * (1 + 1e-9)
    np.testing.assert_allclose(plan.inputs.ravel(), ref.x, atol=1e-6 * np.abs(ref.x).max())


def test_a_point_without_certificate_is_no_plan():
    # only a negative input weight: unbounded below; IPOPT reports success at the stationary
    # point u = 0 it starts from (a maximum), which the curvature check refuses
    spec = damped_pendulum()
    with pytest.raises(SolveError):
        spec.ocp.solve(np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0]))
