import json

import jax.numpy as jnp
import numpy as np
import optax
import pytest
from _tune_data import write_dataset

from jaxslip import cli, data
from jaxslip.detect import core, runtime, thesis
from jaxslip.errors import InputError
from jaxslip.tune import dataset, evaluate, loss, pipeline, tuner

DET = thesis.DETECTOR
BAD_START = core.make_params(
    DET, margin_m=2.0, eps_v_percentile=60.0, eps_p=0.04, lowpass_cutoff_hz=2.0
)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune") / "data"
    write_dataset(d, seed=3, rollouts=8, samples=1500, invalid=(5,))
    loaded = dataset.load(d, DET.inputs, "true")
    tr, va = dataset.split_rollouts(dataset.n_rollouts(loaded.batch), 0.3, 0)
    return d, loaded, dataset.take(loaded.batch, tr), dataset.take(loaded.batch, va)


def test_params_round_trip_through_the_tuners_reals():
    p = core.make_params(DET, margin_m=0.25, eps_v_percentile=97.5, eps_p=0.012,
                         lowpass_cutoff_hz=33.0)  # fmt: skip
    back = core.to_constrained(DET, core.to_unconstrained(DET, p), p)
    for a, b in zip(back, p, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5)
    # every real maps into the valid ranges
    u = {n: jnp.asarray(x) for n, x in zip(core.tunable_names(DET), (-30.0, 40.0, -50.0, 60.0),
                                          strict=True)}  # fmt: skip
    c = core.to_constrained(DET, u, p)
    assert c.margin_m > 0 and 0 < c.eps_v_percentile <= 100 and c.eps_p >= 0
    assert thesis.F_MIN_HZ * (1 - 1e-5) <= c.lowpass_cutoff_hz <= thesis.F_MAX_HZ * (1 + 1e-5)


def test_loader_drops_invalid_and_splits_by_rollout(synth):
    _, loaded, train, val = synth
    assert loaded.n_invalid == 1 and 5 not in loaded.rollout_index
    assert dataset.n_rollouts(train) + dataset.n_rollouts(val) == 7
    assert set(train.log) == {"contact", *DET.inputs}
    a = dataset.split_rollouts(7, 0.3, 0)
    b = dataset.split_rollouts(7, 0.3, 0)
    assert np.array_equal(a[0], b[0]) and not set(a[0]) & set(a[1])


def test_loader_refuses_nan_in_a_valid_rollout_only(synth):
    d, loaded, _, _ = synth
    from jaxslip import data

    keys = dataset._needed(DET.inputs, "true", ()) + ["t", "valid", "rollout_index"]
    arrays = data.load_rollouts(d, keys)
    bad = {**arrays, "foot_vel_b": arrays["foot_vel_b"].copy()}
    bad["foot_vel_b"][5, 10, 0, 0] = np.nan  # rollout 5 is the invalid one
    again = dataset.from_arrays(bad, DET.inputs, "true")
    np.testing.assert_array_equal(again.batch.log["foot_vel_b"], loaded.batch.log["foot_vel_b"])
    bad["foot_vel_b"][2, 10, 0, 0] = np.inf
    with pytest.raises(InputError, match="foot_vel_b.*NaN or inf in a valid rollout"):
        dataset.from_arrays(bad, DET.inputs, "true", source="synth")


