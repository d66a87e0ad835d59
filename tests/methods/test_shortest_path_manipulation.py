"""shortest-path on ManipulationChain-v0 (P1 §4): recovery of Q, R and of the active shoulder constraints.

Noise-free predictive corrections of the synthetic subjects (the exact expert of (P1-2)),
their first 1.2 s (e = 65, P1 §4.2) from the start of the movement, in the acceleration form
of the env, where every true limit bounds one coordinate of the stage point; box candidates
per joint group of Table P1-1 (none on the object joints, P1 §4.2).  References: the
subjects' true Q, R and limits (the truth of the env), and which limits the data touch.
"""

import numpy as np
import pytest

import ioc_envs
import methods

ENV = "ioc_envs/ManipulationChain-v0"
#: P1 §4.2's threshold, on the scaled multiplier sums of shortest-path (the constraint's share of
#: the stationarity equations, invariant to the scale of the cost: subject 3's Q is 1e-4 of
#: subject 1's, Figure P1-4, and so are its raw Lambda_j)
LAMBDA_BAR = 1e-3
ELBOW = {"x3", "x11", "u3"}


def scale_invariant_error(estimate, truth):
    c = (estimate @ truth) / (estimate @ estimate)
    return np.linalg.norm(c * estimate - truth) / np.linalg.norm(truth)


def corrections(subject, n):
    kw = {"subject": subject, "horizon": 5, "demo_seconds": 1.2, "form": "acceleration"}
    return ioc_envs.params(ENV, **kw), ioc_envs.demonstrations(ENV, n, seed=subject, **kw)


def active_true_labels(params, demos):
    spec = params.spec()
    data = spec.unpack(demos)
    return {c.label for c in params.constraints_to_identify()
            if any(c.values(x, u).max() > -1e-7 for x, u in data)}


def check_recovery(subject, n):
    params, demos = corrections(subject, n)
    spec = params.spec()
    fit = methods.make("shortest-path", candidates="box", threshold=LAMBDA_BAR,
                       candidate_groups=tuple(params.candidate_groups().values())).fit(spec, demos, seed=0)
    assert fit.status == "optimal"
    theta = fit.params["theta"]
    assert scale_invariant_error(theta, params.true_theta()) <= 0.02
    R = fit.params["R"]
    assert np.isclose(np.trace(R), 1.0) and np.linalg.eigvalsh(R).min() >= -1e-9
    active = active_true_labels(params, demos)
    identified = {c.label for c in fit.identified_constraints}
    # identified: only limits of the subject that the data touch, all of the shoulder
    assert identified and identified <= active, (identified, active)
    assert not {label.split()[0] for label in identified} & ELBOW
    # every candidate that is not one of the subject's limits has a scaled multiplier sum below Lambda-bar
    true_labels = {c.label for c in params.constraints_to_identify()}
    spurious = {k: v for k, v in fit.diagnostics["Lambda_scaled"].items() if k not in true_labels}
    assert max(spurious.values(), default=0.0) < LAMBDA_BAR, spurious
    return fit


def test_recovers_q_r_and_active_shoulder_constraints_of_subject_1():
    fit = check_recovery(1, 3)
    assert fit.constraint_candidates == 2 * (3 + 1 + 3 + 1 + 3 + 1)       # box bounds of the six groups


@pytest.mark.slow
@pytest.mark.parametrize("subject", [1, 2, 3])
def test_recovers_every_subject_from_15_corrections(subject):
    check_recovery(subject, 15)


@pytest.mark.slow
def test_without_rate_candidates_the_acceleration_limits_bias_the_cost():
    """The velocity form has no acceleration coordinate: its candidates cannot explain the
    saturated start of a correction (a(k) = 8 rad/s^2), and Q, R come out wrong — why the
    acceleration form exists."""
    kw = {"subject": 1, "horizon": 5, "demo_seconds": 1.2}
    params = ioc_envs.params(ENV, **kw)
    demos = ioc_envs.demonstrations(ENV, 3, seed=1, **kw)
    fit = methods.make("shortest-path", candidates="box",
                       candidate_groups=tuple(params.candidate_groups().values())).fit(params.spec(), demos, seed=0)
    assert scale_invariant_error(fit.params["theta"], params.true_theta()) > 0.05
