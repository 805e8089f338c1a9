import json

import jax.numpy as jnp
import numpy as np
import pytest
from _tune_data import write_dataset

from jaxslip import cli
from jaxslip.detect import runtime, thesis
from jaxslip.errors import InputError
from jaxslip.tune import dataset, evaluate, loss, params, pipeline, tuner

BAD_START = params.make_tunable(
    margin_m=2.0, eps_v_percentile=60.0, eps_p=0.04, lowpass_cutoff_hz=2.0
)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune") / "data"
    write_dataset(d, seed=3, rollouts=8, samples=1500, invalid=(5,))
    loaded = dataset.load(d, "true")
    tr, va = dataset.split_rollouts(loaded.batch.label.shape[0], 0.3, 0)
    return d, loaded, loss.take(loaded.batch, tr), loss.take(loaded.batch, va)


def test_params_round_trip():
    p = params.make_tunable(0.25, 97.5, 0.012, 33.0)
    back = params.to_constrained(params.to_unconstrained(p))
    np.testing.assert_allclose(np.array(back), np.array(p), rtol=1e-5)
    # every real maps into the valid ranges
    u = params.Unconstrained(*(jnp.asarray(x) for x in (-30.0, 40.0, -50.0, 60.0)))
    c = params.to_constrained(u)
    assert c.margin_m > 0 and 0 < c.eps_v_percentile <= 100 and c.eps_p >= 0
    assert params.F_MIN_HZ * (1 - 1e-5) <= c.lowpass_cutoff_hz <= params.F_MAX_HZ * (1 + 1e-5)


def test_loader_drops_invalid_and_splits_by_rollout(synth):
    _, loaded, train, val = synth
    assert loaded.n_invalid == 1 and 5 not in loaded.rollout_index
    assert train.label.shape[0] + val.label.shape[0] == 7
    a = dataset.split_rollouts(7, 0.3, 0)
    b = dataset.split_rollouts(7, 0.3, 0)
    assert np.array_equal(a[0], b[0]) and not set(a[0]) & set(a[1])


def test_calibration_is_pooled_numpy_percentile(synth):
    _, _, train, _ = synth
    p = params.make_tunable(0.3, 95.0, 0.01, 20.0)
    dv, _ = loss.signals(train, p)
    eps = np.asarray(tuner.calibrate(p, train))
    dv, contact = np.asarray(dv), np.asarray(train.contact)
    ref = [np.percentile(dv[..., i][contact[..., i]], 95.0) for i in range(4)]
    np.testing.assert_allclose(eps, ref, rtol=1e-5)
    np.testing.assert_allclose(tuner.calibrate_float64(p, train), ref, rtol=1e-4)


def test_soft_flags_tend_to_hard_detector(synth):
    _, _, train, _ = synth
    p = params.make_tunable(0.3, 93.0, 0.004, 20.0)
    dv, dp = loss.signals(train, p)
    eps_v = loss.calibrate_eps_v(dv, train.contact, p.eps_v_percentile)
    hard = np.asarray(loss.hard_flags(train, p, eps_v))  # thesis.detect, hard form
    scales = loss.signal_scales(dv, dp, train.stance)
    soft = np.asarray(loss.soft_flags(dv, dp, train.contact, eps_v, p.eps_p, 1e-6, scales))
    assert hard.any()
    assert np.mean((soft > 0.5) != hard) < 1e-4
    # and with unit scales it is the thesis soft form itself
    params_t = loss.detector_params(p, eps_v, temperature=0.05)
    ref = thesis.detect(*(x[0] for x in train[1:6]), train.t, params_t, form="soft").slip
    one = loss.soft_flags(dv[:1], dp[:1], train.contact[:1], eps_v, p.eps_p, 0.05, jnp.ones(2))
    np.testing.assert_allclose(one[0], ref, atol=1e-6)


