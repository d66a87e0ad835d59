"""True stage constraints as half-spaces a^T [x; u] <= b."""

import numpy as np

from ioc_envs.core.constraints import LinearConstraint, input_bounds


def test_input_bounds_and_their_values():
    upper, lower = input_bounds(2, 1, -5.0, 5.0)
    assert (upper.label, upper.a, upper.b) == ("u0 <= 5", (0.0, 0.0, 1.0), 5.0)
    assert (lower.label, lower.a, lower.b) == ("u0 >= -5", (0.0, 0.0, -1.0), 5.0)
    states, inputs = np.zeros((4, 2)), np.array([[5.0], [1.0], [-6.0]])
    np.testing.assert_allclose(upper.values(states, inputs), [0.0, -4.0, -11.0])
    np.testing.assert_allclose(lower.values(states, inputs), [-10.0, -6.0, 1.0])


def test_infinite_bounds_are_no_constraints_and_general_rows_evaluate():
    assert [c.label for c in input_bounds(1, 2, [-1.0, -np.inf], [np.inf, 2.0])] == ["u0 >= -1", "u1 <= 2"]
    c = LinearConstraint("x0 + u0 <= 1", (1.0, 1.0), 1.0)
    np.testing.assert_allclose(c.values(np.array([[0.5], [2.0]]), np.array([[0.25]])), [-0.25])
