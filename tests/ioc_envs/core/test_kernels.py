"""Python kernels of SX functions against CasADi's own evaluation of the same functions."""

import casadi as ca
import numpy as np
import pytest

from ioc_envs.core.kernels import UnsupportedOperation, python_kernel


def every_operation():
    """An SX function with every translated operation (on arguments inside their domains)."""
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    a, b = x[0], x[1]
    out = ca.vertcat(a + b, a - b, a * b, a / b, -a, a ** 2, 2 * a, 1 / b, ca.power(b, a), b ** 2.5,
                     ca.exp(a), ca.log(b), ca.sqrt(b), ca.sin(a), ca.cos(a), ca.tan(a), ca.asin(a / 4),
                     ca.acos(a / 4), ca.atan(a), ca.atan2(a, b), ca.sinh(a), ca.cosh(a), ca.tanh(a),
                     ca.fabs(a), ca.sign(a), ca.sign(y), ca.fmin(a, b), ca.fmax(a, b), 3.0, ca.inf * y)
    return ca.Function("ops", [x, y], [out, ca.SX(2, 1)])   # the second output: structural zeros


def casadi_values(fn, x, y):
    return np.concatenate([np.asarray(v, dtype=float).ravel(order="F") for v in fn(x, y)])


@pytest.mark.parametrize("x", [(0.3, 1.7), (-1.2, 0.4), (2.5, 3.0)])
def test_scalar_kernel_computes_what_casadi_computes(x):
    fn = every_operation()
    kernel = python_kernel(fn)
    # the same IEEE operations in the same order: equal to the last bit
    np.testing.assert_array_equal(np.array(kernel(*x, 0.0)), casadi_values(fn, x, 0.0))


def test_vector_kernel_evaluates_copies_at_once():
    fn = every_operation()
    rng = np.random.default_rng(0)
    xs = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(0.1, 3, 50)])
    ys = rng.uniform(0.5, 1, 50)
    out = python_kernel(fn, "vector")(xs[:, 0], xs[:, 1], ys)
    got = np.column_stack([np.broadcast_to(v, (50,)) for v in out])
    want = np.array([casadi_values(fn, xi, yi) for xi, yi in zip(xs, ys)])
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-300)


def test_dense_positions_of_matrix_inputs_and_outputs():
    M, v = ca.SX.sym("M", 2, 2), ca.SX.sym("v", 2)
    fn = ca.Function("mv", [M, v], [ca.mtimes(M, v), M.T])
    entries = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]    # M column-major, then v
    m, vec = np.array(entries[:4]).reshape(2, 2, order="F"), np.array(entries[4:])
    np.testing.assert_array_equal(python_kernel(fn)(*entries), np.r_[m @ vec, m.T.ravel(order="F")])


def test_python_raises_where_ieee_returns_inf():
    x = ca.SX.sym("x")
    fn = ca.Function("f", [x], [1 / x, ca.log(x)])
    with pytest.raises(ZeroDivisionError):
        python_kernel(fn)(0.0)
    with pytest.raises(ValueError):
        python_kernel(fn)(-1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv, log = python_kernel(fn, "vector")(np.array([0.0, -1.0]))
    assert inv[0] == np.inf and np.isnan(log[1])


def test_functions_without_translation_are_refused():
    x = ca.MX.sym("x")
    with pytest.raises(UnsupportedOperation, match="not an SX function"):
        python_kernel(ca.Function("m", [x], [ca.sin(x)]))
    s = ca.SX.sym("s")
    with pytest.raises(UnsupportedOperation, match="operation"):
        python_kernel(ca.Function("floor", [s], [ca.floor(s)]))
    with pytest.raises(ValueError, match="flavour"):
        python_kernel(ca.Function("id", [s], [s]), "fortran")
