"""The discretised single-track vehicle: the affine form (P4-3), its order against an ODE solver,
and inputs that reach the position (issue 16 item 2)."""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioc_envs.envs.driving.vehicle import Vehicle

X = np.array([3.0, -1.0, 0.4, 12.0, 0.06])
U = np.array([0.8, -0.03])


def test_step_is_affine_in_the_input():
    vehicle, rng = Vehicle(), np.random.default_rng(0)
    for _ in range(5):
        u = rng.standard_normal(2)
        assert np.allclose(vehicle.step(X, u), vehicle.f(X) + vehicle.g(X) @ u, atol=1e-12)
    jac = np.column_stack([(vehicle.step(X, U + e) - vehicle.step(X, U - e)) / 2e-6 for e in 1e-6 * np.eye(2)])
    assert np.allclose(jac, vehicle.g(X), atol=1e-8)


def test_inputs_reach_heading_and_position_in_one_step():
    G = Vehicle().g(X)
    assert np.all(np.abs(G[:3]) > 1e-3)


def test_second_order_against_an_ode_solver():
    errors = []
    for dt in (0.4, 0.2, 0.1):
        vehicle = Vehicle(dt=dt)
        exact = solve_ivp(lambda t, y: vehicle.derivative(y, U), (0, dt), X, rtol=1e-12, atol=1e-12).y[:, -1]
        errors.append(np.abs(exact - vehicle.step(X, U)).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert orders == pytest.approx([3.0, 3.0], abs=0.15)          # local error O(Ts^3)


def test_casadi_step_equals_numpy_step():
    vehicle = Vehicle()
    x, u = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    step = ca.Function("step", [x, u], [vehicle.casadi_step(x, u)])
    assert np.allclose(np.asarray(step(X, U)).ravel(), vehicle.step(X, U), atol=1e-12)


def test_vectorised_over_steps():
    vehicle = Vehicle()
    xs, us = np.stack([X, X + 0.1]), np.stack([U, -U])
    assert np.allclose(vehicle.step(xs, us)[1], vehicle.step(X + 0.1, -U))
