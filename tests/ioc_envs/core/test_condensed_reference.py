"""The condensed functions give the numbers stored before their construction was made lazy."""

import json

import numpy as np
import pytest

from tests.ioc_envs.core import condensed_reference as ref

STORED = json.loads(ref.STORE.read_text())


def _fingerprints(value) -> list:
    """One fingerprint [shape, sum, sum of squares, weighted sum] or a list of them, as a list."""
    return value if isinstance(value[0][0], list) else [value]


@pytest.mark.parametrize("name", sorted(STORED))
def test_condensed_functions_are_unchanged(name):
    now, before = ref.evaluate(ref.specs()[name]), STORED[name]
    assert now.keys() == before.keys()
    assert now["properties"] == before["properties"] and now["labels"] == before["labels"]
    for key in sorted(set(now) - {"properties", "labels"}):
        for a, b in zip(_fingerprints(now[key]), _fingerprints(before[key]), strict=True):
            assert a[0] == b[0], key
            np.testing.assert_allclose(a[1:], b[1:], rtol=1e-12, atol=1e-12, err_msg=key)
