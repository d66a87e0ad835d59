"""The light trajectory type: imitation's fields and validation, accepted alongside imitation's own."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest

import ioc_envs
from ioc_envs import DataError, Trajectory, TrajectoryWithRew
from ioc_envs.data.trajectory import as_trajectory, is_trajectory
from ioc_envs.segments import segment

imitation_types = pytest.importorskip("imitation.data.types")

ENV = "ioc_envs/ConstrainedLQ-v0"
SPEC = ioc_envs.spec(ENV)
ROOT = pathlib.Path(__file__).parents[3]

# (obs, acts, infos, rews) of well-formed and malformed trajectories
CASES = [
    (np.zeros((4, 2)), np.zeros((3, 1)), None, np.zeros(3)),
    (np.zeros((4, 2)), np.zeros((3, 1)), np.array([{}] * 3), np.zeros(3)),
    (np.zeros((3, 2)), np.zeros((3, 1)), None, np.zeros(3)),            # obs not one longer
    (np.zeros((5, 2)), np.zeros((3, 1)), None, np.zeros(3)),
    (np.zeros((4, 2)), np.zeros((3, 1)), np.array([{}] * 2), np.zeros(3)),  # infos of the wrong length
    (np.zeros((1, 2)), np.zeros((0, 1)), None, np.zeros(0)),            # no action
    (np.zeros((4, 2)), np.zeros((3, 1)), None, np.zeros(2)),            # rewards of the wrong length
    (np.zeros((4, 2)), np.zeros((3, 1)), None, np.zeros((3, 1))),       # rewards not 1-D
    (np.zeros((4, 2)), np.zeros((3, 1)), None, np.zeros(3, dtype=int)),  # rewards not float
]


def _accepts(cls, **fields) -> bool:
    try:
        cls(**fields)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize(("obs", "acts", "infos", "rews"), CASES)
def test_validation_is_imitations(obs, acts, infos, rews):
    plain = dict(obs=obs, acts=acts, infos=infos, terminal=True)
    assert _accepts(Trajectory, **plain) == _accepts(imitation_types.Trajectory, **plain)
    assert (_accepts(TrajectoryWithRew, **plain, rews=rews)
            == _accepts(imitation_types.TrajectoryWithRew, **plain, rews=rews))


def test_bad_trajectories_raise_data_error():
    with pytest.raises(DataError, match="one more observation"):
        Trajectory(obs=np.zeros((3, 2)), acts=np.zeros((3, 1)), infos=None, terminal=True)
    with pytest.raises(DataError, match="floats"):
        TrajectoryWithRew(obs=np.zeros((2, 2)), acts=np.zeros((1, 1)), infos=None, terminal=True,
                          rews=np.zeros(1, dtype=int))


def test_fields_length_and_equality():
    t = Trajectory(obs=np.arange(8.0).reshape(4, 2), acts=np.ones((3, 1)), infos=None, terminal=False)
    assert len(t) == 3 and [f for f in vars(t)] == ["obs", "acts", "infos", "terminal"]
    assert t == Trajectory(obs=t.obs.copy(), acts=t.acts.copy(), infos=np.array([{}] * 3), terminal=False)
    assert t != Trajectory(obs=t.obs, acts=t.acts + 1, infos=None, terminal=False)
    assert t != TrajectoryWithRew(obs=t.obs, acts=t.acts, infos=None, terminal=False, rews=np.zeros(3))
    with pytest.raises(AttributeError):
        t.terminal = True   # frozen


def test_imitation_trajectories_are_accepted_and_converted():
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, rewards=True)[0]
    theirs = imitation_types.TrajectoryWithRew(obs=demo.obs, acts=demo.acts, infos=demo.infos,
                                               terminal=demo.terminal, rews=demo.rews)
    assert is_trajectory(theirs) and as_trajectory(theirs) == demo
    assert type(as_trajectory(theirs)) is TrajectoryWithRew
    plain = imitation_types.Trajectory(obs=demo.obs, acts=demo.acts, infos=None, terminal=True)
    assert type(as_trajectory(plain)) is Trajectory
    (x, u), = SPEC.unpack([demo])
    for states, inputs in SPEC.unpack([theirs, plain]):
        np.testing.assert_array_equal(states, x)
        np.testing.assert_array_equal(inputs, u)
    piece = segment(SPEC, theirs, 2, 3)
    assert isinstance(piece, TrajectoryWithRew)
    np.testing.assert_array_equal(piece.rews, demo.rews[2:5])
    np.testing.assert_array_equal(SPEC.states(piece), x[2:6])


def test_non_trajectories_are_refused():
    assert not is_trajectory((np.zeros((2, 4)), np.zeros((1, 1))))
    with pytest.raises(DataError, match="expected a Trajectory"):
        as_trajectory({"obs": np.zeros((2, 4)), "acts": np.zeros((1, 1))})


def test_import_ioc_envs_needs_no_deep_learning_stack():
    code = ("import sys, ioc_envs, gymnasium as gym; gym.make('ioc_envs/LQR-v0').reset(seed=0); "
            "ioc_envs.demonstrations('ioc_envs/LQR-v0', 1, seed=0); "
            "print(sorted(m for m in ('torch', 'imitation', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
