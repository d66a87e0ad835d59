"""Motion-capture recordings of the synthetic subjects (P1 §4.1, §4.3, Figure P1-7).

A recorded correction of ``ManipulationChain-v0`` with ``recording="mocap"`` is made as the
thesis describes its data, from the subject's noise-free behaviour:

1. **Predictive part**: the exact expert's optimal correction (P1-2) from the disturbed state.
2. **Reactive part** after ``REACTIVE_START`` (about 1.4 s, Figure P1-7): small corrective
   movements around the target — the arm angles gain
   :math:`\\delta x_h(t) = \\sum_j a_j\\,(1 - \\cos 2\\pi f_j (t - t_r))\\, v_j` along the two
   arm velocities :math:`v_j` that the object follows exactly at the target
   (:func:`~ioc_envs.envs.manipulation.subjects.closure_directions`), with amplitudes
   :math:`a_j \\sim U(0.5, 1)\\cdot` ``REACTIVE_AMPLITUDE`` and frequencies
   :math:`f_j \\sim U(1.5, 3)` Hz drawn per correction; the object follows them by (P1-16).
   These are not part of any shortest path of the subject's cost.
3. **Motion capture**: every angle is measured with Gaussian noise of standard deviation
   ``mocap_sigma`` (default 0.2°).
4. **Smoothing**: the thesis' unscented Kalman filter with a static process model
   (:math:`x(k+1) = x(k) + w`) — with angle measurements and this linear model the unscented
   transform is exact and the filter *is* the Kalman filter, run here per angle with process
   standard deviation ``filter_sigma`` (default ``mocap_sigma``): a causal exponential
   smoother with a lag of about one step.
5. **Inputs** as finite differences of the smoothed arm angles, :math:`u(k) = (x_h(k+1) -
   x_h(k))/T_s` (P1 §4.1), and the object angles as the model's response (P1-16) to them from
   the smoothed initial state, so that a recording is a trajectory of the spec (the data
   validators check the dynamics); the noise of the object angles is thereby the
   propagated noise of the arm angles and of their initial values.

Using more than the first ~1.2 s of such a recording brings in the reactive part and the
low signal-to-noise ratio near rest, which is what Figure P1-7 shows.
"""

from __future__ import annotations

import numpy as np

from ioc_envs.envs.manipulation.subjects import closure_directions, subject

__all__ = ["REACTIVE_START", "REACTIVE_AMPLITUDE", "reactive_offsets", "kalman_random_walk", "mocap_recording",
           "to_acceleration_form"]

#: start t_r (s) of the reactive corrections
REACTIVE_START = 1.4
#: scale (rad) of the reactive arm movements
REACTIVE_AMPLITUDE = 0.03


def reactive_offsets(times: np.ndarray, directions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """:math:`\\delta x_h(t)` (len(times), 4) of item 2 of the module docstring (4 draws: 2 amplitudes, 2 frequencies)."""
    amplitude = REACTIVE_AMPLITUDE * rng.uniform(0.5, 1.0, 2)
    frequency = rng.uniform(1.5, 3.0, 2)
    s = np.maximum(np.asarray(times, dtype=float) - REACTIVE_START, 0.0)[:, None]
    return ((amplitude * (1.0 - np.cos(2 * np.pi * frequency * s))) @ np.asarray(directions)).reshape(len(s), -1)


def kalman_random_walk(measurements: np.ndarray, sigma_measurement: float, sigma_process: float) -> np.ndarray:
    """Filtered estimates of the random-walk model x(k+1) = x(k) + w, y = x + v, per column."""
    y = np.asarray(measurements, dtype=float)
    out = np.empty_like(y)
    x, P = y[0].copy(), np.full(y.shape[1], sigma_measurement ** 2)
    out[0] = x
    for k in range(1, len(y)):
        P = P + sigma_process ** 2                     # predict: static model
        K = P / (P + sigma_measurement ** 2)
        x = x + K * (y[k] - x)                         # update with the measured angles
        P = (1.0 - K) * P
        out[k] = x
    return out


def to_acceleration_form(states: np.ndarray, inputs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(x, u) of a correction from rest -> (z, a): z_k = (x_k, u_{k-1}) with u_{-1} = 0, a_k = (u_k - u_{k-1})/Ts."""
    inputs = np.asarray(inputs, dtype=float).reshape(-1, 4)
    previous = np.vstack([np.zeros((1, 4)), inputs])
    return np.hstack([np.asarray(states, dtype=float), previous]), np.diff(previous, axis=0) / dt


def mocap_recording(params, states: np.ndarray, rng: np.random.Generator, mocap_sigma: float,
                    filter_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Recorded (states, inputs) of one correction from the subject's noise-free angles ``states``
    (T+1, 8) (module docstring), in the velocity form.

    Draws, in this order: the reactive part (4 numbers), then the measurement noise
    (len(states) x 8).
    """
    model = params.model()
    states = np.array(states, dtype=float)
    times = np.arange(len(states)) * model.dt
    sub = subject(params.subject)
    directions = closure_directions(sub.arm, sub.posture, np.r_[params.target, 0.0, 0.0])
    arm = states[:, :4] + reactive_offsets(times, directions, rng)
    # the object follows the reactive movements by (P1-16)
    true_states = [np.r_[arm[0], states[0, 4:]]]
    for k in range(len(arm) - 1):
        true_states.append(model.step(true_states[-1], (arm[k + 1] - arm[k]) / model.dt))
    true_states = np.array(true_states)
    measured = true_states + mocap_sigma * rng.standard_normal(true_states.shape)
    smoothed = kalman_random_walk(measured, mocap_sigma, filter_sigma)
    inputs = np.diff(smoothed[:, :4], axis=0) / model.dt
    recorded = [smoothed[0]]
    for u in inputs:
        recorded.append(model.step(recorded[-1], u))
    return np.array(recorded), inputs
