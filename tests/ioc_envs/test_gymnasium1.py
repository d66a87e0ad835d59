"""The core install under gymnasium 1.x: what RL code gets from ``pip install ioc-bench`` (no extras).

``.ci/run`` runs this module in a fresh venv with the core install and the newest gymnasium 1.x,
first without torch (nothing here may need it), then with a current stable-baselines3 next to
``tests/ioc_envs/test_registration.py`` (both checkers and PPO on every id).  The main venv has
gymnasium 0.29 and the deep extra, so there the module is skipped.
"""

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

if int(gym.__version__.split(".")[0]) < 1:
    pytest.skip(f"gymnasium {gym.__version__} < 1 (the second venv of .ci/run runs this module)",
                allow_module_level=True)

import ioc_envs  # noqa: E402
import methods  # noqa: E402
from ioc_envs.registration import ENVS  # noqa: E402

DEEP = ("airl", "bc", "dagger", "gail")


def test_import_ioc_envs_imports_no_torch_imitation_or_sb3():
    code = ("import sys, ioc_envs, gymnasium as gym\n"
            "for env_id in ioc_envs.env_ids():\n"
            "    gym.make(env_id).reset(seed=0)\n"
            "print(sorted(m for m in ('torch', 'imitation', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_module_form_and_gymnasium_checker(env_id):
    code = f"import gymnasium as gym; print(gym.make('ioc_envs:{env_id}').spec.id)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == env_id
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and np.isfinite(reward) and not terminated


def test_demonstrations_and_a_thesis_estimator_without_the_deep_extra():
    env_id = "ioc_envs/ConstrainedLQ-v0"
    spec = ioc_envs.spec(env_id)
    demos = ioc_envs.demonstrations(env_id, 3, seed=0)
    assert all(isinstance(d, ioc_envs.Trajectory) and d.obs.shape == (spec.horizon + 1, spec.obs_dim) for d in demos)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    theta = ioc_envs.truth(env_id)["theta"]
    assert result.status == "optimal"
    np.testing.assert_allclose(result.params["theta"] / result.params["theta"][-1], theta / theta[-1], rtol=1e-6)


without_deep = pytest.mark.skipif(all(methods.unavailable(n) is None for n in DEEP),
                                  reason="the deep extra is installed here")


@without_deep
def test_the_registry_lists_the_deep_baselines_and_names_the_extra():
    for name in DEEP:
        assert name in methods.names() and 'pip install "ioc-bench[deep]"' in methods.unavailable(name)
        with pytest.raises(ioc_envs.MissingDependencyError, match=r"ioc-bench\[deep\]"):
            methods.make(name)


@without_deep
def test_the_command_lists_the_deep_baselines_as_unavailable():
    code = "import sys; from eval.cli import main; sys.exit(main(['methods', '--json']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rows = {row["name"]: row for row in json.loads(out.stdout)}
    assert set(DEEP) <= set(rows) and all("ioc-bench[deep]" in rows[n]["summary"] for n in DEEP)
    assert "ioc-bench[deep]" not in rows["kkt-relaxed"]["summary"]
