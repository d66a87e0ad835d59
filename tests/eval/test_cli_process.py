"""The ``ioc-bench`` command as a user runs it: in its own process, with real files and pipes.

Every path the user can get wrong ends in one line ``ioc-bench: error: ...`` and exit
status 2 (never a traceback), and ``--help`` starts without the heavy stacks.  The same path
cases run in-process (fast) in ``test_cli.py``; here each is its own process (slow: every
process pays the imports).
"""

import os
import pathlib
import subprocess
import sys

import pytest

from eval.runner import run_sweep
from eval.sweep_config import parse_sweep

ROOT = pathlib.Path(__file__).resolve().parents[2]
ONE_RUN = "name: one\ntasks: [lq-linear-clean]\nmethods: [kkt-relaxed]\nseeds: 1\n"


def _command(*args: str, **popen) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "eval.cli", *args], cwd=ROOT, env=env, text=True,
                            stdout=popen.pop("stdout", subprocess.PIPE), stderr=subprocess.PIPE, **popen)


def one_run_store(path: pathlib.Path) -> pathlib.Path:
    """A results store with one run (kkt-relaxed on lq-linear-clean)."""
    run_sweep(parse_sweep(ONE_RUN), path, workers=1, progress=False)
    return path


def path_cases(tmp_path: pathlib.Path, store: pathlib.Path) -> dict[str, tuple[str, ...]]:
    """Words of the expected error -> arguments, for every unusable path of issue 12 item 8."""
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory")
    (tmp_path / "one.yaml").write_text(ONE_RUN)
    cases = {
        "is a file, not a directory": ("sweep", str(tmp_path / "one.yaml"), "--store", str(a_file / "x.sqlite")),
        "a-file is a file, not a directory": ("report", "--store", str(store), "--out", str(a_file / "rep")),
        "cannot write the table": ("table", "--store", str(store), "--out", str(a_file / "t.md")),
        "no such file": ("table", "--store", str(store), "--into", str(tmp_path / "missing.md")),
    }
    if pathlib.Path("/proc/self").is_dir():   # procfs: no new directories, no new files
        cases["cannot create the report directory"] = ("report", "--store", str(store), "--out",
                                                       "/proc/ioc-bench-test/rep")
        cases["cannot write the table /proc"] = ("table", "--store", str(store), "--out", "/proc/ioc-bench.md")
    return cases


def _assert_one_line_error(proc: subprocess.Popen, words: str) -> None:
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("ioc-bench: error: ") and words in err, err


@pytest.mark.slow
def test_unusable_paths_give_one_line_errors(tmp_path):
    cases = path_cases(tmp_path, one_run_store(tmp_path / "r.sqlite"))
    procs = {words: _command(*args) for words, args in cases.items()}  # started together, checked in turn
    for words, proc in procs.items():
        _assert_one_line_error(proc, words)


def test_a_closed_pipe_is_one_line_not_a_traceback():
    read, write = os.pipe()
    os.close(read)                 # like ``| head -c 100`` that has already exited
    try:
        proc = _command("methods", "--json", stdout=write)
    finally:
        os.close(write)
    _assert_one_line_error(proc, "broken pipe")


def test_a_store_in_a_new_directory_is_created_with_a_message(tmp_path):
    (tmp_path / "one.yaml").write_text(ONE_RUN)
    target = tmp_path / "new" / "sub" / "r.sqlite"
    proc = _command("sweep", str(tmp_path / "one.yaml"), "--store", str(target), "--no-progress")
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and target.is_file() and "1 computed (1 optimal)" in out
    assert f"ioc-bench: created directory {target.parent} for the results store" in err


#: the stacks a listing must not load: the deep baselines', the solvers' (building a spec compiles
#: CasADi functions; scipy.optimize is the bulk of scipy's import) and the gait plant's physics
_STACKS = ("torch", "imitation", "stable_baselines3", "casadi", "scipy.optimize", "mujoco")
_MODULES = ("import sys\nfrom eval.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            f"print(' '.join(sorted(m for m in {(*_STACKS, 'ioc_envs', 'scipy')!r} if m in sys.modules)), "
            "file=sys.stderr)\n")


def _modules_after(*args: str) -> set[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", _MODULES, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300, check=True)
    return set(done.stderr.strip().splitlines()[-1].split()) if done.stderr.strip() else set()


def test_help_imports_none_of_the_stacks():
    assert _modules_after("--help") == set()
    assert _modules_after("report", "--help") == set()


def test_listings_import_neither_torch_nor_the_solvers():
    """``envs`` and ``tasks`` read the envs' declarations and the tasks' recipes: no spec built,
    no env module loaded (issue 12 item 9; ``benchmarks/bench_cli_listings.py`` times them)."""
    for args in (("envs",), ("envs", "--json"), ("tasks",), ("tasks", "--json")):
        loaded = _modules_after(*args)
        assert "ioc_envs" in loaded and not set(_STACKS) & loaded, (args, loaded)
