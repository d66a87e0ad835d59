"""The gait-trainer plant of GaitSettings-v0: anthropometry, references, physics, features (issue 15, item 1)."""

import mujoco
import numpy as np
import pytest

from ioc_envs import ConfigError, DataError
from ioc_envs.envs.gait.anthropometry import Body
from ioc_envs.envs.gait.features import FEATURE_NAMES, WINDOWS, gait_features
from ioc_envs.envs.gait.orthosis import hip_reference, knee_reference
from ioc_envs.envs.gait.plant import GaitPlant, Walk
from ioc_envs.envs.gait.settings import LOWER, STEPS, UPPER, check_settings, normalise, snap
from ioc_envs.envs.gait.subjects import subject

SETTINGS = np.array([41.0, 3.0, 62.0, 3.0, 2.0, 0.45, 25.0])


@pytest.fixture(scope="module")
def plant():
    return GaitPlant(Body(175, 75))


@pytest.fixture(scope="module")
def walk(plant):
    return plant.walk(SETTINGS)


def test_segments_follow_winters_table():
    """Winter (2009) Table 4.1 for a 175 cm, 75 kg body, computed by hand."""
    body = Body(175, 75)
    thigh, shank, foot = body.segment("thigh"), body.segment("shank"), body.segment("foot")
    assert thigh.length == pytest.approx(0.245 * 1.75) and thigh.mass == pytest.approx(7.5)
    assert shank.length == pytest.approx(0.246 * 1.75) and shank.mass == pytest.approx(3.4875)
    assert foot.mass == pytest.approx(1.0875) and thigh.com == pytest.approx(0.433 * 0.42875)
    assert thigh.inertia == pytest.approx(7.5 * (0.323 * 0.42875) ** 2)
    with pytest.raises(ConfigError, match="height"):
        Body(90, 70)


def test_the_model_carries_the_whole_body_mass(plant):
    """HAT + two legs of Winter's fractions = the body weight (the fractions sum to one)."""
    m = plant.model
    belt = m.body("belt").id
    total = sum(m.body_mass[i] for i in range(1, m.nbody) if i != belt)
    assert total == pytest.approx(75.0, rel=1e-6)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(75.0 + m.body_mass[belt])


def test_references_span_the_ranges_of_motion_and_their_rates_are_derivatives():
    phi = np.linspace(0, 1, 20001)[:-1]
    q, dq = hip_reference(phi, 41.0, 3.0)
    assert np.rad2deg(q.max() - q.min()) == pytest.approx(41.0, abs=1e-4)
    assert np.rad2deg(q.max() + q.min()) / 2 == pytest.approx(3.0, abs=1e-4)
    k, dk = knee_reference(phi, 62.0, 3.0)
    assert np.rad2deg(k.min()) == pytest.approx(3.0, abs=1e-4) and np.rad2deg(k.max()) == pytest.approx(65.0, abs=1e-3)
    h = 1e-6
    for f, d, args in ((hip_reference, dq, (41.0, 3.0)), (knee_reference, dk, (62.0, 3.0))):
        fd = (f(phi + h, *args)[0] - f(phi - h, *args)[0]) / (2 * h)
        np.testing.assert_allclose(d, fd, atol=1e-4 * np.abs(fd).max())


def test_settings_are_checked_normalised_and_snapped():
    np.testing.assert_allclose(normalise(LOWER), 0.0)
    np.testing.assert_allclose(normalise(UPPER), 1.0)
    np.testing.assert_allclose(snap([41.4, 3.4, 61.0, 2.6, 2.04, 0.452, 25.0]), [41, 3, 62, 3, 2.0, 0.45, 25])
    with pytest.raises(DataError, match="speed=4"):
        check_settings([41, 3, 62, 3, 4.0, 0.45, 25])
    with pytest.raises(DataError, match="finite"):
        check_settings([41, 3, np.nan, 3, 2.0, 0.45, 25])
    with pytest.raises(DataError, match="7 finite"):
        check_settings([41, 3])


def test_the_orthosis_tracks_its_reference_and_the_belt_runs_at_the_treadmill_speed(walk):
    err = np.rad2deg(np.abs(walk.angle - walk.reference))
    assert np.median(err) < 3.0                  # stiff servos (guidance 100 %)
    np.testing.assert_allclose(walk.belt_velocity, -2.0 / 3.6, atol=0.02)
    contact = walk.in_contact()
    # alternate stance: each heel carries load in one part of the cycle and is off the belt in the other
    assert 0.3 < contact[:, 0].mean() < 0.8 and 0.3 < contact[:, 2].mean() < 0.8