def test_torque_contact_is_estimated_for_the_valid_rollouts_chunk_by_chunk(synth):
    """The load's contact (chunks of the valid rollouts on the device) against the direct one."""
    import jax

    from jaxslip import data, robots
    from jaxslip.model import contact as contact_model

    d, _, _, _ = synth
    arrays = data.load_rollouts(d)
    n, steps = arrays["valid"].shape[0], arrays["t"].shape[0]
    rng = np.random.default_rng(4)
    hyq = robots.load("hyq")
    arrays["q"] = (hyq.q_nominal + rng.normal(0, 0.1, (n, steps, 12))).astype(np.float32)
    arrays["qd"] = rng.normal(0, 1.0, (n, steps, 12)).astype(np.float32)
    arrays["tau"] = rng.normal(0, 8.0, (n, steps, 12)).astype(np.float32)
    inputs = (*DET.inputs, dataset.RATIO)
    # the quasi-static F_min of configs before 2026-12-23; chunks of 4: rows 0-3, 4 6 7
    loaded = dataset.from_arrays(arrays, inputs, "estimated", hyq.contact_f_min_n)
    ok = arrays["valid"]
    force, alpha = jax.jit(contact_model.estimate_contact, static_argnums=0)(
        hyq, *(arrays[k][ok] for k in ("q", "qd", "tau", "gravity_b")), f_min=hyq.contact_f_min_n
    )
    contact = loaded.batch.log["contact"]
    assert 0.05 < contact.mean() < 0.95  # the check below can fail both ways
    assert np.mean(contact != np.asarray(alpha)) < 1e-4  # a force on F_min may round apart
    np.testing.assert_allclose(loaded.batch.log[dataset.RATIO],
                               contact_model.force_ratio(np.asarray(force), hyq.contact_f_min_n),
                               rtol=2e-6, atol=1e-6)  # fmt: skip
    # the default, the dynamic estimate (SPEC §3), chunk by chunk = one call per rollout
    dyn = dataset.from_arrays(arrays, inputs, "estimated")
    params = contact_model.default_contact_params(hyq)
    assert dyn.contact_f_min == params
    log = {k: arrays[k][ok] for k in ("q", "qd", "tau", "gravity_b")} | {"t": arrays["t"]}
    want, ratio = jax.jit(lambda x: contact_model.estimate_log(hyq, params, x))(log)
    np.testing.assert_array_equal(dyn.batch.log["contact"], np.asarray(want))
    # float32, chunked and vmapped apart: the forces to rounding (~2e-6 N/N seen)
    np.testing.assert_allclose(dyn.batch.log[dataset.RATIO], ratio, rtol=1e-5, atol=2e-5)
    arrays["tau"][5, 7, 3] = np.nan  # rollout 5 is invalid: not read
    dataset.from_arrays(arrays, inputs, "estimated")
    arrays["tau"][6, 7, 3] = np.inf
    with pytest.raises(InputError, match="synth: tau: NaN or inf in a valid rollout"):
        dataset.from_arrays(arrays, inputs, "estimated", source="synth")