def test_losses_match_hard_f1_and_rank_predictions():
    label = np.zeros((1, 100, 4), bool)
    label[0, 10:30, 0] = True
    stance = np.ones_like(label)
    perfect, none = label.astype(np.float32), np.zeros(label.shape, np.float32)
    assert float(loss.soft_f1_loss(perfect, label, stance)) == pytest.approx(0.0, abs=1e-6)
    assert float(loss.soft_f1_loss(none, label, stance)) == pytest.approx(1.0)
    half = perfect.copy()
    half[0, 20:30, 0] = 0.0  # recall 0.5, precision 1 -> F1 2/3
    assert float(loss.soft_f1_loss(half, label, stance)) == pytest.approx(1 / 3, abs=1e-6)
    ce = [float(loss.weighted_ce_loss(x * 0.98 + 0.01, label, stance)) for x in (perfect, half)]
    assert ce[0] < ce[1]


def test_update_step_traced_once(synth):
    _, _, train, _ = synth
    opt = __import__("optax").adam(0.05)
    u = params.to_unconstrained(BAD_START)
    state = opt.init(u)
    step = tuner.make_update_step(opt, "soft_f1")
    tb = loss.Batch(*(jnp.asarray(x) for x in train))
    scales = tuner.signal_scales(BAD_START, tb)
    idx = jnp.arange(2)
    for k, temp in enumerate((0.3, 0.1, 0.03)):
        u, state, value, _ = step(u, state, tb, idx + k, jnp.asarray(temp), scales)
    assert step.traces[0] == 1
    assert np.isfinite(float(value))


def test_tuner_improves_bad_start_and_is_reproducible(synth):
    _, _, train, val = synth
    cfg = tuner.TunerConfig(steps=60, eval_every=10, patience=6, batch_rollouts=3, seed=1)
    start_f1 = tuner.hard_metrics(BAD_START, tuner.calibrate(BAD_START, train), val)["f1"]
    r = tuner.tune(train, val, BAD_START, cfg)
    assert r.val_metrics["f1"] > max(0.6, start_f1 + 0.3), (start_f1, r.val_metrics)
    assert r.best_step > 0 and r.history["val_f1"][0] == pytest.approx(start_f1)
    again = tuner.tune(train, val, BAD_START, cfg)
    assert np.array_equal(np.array(again.tunable), np.array(r.tunable))
    # the hard detector's validation F1 picks the result: it is the best seen
    assert r.val_metrics["f1"] == pytest.approx(max(r.history["val_f1"]), abs=1e-6)


def test_export_round_trips_through_runtime(synth, tmp_path):
    _, loaded, train, val = synth
    p = params.make_tunable(0.2, 92.0, 0.003, 30.0)
    eps_v = tuner.calibrate_float64(p, train)
    cfg = tuner.to_config(p, eps_v, 50.0, {"seed": 1, "metric": float("nan")} | {"ok": 1})
    path = tmp_path / "tuned.json"
    with pytest.raises(ValueError):  # NaN is not JSON: provenance must be sanitised
        runtime.save_config(cfg, path)
    cfg = tuner.to_config(p, eps_v, 50.0, pipeline._sanitize({"metric": float("nan")}))
    runtime.save_config(cfg, path)
    back = runtime.load_config(path)
    assert back == cfg and json.loads(path.read_text())["schema_version"] == 1
    flags = evaluate.config_flags(back, val)
    assert flags.any()
    for n in range(val.label.shape[0]):
        log = {k: np.asarray(getattr(val, k)[n], np.float64) for k in runtime.FOOT_KEYS}
        log |= {"t": val.t, "contact": val.contact[n]}
        np.testing.assert_array_equal(runtime.detect_log(log, back)["slip"], flags[n])
    det = runtime.StreamingDetector(back)
    stream = [det.step({k: v[i] for k, v in log.items()}) for i in range(400)]
    np.testing.assert_array_equal(np.array(stream), flags[-1, :400])


def test_export_rejects_leg_never_in_contact(synth):
    with pytest.raises(InputError, match="eps_v"):
        tuner.to_config(params.make_tunable(), [1.0, np.inf, 1.0, 1.0], 50.0, {})


