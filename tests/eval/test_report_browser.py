"""The leaderboard page in a real browser: headless Chromium (Debian package ``chromium``).

A copy of the page gets a probe script that, after load, measures the layout at a 1400 px
window — the page's scroll width, every table's overflow, every image's decoded size — and
sorts and filters one table through the page's own controls, then writes the findings into
the DOM, which ``--dump-dom`` returns.  A screenshot is saved next to the report for a look.
"""

from __future__ import annotations

import json
import pathlib
import re
import shutil
import subprocess

import numpy as np
import pytest

from eval.report import build
from eval.store import RunRecord, Store
from eval.tasks import Task

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if pathlib.Path("/usr/bin/chromium").exists() else None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt install "
                                                         "chromium); the report's layout is checked in a browser")
WIDTH = 1400
#: labels as long as the registered ones, crowded in accuracy and fit time (the scatter's worst case)
LABELS = ("kkt-relaxed", "kkt-ml", "kkt-ml-x0", "kkt-finite-horizon", "shortest-path", "ml-finite-horizon",
          "feature-matching", "maxent-local", "maxent-sampled", "guided-cost (neural reward, 2 layers)")
PARTIAL = ("riccati-convex", "riccati-ml")

PROBE = """
<script>
window.addEventListener("load", function () {
  var tables = Array.prototype.map.call(document.querySelectorAll("table"), function (t) {
    var box = t.parentNode;
    return {overflow: box.scrollWidth - box.clientWidth, width: t.getBoundingClientRect().width};
  });
  var images = Array.prototype.map.call(document.images, function (img) {
    return {complete: img.complete, width: img.naturalWidth, height: img.naturalHeight};
  });
  var table = document.querySelector("table.sortable"), th = table.tHead.rows[0].cells[1];
  th.click();
  var sorted = Array.prototype.map.call(table.tBodies[0].rows, function (r) { return r.cells[1].textContent; });
  th.click();
  var reversed = Array.prototype.map.call(table.tBodies[0].rows, function (r) { return r.cells[1].textContent; });
  var box = document.querySelector("input.filter");
  box.value = "kkt-ml";
  box.dispatchEvent(new Event("input"));
  var shown = Array.prototype.filter.call(table.tBodies[0].rows, function (r) { return r.style.display !== "none"; })
    .map(function (r) { return r.cells[1].textContent; });
  var out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({scrollWidth: document.documentElement.scrollWidth,
    clientWidth: document.documentElement.clientWidth, tables: tables, images: images,
    sorted: sorted, reversed: reversed, filtered: shown});
  document.body.appendChild(out);
});
</script>
"""


def _store(path: pathlib.Path) -> Store:
    """Ten methods on four tasks of two suites, two more on one suite only; scores over 14 decades."""
    store = Store(path)
    tasks = [Task(name=f"lq-{k}", env_id="ioc_envs/ConstrainedLQ-v0") for k in ("a", "b")] + \
            [Task(name=f"lqr-{k}", env_id="ioc_envs/LQR-v0") for k in ("a", "b")]
    store.register_tasks(tasks)
    sweep = store.begin_sweep("sweeps/browser.yaml", "name: browser\n", {"git_revision": "abc", "date": "today"})
    rng = np.random.default_rng(0)
    for t, task in enumerate(tasks):
        labels = LABELS + (PARTIAL if task.name.startswith("lqr") else ())
        for m, label in enumerate(labels):
            for seed in range(5):
                error = 10.0 ** (-14 + 1.3 * m + t) * (1 + rng.uniform())
                metrics = {"input_error": error, "param_error": 2 * error, "regret": 0.1 * error,
                           "state_error": error, "constraint_violations": 0, "plan_failures": 0}
                ok = not (label == "kkt-ml-x0" and seed == 0)
                store.add(RunRecord(key=f"{task.name}-{label}-{seed}", task=task.name, task_version=1,
                                    method=label, label=label, config={}, seed=seed,
                                    status="optimal" if ok else "failed",
                                    error="" if ok else "IPOPT: Maximum_Iterations_Exceeded " * 8,
                                    metrics=metrics if ok else {},
                                    data_used={"demonstrations": 1 + t, "transitions": 10 * (1 + t), "env_steps": 0},
                                    fit_seconds=0.01 * (1 + 0.05 * m) * (1 + 0.1 * rng.uniform()), sweep_id=sweep))
    return store


def _chromium(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           f"--window-size={WIDTH},1000", *args], capture_output=True, text=True, timeout=180)


def test_report_fits_1400_px_images_load_tables_sort_and_filter(tmp_path):
    with _store(tmp_path / "s.sqlite") as store:
        html_path, _ = build(store, tmp_path / "report", reps=200)
    page = html_path.read_text(encoding="utf-8")
    probed = tmp_path / "report" / "probed.html"
    probed.write_text(page.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    done = _chromium("--virtual-time-budget=10000", "--dump-dom", probed.as_uri())
    match = re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.S)
    assert match, f"the probe did not run: {done.stderr[-2000:]}"
    found = json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert found["clientWidth"] <= WIDTH and found["scrollWidth"] <= found["clientWidth"], found["scrollWidth"]
    assert all(t["overflow"] <= 0 for t in found["tables"]), found["tables"]   # no table needs its own scrollbar
    assert len(found["images"]) >= 5 and all(i["complete"] and i["width"] > 0 for i in found["images"])
    ranked = list(LABELS)      # the first table ranks the ten full-coverage methods, not the two partial ones
    assert found["sorted"] == sorted(ranked, key=str.lower) and found["reversed"] == found["sorted"][::-1]
    assert sorted(found["filtered"]) == ["kkt-ml", "kkt-ml-x0"]
    shot = tmp_path / "report" / "screenshot.png"
    _chromium(f"--screenshot={shot}", html_path.as_uri())
    assert shot.is_file() and shot.stat().st_size > 10_000
