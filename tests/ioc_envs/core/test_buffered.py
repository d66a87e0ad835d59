import casadi as ca
import numpy as np

from ioc_envs.core.buffered import BufferedFunction


def test_buffered_function_equals_the_casadi_call_with_structural_zeros():
    x = ca.SX.sym("x", 3)
    expr = ca.vertcat(ca.vec(ca.jacobian(ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 2), x)), x[0])  # sparse Jacobian
    fn = BufferedFunction("f", x, expr)
    w = np.array([0.3, -1.2, 2.0])
    expected = np.array([np.cos(0.3) * -1.2, 0.0, np.sin(0.3), 0.0, 0.0, 4.0, 0.3])  # column-major vec
    out = fn(w)
    np.testing.assert_allclose(out, expected, rtol=1e-15)
    np.testing.assert_allclose(out, np.asarray(ca.Function("g", [x], [expr])(w)).ravel(), rtol=1e-15)
    out[:] = 0.0                                     # a copy: the next call is unaffected
    np.testing.assert_allclose(fn(w), expected, rtol=1e-15)
