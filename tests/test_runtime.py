import json
import os

import numpy as np
import pytest
from _detect_data import numpy_detector, synthetic_log

from jaxslip.detect import runtime
from jaxslip.errors import InputError

GOOD = {
    "schema_version": 1,
    "margin_m": 0.3,
    "eps_v": [0.5, 0.5, 0.6, 0.6],
    "eps_v_percentile": 99.0,
    "eps_p": 0.005,
    "lowpass_cutoff_hz": 20.0,
    "contact_f_min": 50.0,
    "provenance": {"data": "synthetic"},
}


def _write(tmp_path, obj, name="c.json"):
    path = tmp_path / name
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_load_valid_config(tmp_path):
    cfg = runtime.load_config(_write(tmp_path, GOOD))
    assert cfg.eps_v == (0.5, 0.5, 0.6, 0.6) and cfg.lowpass_cutoff_hz == 20.0
    cfg = runtime.load_config(_write(tmp_path, {**GOOD, "lowpass_cutoff_hz": None}))
    assert cfg.lowpass_cutoff_hz is None and np.isinf(cfg.to_params().lowpass_cutoff_hz)


BAD = [
    ("schema_version", 2),
    ("schema_version", "1"),
    ("schema_version", True),
    ("margin_m", 0.0),
    ("margin_m", -1),
    ("margin_m", "0.3"),
    ("margin_m", None),
    ("eps_v", [0.5, 0.5, 0.5]),
    ("eps_v", [0.5, 0.5, 0.5, 0.0]),
    ("eps_v", [0.5, 0.5, 0.5, "x"]),
    ("eps_v", 0.5),
    ("eps_v_percentile", 0.0),
    ("eps_v_percentile", 100.0),
    ("eps_v_percentile", True),
    ("eps_p", -0.01),
    ("lowpass_cutoff_hz", 0.0),
    ("lowpass_cutoff_hz", [20.0]),
    ("contact_f_min", 0.0),
    ("provenance", "none"),
    ("surprise", 1),
]


@pytest.mark.parametrize("field,value", BAD)
def test_bad_field_value_names_file_and_field(tmp_path, field, value):
    path = _write(tmp_path, {**GOOD, field: value})
    with pytest.raises(InputError) as err:
        runtime.load_config(path)
    assert str(path) in str(err.value) and field in str(err.value)


@pytest.mark.parametrize("field", list(GOOD))
def test_missing_field(tmp_path, field):
    obj = {k: v for k, v in GOOD.items() if k != field}
    with pytest.raises(InputError, match=field):
        runtime.load_config(_write(tmp_path, obj))


@pytest.mark.parametrize(
    "text", ["{not json", "[1, 2]", "", '{"schema_version": 1, "margin_m": NaN}']
)
def test_malformed_config_files(tmp_path, text):
    with pytest.raises(InputError, match="c.json"):
        runtime.load_config(_write(tmp_path, text))


