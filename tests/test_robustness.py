"""experiments/robustness.py end to end on a tiny set (issue 22): one compile, two sets."""

import json
import pathlib
import sys

import numpy as np

from jaxslip import data

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "experiments/results/cpu_estimator_grid/tuned48_tied.json"


def test_robustness_matrix_runs(tmp_path):
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import robustness
    finally:
        sys.path.pop(0)
    out = tmp_path / "rob"
    rc = robustness.main([
        "--config", f"tied={CONFIG}", "--rollouts", "2", "--seconds", "1.0", "--batch", "2",
        "--levels", "target", "--only", "log_rate_hz", "--out", str(out),
    ])  # fmt: skip
    assert rc == 0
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