def test_bucket_sizes_round_up_by_at_most_an_eighth():
    sizes = [tuner.bucket_size(n) for n in range(1, 5000)]
    for n, b in zip(range(1, 5000), sizes, strict=True):
        assert n <= b <= max(n, n * 9 // 8 + 1), (n, b)
    assert sizes == sorted(sizes) and sizes[:16] == list(range(1, 17))
    assert tuner.bucket_size(3044) == tuner.bucket_size(3048) == 3072
    assert tuner.bucket_size(1015) == tuner.bucket_size(1016) == 1024


SENSITIVE = {
    "thesis": {"eps_v_percentile": 93.0, "eps_p": 0.004},
    "focchi_one_leg": {"eps": 0.1},
    "focchi_multi_leg": {"eps": 0.1},
    "estimator": {"threshold_mps": 0.03},
}


@pytest.mark.parametrize("name", sorted(SENSITIVE))
def test_padding_rollouts_are_inert(synth, name):
    """Calibration, soft scales, metrics and soft/hard agreement ignore the padding."""
    from jaxslip.detect import registry

    d, *_ = synth
    det = registry.get(name)
    batch = tuner._to_jax(dataset.load(d, det.inputs, "true").batch)
    padded = tuner.pad_rollouts(batch, dataset.n_rollouts(batch) + 5)
    assert dataset.n_rollouts(padded) == 12 and not np.asarray(padded.stance)[7:].any()
    # settings that raise flags on these rollouts
    start = core.make_params(det, **SENSITIVE.get(name, {}))
    p = tuner.calibrate(det, start, batch)
    for a, b in zip(p, tuner.calibrate(det, start, padded), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6)
    np.testing.assert_allclose(
        tuner.signal_scales(det, p, padded), tuner.signal_scales(det, p, batch), rtol=1e-5
    )
    m, m_pad = tuner.hard_metrics(det, p, batch), tuner.hard_metrics(det, p, padded)
    assert m["tp"] > 0 and m["fp"] > 0 and m == pytest.approx(m_pad, rel=1e-6, nan_ok=True)
    scale = tuner.signal_scales(det, p, batch)
    assert tuner.soft_hard_agreement(det, p, padded, 0.05, scale) == pytest.approx(
        tuner.soft_hard_agreement(det, p, batch, 0.05, scale), rel=1e-5
    )


@pytest.mark.parametrize("name", ["thesis", "estimator"])
def test_evaluation_with_padding_equals_evaluation_without(synth, monkeypatch, name):
    """``detector_flags`` (every calibration) and ``flag_metrics`` drop their padding."""
    from jaxslip.detect import registry

    d, *_ = synth
    det = registry.get(name)
    batch = dataset.load(d, det.inputs, "true").batch
    p = core.make_params(det, **SENSITIVE[name])
    out = {}
    for extra in (0, 5):
        monkeypatch.setattr(evaluate, "bucket_size", lambda n, extra=extra: n + extra)
        for calibration in evaluate.CALIBRATIONS:
            flags = evaluate.detector_flags(det, p, batch, calibration, calib=batch)
            assert flags.shape == batch.label.shape
            out[extra, calibration] = flags, evaluate.flag_metrics(flags, batch)
    for calibration in evaluate.CALIBRATIONS:
        (f0, m0), (f5, m5) = out[0, calibration], out[5, calibration]
        np.testing.assert_array_equal(f5, f0)
        assert m0["tp"] > 0 and m5.keys() == m0.keys()
        for a, b in [(m5, m0), *((m5["per_leg"][k], v) for k, v in m0["per_leg"].items())]:
            for key, v in b.items():
                if key != "per_leg":
                    assert a[key] == (v if v is None else pytest.approx(v, rel=1e-6)), key


@pytest.mark.parametrize("windows", [False, True])
def test_tuning_with_padding_equals_tuning_without(synth, monkeypatch, windows):
    _, _, train, val = synth
    cfg = tuner.TunerConfig(steps=6, eval_every=3, batch_rollouts=None if not windows else 4,
                            window_s=0.4 if windows else None, burn_in_s=0.05)  # fmt: skip
    runs = []
    for extra in (0, 3):
        monkeypatch.setattr(tuner, "bucket_size", lambda n, extra=extra: n + extra)
        runs.append(tuner.tune(DET, train, val, BAD_START, cfg))
    plain, padded = runs
    for key in ("loss", "val_f1", "train_f1"):
        np.testing.assert_allclose(padded.history[key], plain.history[key], rtol=1e-5)
    for a, b in zip(padded.params, plain.params, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5)
    assert padded.val_metrics == pytest.approx(plain.val_metrics, rel=1e-5, nan_ok=True)


def test_calibration_is_pooled_numpy_percentile(synth):
    _, _, train, _ = synth
    p = core.make_params(DET, margin_m=0.3, eps_v_percentile=95.0, eps_p=0.01)
    sig = loss.signals(DET, train, p)
    eps = np.asarray(tuner.calibrate(DET, p, train).eps_v)
    dv, contact = np.asarray(sig.dv_bar), np.asarray(train.log["contact"])
    ref = [np.percentile(dv[..., i][contact[..., i]], 95.0) for i in range(4)]
    np.testing.assert_allclose(eps, ref, rtol=1e-5)
    np.testing.assert_allclose(tuner.calibrate_float64(DET, p, train).eps_v, ref, rtol=1e-4)


def test_float64_calibration_of_a_detector_without_calibrated_fields_is_a_cast(synth):
    from jaxslip.detect import estimator

    _, _, train, _ = synth
    p = core.make_params(estimator.DETECTOR, threshold_mps=0.07)
    out = tuner.calibrate_float64(estimator.DETECTOR, p, train)
    for a, b in zip(out, p, strict=True):
        assert np.asarray(a).dtype == np.float64
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b, np.float64))


