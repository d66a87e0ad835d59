"""The driving-log container of P4 (Problem 1's data set): validation and windows."""

import numpy as np
import pytest

from ioc_envs import DataError, DrivingLog, TrafficContext

DT, STEPS = 0.5, 8


def straight_drive(**overrides):
    """A car at 50 km/h on the centerline of a straight: (x, y, heading, speed), inputs (accel, steering rate)."""
    v = 50 / 3.6
    t = DT * np.arange(STEPS + 1)
    states = np.column_stack([v * t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, v)])
    requirements = np.column_stack([np.zeros_like(t), states[:, 3], np.zeros_like(t), np.zeros_like(t)])
    context = TrafficContext("oval-200m-r53.6m", lane=np.zeros(STEPS + 1), progress=states[:, 0],
                             obstacles=np.zeros((STEPS + 1, 0, 2)), separation=np.full(STEPS + 1, np.inf))
    kwargs = {"time": t, "states": states, "inputs": np.zeros((STEPS, 2)), "requirements": requirements,
              "requirement_names": ("centerline", "velocity", "comfort", "obstacle"),
              "targets": (0.0, v, 0.0, 0.0), "context": context, "driver": "driver-1", "dt": DT}
    return DrivingLog(**{**kwargs, **overrides})


def test_a_valid_log():
    log = straight_drive()
    assert log.steps == STEPS and log.seconds == STEPS * DT
    np.testing.assert_array_equal(log.requirement("velocity"), np.full(STEPS + 1, 50 / 3.6))
    assert log.context.obstacles.shape == (STEPS + 1, 0, 2) and log.context.lane.dtype.kind == "i"
    with pytest.raises(ValueError):
        log.states[0, 0] = 1.0
    with pytest.raises(DataError, match="no .fuel."):
        log.requirement("fuel")


@pytest.mark.parametrize(("overrides", "message"), [
    ({"time": DT * np.arange(STEPS + 1) ** 1.1}, "advance by dt"),
    ({"dt": 0.0}, "dt"),
    ({"inputs": np.zeros((STEPS + 1, 2))}, "inputs must have shape"),
    ({"states": np.zeros((1, 4))}, "T >= 1"),
    ({"states": np.full((STEPS + 1, 4), np.nan)}, "finite"),
    ({"requirements": np.zeros((STEPS + 1, 3))}, "requirement_names"),
    ({"requirement_names": ("a", "a", "b", "c")}, "distinct"),
    ({"targets": (0.0, 1.0)}, "targets"),
    ({"driver": ""}, "driver"),
    ({"context": "oval"}, "TrafficContext"),
    ({"context": TrafficContext("oval", np.zeros(STEPS), np.zeros(STEPS + 1))}, "lane"),
    ({"context": TrafficContext("oval", np.full(STEPS + 1, 0.5), np.zeros(STEPS + 1))}, "integers"),
    ({"context": TrafficContext("oval", np.zeros(STEPS + 1), np.zeros(STEPS + 1),
                                separation=-np.ones(STEPS + 1))}, "separation"),
    ({"context": TrafficContext("", np.zeros(STEPS + 1), np.zeros(STEPS + 1))}, "track"),
])
def test_malformed_logs_are_refused(overrides, message):
    with pytest.raises(DataError, match=message):
        straight_drive(**overrides)


def test_windows_keep_the_input_convention_of_p4_3():
    """u_k acts from step k-1 to k: steps 2..5 carry the states x_2..x_5 and the inputs u_3..u_5."""
    inputs = np.arange(2 * STEPS, dtype=float).reshape(STEPS, 2)          # row k-1 is u_k
    log = straight_drive(inputs=inputs)
    w = log.window(2, 5)
    assert w.steps == 3 and w.time[0] == 2 * DT
    np.testing.assert_array_equal(w.states, log.states[2:6])
    np.testing.assert_array_equal(w.inputs, inputs[2:5])                   # u_3, u_4, u_5
    np.testing.assert_array_equal(w.context.progress, log.context.progress[2:6])
    for bad in ((3, 3), (-1, 2), (0, STEPS + 1)):
        with pytest.raises(DataError, match="window"):
            log.window(*bad)
