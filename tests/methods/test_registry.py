"""The estimator registry (the fit contract of every estimator: test_estimator_contract.py)."""

import dataclasses
from importlib import metadata
from typing import ClassVar

import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import ConfigError, UnknownNameError, UnsupportedProblemError
from methods import OPTIMAL, Estimator, FittedResult
from methods import registry

ENV = "ioc_envs/ConstrainedLQ-v0"


@dataclasses.dataclass
class LeastInputs(Estimator):
    """Test estimator: always answers theta = (0, 0, 0, 1) (penalise only inputs)."""

    name: ClassVar[str] = "test-least-inputs"
    requires: ClassVar[frozenset[str]] = frozenset({"linear-dynamics"})
    scale: float = 1.0

    def _fit(self, problem, demos, rng):
        return FittedResult(self.name, problem, {"theta": np.r_[0.0, 0.0, 0.0, self.scale]}, OPTIMAL)


def test_names_and_make():
    assert "kkt-relaxed" in methods.names()
    assert methods.make("kkt-relaxed").name == "kkt-relaxed"


def test_unknown_method_and_config():
    with pytest.raises(UnknownNameError, match="available"):
        methods.make("no-such-method")
    with pytest.raises(ConfigError, match="valid"):
        methods.make("kkt-relaxed", learning_rate=0.1)


def test_runtime_registration_and_support_declaration():
    methods.register(LeastInputs)
    try:
        assert "test-least-inputs" in methods.names()
        est = methods.make("test-least-inputs", scale=2.0)
        result = est.fit(ioc_envs.spec(ENV), ioc_envs.demonstrations(ENV, 2, seed=0), seed=1)
        assert result.fit_seconds >= 0 and result.data_used["demonstrations"] == 2
        np.testing.assert_array_equal(result.params["theta"], [0.0, 0.0, 0.0, 2.0])   # the config reached it
        # theta = (0, 0, 0, 2) costs 2 sum v^2 >= 0, zero only at v = 0: the plan from any state is v = 0
        np.testing.assert_allclose(result.plan([1.5, -0.7]), np.zeros((11, 1)), atol=1e-9)
        with pytest.raises(UnsupportedProblemError, match="linear-dynamics"):
            est.fit(ioc_envs.spec(ENV, system="nonlinear"), ioc_envs.demonstrations(ENV, 1, seed=0, system="nonlinear"))
    finally:
        registry._RUNTIME.pop("test-least-inputs")


def test_entry_point_plugins_are_discovered(monkeypatch):
    ep = metadata.EntryPoint(name="third-party", value=f"{__name__}:LeastInputs", group=registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "_entry_points", lambda: {"third-party": ep})
    assert "third-party" in methods.names()
    assert methods.get("third-party") is LeastInputs


def test_register_rejects_non_estimators():
    with pytest.raises(ConfigError):
        methods.register(dict)
