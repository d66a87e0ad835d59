"""Benchmark tasks: the registry, validation and the seed streams."""

import numpy as np
import pytest

import eval.tasks as tasks
import methods
from eval.tasks import Task, derive_seed
from ioc_envs import ConfigError, UnknownNameError
from ioc_envs.envs.constrained_lq import MPC_STEPS
from tests.eval import references

ENV = "ioc_envs/ConstrainedLQ-v0"


def test_builtin_constrained_lq_tasks():
    names = tasks.names()
    for system in ("linear", "nonlinear"):
        assert {f"lq-{system}-clean", f"lq-{system}-noisy"} <= set(names)
        noisy = tasks.get(f"lq-{system}-noisy")
        assert noisy.kwargs == {"system": system} and noisy.sigma_u == noisy.sigma_x0 == 0.01
        assert noisy.n_demos == 1 and noisy.primary_metric == "input_error"
    with pytest.raises(UnknownNameError, match="available"):
        tasks.get("no-such-task")


def test_data_are_shared_across_methods_and_noise_levels():
    clean, noisy = tasks.get("lq-linear-clean"), tasks.get("lq-linear-noisy")
    a, b = clean.data(3), clean.data(3)
    np.testing.assert_array_equal(a[0].obs, b[0].obs)  # same seed -> same data, whoever asks
    assert not np.array_equal(clean.data(4)[0].obs, a[0].obs)
    # the same z(0) and noise draws at both levels: x(0) = z(0) + sigma_x0 eps (P2-3a) with the same eps,
    # so the deviation of the noisy x(0) from the clean one is linear in sigma (exact up to round-off of z(0))
    deviation = noisy.data(3)[0].obs[0, :2] - a[0].obs[0, :2]
    doubled = Task(name="t-doubled", env_id=ENV, sigma_u=0.02, sigma_x0=0.02).data(3)[0].obs[0, :2] - a[0].obs[0, :2]
    np.testing.assert_allclose(doubled, 2 * deviation, rtol=0, atol=1e-14)
    assert np.abs(deviation).min() > 0
    assert derive_seed(3, "data") != derive_seed(3, "fit")
    np.testing.assert_array_equal(clean.heldout_states(), noisy.heldout_states())
    assert clean.heldout_states().shape == (20, 2)


def test_task_validation_and_registration():
    task = Task(name="t-small", env_id="ConstrainedLQ-v0", env_kwargs={"system": "nonlinear"}, heldout=3)
    assert task.env_id == ENV  # namespace added
    assert task.definition()["env_kwargs"] == {"system": "nonlinear"}
    assert hash(task) == hash(Task(name="t-small", env_id=ENV, env_kwargs={"system": "nonlinear"}, heldout=3))
    assert task.fingerprint != Task(name="t-small", env_id=ENV, heldout=3).fingerprint
    tasks.register(task)
    assert tasks.get("t-small") is task
    tasks.register(task)  # the same definition again is fine
    with pytest.raises(ConfigError, match="already registered"):
        tasks.register(Task(name="t-small", env_id=ENV, heldout=4))
    for bad, match in (({"n_demos": 0}, "n_demos"), ({"sigma_u": -1.0}, "sigma_u"), ({"metrics": ("nope",)}, "metric"),
                       ({"name": "has space"}, "whitespace"), ({"version": 1.5}, "version")):
        with pytest.raises(ConfigError, match=match):
            Task(**{"name": "bad", "env_id": ENV, **bad})
    with pytest.raises(UnknownNameError):
        Task(name="bad", env_id="NoSuchEnv-v0")
    with pytest.raises(ConfigError, match="generates \\['demonstrations'\\], not 'ratings'"):
        type("RatingsTask", (Task,), {"data_kind": "ratings"})(name="bad", env_id=ENV)
    # the env checks its keywords when the task first builds it (defining and listing tasks loads no env)
    for kwargs, match in (({"system": "cubic"}, "system"), ({"sytem": "linear"}, "unknown keyword")):
        task = Task(name="bad", env_id=ENV, env_kwargs=kwargs)
        for use in (task.env_params, task.spec, lambda: task.data(0), task.heldout_states):
            with pytest.raises(ConfigError, match=match):
                use()


def test_misspecified_tasks_carry_their_demonstrator_into_the_definition_and_the_data():
    clean, mis = tasks.get("lq-linear-clean"), tasks.get("lq-linear-misspecified")
    assert mis.demonstrator == "misspecified" and not mis.quick and clean.demonstrator == "exact"
    assert "demonstrator" not in clean.definition()        # definitions from before the field are unchanged
    assert mis.definition()["demonstrator"] == "misspecified"
    twin = Task(**{**{f: getattr(mis, f) for f in ("name", "env_id", "env_kwargs")}, "demonstrator": "exact"})
    assert twin.fingerprint != mis.fingerprint
    a, b = clean.data(2)[0], mis.data(2)[0]
    np.testing.assert_array_equal(a.obs[0], b.obs[0])        # the same z(0) ...
    # ... demonstrated by someone else: the exact expert's (P2-2) and the 4-step receding-horizon
    # human's inputs, both solved again by BVLS (exact QP solutions agree to round-off: 1e-14 measured,
    # 1e-10 with margin), and the two differ by far more than that
    assert MPC_STEPS == 4                                      # the look-ahead the env documents
    z0 = a.obs[0, :2]
    expert, human = references.di_plan(z0), references.di_receding_horizon(z0, 4)
    np.testing.assert_allclose(a.acts.ravel(), expert, atol=1e-10)
    np.testing.assert_allclose(b.acts.ravel(), human, atol=1e-10)
    assert np.abs(expert - human).max() > 1e3 * 1e-10
    np.testing.assert_array_equal(mis.data(2)[0].acts, b.acts)
    np.testing.assert_array_equal(mis.demonstrator_behaviour(2)[0].acts, b.acts)   # noise-free: the data
    noisy = tasks.get("lq-linear-noisy")
    np.testing.assert_array_equal(noisy.demonstrator_behaviour(2)[0].acts, a.acts)  # the noise-free twin
    for name in ("lq-nonlinear-misspecified", "lqr-misspecified", "pendulum-misspecified"):
        assert tasks.get(name).demonstrator == "misspecified" and not tasks.get(name).quick


def test_interactive_methods_are_not_run_on_misspecified_tasks():
    dagger = methods.get("dagger")
    assert tasks.get("lq-linear-clean").unsupported_reason(dagger) is None
    assert "misspecified" in tasks.get("lq-linear-misspecified").unsupported_reason(dagger)


def test_demonstrator_and_primary_metric_validation():
    with pytest.raises(ConfigError, match="valid: \\['exact', 'misspecified'\\]"):
        Task(name="bad", env_id=ENV, demonstrator="human")
    with pytest.raises(ConfigError, match="higher-is-better"):
        Task(name="bad", env_id=ENV, metrics=("constraint_recall", "input_error"))
    pendulum = tasks.get("pendulum-clean")
    assert pendulum.version == 3 and pendulum.metrics[-3:] == ("constraint_violations", "constraint_precision",
                                                               "constraint_recall")
