import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxslip.detect import signals


def test_scaled_velocity_deviation_hand_computed():
    vd = np.array([1.0, 0.0, -0.5])
    v = np.array([0.5, 0.2, -0.5])
    expected = np.sqrt((0.5 / 1.3) ** 2 + (0.2 / 0.3) ** 2 + 0.0)  # eq. 4.2.3, m = 0.3
    got = signals.scaled_velocity_deviation(jnp.asarray(vd), jnp.asarray(v), 0.3)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_position_deviation_hand_computed():
    # | ||(0.3, 0.4, 0)|| - ||(0, 0, 0.4)|| | = |0.5 - 0.4| (eq. 4.2.6)
    got = signals.position_deviation(jnp.array([0.3, 0.4, 0.0]), jnp.array([0.0, 0.0, 0.4]))
    np.testing.assert_allclose(got, 0.1, rtol=1e-6)


def test_signals_batch_shapes(rng):
    a, b = rng.normal(size=(2, 5, 4, 3))
    assert signals.scaled_velocity_deviation(a, b, 0.3).shape == (5, 4)
    assert signals.position_deviation(a, b).shape == (5, 4)


def _numpy_lowpass(x, t, fc):
    y = np.array(x, dtype=float)
    rc = 1.0 / (2 * np.pi * fc)
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        y[k] = y[k - 1] + dt / (rc + dt) * (x[k] - y[k - 1])
    return y


def test_lowpass_matches_numpy_reference_nonuniform_time(rng):
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, 300))
    x = rng.normal(size=(300, 4, 2))
    with jax.enable_x64(True):
        got = np.asarray(jax.jit(signals.lowpass)(x, t, 15.0))
    np.testing.assert_allclose(got, _numpy_lowpass(x, t, 15.0), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(got[0], x[0])  # y_0 = x_0


def test_lowpass_step_response_first_sample():
    dt, fc = 1e-3, 20.0
    a = dt / (1.0 / (2 * np.pi * fc) + dt)
    t = np.arange(4) * dt
    x = np.array([0.0, 1.0, 1.0, 1.0])
    with jax.enable_x64(True):
        y = np.asarray(signals.lowpass(x, t, fc))
    np.testing.assert_allclose(y, [0.0, a, a + a * (1 - a), 1 - (1 - a) ** 3], rtol=1e-12)


def test_no_filter_is_identity(rng):
    x = rng.normal(size=(50, 3)).astype(np.float32)
    y = signals.lowpass(x, np.arange(50) * 1e-3, jnp.inf)
    np.testing.assert_array_equal(np.asarray(y), x)


@pytest.mark.parametrize("fc", [0.5, 5.0, 200.0])
def test_lowpass_gain_in_unit_interval(fc):
    a = float(signals.lowpass_gain(1e-3, fc))
    assert 0.0 < a < 1.0
    np.testing.assert_allclose(a, 1e-3 / (1 / (2 * np.pi * fc) + 1e-3), rtol=1e-6)


METHODS = ["scan", "associative"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("fc", [0.01, 2.0, 20.0, 300.0, 1e9])
def test_lowpass_methods_match_numpy_loop_float64(rng, method, fc):
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, 2000))
    x = rng.uniform(0.0, 2.0, (2000, 4, 2))  # ΔV̄, ΔP are >= 0
    with jax.enable_x64(True):
        got = np.asarray(
            jax.jit(signals.lowpass, static_argnames="method")(x, t, fc, method=method)
        )
    np.testing.assert_allclose(got, _numpy_lowpass(x, t, fc), rtol=1e-12)
    np.testing.assert_array_equal(got[0], x[0])


@pytest.mark.parametrize("method", METHODS)
def test_lowpass_float32_within_1e5_of_float64_loop(rng, method):
    t = np.arange(5000) * 1e-3
    x = rng.uniform(0.0, 2.0, (5000, 8)).astype(np.float32)
    got = np.asarray(signals.lowpass(x, t, 20.0, method=method))
    assert got.dtype == np.float32
    # float32 time stamps (x64 off): the reference sees the same rounded t.
    t32 = t.astype(np.float32).astype(float)
    np.testing.assert_allclose(got, _numpy_lowpass(x.astype(float), t32, 20.0), rtol=1e-5)


@pytest.mark.parametrize("method", METHODS)
def test_lowpass_long_log_is_stable(rng, method):
    # 10 minutes at 1 kHz: bounded by the input's range and equal to the sequential loop.
    n = 600_000
    t = np.arange(n) * 1e-3
    x = rng.uniform(0.0, 1.0, (n, 2))
    with jax.enable_x64(True):
        got = np.asarray(
            jax.jit(signals.lowpass, static_argnames="method")(x, t, 5.0, method=method)
        )
    ref = _numpy_lowpass(x[:, 0], t, 5.0)
    np.testing.assert_allclose(got[:, 0], ref, rtol=1e-12)
    assert np.isfinite(got).all() and got.min() >= 0.0 and got.max() <= 1.0


@pytest.mark.parametrize("method", METHODS)
def test_lowpass_very_low_cutoff_keeps_its_tiny_gain(method):
    # a ≈ 6e-9: 1 − a is exact only in the complement form; y creeps towards the step.
    fc, dt, n = 1e-6, 1e-3, 1000
    a = dt / (1.0 / (2 * np.pi * fc) + dt)
    t = np.arange(n) * dt
    x = np.ones(n)
    x[0] = 0.0
    with jax.enable_x64(True):
        y = np.asarray(signals.lowpass(x, t, fc, method=method))
    np.testing.assert_allclose(y[1:], -np.expm1(np.arange(1, n) * np.log1p(-a)), rtol=1e-9)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_no_filter_is_exact_identity_for_both_methods(rng, method, dtype):
    x = rng.normal(size=(1000, 4, 2)).astype(dtype)
    with jax.enable_x64(dtype == np.float64):
        y = np.asarray(signals.lowpass(x, np.arange(1000) * 1e-3, jnp.inf, method=method))
    np.testing.assert_array_equal(y, x)


@pytest.mark.parametrize("method", METHODS)
def test_lowpass_gradients_in_cutoff_and_data(rng, method):
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, 64))
    x0 = rng.uniform(0.0, 1.0, (64, 3))
    w = rng.normal(size=(64, 3))
    with jax.enable_x64(True):

        def loss(fc, x):
            return jnp.sum(w * signals.lowpass(x, t, fc, method=method))

        check_grads(loss, (jnp.float64(12.0), jnp.asarray(x0)), order=2, modes=("fwd", "rev"))


def test_lowpass_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        signals.lowpass(jnp.ones(3), jnp.arange(3.0), 5.0, method="fft")
