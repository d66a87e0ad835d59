"""The data collection of P3 §4.2 (Table P3-2): rated settings around each subject's physiological gait.

For each training subject a therapist rates 32 sets of settings, given as deviations from
the subject's physiological settings (the "initial physiological gait", IPG, Set 0).  The
bodyweight support deviations of Table P3-2 are percentages of the body weight.  Deviations
that leave the ranges of Table P3-1 are clipped to them.  The result is one
:class:`~ioc_envs.data.ratings.Ratings` container of the samples (P3-2): 48 features, the
7 settings and 4 ratings per set, with rater and subject ids.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ioc_envs.data.ratings import Ratings
from ioc_envs.envs.gait.features import FEATURE_NAMES
from ioc_envs.envs.gait.session import Session
from ioc_envs.envs.gait.settings import LOWER, SETTING_NAMES, UPPER
from ioc_envs.envs.gait.subjects import subject, subject_names
from ioc_envs.errors import ConfigError

__all__ = ["TABLE_P3_2", "collection_settings", "collect_ratings"]

#: Table P3-2: per set, the deviations {setting index: value} from the IPG (BWS in % of body weight)
TABLE_P3_2 = (
    {}, {0: 6}, {0: 12}, {0: -6}, {0: -12}, {1: 4}, {1: 8}, {1: -5},
    {0: 12, 1: -3}, {0: 12, 1: 3}, {0: -12, 1: -3}, {0: -12, 1: 3},
    {2: 6}, {2: 12}, {2: -9}, {2: -15}, {3: 4}, {3: 8}, {2: 15, 3: 6}, {2: 21, 3: 6},
    {4: 0.5}, {4: 1.0}, {4: -0.5}, {4: -1.0}, {5: 0.03}, {5: 0.05}, {5: -0.03}, {5: -0.05},
    {6: 15}, {6: 30}, {6: -15}, {6: -30},
)


def collection_settings(name: str) -> np.ndarray:
    """The 32 settings (32, 7) of Table P3-2 for subject ``name``, clipped to Table P3-1."""
    s = subject(name)
    rows = []
    for deviation in TABLE_P3_2:
        row = s.physiological.copy()
        for k, value in deviation.items():
            row[k] += value * s.body.weight_kg / 100.0 if k == 6 else value
        rows.append(np.clip(row, LOWER, UPPER))
    return np.array(rows)


def collect_ratings(subjects: Sequence[str] | None = None, *, seed: int | None,
                    therapists: Sequence[str] = ("therapist-1", "therapist-2")) -> Ratings:
    """Rated samples (P3-2) of Table P3-2's sets on ``subjects`` (default: the 16 training subjects).

    Subject i is rated by ``therapists[i % len(therapists)]`` in one session (one strap
    tightness), with sensor and rater noise from ``seed``.

    Raises
    ------
    ConfigError
        Unknown subject or therapist names, or no subjects.
    """
    names = subject_names("training") if subjects is None else tuple(subjects)
    if not names or not therapists:
        raise ConfigError("collect_ratings needs at least one subject and one therapist")
    rngs = np.random.default_rng(seed).spawn(len(names))
    features, labels, settings, raters, who = [], [], [], [], []
    for i, name in enumerate(names):
        rater = therapists[i % len(therapists)]
        session = Session(name, rater, rngs[i])
        for row in collection_settings(name):
            e = session.evaluate(row)
            features.append(e.features)
            labels.append(e.ratings)
            settings.append(row)
            raters.append(rater)
            who.append(name)
    return Ratings(np.array(features), np.array(labels), raters, np.array(settings), who,
                   feature_names=FEATURE_NAMES, setting_names=SETTING_NAMES)
