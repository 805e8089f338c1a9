"""The detector protocol, checked for every registered detector (jaxslip.detect.registry).

A detector added to the registry gets these tests for free: its parameter fields
and config validation, soft → hard as T → 0, gradients of its soft form
(``check_grads``), chunked signals equal to one call, streaming equal to batch,
no retracing across parameter values, and a clear error for a missing input.
"""

import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _detect_data import synthetic_log, with_imu
from jax.test_util import check_grads

from jaxslip.detect import core, registry, runtime
from jaxslip.errors import InputError

DETECTORS = sorted(registry.DETECTORS)
KNOWN_INPUTS = {
    "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b", "imu_gyro_b",
    "imu_acc_b", "gravity_b", "base_quat_w",
}  # fmt: skip
# parameter values that make each detector flag something on the synthetic crawl log
ACTIVE = {
    "thesis": {"eps_v": 0.5, "eps_p": 0.005, "eps_v_percentile": 95.0},
    "focchi_one_leg": {"eps": 0.2},
    "focchi_multi_leg": {"eps": 0.3, "tau_s": 0.5},
    "estimator": {
        "threshold_mps": 0.3,
        "hysteresis": 0.8,
        "lowpass_cutoff_hz": 50.0,
        "min_duration_s": 0.004,
    },
}


def _f64_log(log):
    keys = ("t", "contact", *KNOWN_INPUTS)
    return {k: (log[k] if k == "contact" else np.asarray(log[k], np.float64))
            for k in keys if k in log}  # fmt: skip


@pytest.fixture(scope="module")
def log():
    rng = np.random.default_rng(21)
    return _f64_log(with_imu(synthetic_log(rng, n=1200, slip=(300, 700)), rng))


def _params(det, dtype=None):
    return core.make_params(det, dtype=dtype, **ACTIVE.get(det.name, {}))