def test_soft_flags_tend_to_hard_detector(synth):
    _, _, train, _ = synth
    p = tuner.calibrate(DET, core.make_params(DET, eps_v_percentile=93.0, eps_p=0.004), train)
    sig = loss.signals(DET, train, p)
    hard = np.asarray(core.batch_flags(DET, sig, p))
    scale = tuner.signal_scales(DET, p, train)
    soft = np.asarray(core.batch_flags(DET, sig, p, 1e-6 * scale))
    assert hard.any()
    assert np.mean((soft > 0.5) != hard) < 1e-4
    agree = tuner.soft_hard_agreement(DET, p, train, 1e-6, scale)
    assert agree["disagree_fraction"] < 1e-4
    assert agree["soft_f1"] == pytest.approx(agree["hard_f1"], abs=1e-3)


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
    opt = optax.adam(0.05)
    u = core.to_unconstrained(DET, BAD_START)
    state = opt.init(u)
    step = tuner.make_update_step(DET, opt, "soft_f1")
    tb = tuner._to_jax(train)
    scale = tuner.signal_scales(DET, BAD_START, tb)
    idx = jnp.arange(2)
    for k, temp in enumerate((0.3, 0.1, 0.03)):
        u, state, value, _ = step(u, state, BAD_START, tb, idx + k, jnp.asarray(temp), scale)
    assert step.traces[0] == 1
    assert np.isfinite(float(value))


def test_tuner_improves_bad_start_and_is_reproducible(synth):
    _, _, train, val = synth
    cfg = tuner.TunerConfig(steps=60, eval_every=10, patience=6, batch_rollouts=3, seed=1)
    start_f1 = tuner.hard_metrics(DET, tuner.calibrate(DET, BAD_START, train), val)["f1"]
    r = tuner.tune(DET, train, val, BAD_START, cfg)
    assert r.val_metrics["f1"] > max(0.6, start_f1 + 0.3), (start_f1, r.val_metrics)
    assert r.best_step > 0 and r.history["val_f1"][0] == pytest.approx(start_f1)
    again = tuner.tune(DET, train, val, BAD_START, cfg)
    for a, b in zip(again.params, r.params, strict=True):
        np.testing.assert_array_equal(a, b)
    # the hard detector's validation F1 picks the result: it is the best seen
    assert r.val_metrics["f1"] == pytest.approx(max(r.history["val_f1"]), abs=1e-6)


def test_better_breaks_f1_ties_by_the_validation_loss():
    assert tuner.better(0.91, 0.50, 0.90, 0.10)  # higher F1 wins whatever the loss
    assert not tuner.better(0.89, 0.01, 0.90, 0.10)
    assert tuner.better(0.90, 0.09, 0.90, 0.10)  # F1 tied: lower loss is better
    assert not tuner.better(0.90, 0.11, 0.90, 0.10)
    assert not tuner.better(0.90, 0.10 - 1e-8, 0.90, 0.10)  # rounding is not progress


def test_flat_validation_is_reported_unchanged(synth):
    """Validation flat from the start (parameters that barely move): the result is the start."""
    _, _, train, val = synth
    cfg = tuner.TunerConfig(steps=40, learning_rate=1e-9, eval_every=5, patience=3)
    r = tuner.tune(DET, train, val, BAD_START, cfg)
    assert len(set(r.history["val_f1"])) == 1  # flat
    assert r.unchanged and r.best_step == 0 and r.steps_run == 15  # 3 checks without gain
    assert r.outcome().startswith("unchanged: the config equals its starting point")
    for name in core.tunable_names(DET):
        np.testing.assert_allclose(getattr(r.params, name), getattr(BAD_START, name), rtol=1e-6)
    improved = tuner.tune(DET, train, val, BAD_START, tuner.TunerConfig(
        steps=60, eval_every=10, patience=6, batch_rollouts=3, seed=1))  # fmt: skip
    assert not improved.unchanged and improved.outcome().startswith("tuned: validation F1")


