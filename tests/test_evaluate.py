import json

import numpy as np
import pytest
from _tune_data import write_dataset

from jaxslip import cli
from jaxslip.schema import LEGS
from jaxslip.tune import dataset, evaluate

DT = 0.001
CONFIG = {  # a SPEC §10 config for the synthetic datasets
    "schema_version": 1,
    "margin_m": 0.3,
    "eps_v": [0.8, 0.8, 0.8, 0.8],
    "eps_v_percentile": 95.0,
    "eps_p": 0.002,
    "lowpass_cutoff_hz": 20.0,
    "contact_f_min": 50.0,
    "provenance": {},
}


def hand_batch():
    """One rollout, 6 s, all legs in stance; LF slips in [1000, 1100) and [3000, 3050)."""
    n = 6000
    t = np.arange(n) * DT
    z = np.zeros((1, n, 4, 3), np.float32)
    stance = np.ones((1, n, 4), bool)
    label = np.zeros((1, n, 4), bool)
    label[0, 1000:1100, 0] = True
    label[0, 3000:3050, 0] = True
    log = {k: z for k in ("foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")}
    return dataset.Batch(t, {**log, "contact": stance}, stance, label)


def test_metrics_on_hand_made_flags():
    b = hand_batch()
    flags = np.zeros(b.label.shape, bool)
    flags[0, 1004:1100, 0] = True  # first event: detected 4 ms late, 96 of 100 samples
    flags[0, 5000:5010, 1] = True  # a false alarm on RF (10 samples) outside any event
    flags[0, 5500:5510, 1] = True  # and another
    m = evaluate.flag_metrics(flags, b)
    tp, fp, fn = 96, 20, 4 + 50
    assert (m["tp"], m["fp"], m["fn"]) == (tp, fp, fn)
    assert m["precision"] == pytest.approx(tp / (tp + fp))
    assert m["recall"] == pytest.approx(tp / (tp + fn))
    assert m["f1"] == pytest.approx(2 * tp / (2 * tp + fp + fn))
    assert m["event_recall"] == pytest.approx(0.5) and m["n_events"] == 2
    assert m["latency_ms_median"] == pytest.approx(4.0) and m["latency_ms_p95"] == pytest.approx(
        4.0
    )
    leg_min = 4 * 6000 * DT / 60.0  # every sample of every leg (SPEC §9)
    assert m["false_alarms_per_min"] == pytest.approx(2 / leg_min, rel=1e-5)
    assert m["false_alarms_stance_per_min"] == m["false_alarms_per_min"]
    assert m["false_alarms_swing_per_min"] == 0.0 and m["short_slip_detections"] == 0
    assert m["contact_agreement"] == {"stance": 1.0, "swing": None}  # no swing sample
    lf, rf = m["per_leg"]["LF"], m["per_leg"]["RF"]
    assert lf["precision"] == pytest.approx(1.0) and lf["false_alarms_per_min"] == 0.0
    assert rf["precision"] == pytest.approx(0.0) and rf["recall"] is None  # no positives on RF
    assert rf["false_alarms_per_min"] == pytest.approx(2 / (6000 * DT / 60.0), rel=1e-5)
    assert set(m["per_leg"]) == {"LF", "RF", "LH", "RH"}


def test_flag_high_long_before_event_is_not_a_detection():
    b = hand_batch()
    flags = np.zeros(b.label.shape, bool)
    flags[0, 975:1100, 0] = True  # rose 25 ms before the event: no rise inside it, too early
    m = evaluate.flag_metrics(flags, b)
    assert m["event_recall"] == 0.0 and m["latency_ms_median"] is None
    assert m["per_leg"]["LF"]["false_alarms_per_min"] > 0


def test_flag_rising_just_before_event_is_an_early_detection():
    b = hand_batch()
    flags = np.zeros(b.label.shape, bool)
    flags[0, 990:1100, 0] = True  # rose 10 ms before the event and stays up into it
    m = evaluate.flag_metrics(flags, b)
    assert m["event_recall"] == pytest.approx(0.5) and m["latency_ms_median"] == pytest.approx(-10)
    assert m["false_alarms_per_min"] == 0.0


def test_cli_evaluate_writes_spec_keys(tmp_path, capsys):
    d = tmp_path / "data"
    write_dataset(d, seed=4, rollouts=4, samples=800, invalid=(2,))
    cfg = CONFIG
    (tmp_path / "c.json").write_text(json.dumps(cfg))
    out = tmp_path / "m.json"
    args = [
        "evaluate",
        "--config",
        str(tmp_path / "c.json"),
        "--data",
        str(d),
        "--json",
        str(out),
        "--contact",
        "true",
    ]
    assert cli.main(args) == 0
    m = json.loads(out.read_text())
    for key in evaluate.METRIC_KEYS:
        assert key in m and all(key in m["per_leg"][leg] for leg in LEGS)
    assert m["n_rollouts"] == 3 and m["n_invalid"] == 1
    assert m["tp"] > 0
    assert cli.main(args[:-2] + ["--eps-v-mode", "percentile", "--contact", "true"]) == 0
    assert json.loads(out.read_text())["eps_v_mode"] == "percentile"
    # bad config value -> exit 2 naming the field
    (tmp_path / "c.json").write_text(json.dumps(cfg | {"margin_m": -1}))
    assert cli.main(args) == 2
    assert "margin_m" in capsys.readouterr().err


def test_cli_evaluate_per_gait(tmp_path, capsys):
    """--gait keeps one gait's rollouts; the two gaits' counts add up to the whole."""
    d = tmp_path / "data"
    write_dataset(d, seed=5, rollouts=4, samples=800, invalid=(2,))  # crawl 0; trot 1, 3
    (tmp_path / "c.json").write_text(json.dumps(CONFIG))
    out = {}
    for gait in (None, "crawl", "trot"):
        path = tmp_path / f"m_{gait}.json"
        args = ["evaluate", "--config", str(tmp_path / "c.json"), "--data", str(d)]
        args += ["--json", str(path), "--contact", "true"] + (["--gait", gait] if gait else [])
        assert cli.main(args) == 0
        out[gait] = json.loads(path.read_text())
    assert (out["crawl"]["n_rollouts"], out["trot"]["n_rollouts"]) == (1, 2)
    assert out["trot"]["gait"] == "trot" and out[None]["gait"] is None
    for key in ("tp", "fp", "fn", "n_events"):
        assert out["crawl"][key] + out["trot"][key] == out[None][key], key
    assert out["trot"]["tp"] > 0
    # a gait the dataset does not hold -> exit 2 with the reason
    one = tmp_path / "one"
    write_dataset(one, seed=5, rollouts=1, samples=800)  # a single crawl rollout
    args = ["evaluate", "--config", str(tmp_path / "c.json"), "--data", str(one)]
    args += ["--json", str(tmp_path / "x.json"), "--contact", "true", "--gait", "trot"]
    assert cli.main(args) == 2
    assert "no valid trot rollout" in capsys.readouterr().err