def test_unknown_detector_names_the_known_ones(tmp_path, capsys):
    from jaxslip import cli

    with pytest.raises(InputError, match="unknown detector 'nope'"):
        registry.get("nope")
    rc = cli.main(["tune", "--data", str(tmp_path), "--out", str(tmp_path / "t.json"),
                   "--detector", "nope"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "unknown detector 'nope'" in err and "thesis" in err


@pytest.mark.parametrize("name", DETECTORS)
def test_fields_describe_the_parameter_pytree(name):
    det = registry.get(name)
    assert tuple(p.name for p in det.fields) == det.params_type._fields
    assert set(det.inputs) <= KNOWN_INPUTS
    assert ACTIVE[name]  # every detector has test values
    params = core.make_params(det)
    obj = core.as_floats(det, params)
    back = core.params_from_json(det, json.loads(json.dumps(obj)), "x.json")
    for a, b in zip(back, params, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b, np.float64), rtol=1e-6)
    # every real maps into each tuned field's valid range, and back
    for n in core.tunable_names(det):
        p = core.field(det, n)
        for u in (-30.0, 0.0, 40.0):
            x = float(p.transform.forward(jnp.float32(u)))
            assert p.low is None or x >= p.low
            assert p.high is None or x <= p.high
        x0 = getattr(params, n)
        np.testing.assert_allclose(p.transform.forward(p.transform.inverse(x0)), x0, rtol=1e-5)


@pytest.mark.parametrize("name", DETECTORS)
def test_config_rejects_bad_fields_naming_them(name, tmp_path):
    det = registry.get(name)
    cfg = runtime.make_config(det, core.make_params(det), 50.0, {"note": "test"})
    obj = cfg.to_json()
    runtime.save_config(cfg, tmp_path / "c.json")
    back = runtime.load_config(tmp_path / "c.json")
    assert back.detector == name and back.to_json() == obj
    first = det.fields[0].name
    for bad, msg in (
        ({**obj["params"], first: "x"}, f"params.{first}"),
        ({**obj["params"], "extra": 1.0}, "params.extra"),
        ({k: v for k, v in obj["params"].items() if k != first}, f"params.{first}"),
    ):
        with pytest.raises(InputError, match=msg):
            runtime.validate_config({**obj, "params": bad}, "c.json")  # fmt: skip
    with pytest.raises(InputError, match="c.json: detector: unknown detector"):
        runtime.validate_config({**obj, "detector": "nope"}, "c.json")


@pytest.mark.parametrize("name", DETECTORS)
def test_soft_tends_to_hard_as_temperature_goes_to_zero(name, log):
    det = registry.get(name)
    with jax.enable_x64(True):
        params = _params(det, jnp.float64)
        _, hard = core.run(det, log, params)
        assert np.asarray(hard).any(), "the test values flag nothing"
        gaps = []
        for temp in (1e-2, 1e-5, 1e-10):
            _, soft = core.run(det, log, params, jnp.float64(temp))
            gaps.append(float(jnp.max(jnp.abs(soft - hard))))
    assert gaps[-1] < 1e-6 and gaps[0] > gaps[-1]


@pytest.mark.parametrize("name", DETECTORS)
def test_soft_gradients_are_correct(name, log):
    det = registry.get(name)
    short = {k: (v if k == "t" else v[250:450]) for k, v in log.items()}
    short["t"] = log["t"][250:450]
    weights = np.random.default_rng(0).uniform(0.5, 1.5, (200, 4))
    with jax.enable_x64(True):
        base = _params(det, jnp.float64)
        u0 = core.to_unconstrained(det, base)

        @jax.jit
        def loss(u):
            params = core.to_constrained(det, u, base)
            temperature = jnp.float64(0.05)
            sig, _ = det.signals(short, params, None, temperature)
            params = det.calibrate(jax.tree.map(lambda x: x[None], sig), params)
            flags, _ = det.flags(sig, params, temperature)
            return jnp.sum(weights * flags)

        grads = jax.grad(loss)(u0)
        assert all(np.all(np.isfinite(np.asarray(g))) for g in grads.values())
        assert any(np.abs(np.asarray(g)).max() > 1e-8 for g in grads.values())
        check_grads(loss, (u0,), order=1, modes=("fwd", "rev"), atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("name", DETECTORS)
def test_chunked_signals_equal_one_call(name, log):
    det = registry.get(name)
    with jax.enable_x64(True):
        params = _params(det, jnp.float64)
        whole, _ = det.signals(log, params)
        parts, carry = [], None
        for a, b in ((0, 333), (333, 700), (700, 1200)):
            chunk = {k: (v[a:b]) for k, v in log.items()}
            part, carry = det.signals(chunk, params, carry)
            parts.append(part)
    joined = jax.tree.map(lambda *x: np.concatenate(x), *parts)
    for a, b in zip(jax.tree.leaves(joined), jax.tree.leaves(whole), strict=True):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12,
                                   atol=1e-14)  # fmt: skip


@pytest.mark.parametrize("name", DETECTORS)
def test_streaming_equals_batch(name, log, monkeypatch):
    det = registry.get(name)
    cfg = runtime.make_config(det, _params(det), 50.0)
    monkeypatch.setattr(runtime, "CHUNK", 256)  # several chunks
    batch = runtime.detect_log(log, cfg)["slip"]
    stream = runtime.StreamingDetector(cfg)
    keys = ("t", "contact", *det.inputs)
    flags = np.array([stream.step({k: log[k][i] for k in keys}) for i in range(len(log["t"]))])
    np.testing.assert_array_equal(flags, batch)
    assert batch.any()


@pytest.mark.parametrize("name", DETECTORS)
def test_no_retracing_across_new_parameter_values(name, log):
    det = registry.get(name)
    traces = []

    @functools.partial(jax.jit, static_argnums=0)
    def run(det, params, temperature):
        traces.append(1)
        return core.run(det, log, params, temperature)[1]

    for i in range(3):
        values = {n: np.asarray(getattr(_params(det), n)) * (1.0 + 0.1 * i)
                  for n in core.tunable_names(det)}  # fmt: skip
        run(det, core.make_params(det, **values), jnp.float32(0.1 / (i + 1))).block_until_ready()
    assert len(traces) == 1


@pytest.mark.parametrize("name", DETECTORS)
def test_missing_input_names_key_and_detector(name, log):
    det = registry.get(name)
    cfg = runtime.make_config(det, _params(det), 50.0)
    key = det.inputs[-1]
    broken = {k: v for k, v in log.items() if k != key}
    with pytest.raises(
        InputError, match=f"log.npz: {key}: missing \\(detector '{name}' needs it"
    ):
        runtime.detect_log(broken, cfg, source="log.npz")


def test_estimator_scan_unroll_changes_no_result(log, monkeypatch):
    """``estimator.SCAN_UNROLL`` is speed only: unrolled scans give the same signals, flags."""
    from jaxslip.detect import estimator

    det = registry.get("estimator")
    outs = []
    for unroll in (1, 8):
        monkeypatch.setitem(estimator.SCAN_UNROLL, jax.default_backend(), unroll)
        assert estimator.scan_unroll() == unroll
        with jax.enable_x64(True):
            params = _params(det, jnp.float64)
            sig, _ = det.signals(log, params)
            flags, _ = det.flags(sig, params)
        outs.append((sig, np.asarray(flags)))
    (sig1, flags1), (sig8, flags8) = outs
    assert flags1.any() and not flags1.all()
    np.testing.assert_array_equal(flags8, flags1)
    for a, b in zip(jax.tree.leaves(sig8), jax.tree.leaves(sig1), strict=True):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12,
                                   atol=1e-14)  # fmt: skip