def test_f1_ties_do_not_stop_the_search_before_the_parameters_move(synth, monkeypatch):
    """With every check's F1 tied, the validation loss picks a later check and resets patience."""
    _, _, train, val = synth
    real = tuner.hard_metrics
    monkeypatch.setattr(tuner, "hard_metrics", lambda *a, **k: real(*a, **k) | {"f1": 0.5})
    cfg = tuner.TunerConfig(steps=40, eval_every=5, patience=2, batch_rollouts=3, seed=1)
    r = tuner.tune(DET, train, val, BAD_START, cfg)
    assert set(r.history["val_f1"]) == {0.5}
    assert not r.unchanged and r.best_step > 0, r.history["val_loss"]
    i = r.history["eval_step"].index(r.best_step)
    assert r.history["val_loss"][i] == min(r.history["val_loss"]) < r.history["val_loss"][0]
    assert "loss (F1 tied)" in r.outcome()


def test_export_round_trips_through_runtime(synth, tmp_path):
    _, loaded, train, val = synth
    p = core.make_params(DET, margin_m=0.2, eps_v_percentile=92.0, eps_p=0.003,
                         lowpass_cutoff_hz=30.0)  # fmt: skip
    p = tuner.calibrate_float64(DET, p, train)
    path = tmp_path / "tuned.json"
    with pytest.raises(ValueError, match="provenance.metric"):  # NaN is not JSON: sanitise
        tuner.to_config(DET, p, 50.0, {"seed": 1, "metric": float("nan")} | {"ok": 1})
    cfg = tuner.to_config(DET, p, 50.0, pipeline._sanitize({"metric": float("nan")}))
    runtime.save_config(cfg, path)
    back = runtime.load_config(path)
    assert back.to_json() == cfg.to_json() and json.loads(path.read_text())["schema_version"] == 2
    flags = evaluate.detector_flags(back.det, back.params, val)
    assert flags.any()
    for n in range(dataset.n_rollouts(val)):
        log = {k: np.asarray(v[n], np.float64) for k, v in val.log.items() if k != "contact"}
        log |= {"t": val.t, "contact": val.log["contact"][n]}
        np.testing.assert_array_equal(runtime.detect_log(log, back)["slip"], flags[n])
    det = runtime.StreamingDetector(back)
    stream = [det.step({k: v[i] for k, v in log.items()}) for i in range(400)]
    np.testing.assert_array_equal(np.array(stream), flags[-1, :400])


def test_export_rejects_leg_never_in_contact():
    p = core.make_params(DET, eps_v=[1.0, np.inf, 1.0, 1.0])
    with pytest.raises(InputError, match=r"params.eps_v\[1\]"):
        tuner.to_config(DET, p, 50.0, {})


@pytest.mark.parametrize("name", ["focchi_one_leg", "focchi_multi_leg"])
def test_focchi_rules_are_tunable_too(synth, name):
    from jaxslip.detect import registry

    d, *_ = synth
    det = registry.get(name)
    loaded = dataset.load(d, det.inputs, "true")
    tr, va = dataset.split_rollouts(dataset.n_rollouts(loaded.batch), 0.3, 0)
    train, val = dataset.take(loaded.batch, tr), dataset.take(loaded.batch, va)
    start = core.make_params(det, eps=1.0)  # too high: flags (almost) nothing
    cfg = tuner.TunerConfig(steps=40, learning_rate=0.2, eval_every=5, patience=8,
                            batch_rollouts=3)  # fmt: skip
    r = tuner.tune(det, train, val, start, cfg)
    assert r.val_metrics["f1"] > r.history["val_f1"][0] + 0.2, r.history["val_f1"]
    assert float(r.params.eps) < 1.0