def test_the_48_features_are_the_table_p3_3_statistics_of_the_windows():
    """On a synthetic walk with known signals, against a separately written computation."""
    dt, period = 0.01, 2.0
    t = np.arange(0, 4 * period, dt)
    phase, cycle = (t / period) % 1.0, (t // period).astype(int)
    rate = np.c_[np.cos(t), -np.sin(t), np.cos(t), -np.sin(t)]
    angle = np.c_[np.sin(t), np.cos(t), np.sin(t + np.pi), np.cos(t + np.pi)]
    torque = np.c_[t, t ** 2, t + 1, 2 * t]
    n = len(t)
    synthetic = Walk(phase, cycle, angle, rate, torque, angle, np.zeros(n), np.zeros((n, 4, 2)),
                     np.zeros((n, 4, 2)), np.zeros(n), dt)
    x = gait_features(synthetic)
    lo, hi = WINDOWS["MS"]
    per_leg = []
    for leg, shift in ((0, 0.0), (1, 0.5)):
        ph = (phase + shift) % 1
        cy = cycle + (phase >= 1 - shift) if shift else cycle
        rows = []
        for c in range(5):
            m = (ph >= lo) & (ph < hi) & (cy == c)
            if m.sum() < 0.8 * 0.18 * period / dt:
                continue
            knee = 2 * leg + 1
            rows.append([np.mean(torque[m, knee] * rate[m, knee]), angle[m, knee].min(), angle[m, knee].max(),
                         np.ptp(angle[m, knee]), torque[m, knee].mean(), torque[m, knee].var()])
        per_leg.append(np.mean(rows, axis=0))
    i = FEATURE_NAMES.index("MS_knee_power_mean")
    np.testing.assert_allclose(x[i:i + 6], np.mean(per_leg, axis=0), rtol=1e-12)


def test_same_seed_same_features_and_noise_changes_them(walk):
    a = gait_features(walk, np.random.default_rng(5))
    b = gait_features(walk, np.random.default_rng(5))
    c = gait_features(walk, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (48,) and np.isfinite(a).all() and not np.array_equal(a, c)
    clean = gait_features(walk)
    angles = [i for i, n in enumerate(FEATURE_NAMES) if "angle_m" in n]
    assert np.abs(a - clean)[angles].max() < np.deg2rad(2.0)     # 0.3 deg sensor noise, extremes of ~20 samples


def test_walks_are_deterministic(plant):
    a, b = plant.walk(SETTINGS, n_cycles=5, transient=1), plant.walk(SETTINGS, n_cycles=5, transient=1)
    np.testing.assert_array_equal(a.angle, b.angle)
    with pytest.raises(ConfigError, match="transient"):
        plant.walk(SETTINGS, n_cycles=3, transient=3)


#: setting -> (feature, sign): the measured feature each setting physically moves (module docstring of the env)
DIRECTIONS = {0: ("SW_hip_angle_range", +1), 1: ("TO_hip_angle_min", +1), 2: ("SW_knee_angle_max", +1),
              3: ("MS_knee_angle_min", +1), 4: ("TO_hip_torque_mean", +1), 5: ("SW_hip_power_mean", +1),
              6: ("HS_knee_torque_mean", +1)}


@pytest.mark.parametrize("name", ["test-03", "train-03"])
def test_each_setting_moves_the_feature_it_physically_should(name):
    s0, p = subject(name).physiological, subject(name).plant()
    for k, (feature, sign) in DIRECTIONS.items():
        lo = np.clip(s0 - 2 * STEPS[k] * np.eye(7)[k], LOWER, UPPER)
        hi = np.clip(s0 + 2 * STEPS[k] * np.eye(7)[k], LOWER, UPPER)
        i = FEATURE_NAMES.index(feature)
        change = gait_features(p.walk(hi))[i] - gait_features(p.walk(lo))[i]
        assert sign * change > 0, (k, feature, change)
    # knee ROM: the swing flexion follows the reference's 4 steps of 3 degrees
    i = FEATURE_NAMES.index("SW_knee_angle_max")
    lo, hi = s0 - 6 * np.eye(7)[2], s0 + 6 * np.eye(7)[2]
    change = gait_features(p.walk(np.clip(hi, LOWER, UPPER)))[i] - gait_features(p.walk(np.clip(lo, LOWER, UPPER)))[i]
    expected = np.deg2rad(np.clip(hi, LOWER, UPPER)[2] - np.clip(lo, LOWER, UPPER)[2])
    assert change == pytest.approx(expected, rel=0.15)
