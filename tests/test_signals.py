import jax
import jax.numpy as jnp
import numpy as np
import pytest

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