def test_estimator_tuner_improves_a_bad_start(synth):
    """SPEC §11 detector, tuned end to end (filter noises, gate, cut-off, thresholds)."""
    from jaxslip.detect import estimator

    d, *_ = synth
    det = estimator.DETECTOR
    loaded = dataset.load(d, det.inputs, "true")
    tr, va = dataset.split_rollouts(dataset.n_rollouts(loaded.batch), 0.3, 0)
    train, val = dataset.take(loaded.batch, tr), dataset.take(loaded.batch, va)
    # thresholds far above every slide, a filter that trusts the legs too little
    start = core.make_params(det, threshold_mps=1.0, sigma_leg=0.2, lowpass_cutoff_hz=5.0)
    cfg = tuner.TunerConfig(steps=30, learning_rate=0.2, eval_every=5, patience=4,
                            batch_rollouts=3)  # fmt: skip
    r = tuner.tune(det, train, val, start, cfg)
    assert r.history["val_f1"][0] < 0.2
    assert r.val_metrics["f1"] > r.history["val_f1"][0] + 0.4, r.history["val_f1"]
    assert np.min(r.params.threshold_mps) < 0.5  # legs that slip in training: lowered


@pytest.mark.parametrize("name", ["thesis", "estimator"])
def test_windows_start_where_the_whole_log_is(synth, name):
    """A window's signals from its warm-start carry equal the whole rollout's there."""
    import jax

    from jaxslip.detect import registry

    d, *_ = synth
    det = registry.get(name)
    batch = tuner.to_float64(dataset.load(d, det.inputs, "true").batch)
    with jax.enable_x64(True):
        params = core.astype(core.make_params(det), np.float64)
        whole = loss.signals(det, batch, params)
        length = 300
        carries = loss.window_carries(det, batch, params, length)
        rollout, window = np.array([0, 3, 6, 2]), np.array([0, 2, 3, 1])
        sub, carry = loss.window_batch(batch, carries, rollout, window, length, burn=50)

        def one(lg, t, c):
            return det.signals({**lg, "t": t}, params, c)[0]

        part = jax.vmap(one)(sub.log, sub.t, carry)
    start = (window + 1) * length
    for a, b in zip(jax.tree.leaves(part), jax.tree.leaves(whole), strict=True):
        ref = np.stack(
            [np.asarray(b)[r, s : s + length] for r, s in zip(rollout, start, strict=True)]
        )
        np.testing.assert_allclose(np.asarray(a, float), ref.astype(float), rtol=1e-9, atol=1e-12)
    assert not np.asarray(sub.valid)[:, :50].any()  # burn-in out of the loss (SPEC §9 mask)
    assert np.asarray(sub.valid)[:, 50:].all()


def test_windowed_tuning_improves_a_bad_start(synth):
    _, _, train, val = synth
    cfg = tuner.TunerConfig(steps=60, eval_every=10, patience=6, batch_rollouts=8,
                            window_s=0.4, burn_in_s=0.05, seed=2)  # fmt: skip
    start_f1 = tuner.hard_metrics(DET, tuner.calibrate(DET, BAD_START, train), val)["f1"]
    r = tuner.tune(DET, train, val, BAD_START, cfg)
    assert r.val_metrics["f1"] > max(0.5, start_f1 + 0.3), (start_f1, r.history["val_f1"])


