"""Ratings of system behaviour by human raters: the data of P3 (therapists rating gait cycles).

P3 learns a reward model from samples :math:`\\{x_i, s_i, r_i\\}_{i=1}^N` (P3-2): a feature
vector :math:`x_i` of the system's behaviour (the 48 gait features of Table P3-3, 12 per
gait phase), the input settings :math:`s_i` that produced it (Table P3-1) and integer
ratings :math:`r_i \\in \\{1, \\dots, S\\}` — one per gait phase (heel strike, mid stance, toe
off, swing; P3 §4.1), given by a therapist.  :class:`Ratings` holds such samples with who
rated them and who walked, validated on construction, so that an estimator can rely on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ioc_envs.data.checks import column, frozen, names
from ioc_envs.errors import DataError

__all__ = ["Ratings", "GAIT_PHASES"]

#: the gait phases rated in P3 §4.1 (Figure P3-5): heel strike, mid stance, toe off, swing
GAIT_PHASES = ("HS", "MS", "TO", "SW")


@dataclasses.dataclass(frozen=True, eq=False)
class Ratings:
    """Rated samples (P3-2): features, settings and integer ratings per phase, with raters.

    Parameters
    ----------
    features : array_like, shape (N, n_f)
        Feature vector :math:`x_i` of each rated behaviour (raw units; P3 normalises them to
        zero mean and unit variance on the training data, which is the estimator's job).
    labels : array_like of int, shape (N, n_phases)
        Rating :math:`r_i` of each sample in each phase, integers in ``1..scale``.
    raters : sequence of str, length N
        Who gave each sample's ratings (e.g. ``"therapist-1"``).
    settings : array_like, shape (N, n_s), optional
        Input settings :math:`s_i` that produced each behaviour (for the steady-state model
        of P3 §3.2).
    subjects : sequence of str, length N, optional
        Who produced each behaviour (e.g. the patient walking), for splits by subject.
    phases : sequence of str
        Names of the label columns; default the four gait phases of P3.
    scale : int
        :math:`S`, the best rating (P3 uses 3, and 2 for good/bad).
    feature_names, setting_names : sequence of str, optional
        Column names (e.g. Table P3-3's features per phase, Table P3-1's settings).
    trajectories : sequence, optional
        The recorded behaviour behind each sample (e.g. the gait cycles whose features were
        computed), N items, if kept.

    Raises
    ------
    DataError
        Wrong shapes, non-finite features or settings, ratings that are not integers in
        ``1..scale``, missing or malformed rater/subject ids, mismatched names.
    """

    features: np.ndarray
    labels: np.ndarray
    raters: tuple[str, ...]
    settings: np.ndarray | None = None
    subjects: tuple[str, ...] | None = None
    phases: tuple[str, ...] = GAIT_PHASES
    scale: int = 3
    feature_names: tuple[str, ...] | None = None
    setting_names: tuple[str, ...] | None = None
    trajectories: tuple[Any, ...] | None = None

    def __post_init__(self):
        try:
            features = np.asarray(self.features, dtype=float)
            labels = np.asarray(self.labels)
            settings = None if self.settings is None else np.asarray(self.settings, dtype=float)
        except (TypeError, ValueError) as exc:
            raise DataError(f"ratings: features, labels and settings must be numeric arrays: {exc}") from None
        if features.ndim != 2 or len(features) == 0 or features.shape[1] == 0:
            raise DataError(f"ratings: features must have shape (N, n_f) with N, n_f >= 1, got {features.shape}")
        n = len(features)
        if not np.isfinite(features).all():
            raise DataError("ratings: features must be finite (found NaN or inf)")
        if not (isinstance(self.scale, (int, np.integer)) and not isinstance(self.scale, bool) and self.scale >= 2):
            raise DataError(f"ratings: scale must be an integer >= 2, got {self.scale!r}")
        phases = names(self.phases, None, "ratings: phases", distinct=True)
        if not phases:
            raise DataError("ratings: phases must name at least one rated phase")
        if labels.shape == (n,) and len(phases) == 1:
            labels = labels[:, None]
        if labels.shape != (n, len(phases)):
            raise DataError(f"ratings: labels must have shape ({n}, {len(phases)}) (one rating per sample and "
                            f"phase {phases}), got {labels.shape}")
        if labels.dtype.kind not in "iuf" or not np.isfinite(labels.astype(float)).all() \
                or not np.array_equal(labels, np.round(labels)):
            raise DataError("ratings: labels must be integers")
        labels = labels.astype(int)
        if labels.min() < 1 or labels.max() > self.scale:
            raise DataError(f"ratings: labels must lie in 1..{self.scale}, got {labels.min()}..{labels.max()}")
        raters = names(self.raters, n, "ratings: raters")
        subjects = None if self.subjects is None else names(self.subjects, n, "ratings: subjects")
        if settings is not None:
            if settings.ndim != 2 or len(settings) != n or settings.shape[1] == 0:
                raise DataError(f"ratings: settings must have shape ({n}, n_s), got {settings.shape}")
            if not np.isfinite(settings).all():
                raise DataError("ratings: settings must be finite (found NaN or inf)")
        feature_names = None if self.feature_names is None else names(self.feature_names, features.shape[1],
                                                                       "ratings: feature_names")
        setting_names = None
        if self.setting_names is not None:
            if settings is None:
                raise DataError("ratings: setting_names given without settings")
            setting_names = names(self.setting_names, settings.shape[1], "ratings: setting_names")
        trajectories = None
        if self.trajectories is not None:
            trajectories = tuple(self.trajectories)
            if len(trajectories) != n:
                raise DataError(f"ratings: {len(trajectories)} trajectories for {n} samples")
        for name, value in (("features", frozen(features)), ("labels", frozen(labels)), ("raters", raters),
                            ("settings", None if settings is None else frozen(settings)), ("subjects", subjects),
                            ("phases", phases), ("scale", int(self.scale)), ("feature_names", feature_names),
                            ("setting_names", setting_names), ("trajectories", trajectories)):
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return len(self.features)

    @property
    def n_features(self) -> int:
        return self.features.shape[1]

    def phase(self, name: str) -> np.ndarray:
        """The ratings (N,) of one phase.

        Raises
        ------
        DataError
            For a phase that is not rated here.
        """
        return column(self.labels, self.phases, name, "ratings")

    def select(self, rows) -> Ratings:
        """The samples at ``rows`` (indices or a boolean mask), e.g. a training split."""
        index = np.arange(len(self))[np.asarray(rows)]
        if index.size == 0:
            raise DataError("ratings: a selection must keep at least one sample")

        def pick(values):
            return None if values is None else tuple(values[i] for i in index)

        return dataclasses.replace(self, features=self.features[index], labels=self.labels[index],
                                   raters=pick(self.raters), subjects=pick(self.subjects),
                                   settings=None if self.settings is None else self.settings[index],
                                   trajectories=pick(self.trajectories))

    def binary(self) -> Ratings:
        """The good/bad ratings of P3 §5 (S = 2): the best rating is good (2), every other bad (1)."""
        return dataclasses.replace(self, labels=np.where(self.labels == self.scale, 2, 1), scale=2)

    @classmethod
    def concatenate(cls, parts: Sequence[Ratings]) -> Ratings:
        """Samples of several containers with the same phases, scale and columns, in order.

        Raises
        ------
        DataError
            Empty input, or containers that do not describe the same quantities.
        """
        parts = list(parts)
        if not parts or not all(isinstance(p, Ratings) for p in parts):
            raise DataError(f"ratings: expected a non-empty list of Ratings, got {parts!r:.80}")
        first = parts[0]
        for p in parts[1:]:
            same = (p.phases, p.scale, p.n_features, p.feature_names, p.setting_names) == \
                (first.phases, first.scale, first.n_features, first.feature_names, first.setting_names)
            if not same or (p.settings is None) != (first.settings is None) \
                    or (p.subjects is None) != (first.subjects is None) \
                    or (p.trajectories is None) != (first.trajectories is None):
                raise DataError("ratings: cannot concatenate containers with different phases, scales or columns")

        def joined(attr):
            values = [getattr(p, attr) for p in parts]
            return None if values[0] is None else tuple(v for vs in values for v in vs)

        return cls(np.vstack([p.features for p in parts]), np.vstack([p.labels for p in parts]), joined("raters"),
                   None if first.settings is None else np.vstack([p.settings for p in parts]), joined("subjects"),
                   first.phases, first.scale, first.feature_names, first.setting_names, joined("trajectories"))
