"""The event-level operating point (jaxslip.tune.operating), ``jaxslip tune --operating-point``."""

import json

import numpy as np
import pytest
from _detect_data import with_force_ratio
from _tune_data import write_dataset

from jaxslip import cli
from jaxslip.detect import core, registry, runtime
from jaxslip.tune import dataset, evaluate, operating, pipeline

DET = registry.get("estimator")
GRID = {"threshold_mps": (0.06, 0.12, 0.25), "min_duration_s": (0.0, 0.004),
        "flag_contact_fraction": (1.0, 0.5)}  # fmt: skip


def test_rank_maximises_worst_gait_recall_under_the_false_alarm_target():
    nan = np.nan
    #              recall (crawl, trot)   false alarms / stance-min   F1
    rows = [
        ((0.90, 0.80), (0.5, 0.9), (0.85, 0.85)),  # as tuned; feasible, worst recall 0.80
        ((0.99, 0.97), (0.5, 1.5), (0.9, 0.9)),  # best recall, but trot over the target
        ((0.85, 0.85), (1.0, 0.2), (0.8, 0.8)),  # feasible, worst recall 0.85
        ((0.85, 0.85), (1.0, 0.2), (0.9, 0.8)),  # the same recall, higher F1: wins the tie
        ((0.70, nan), (0.1, 0.1), (0.9, nan)),  # trot without events: 0.70 bounds it
        ((0.95, 0.95), (0.5, 0.5), (0.9, 0.396)),  # trot F1 collapsed (< 0.9 x 0.85): refused
    ]
    r, fa, f1 = (np.array([row[i] for row in rows]) for i in range(3))
    assert operating.rank(r, fa, f1) == (3, "feasible", 4)
    assert operating.rank(r[[0, 5]], fa[[0, 5]], f1[[0, 5]]) == (0, "feasible", 1)
    # an exact tie down to the false alarms: the earlier point (as tuned first)
    assert operating.rank(r[[2, 2]], fa[[2, 2]], f1[[2, 2]])[0] == 0


def test_rank_without_a_feasible_point_takes_the_least_shortfall():
    r = np.array([(0.90, 0.90), (0.95, 0.96), (0.80, 1.00)])
    fa = np.array([(2.0, 2.0), (3.0, 1.5), (1.2, 1.2)])
    # shortfalls: 2 + 2 = 4; 0 + (2 + 0.5) = 2.5; 3 + 0.4 = 3.4
    assert operating.rank(r, fa, np.ones_like(r)) == (1, "trade-off", 0)
    # no stance outside events (NaN false alarms) counts as none
    assert operating.rank(r, np.full_like(fa, np.nan), np.ones_like(r)) == (1, "feasible", 3)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    d = tmp_path_factory.mktemp("operating") / "data"
    write_dataset(d, seed=5, rollouts=6, samples=1500)
    loaded = dataset.load(d, core.all_inputs(DET), "true")
    batch = loaded.batch
    ratio = np.stack([with_force_ratio({"contact": c})["contact_force_ratio"]
                      for c in batch.log["contact"]]).astype(np.float32)  # fmt: skip
    batch = batch._replace(log={**batch.log, "contact_force_ratio": ratio})
    return d, batch, loaded.factors["gait"]


def test_choose_reports_what_the_runtime_path_measures(synth):
    _, batch, gaits = synth
    assert set(gaits) == {"crawl", "trot"}
    start = core.make_params(DET, threshold_mps=[0.1, 0.2, 0.1, 0.2])
    op = operating.choose(DET, start, batch, gaits, GRID)
    rec = op.record
    assert rec["n_points"] == 1 + 3 * 2 * 2 and rec["criterion"] == "events"
    assert rec["as_tuned_values"] == {
        "threshold_mps": pytest.approx(0.15),
        "min_duration_s": 0.0,
        "flag_contact_fraction": 1.0,
    }
    chosen = rec["chosen_values"]
    th = np.asarray(op.params.threshold_mps)
    assert np.mean(th) == pytest.approx(chosen["threshold_mps"])
    np.testing.assert_allclose(th / th[0], [1.0, 2.0, 1.0, 2.0])  # the legs' ratios kept
    assert float(op.params.min_duration_s) == chosen["min_duration_s"]
    assert float(op.params.flag_contact_fraction) == chosen["flag_contact_fraction"]
    for field in ("sigma_acc", "gate", "hysteresis"):  # fields off the grid: as they were
        assert float(getattr(op.params, field)) == pytest.approx(float(getattr(start, field)))
    # the recorded validation metrics are those of the runtime's float64 path, per gait
    for gait, m in rec["validation"].items():
        part = dataset.take(batch, np.where(gaits == gait)[0])
        ref = evaluate.flag_metrics(evaluate.detector_flags(DET, op.params, part), part)
        for key in ("f1", "event_recall", "false_alarms_per_min"):
            assert m[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-9), (gait, key)
        assert m["n_rollouts"] == part.label.shape[0]
    # no grid point beats the chosen one by the criterion (the as-tuned one included)
    rows = [rec["validation"], rec["validation_as_tuned"]]
    worst = [min(v["event_recall"] for v in row.values()) for row in rows]
    feasible = [all(v["false_alarms_per_min"] <= 1.0 for v in row.values()) for row in rows]
    if rec["rule"] == "feasible":
        assert feasible[0] and (not feasible[1] or worst[0] >= worst[1])
    json.dumps(pipeline._sanitize(rec), allow_nan=False)


def test_choose_refuses_a_detector_without_operating_fields(synth):
    _, batch, gaits = synth
    thesis = registry.get("thesis")
    with pytest.raises(Exception, match="has no operating-point fields"):
        operating.choose(thesis, core.make_params(thesis), batch, gaits)


def test_tune_cli_records_the_operating_point(synth, tmp_path, capsys):
    d, _, _ = synth
    out = tmp_path / "tuned.json"
    rc = cli.main(["tune", "--data", str(d), "--out", str(out), "--contact", "true",
                   "--detector", "estimator", "--steps", "2", "--eval-every", "1",
                   "--batch-rollouts", "2", "--operating-point", "events"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0 and "operating point (" in text
    cfg = runtime.load_config(out)
    op = cfg.to_json()["provenance"]["operating_point"]
    assert op["criterion"] == "events" and op["rule"] in ("feasible", "trade-off")
    assert set(op["validation"]) == {"crawl", "trot"}
    for name in ("min_duration_s", "flag_contact_fraction"):
        assert float(getattr(cfg.params, name)) == op["chosen_values"][name]
    assert np.mean(cfg.params.threshold_mps) == pytest.approx(op["chosen_values"]["threshold_mps"])
    rc = cli.main(["tune", "--data", str(d), "--out", str(tmp_path / "t.json"),
                   "--contact", "true", "--operating-point", "events"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "detector 'thesis' has no operating-point fields" in err