def test_cli_tune_writes_config_and_report(synth, tmp_path, capsys):
    d, *_ = synth
    out, rep = tmp_path / "tuned.json", tmp_path / "report"
    args = ["tune", "--data", str(d), "--out", str(out), "--report", str(rep), "--contact",
            "true", "--steps", "20", "--batch-rollouts", "3", "--no-grid"]  # fmt: skip
    # the thesis detector finds none of these synthetic slips: refused, nothing written
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "validation F1 is 0 at all 3 checks" in err and "--allow-zero-f1" in err, err
    assert not out.exists() and not rep.exists()
    rc = cli.main([*args, "--allow-zero-f1"])
    assert rc == 0, capsys.readouterr().err
    cfg = runtime.load_config(out)
    prov = cfg.provenance
    assert cfg.detector == "thesis" and prov["detector"] == "thesis"
    assert prov["data"]["invalid_rollouts"] == 1 and prov["data"]["scenario"] == "synthetic"
    assert prov["tuner"]["seed"] == 0 and "jax" in prov["versions"]
    assert prov["tuner"]["per_leg"] is False and prov["tuner"]["window_s"] is None
    assert 0.0 <= prov["validation_metrics"]["f1"] <= 1.0
    assert set(prov["timing_s"]) == {"load", "tune", "calibrate_and_validate"}
    assert all(v > 0 for v in prov["timing_s"].values())
    assert prov["tuner"]["unchanged"] == (prov["tuner"]["best_step"] == 0)
    assert prov["tuner"]["outcome"].split(":")[0] in ("tuned", "unchanged")
    printed = capsys.readouterr().out
    assert "time: load " in printed and prov["tuner"]["outcome"] in printed
    summary = json.loads((rep / "report.json").read_text())
    methods = summary["comparison"]["methods"]
    assert {"tuned", "Focchi multi-leg (eps 1 m/s)"} <= set(methods)
    assert "per_leg" in methods["tuned"]
    for name in ("curves.png", "pr_curve.png", "report.md"):
        assert (rep / name).stat().st_size > 100


