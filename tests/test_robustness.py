"""experiments/robustness.py end to end on a tiny set (issue 22): one compile, two sets.

The experiment runs as its own process, as a user runs it (``python experiments/robustness.py``),
without the test run's persistent compilation cache: twice (of about four CI runs, 2026-12-23/24)
the pytest worker running it in-process died of a segmentation fault inside jaxlib, in
``executable.serialize()`` while JAX wrote this program to that cache (``compilation_cache.
put_executable_and_time``), never when run alone. A script enables no cache, so nothing is
serialized, and a crash there would fail this test, not kill the worker.
"""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np

from jaxslip import data
from jaxslip.compile_cache import CACHE_ENV

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "experiments/results/cpu_estimator_grid/tuned48_tied.json"
NO_CACHE = {**os.environ, CACHE_ENV: "off"}


def test_robustness_matrix_runs(tmp_path):
    out = tmp_path / "rob"
    run = subprocess.run([
        sys.executable, str(ROOT / "experiments/robustness.py"), "--config", f"tied={CONFIG}",
        "--rollouts", "2", "--seconds", "1.0", "--batch", "2", "--levels", "target",
        "--only", "log_rate_hz", "--out", str(out),
    ], capture_output=True, text=True, timeout=900, env=NO_CACHE)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    result = json.loads((out / "robustness.json").read_text())
    row = result["table"]["tied"]
    assert list(row) == ["unshifted", "log_rate_hz=500"]
    assert row["unshifted"]["meets_target"] is None
    cell = row["log_rate_hz=500"]
    assert 0.0 <= cell["all"]["f1"] <= 1.0 and cell["all"]["n_rollouts"] == 2
    assert cell["f1_drop"] == cell["all"]["f1"] - row["unshifted"]["all"]["f1"]
    # the 500 Hz set is the unshifted one at every other sample
    fast = data.load_rollouts(out / "data/unshifted", ["q"])
    slow = data.load_rollouts(out / "data/log_rate_hz=500", ["q"])
    np.testing.assert_allclose(np.diff(slow["t"]), 0.002, rtol=1e-9)
    np.testing.assert_array_equal(slow["q"], fast["q"][:, ::2])
    manifest = data.load_manifest(out / "data/log_rate_hz=500")
    assert manifest["config"]["randomization"]["fixed"]["log_rate_hz"] == 500.0
    assert (out / "robustness.png").stat().st_size > 1000
    assert "log_rate_hz=500" in (out / "robustness.md").read_text()
