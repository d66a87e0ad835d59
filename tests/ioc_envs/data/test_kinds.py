"""The data-kind registry: containers, validators, what a fit used."""

import numpy as np
import pytest

import ioc_envs
from ioc_envs import DataError, UnknownNameError
from ioc_envs.data import kinds
from tests.ioc_envs.data.test_driving_log import straight_drive
from tests.ioc_envs.data.test_ratings import sample

SPEC = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")


def test_the_built_in_kinds():
    assert {"demonstrations", "ratings", "driving-log"} <= set(kinds.names())
    with pytest.raises(UnknownNameError, match="unknown data kind"):
        kinds.get("preferences")


def test_demonstrations_validate_against_the_spec():
    demos = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 2, seed=0)
    kind = kinds.get("demonstrations")
    arrays = kind.validate(SPEC, demos, exact_horizon=True)
    assert kind.used(arrays) == {"demonstrations": 2, "transitions": 2 * SPEC.horizon}
    with pytest.raises(DataError, match="exactly"):
        kind.validate(SPEC, [SPEC.trajectory(SPEC.states(demos[0])[:5], SPEC.inputs(demos[0])[:4])],
                      exact_horizon=True)


def test_ratings_are_one_container_or_several_concatenated():
    kind, r = kinds.get("ratings"), sample()
    assert kind.validate(SPEC, r) is r
    both = kind.validate(SPEC, [r, r])
    assert len(both) == 12 and kind.used(both) == {"ratings": 48, "rated_samples": 12}
    for bad in ([], [r, "x"], np.ones((3, 3))):
        with pytest.raises(DataError, match="Ratings"):
            kind.validate(SPEC, bad)


def test_driving_logs_are_of_one_driver_and_the_spec_dimensions():
    kind, log = kinds.get("driving-log"), straight_drive()
    car = ioc_envs.ProblemSpec(name="car", n_x=4, n_u=2, horizon=8, dynamics=lambda x, u: x,
                               features=lambda X, U: X[0, 0], param_names=("a",))
    assert kind.used(kind.validate(car, [log, log])) == {"driving_logs": 2, "transitions": 16}
    with pytest.raises(DataError, match="several drivers"):
        kind.validate(car, [log, straight_drive(driver="driver-2")])
    with pytest.raises(DataError, match="n_x = 2"):
        kind.validate(SPEC, [log])
    with pytest.raises(DataError, match="DrivingLog"):
        kind.validate(car, [])
