"""``jaxslip demo`` end to end on a tiny setting (same MJX shapes as test_simulate)."""

import json

from jaxslip import demo
from jaxslip.detect import runtime


def test_demo_writes_config_report_and_figures(tmp_path):
    settings = dict(
        train_rollouts=4, test_rollouts=2, seconds=0.5, batch=4, chunk_steps=250,
        tune_steps=4, grid=None, batch_rollouts=2,
    )  # fmt: skip
    stages = []
    summary = demo.run_demo(tmp_path, settings, on_stage=stages.append)
    assert [s.split()[0] for s in stages] == [
        "simulate", "simulate", "tune", "tune", "evaluate", "report"]  # fmt: skip
    cfg = runtime.load_config(tmp_path / "tuned.json")
    assert cfg.provenance["data"]["scenario"] == "random"
    assert cfg.detector == "estimator"  # the best detector is the default
    assert runtime.load_config(tmp_path / "tuned_thesis.json").detector == "thesis"
    evaluation = json.loads((tmp_path / "evaluation.json").read_text())
    assert list(evaluation) == [
        "estimator tuned", "estimator untuned (chi2 gate 7.82)", "estimator shipped (hyq)",
        "thesis tuned",
        "thesis defaults (p 99, per-rollout)", "Focchi one-leg (eps 0.04 m/s)",
        "Focchi multi-leg (eps 1 m/s)",
    ]  # fmt: skip
    for m in evaluation.values():
        assert set(m["per_leg"]) == {"LF", "RF", "LH", "RH"}
        assert m["per_gait"]  # at least one gait among the held-out rollouts
    rmse = evaluation["estimator tuned"]["base_vel_rmse_mps"]["all"]
    assert 0 <= rmse < evaluation["estimator tuned"]["leg_odometry_rmse_mps"]["all"]
    assert "base_vel_rmse_mps" not in evaluation["thesis tuned"]
    report = (tmp_path / "report.md").read_text()
    pngs = [line[line.index("(") + 1 : -1] for line in report.splitlines() if line.startswith("![")]
    assert len(pngs) >= 3
    for name in pngs:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert (
        summary["held_out"]["estimator tuned"]["per_leg"]["LF"].keys()
        == evaluation["estimator tuned"]["per_leg"]["LF"].keys()
    )