def test_unreadable_config(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        runtime.load_config(tmp_path / "absent.json")


def test_save_config_round_trip_and_atomic(tmp_path):
    cfg = runtime.validate_config(GOOD)
    path = tmp_path / "out.json"
    runtime.save_config(cfg, path)
    assert runtime.load_config(path) == cfg
    assert os.listdir(tmp_path) == ["out.json"]  # no temp file left
    bad = runtime.Config(**{**cfg.__dict__, "eps_p": -1.0})
    with pytest.raises(InputError, match="eps_p"):
        runtime.save_config(bad, tmp_path / "bad.json")
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


@pytest.fixture(scope="module")
def log():
    return synthetic_log(np.random.default_rng(11), uniform=False)


@pytest.mark.parametrize("cutoff", [20.0, None])
def test_batch_equals_streaming(log, cutoff):
    cfg = runtime.validate_config({**GOOD, "lowpass_cutoff_hz": cutoff})
    batch = runtime.detect_log(log, cfg)
    det = runtime.StreamingDetector(cfg)
    flags, dv, dp = [], [], []
    for k in range(len(log["t"])):
        flags.append(det.step({key: log[key][k] for key in log}))
        dv.append(list(det.dv_bar))
        dp.append(list(det.dp))
    np.testing.assert_array_equal(np.array(flags), batch["slip"])
    # Same equations in the same order; XLA fuses multiply-adds (FMA): a few ulp apart.
    np.testing.assert_allclose(np.array(dv), batch["dv_bar"], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.array(dp), batch["dp"], rtol=1e-13, atol=1e-15)
    assert batch["slip"][:, 0].sum() > 20 and not batch["slip"][:, 1:].any()
    det.reset()
    np.testing.assert_array_equal(det.step({key: log[key][0] for key in log}), batch["slip"][0])


def test_batch_matches_numpy_reference_in_both_modes(log):
    cfg = runtime.validate_config(GOOD)
    for mode, pct in (("config", None), ("percentile", 99.0)):
        out = runtime.detect_log(log, cfg, eps_v_mode=mode)
        flags, dv, dp, eps_v = numpy_detector(log, 0.3, cfg.eps_v, 0.005, 20.0, pct)
        np.testing.assert_allclose(out["eps_v"], eps_v, rtol=1e-12)
        np.testing.assert_allclose(out["dv_bar"], dv, rtol=1e-12)
        np.testing.assert_array_equal(out["slip"], flags)
        assert out["dv_bar"].dtype == np.float64


def test_streaming_rejects_time_going_backwards(log):
    det = runtime.StreamingDetector(runtime.validate_config(GOOD))
    sample = {key: log[key][0] for key in log}
    det.step(sample)
    with pytest.raises(InputError, match="t"):
        det.step(sample)


def test_detect_log_checks_its_input(log):
    cfg = runtime.validate_config(GOOD)
    with pytest.raises(InputError, match="contact"):
        runtime.detect_log({k: v for k, v in log.items() if k != "contact"}, cfg)
    with pytest.raises(InputError, match="eps-v-mode"):
        runtime.detect_log(log, cfg, eps_v_mode="median")


@pytest.mark.parametrize("cutoff", [20.0, None])
@pytest.mark.parametrize("mode", ["config", "percentile"])
def test_chunked_batch_equals_one_call_thesis_detect(monkeypatch, cutoff, mode):
    # Realistic-length log over many chunks (and a padded last one): detect_log carries the
    # filter state across chunks; same float64 flags and values as one thesis.detect call.
    import jax

    from jaxslip.detect import thesis

    log = synthetic_log(np.random.default_rng(5), n=3001, uniform=False, slip=(900, 1400))
    cfg = runtime.validate_config({**GOOD, "lowpass_cutoff_hz": cutoff})
    monkeypatch.setattr(runtime, "CHUNK", 256)
    out = runtime.detect_log(log, cfg, eps_v_mode=mode)
    with jax.enable_x64(True):
        ref = jax.jit(thesis.detect, static_argnames=("form", "eps_v_mode"))(
            *(np.asarray(log[k], np.float64) for k in runtime.FOOT_KEYS),
            log["contact"], log["t"], cfg.to_params(np.float64),
            form="hard", eps_v_mode="absolute" if mode == "config" else "percentile",
        )  # fmt: skip
    np.testing.assert_array_equal(out["slip"], np.asarray(ref.slip))
    np.testing.assert_allclose(out["dv_bar"], ref.dv_bar, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out["dp"], ref.dp, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out["eps_v"], ref.eps_v, rtol=1e-13)
    assert out["slip"].any()


def test_streaming_equals_chunked_batch_on_a_long_log(monkeypatch):
    log = synthetic_log(np.random.default_rng(8), n=5000, uniform=False, slip=(1000, 3000))
    cfg = runtime.validate_config(GOOD)
    monkeypatch.setattr(runtime, "CHUNK", 512)
    batch = runtime.detect_log(log, cfg)
    det = runtime.StreamingDetector(cfg)
    keys = ("foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b", "contact")
    bits = [det.step_bits(log["t"][k], *(log[key][k] for key in keys)) for k in range(5000)]
    flags = (np.array(bits)[:, None] >> np.arange(4)) & 1
    np.testing.assert_array_equal(flags.astype(bool), batch["slip"])
    assert batch["slip"].sum() > 100


def test_streaming_accepts_nested_lists(log):
    cfg = runtime.validate_config(GOOD)
    a, b = runtime.StreamingDetector(cfg), runtime.StreamingDetector(cfg)
    for k in range(50):
        sample = {key: log[key][k] for key in log}
        as_lists = {key: np.asarray(v).tolist() for key, v in sample.items()}
        np.testing.assert_array_equal(a.step(sample), b.step(as_lists))
    assert a.dv_bar == b.dv_bar and a.dp == b.dp
