"""Splicing a generated table into a document; one task version per table."""

import csv
import io

import pytest

from eval.report import build
from eval.store import RunRecord, Store
from eval.tables import render, splice
from ioc_envs import ConfigError


def test_splice_replaces_only_the_marked_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# t\n<!-- comparison:begin -->\nold\n<!-- comparison:end -->\ntail\n")
    splice(readme, "comparison", "| a |\n|---|\n")
    assert readme.read_text() == "# t\n<!-- comparison:begin -->\n| a |\n|---|\n<!-- comparison:end -->\ntail\n"
    with pytest.raises(ConfigError, match="exactly one"):
        splice(readme, "other", "x")


def _versioned_store(path):
    """Task t under version 1 (error 1.0, 3 runs) and version 2 (error 0.1, 2 runs): never to be pooled."""
    store = Store(path)
    for version, error, seeds in ((1, 1.0, range(3)), (2, 0.1, range(2))):
        for seed in seeds:
            store.add(RunRecord(key=f"t-{version}-{seed}", task="t", task_version=version, method="m", label="m",
                                config={}, seed=seed, status="optimal", metrics={"input_error": error},
                                data_used={"ratings": 12, "env_steps": 0}))
    return store


def test_tables_show_one_task_version_the_latest_by_default(tmp_path):
    with _versioned_store(tmp_path / "v.sqlite") as store:
        text = render(store, metric="input_error")
        assert "| m | 0.1 [0.1, 0.1] |" in text and "1/1" not in text and "2/2" in text   # v2 only, 2 runs
        assert "t v2" in text and "3 runs of other versions not shown" in text
        assert text.splitlines()[2].endswith("| fit time [s] | ratings | env steps | ok runs |")   # what was used
        old = render(store, metric="input_error", versions={"t": 1})
        assert "| m | 1 [1, 1] |" in old and "3/3" in old and "as selected" in old
        rows = list(csv.DictReader(io.StringIO(render(store, metric="input_error", fmt_name="csv"))))
        assert [(r["task_version"], r["runs"], r["ratings"]) for r in rows] == [("2", "2", "12.0")]
        with pytest.raises(ConfigError, match="stored versions: \\[1, 2\\]"):
            render(store, metric="input_error", versions={"t": 3})


def test_the_report_never_pools_task_versions(tmp_path):
    with _versioned_store(tmp_path / "v.sqlite") as store:
        html_path, md_path = build(store, tmp_path / "report", metric="input_error", reps=50)
        md = md_path.read_text()
        assert "2 runs of 1 methods" in md and "t v2" in md and "3 runs of other versions not shown" in md
