"""The ratings container of P3 (P3-2): validation, views, the good/bad reduction of P3 §5."""

import numpy as np
import pytest

from ioc_envs import DataError, Ratings


def sample(n=6, seed=0, **overrides):
    rng = np.random.default_rng(seed)
    kwargs = {"features": rng.standard_normal((n, 5)), "labels": rng.integers(1, 4, (n, 4)),
              "raters": [f"therapist-{i % 2}" for i in range(n)], "settings": rng.uniform(0, 1, (n, 7)),
              "subjects": [f"subject-{i // 3}" for i in range(n)]}
    return Ratings(**{**kwargs, **overrides})


def test_a_valid_container_is_frozen_and_typed():
    r = sample()
    assert len(r) == 6 and r.n_features == 5 and r.labels.dtype.kind == "i"
    assert r.phases == ("HS", "MS", "TO", "SW") and r.scale == 3
    with pytest.raises(ValueError):
        r.features[0, 0] = 1.0           # the container owns read-only copies
    np.testing.assert_array_equal(r.phase("TO"), r.labels[:, 2])


@pytest.mark.parametrize(("overrides", "message"), [
    ({"features": np.zeros((6, 0))}, "shape"),
    ({"features": np.full((6, 5), np.nan)}, "finite"),
    ({"labels": np.zeros((6, 4), dtype=int)}, "1..3"),
    ({"labels": np.full((6, 4), 4)}, "1..3"),
    ({"labels": np.full((6, 4), 2.5)}, "integers"),
    ({"labels": np.ones((6, 3), dtype=int)}, "one rating per sample and phase"),
    ({"raters": ["a"] * 5}, "6 names"),
    ({"raters": ["a"] * 5 + [""]}, "non-empty"),
    ({"subjects": "subject-0"}, "sequence"),
    ({"settings": np.ones((5, 7))}, "settings"),
    ({"settings": np.full((6, 7), np.inf)}, "finite"),
    ({"settings": None, "setting_names": ["s"] * 7}, "without settings"),
    ({"phases": ("HS", "HS", "TO", "SW")}, "distinct"),
    ({"scale": 1}, "scale"),
    ({"feature_names": ["x"] * 4}, "5 names"),
    ({"trajectories": [None] * 5}, "5 trajectories for 6 samples"),
])
def test_malformed_ratings_are_refused(overrides, message):
    with pytest.raises(DataError, match=message):
        sample(**overrides)


def test_binary_ratings_are_good_for_the_best_rating_only():
    """P3 §5: ratings 1 and 2 are samples of a bad gait, rating 3 of a good one (S = 2)."""
    r = sample(labels=np.array([[1, 2, 3, 3]] * 6))
    b = r.binary()
    assert b.scale == 2 and np.array_equal(b.labels, np.array([[1, 1, 2, 2]] * 6))


def test_select_and_concatenate_split_and_restore_the_samples():
    r = sample(n=9, seed=3)
    train, held_out = r.select(np.arange(9) < 6), r.select([6, 7, 8])
    back = Ratings.concatenate([train, held_out])
    for name in ("features", "labels", "settings"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    assert back.raters == r.raters and back.subjects == r.subjects
    with pytest.raises(DataError, match="at least one"):
        r.select(np.zeros(9, dtype=bool))
    with pytest.raises(DataError, match="different"):
        Ratings.concatenate([r, r.binary()])
