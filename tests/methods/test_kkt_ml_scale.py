"""kkt-ml at scale (issues 13 and 17): the faster search and evaluation give the same estimates.

* A fixed sample of the P2 study's grid cells (:mod:`tests.methods.p2_sample`), the noisy
  corner included, against the estimates stored by the implementation before the speed-ups.
* The issue-17 chain (8 states, 4 inputs, 13 parameters, two PSD blocks, input and velocity
  bounds; :func:`tests.systems.chain`) on its exact noise-free optimum: the estimate is the
  true θ, at horizons where the old search did not finish.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import ConfigError
from methods.kkt_ml.estimators import reported_theta
from tests import systems
from tests.methods import p2_sample


@pytest.mark.parametrize("record", json.loads(p2_sample.STORE.read_text()) + json.loads(p2_sample.NOISY_STORE.read_text()),
                         ids=lambda r: "-".join(map(str, r["cell"])))
def test_p2_sample_estimates_are_unchanged(record):
    """Same status, the same maximum of the likelihood (never lower by more than 1e-10 of it),
    and the same estimate to the SQP's tolerance: θ within 1e-5 where the maximum is flat
    (a maximum on a face of the cone, e.g. θ = (0, 0.93, 0.37, 0) at σ_u = 1e-4, σ_0 = 0.1,
    moves by 2e-6 with round-off while the likelihood agrees to 1e-10)."""
    fitted = p2_sample.fit_cell(*record["cell"])
    for name in ("kkt-ml", "kkt-ml-x0"):
        new, old = fitted[name], record[name]
        assert new["status"] == old["status"]
        np.testing.assert_allclose(new["log_likelihood"], old["log_likelihood"], rtol=1e-9, atol=1e-9)
        assert new["log_likelihood"] >= old["log_likelihood"] - 1e-10 * abs(old["log_likelihood"]) - 1e-12
        np.testing.assert_allclose(new["theta"], old["theta"], rtol=1e-5, atol=1e-5)
        if "z0" in old:
            np.testing.assert_allclose(new["z0"], old["z0"], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("horizon", [10, 20, pytest.param(40, marks=pytest.mark.slow)])
def test_noise_free_chain_gives_the_true_theta(horizon):
    """Exact data (the forward solver's optimum, velocity bounds active over several steps):
    Methods 1 and 2 both return the true θ; Method 2 solves one index set and needs no bound:
    Method 1's index set fits the data exactly (log-likelihood 0, which nothing exceeds)."""
    spec = systems.chain(horizon)
    demo, plan = systems.chain_demo(horizon)
    truth = spec.normalization.apply(systems.CHAIN_THETA, spec.param_names)
    g = np.asarray(spec.condensed.g(plan.inputs.ravel(), systems.CHAIN_X0)).ravel()
    assert (g > -1e-8).sum() >= 10   # bounds are active: the index set matters
    relaxed = methods.make("kkt-relaxed").fit(spec, [demo], seed=0)
    assert relaxed.status == "optimal"
    np.testing.assert_allclose(relaxed.theta, truth, rtol=1e-6, atol=1e-7)
    result = methods.make("kkt-ml", sigma_u=0.01).fit(spec, [demo], seed=0)
    assert result.status == "optimal"
    np.testing.assert_allclose(result.theta, truth, rtol=1e-6, atol=1e-7)
    d = result.diagnostics
    assert d["subproblems_solved"] == 1 and d["bounds_computed"] == 0 and d["fallback"] is None
    assert d["log_likelihood"] >= -1e-12
    assert len(result.active_constraints) == (g > -1e-9).sum()


@pytest.mark.parametrize("name", ["kkt-ml", "kkt-ml-x0"])
def test_time_budget_ends_the_search_with_a_status_and_the_reason(name):
    """A budget that runs out before the first subproblem: status failed, no θ, the reason in
    the diagnostics; a budget that does not run out changes nothing."""
    spec = ioc_envs.spec(p2_sample.ENV)
    demos = ioc_envs.demonstrations(p2_sample.ENV, 1, seed=5, sigma_u=0.05, sigma_x0=0.05)
    config = dict(sigma_u=0.05, **({"sigma_x0": 0.05} if name == "kkt-ml-x0" else {}))
    out_of_time = methods.make(name, max_seconds=1e-9, **config).fit(spec, demos)
    assert out_of_time.status == "failed" and out_of_time.params == {}
    assert "max_seconds=1e-09 ran out after 0 subproblems" in out_of_time.diagnostics["budget"]
    assert "max_seconds" in out_of_time.diagnostics["error"]
    ample = methods.make(name, max_seconds=1e3, **config).fit(spec, demos)
    unlimited = methods.make(name, **config).fit(spec, demos)
    assert ample.status == unlimited.status == "optimal" and ample.diagnostics["budget"] is None
    np.testing.assert_array_equal(ample.theta, unlimited.theta)


def test_bad_time_budget():
    with pytest.raises(ConfigError, match="max_seconds"):
        methods.make("kkt-ml", max_seconds=0.0)


def test_a_maximum_on_the_normalisation_face_is_reported_on_the_unit_sphere():
    """Issue 11 item 3: θ4 = 5e-9 on the unit sphere is zero to the SQP's feasibility tolerance
    (1e-8); normalising it to θ4 = 1 gave |θ| = 2e8 (the old rule rescaled anything above
    1e-9).  Clearly away from the face the spec's normalisation is applied."""
    spec = ioc_envs.spec(p2_sample.ENV)
    unit = np.array([0.6, 0.0, 0.8, 5e-9])
    theta, note = reported_theta(spec, unit / np.linalg.norm(unit), 1e-8)
    assert note is not None and "c^T theta / |c| = 5.0e-09" in note
    np.testing.assert_allclose(np.linalg.norm(theta), 1.0)
    theta, note = reported_theta(spec, np.array([0.6, 0.0, 0.8, 0.01]), 1e-8)
    assert note is None
    np.testing.assert_allclose(theta, [60.0, 0.0, 80.0, 1.0])


def test_fits_on_the_face_say_so_in_the_diagnostics():
    """A stored P2 cell whose maximum has θ4 = 0: unit norm, ``normalized`` False, status optimal."""
    record = next(r for r in json.loads(p2_sample.STORE.read_text()) if r["cell"] == ["linear", 0.01, 0.01, 0])
    spec = ioc_envs.spec(p2_sample.ENV)
    demos = ioc_envs.demonstrations(p2_sample.ENV, 1, seed=0, sigma_u=0.01, sigma_x0=0.01)
    result = methods.make("kkt-ml", sigma_u=0.01).fit(spec, demos, seed=0)
    assert result.status == "optimal" and result.diagnostics["normalized"] is False
    assert "face c^T theta = 0" in result.diagnostics["normalization"]
    np.testing.assert_allclose(np.linalg.norm(result.theta), 1.0)
    np.testing.assert_allclose(result.theta, record["kkt-ml"]["theta"], atol=1e-6)


def test_an_index_set_the_starts_call_infeasible_is_restarted_from_the_best_solution():
    """Issue 11 item 2: demonstration 5 of ``demonstrations(..., 8, seed=0, sigma = 0.0215)``.
    Its maximum has u0[0] on the bound and θ4 = 0; from Method 1's start the SQP of that index
    set ends "infeasible", and kkt-ml called the worse idx = 0 solution optimal
    (||U - V||² = 5.31e-3).  A Nelder–Mead search over θ >= 0 through the forward solver (five
    starts, a separate script) finds 4.6937e-3; the fit must reach it, checked by the forward
    solver at the fitted θ."""
    sigma = 0.0215
    spec = ioc_envs.spec(p2_sample.ENV)
    demo = ioc_envs.demonstrations(p2_sample.ENV, 8, seed=0, sigma_u=sigma, sigma_x0=sigma)[5]
    result = methods.make("kkt-ml", sigma_u=sigma).fit(spec, [demo])
    assert result.status == "optimal" and result.active_constraints == ("u0[0] <= 1",)
    V = spec.ocp.solve(result.theta, spec.states(demo)[0]).inputs.ravel()
    assert np.sum((spec.inputs(demo).ravel() - V) ** 2) <= 4.6937e-3 * (1 + 1e-4)
    np.testing.assert_allclose(result.diagnostics["log_likelihood"], -0.5 * 4.6937e-3 / sigma ** 2, rtol=1e-4)
