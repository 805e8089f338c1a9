"""The detector protocol, checked for every registered detector (jaxslip.detect.registry).

A detector added to the registry gets these tests for free: its parameter fields
and config validation, soft → hard as T → 0, gradients of its soft form
(``check_grads``), chunked signals equal to one call, streaming equal to batch,
no retracing across parameter values, and a clear error for a missing input.
"""

import functools
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _detect_data import synthetic_log, with_force_ratio, with_imu
from jax.test_util import check_grads

from jaxslip.detect import core, registry, runtime
from jaxslip.errors import InputError

DETECTORS = sorted(registry.DETECTORS)
REPO = pathlib.Path(__file__).resolve().parent.parent
KNOWN_INPUTS = {
    "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b", "imu_gyro_b",
    "imu_acc_b", "gravity_b", "base_quat_w",
}  # fmt: skip
KNOWN_OPTIONAL_INPUTS = {"contact_force_ratio"}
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
        "flag_contact_fraction": 0.5,
    },
}


def _f64_log(log):
    keys = ("t", "contact", *KNOWN_INPUTS, *KNOWN_OPTIONAL_INPUTS)
    return {k: (log[k] if k == "contact" else np.asarray(log[k], np.float64))
            for k in keys if k in log}  # fmt: skip


@pytest.fixture(scope="module")
def log():
    rng = np.random.default_rng(21)
    return _f64_log(with_force_ratio(with_imu(synthetic_log(rng, n=1200, slip=(300, 700)), rng)))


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
    assert set(det.optional_inputs) <= KNOWN_OPTIONAL_INPUTS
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


def _short(log):
    """Samples 250-450 of the test log (a slip, touchdowns and lift-offs)."""
    short = {k: (v if k == "t" else v[250:450]) for k, v in log.items()}
    short["t"] = log["t"][250:450]
    return short


def _weighted_soft_flags(det, short, temperature=0.05):
    """params -> Σ w β_soft: the protocol's soft path (signals, calibration, flags) in one sum."""
    weights = np.random.default_rng(0).uniform(0.5, 1.5, (short["t"].shape[0], 4))

    def total(params):
        temp = jnp.float64(temperature)
        sig, _ = det.signals(short, params, None, temp)
        params = det.calibrate(jax.tree.map(lambda x: x[None], sig), params)
        flags, _ = det.flags(sig, params, temp)
        return jnp.sum(weights * flags)

    return total


@pytest.mark.parametrize("name", DETECTORS)
def test_soft_gradients_are_correct(name, log):
    det = registry.get(name)
    with jax.enable_x64(True):
        base = _params(det, jnp.float64)
        u0 = core.to_unconstrained(det, base)
        total = _weighted_soft_flags(det, _short(log))
        loss = jax.jit(lambda u: total(core.to_constrained(det, u, base)))
        grads = jax.grad(loss)(u0)
        assert all(np.all(np.isfinite(np.asarray(g))) for g in grads.values())
        assert any(np.abs(np.asarray(g)).max() > 1e-8 for g in grads.values())
        check_grads(loss, (u0,), order=1, modes=("fwd", "rev"), atol=1e-4, rtol=1e-4)


#: fields with a soft form that gradient tuning leaves alone (the operating-point search
#: chooses them, ``jaxslip.tune.operating``): their soft form must still be right
CHOSEN_SOFT = [("estimator", "min_duration_s"), ("estimator", "flag_contact_fraction")]


@pytest.mark.parametrize("name,field", CHOSEN_SOFT)
def test_soft_gradients_of_chosen_fields(name, field, log):
    det = registry.get(name)
    assert core.field(det, field).transform is None  # not tuned: chosen
    with jax.enable_x64(True):
        base = _params(det, jnp.float64)
        total = _weighted_soft_flags(det, _short(log))
        loss = jax.jit(lambda x: total(base._replace(**{field: x})))
        x0 = jnp.asarray(getattr(base, field), jnp.float64)
        grad = float(jax.grad(loss)(x0))
        assert np.isfinite(grad) and abs(grad) > 1e-6
        check_grads(loss, (x0,), order=1, modes=("fwd", "rev"), atol=1e-4, rtol=1e-4, eps=1e-5)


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
    keys = core.input_keys(det, log)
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
    with pytest.raises(InputError, match=f"log.npz: {key}: missing \\(detector '{name}' needs it"):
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


def test_estimator_flag_gate(log):
    """φ = 1 is the rule without a gate, bit for bit (hard and soft, with or without the
    force ratio); φ = ½ flags a superset, and the new flags need ‖F‖ > F_min / 2."""
    det = registry.get("estimator")
    no_ratio = {k: v for k, v in log.items() if k != "contact_force_ratio"}
    with jax.enable_x64(True):
        one = _params(det, jnp.float64)._replace(flag_contact_fraction=jnp.float64(1.0))
        half = one._replace(flag_contact_fraction=jnp.float64(0.5))
        for temp in (None, jnp.float64(0.05)):
            _, a = core.run(det, log, one, temp)
            _, b = core.run(det, no_ratio, one, temp)
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        _, plain = core.run(det, log, one)
        _, gated = core.run(det, log, half)
        _, absent = core.run(det, no_ratio, half)  # no ratio (contact given): no gate
    plain, gated = np.asarray(plain), np.asarray(gated)
    np.testing.assert_array_equal(np.asarray(absent), plain)
    more = gated & ~plain
    assert more.any() and not (plain & ~gated).any()
    outside = more & ~log["contact"]
    assert outside.any() and np.all(log["contact_force_ratio"][outside] > 0.5)


def test_estimator_config_without_flag_gate_loads_as_before():
    """A config written before ``flag_contact_fraction`` existed loads with φ = 1."""
    path = REPO / "experiments" / "results" / "cpu_estimator_grid" / "tuned48_tied.json"
    raw = json.loads(path.read_text())
    assert "flag_contact_fraction" not in raw["params"]
    cfg = runtime.load_config(path)
    assert float(cfg.params.flag_contact_fraction) == 1.0
    assert cfg.to_json()["params"]["flag_contact_fraction"] == 1.0
    with pytest.raises(InputError, match="params.flag_contact_fraction: must be <= 1"):
        runtime.validate_config({**raw, "params": {**raw["params"], "flag_contact_fraction": 1.5}})