def test_cli_tune_writes_config_and_report(synth, tmp_path, capsys):
    d, *_ = synth
    out, rep = tmp_path / "tuned.json", tmp_path / "report"
    rc = cli.main(
        [
            "tune",
            "--data",
            str(d),
            "--out",
            str(out),
            "--report",
            str(rep),
            "--contact",
            "true",
            "--steps",
            "20",
            "--batch-rollouts",
            "3",
            "--no-grid",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    cfg = runtime.load_config(out)
    prov = cfg.provenance
    assert prov["data"]["invalid_rollouts"] == 1 and prov["data"]["scenario"] == "synthetic"
    assert prov["tuner"]["seed"] == 0 and "jax" in prov["versions"]
    assert 0.0 <= prov["validation_metrics"]["f1"] <= 1.0
    summary = json.loads((rep / "report.json").read_text())
    methods = summary["comparison"]["methods"]
    assert {"tuned", "Focchi multi-leg (eps 1 m/s)"} <= set(methods) and "per_leg" in methods[
        "tuned"
    ]
    for name in ("curves.png", "pr_curve.png", "report.md"):
        assert (rep / name).stat().st_size > 100


def test_tune_one_gait(synth, tmp_path):
    """--gait: tunes on that gait's rollouts only and records it."""
    d, loaded, *_ = synth
    cfg = tuner.TunerConfig(steps=10, batch_rollouts=2)
    pipeline.tune_dataset(
        str(d), str(tmp_path / "t.json"), config=cfg, contact_source="true", gait="trot",
        val_fraction=0.3,
    )  # fmt: skip
    prov = runtime.load_config(tmp_path / "t.json").provenance
    trot = set(loaded.rollout_index[loaded.factors["gait"] == "trot"].tolist())
    used = set(prov["split"]["train_rollouts"]) | set(prov["split"]["val_rollouts"])
    assert prov["data"]["gait"] == "trot" and used == trot and len(trot) >= 2
    with pytest.raises(InputError, match="--gait"):
        pipeline.tune_dataset(str(d), str(tmp_path / "u.json"), contact_source="true", gait="x")


def test_report_grid_search_finds_best_point(synth):
    _, _, train, val = synth
    grid = {
        "margin_m": (0.3,),
        "eps_v_percentile": (60.0, 93.0),
        "eps_p": (0.0, 0.05),
        "lowpass_cutoff_hz": (20.0,),
    }
    from jaxslip.tune import report

    gs = report.grid_search(train, val, grid, block_size=2)
    assert gs["n_points"] == 4 and gs["val_f1"].shape == (4,)
    assert gs["best_params"] == {
        "margin_m": 0.3,
        "eps_v_percentile": 93.0,
        "eps_p": 0.0,
        "lowpass_cutoff_hz": 20.0,
    }
    p = params.make_tunable(0.3, 93.0, 0.0, 20.0)
    ref = tuner.hard_metrics(p, tuner.calibrate(p, train), val)["f1"]
    assert gs["val_f1"][gs["best"]] == pytest.approx(ref, abs=1e-6)


def test_cli_tune_bad_input_exits_2(tmp_path, capsys):
    assert (
        cli.main(["tune", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "t.json")]) == 2
    )
    assert "nope" in capsys.readouterr().err
    # a dataset lacking the labels: the error names the chunk file and the field
    bad = tmp_path / "bad"
    write_dataset(bad, seed=0, rollouts=2, samples=200)
    chunk = bad / "chunk_00000.npz"
    arrays = dict(np.load(chunk))
    del arrays["slip_label"]
    np.savez(chunk, **arrays)
    rc = cli.main(
        ["tune", "--data", str(bad), "--out", str(tmp_path / "t.json"), "--contact", "true"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "chunk_00000.npz" in err and "slip_label" in err
    # NaN in a valid rollout
    nan = tmp_path / "nan"
    write_dataset(nan, seed=0, rollouts=2, samples=200)
    arrays = dict(np.load(nan / "chunk_00000.npz"))
    arrays["foot_vel_b"][0, 5, 0, 0] = np.nan
    np.savez(nan / "chunk_00000.npz", **arrays)
    with pytest.raises(InputError, match="foot_vel_b"):
        dataset.load(nan, "true")
