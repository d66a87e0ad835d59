"""Optional extras: the core install lists the deep baselines, marks them unavailable, names the extra.

A missing ``imitation`` is simulated in a fresh interpreter by ``sys.modules[name] = None``, which
makes both ``import imitation`` and ``importlib.util.find_spec`` behave as if it were not installed.
"""

import json
import pathlib
import subprocess
import sys

import pytest

import methods
from ioc_envs import MissingDependencyError, UnknownNameError
from methods import extras

ROOT = pathlib.Path(__file__).parents[2]
DEEP = ["airl", "bc", "dagger", "gail"]

PROBE = """
import json, sys
for name in {absent!r}:
    sys.modules[name] = None
import ioc_envs, methods
out = {{"listed": methods.names(), "unavailable": {{n: methods.unavailable(n) for n in methods.names()}}}}
errors = {{}}
def attempt(label, fn):
    try:
        fn()
    except ioc_envs.MissingDependencyError as exc:
        errors[label] = [type(exc).__name__, exc.extra, str(exc)]
    except Exception as exc:
        errors[label] = [type(exc).__name__, None, str(exc)]
attempt("make gail", lambda: methods.make("gail"))
attempt("import adapters", lambda: __import__("baselines.imitation_adapters"))
attempt("neural guided-cost", lambda: methods.make("guided-cost", reward="neural"))
spec = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")
demos = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 2, seed=0)
out["kkt-relaxed"] = methods.make("kkt-relaxed").fit(spec, demos).status
out["errors"] = errors
print(json.dumps(out))
"""


def _probe(absent):
    out = subprocess.run([sys.executable, "-c", PROBE.format(absent=list(absent))], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_this_install_has_the_deep_extra():
    assert extras.missing("deep") == []
    assert all(methods.unavailable(n) is None for n in methods.names())


def test_without_imitation_the_deep_baselines_are_listed_unavailable_with_the_extra_named():
    out = _probe(["imitation"])
    assert set(DEEP) <= set(out["listed"])
    for name in DEEP:
        assert 'pip install "ioc-bench[deep]"' in out["unavailable"][name] and "imitation" in out["unavailable"][name]
    assert {n for n, why in out["unavailable"].items() if why} == set(DEEP)
    for label in ("make gail", "import adapters"):
        kind, extra, message = out["errors"][label]
        assert (kind, extra) == ("MissingDependencyError", "deep") and "ioc-bench[deep]" in message
    assert "neural guided-cost" not in out["errors"]    # it needs only torch, which is there
    assert out["kkt-relaxed"] == "optimal"              # the thesis estimators need no extra


def test_without_torch_the_neural_guided_cost_names_the_extra(monkeypatch):
    # (scipy probes sys.modules["torch"], so torch's absence is simulated in the module search)
    monkeypatch.setattr(extras, "_installed", lambda module: module != "torch")
    with pytest.raises(MissingDependencyError, match=r"neural reward needs the optional extra 'deep' \(torch") as err:
        methods.make("guided-cost", reward="neural")
    assert err.value.extra == "deep"
    assert methods.make("guided-cost").reward == "linear"
    assert "torch not installed" in methods.unavailable("bc")


def test_require_and_missing_refuse_unknown_extras():
    with pytest.raises(UnknownNameError, match="unknown extra"):
        extras.missing("gpu")
    with pytest.raises(UnknownNameError, match="not all of"):
        extras.require("deep", "x", modules=("jax",))
    with pytest.raises(UnknownNameError, match="unknown method"):
        methods.unavailable("no-such-method")
    extras.require("deep", "this test")   # installed: no error
    assert issubclass(MissingDependencyError, ImportError)