def test_cli_tune_says_when_the_config_is_its_starting_point(synth, tmp_path, capsys):
    d, *_ = synth
    out = tmp_path / "tuned.json"
    rc = cli.main(["tune", "--data", str(d), "--out", str(out), "--contact", "true",
                   "--steps", "20", "--lr", "1e-9", "--eval-every", "5", "--patience", "2",
                   "--batch-rollouts", "3", "--allow-zero-f1"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "unchanged: the config equals its starting point" in printed
    cfg = runtime.load_config(out)
    assert cfg.provenance["tuner"]["unchanged"] is True
    assert cfg.provenance["tuner"]["outcome"].startswith("unchanged")
    assert cfg.provenance["tuner"]["best_step"] == 0
    start = core.make_params(DET)
    for name in core.tunable_names(DET):
        np.testing.assert_allclose(getattr(cfg.params, name), getattr(start, name), rtol=1e-6)


def test_curves_figure_gives_the_temperature_axis_its_own_room():
    """The left panel's twin (temperature) axis does not reach into the right panel."""
    from jaxslip.tune import report

    steps = list(range(1, 61))
    history = {"step": steps, "loss": [1 / k for k in steps],
               "temperature": list(tuner.temperature_schedule(tuner.TunerConfig(steps=60))),
               "eval_step": [0, 20, 40, 60],
               **{k: [0.5, 0.6, 0.7, 0.8] for k in ("val_f1", "val_precision", "val_recall",
                                                    "val_event_recall", "train_f1")}}  # fmt: skip
    fig = report.curves_figure(history, 40)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    left, right, twin = fig.axes  # the twin axis is created after both panels
    assert twin.get_ylabel() == "temperature T" and right.get_ylabel() == "hard detector"
    assert twin.get_tightbbox(renderer).x1 < right.get_tightbbox(renderer).x0
    assert left.get_tightbbox(renderer).x1 <= twin.get_tightbbox(renderer).x1


def test_cli_tune_another_detector(synth, tmp_path, capsys):
    d, *_ = synth
    out = tmp_path / "one_leg.json"
    rc = cli.main(["tune", "--data", str(d), "--out", str(out), "--contact", "true",
                   "--steps", "10", "--detector", "focchi_one_leg"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    cfg = runtime.load_config(out)
    assert cfg.detector == "focchi_one_leg" and "tuned focchi_one_leg: eps" in (
        capsys.readouterr().out)  # fmt: skip


def test_tune_one_gait(synth, tmp_path):
    """--gait: tunes on that gait's rollouts only and records it."""
    d, loaded, *_ = synth
    cfg = tuner.TunerConfig(steps=10, batch_rollouts=2)
    pipeline.tune_dataset(
        str(d), str(tmp_path / "t.json"), config=cfg, contact_source="true", gait="trot",
        val_fraction=0.3, allow_zero_f1=True,
    )  # fmt: skip
    prov = runtime.load_config(tmp_path / "t.json").provenance
    trot = set(loaded.rollout_index[loaded.factors["gait"] == "trot"].tolist())
    used = set(prov["split"]["train_rollouts"]) | set(prov["split"]["val_rollouts"])
    assert prov["data"]["gait"] == "trot" and used == trot and len(trot) >= 2
    with pytest.raises(InputError, match="gait"):
        pipeline.tune_dataset(str(d), str(tmp_path / "u.json"), contact_source="true", gait="x")


def test_report_grid_search_finds_best_point(synth):
    _, _, train, val = synth
    grid = {"margin_m": (0.3,), "eps_v_percentile": (60.0, 93.0), "eps_p": (0.0, 0.05),
            "lowpass_cutoff_hz": (20.0,)}  # fmt: skip
    from jaxslip.tune import report

    gs = report.grid_search(DET, core.make_params(DET), train, val, grid, block_size=2)
    assert gs["n_points"] == 4 and gs["val_f1"].shape == (4,)
    assert gs["best_params"] == {"margin_m": 0.3, "eps_v_percentile": 93.0, "eps_p": 0.0,
                                 "lowpass_cutoff_hz": 20.0}  # fmt: skip
    p = core.make_params(DET, margin_m=0.3, eps_v_percentile=93.0, eps_p=0.0)
    ref = tuner.hard_metrics(DET, tuner.calibrate(DET, p, train), val)["f1"]
    assert gs["val_f1"][gs["best"]] == pytest.approx(ref, abs=1e-6)


def _rewrite_chunk(folder, arrays):
    """Replaces chunk 0 with ``arrays`` and records it in the manifest (a dataset written so:
    its checksums match, as they would for a simulator that wrote it)."""
    np.savez(folder / "chunk_00000.npz", **arrays)
    manifest = json.loads((folder / "manifest.json").read_text())
    entry = data._chunk_entry(folder, 0)
    manifest["keys"] = entry.pop("keys")
    manifest["chunks"][0] = {**manifest["chunks"][0], **entry}
    (folder / "manifest.json").write_text(json.dumps(manifest))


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
    _rewrite_chunk(bad, arrays)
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
    _rewrite_chunk(nan, arrays)
    with pytest.raises(InputError, match="foot_vel_b"):
        dataset.load(nan, DET.inputs, "true")
    # a detector the dataset has no inputs for names the missing array
    imu = tmp_path / "no_imu"
    write_dataset(imu, seed=0, rollouts=2, samples=200)
    arrays = dict(np.load(imu / "chunk_00000.npz"))
    del arrays["imu_gyro_b"]
    _rewrite_chunk(imu, arrays)
    rc = cli.main(["tune", "--data", str(imu), "--out", str(tmp_path / "e.json"), "--contact",
                   "true", "--detector", "estimator"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "imu_gyro_b: no such array in the dataset" in err


def test_tie_legs_moves_per_leg_fields_together():
    """Default optimiser: per-leg fields get the legs' mean gradient; ``per_leg`` frees them."""
    from jaxslip.detect import registry

    det = registry.get("estimator")
    u = core.to_unconstrained(det, core.make_params(det))
    grads = {k: jnp.zeros_like(v) for k, v in u.items()}
    grads["threshold_mps"] = jnp.array([0.4, -0.2, 1.0, 0.2])
    grads["gate"] = jnp.array(0.3)
    for per_leg in (False, True):
        opt = tuner.make_optimizer(det, tuner.TunerConfig(per_leg=per_leg))
        state = opt.init(u)
        new = u
        for _ in range(3):
            updates, state = opt.update(grads, state, new)
            new = optax.apply_updates(new, updates)
        th = np.asarray(new["threshold_mps"])
        assert (np.ptp(th) == 0) != per_leg  # tied: all equal; free: they spread
        assert not np.allclose(th, np.asarray(u["threshold_mps"]))  # moved either way
        assert float(new["gate"]) != float(u["gate"])  # scalars untouched by the tie
