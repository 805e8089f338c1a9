"""The IMU attitude filter (``jaxslip.estimate.attitude``) and the logs that use it.

* a constant-rate rotation (1 rad/s, 3 s, 1 kHz) with an exact accelerometer: tracked to
  1e-6 rad; the gyro alone (accelerometer gated off) to 2e-6 rad, and the wrong sign of
  the gyro term would be far off;
* a 15 m/s² horizontal trunk push for 0.3 s: the filter's tilt error stays below 2°,
  ``logs.gravity_from_accelerometer``'s goes above 15°;
* ``logs.normalize_log`` without ``gravity_b``: the filter where the log has a gyro, the
  accelerometer low-pass where it has none, the attitude where it has ``base_quat_w``;
* the C++ driver (``detect_csv.cpp``, built as ``tests/test_export_cpp.py`` builds it) on
  CSV logs without ``gravity_b``: the same gravity fallbacks as Python, seen through the
  estimator's signals and the contact estimate's forces.
"""

import re

import _export_cpp_data as cpp_data
import numpy as np
import pytest

from jaxslip import logs, robots
from jaxslip.detect import export_cpp
from jaxslip.estimate import GRAVITY_MPS2, attitude

G = GRAVITY_MPS2
LEVEL = np.array([0.0, 0.0, -1.0])


def angle(a, b):
    """Angles between unit vectors [rad], robust near 0."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def rotating(n=3000, dt=0.001, omega=(0.8, -0.5, 0.3), roll=0.2):
    """A trunk turning at a constant body rate ω: t, ω (T, 3), true gravity in B (T, 3).

    R(t) = R_0 exp(t [ω]×), so g_b(t) = exp(−t [ω]×) g_b(0) (Rodrigues), g_b(0) tilted
    by ``roll`` about x.
    """
    t = np.arange(n) * dt
    omega = np.asarray(omega, np.float64)
    k = omega / np.linalg.norm(omega)
    g0 = np.array([0.0, -np.sin(roll), -np.cos(roll)])
    theta = -np.linalg.norm(omega) * t[:, None]
    g = (g0 * np.cos(theta) + np.cross(k, g0) * np.sin(theta)
         + k * (k @ g0) * (1.0 - np.cos(theta)))  # fmt: skip
    return t, np.tile(omega, (n, 1)), g


def test_constant_rate_rotation_is_tracked():
    t, gyro, g_true = rotating()
    assert angle(g_true[0], g_true[-1]) > 1.0  # it does turn (> 57°)
    exact = attitude.gravity_from_imu(t, gyro, -G * g_true)  # no trunk acceleration
    np.testing.assert_allclose(np.linalg.norm(exact, axis=-1), 1.0, atol=1e-15)
    assert angle(exact, g_true).max() < 1e-6
    # the gyro alone: the accelerometer's norm 5 m/s² off G gets no weight
    gated = -(G + 5.0) * g_true
    assert attitude.acc_weight(G + 5.0) == 0.0
    gyro_only = attitude.gravity_from_imu(t, gyro, gated)
    assert angle(gyro_only, g_true).max() < 2e-6  # 3 s; first order alone: 3e-4
    wrong_sign = attitude.gravity_from_imu(t, -gyro, gated)  # g += dt (ω × g) instead
    assert angle(wrong_sign, g_true).max() > 1.0
    # the streaming filter is the definition
    f = attitude.AttitudeFilter()
    dt = np.diff(t, prepend=t[0])
    steps = [f.step(dt[k], gyro[k], gated[k]) for k in range(len(t))]
    np.testing.assert_array_equal(np.asarray(steps), gyro_only)


def test_a_trunk_push_does_not_tilt_the_estimate(rng):
    n, dt = 3000, 0.001
    t = np.arange(n) * dt
    acc_w = np.zeros((n, 3))
    push = (t >= 1.0) & (t < 1.3)
    acc_w[push, 0] = 15.0  # a horizontal trunk acceleration [m/s²], level trunk
    f = acc_w + [0.0, 0.0, G] + rng.normal(0.0, 0.05, (n, 3))  # f = a − g
    gyro = rng.normal(0.0, 0.002, (n, 3))
    new = np.degrees(angle(attitude.gravity_from_imu(t, gyro, f), LEVEL))
    old = np.degrees(angle(logs.gravity_from_accelerometer(t, f), LEVEL))
    assert new.max() < 2.0, new.max()
    assert old.max() > 15.0, old.max()  # about 21°: the push read as a tilt
    assert new[push].max() < 0.5 and old[push].max() > 8 * new.max()


def test_weight_and_arguments():
    assert attitude.acc_weight(G) == 1.0 == attitude.acc_weight(G - 2.0)
    assert attitude.acc_weight(G + 3.0) == pytest.approx(0.5)
    assert attitude.acc_weight(G - 4.0) == 0.0
    with pytest.raises(ValueError, match="time_constant_s"):
        attitude.AttitudeFilter(time_constant_s=0.0)
    with pytest.raises(ValueError, match="zero_weight_mps2"):
        attitude.AttitudeFilter(full_weight_mps2=3.0, zero_weight_mps2=2.0)
    with pytest.raises(ValueError, match="imu_gyro_b"):
        attitude.gravity_from_imu(np.arange(3.0), np.zeros((2, 3)), np.zeros((3, 3)))
    # a zero specific force: no reading (gyro only); the start then is level ground
    g = attitude.gravity_from_imu(np.arange(3) * 0.01, np.zeros((3, 3)), np.zeros((3, 3)))
    np.testing.assert_array_equal(g, np.tile(LEVEL, (3, 1)))


def test_normalize_log_without_gravity_uses_the_filter(rng):
    t, gyro, g_true = rotating(n=400)
    acc = -G * g_true + rng.normal(0.0, 0.05, g_true.shape)
    raw = {"t": t, "imu_gyro_b": gyro, "imu_acc_b": acc}
    notes = []
    got = logs.normalize_log(raw, "log", notes=notes)
    assert any("attitude filter" in n and "gyro" in n for n in notes), notes
    np.testing.assert_array_equal(got["gravity_b"], attitude.gravity_from_imu(t, gyro, acc))
    assert np.degrees(angle(got["gravity_b"], g_true)).max() < 1.0
    # no gyro: the accelerometer low-pass, as before
    notes = []
    got = logs.normalize_log({"t": t, "imu_acc_b": acc}, "log", notes=notes)
    assert any("low-pass" in n for n in notes) and not any("attitude filter" in n for n in notes)
    np.testing.assert_array_equal(got["gravity_b"], logs.gravity_from_accelerometer(t, acc))
    # an attitude wins over the IMU, gravity_b over both
    quat = np.tile([np.cos(0.1), np.sin(0.1), 0.0, 0.0], (len(t), 1))
    notes = []
    got = logs.normalize_log({**raw, "base_quat_w": quat}, "log", notes=notes)
    assert notes == ["gravity_b: from the attitude estimate base_quat_w"]
    np.testing.assert_allclose(got["gravity_b"][0], [0.0, -np.sin(0.2), -np.cos(0.2)], atol=1e-15)
    notes = []
    got = logs.normalize_log({**raw, "gravity_b": g_true}, "log", notes=notes)
    assert notes == [] and np.allclose(got["gravity_b"], g_true, atol=1e-15)


# --- the C++ driver ------------------------------------------------------------------

needs_cpp = pytest.mark.skipif(
    cpp_data.compiler() is None, reason="no C++ compiler (g++ or c++) on PATH: C++ untested"
)
CPP_CONFIGS = ("estimator_untuned", "thesis_untuned")
N_CPP = 2000  # samples of the frozen rollout with the most slips (sim7)


def test_cpp_driver_constants_are_the_python_defaults():
    src = (export_cpp._TEMPLATES / export_cpp.DRIVER).read_text()

    def constant(name):
        return float(re.search(rf"constexpr double {name} = ([0-9.e+-]+);", src).group(1))

    assert constant("kAttitudeTimeConstantS") == attitude.ACC_TIME_CONSTANT_S
    assert constant("kAttitudeFullWeightMps2") == attitude.ACC_FULL_WEIGHT_MPS2
    assert constant("kAttitudeZeroWeightMps2") == attitude.ACC_ZERO_WEIGHT_MPS2
    assert constant("kAttitudeGravityMps2") == GRAVITY_MPS2
    assert constant("kGravityFromAccS") == logs.GRAVITY_FROM_ACC_S


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """config name -> the compiled detect_csv of its export (compiled in parallel)."""
    if cpp_data.compiler() is None:
        pytest.skip("no C++ compiler")
    root = tmp_path_factory.mktemp("cpp")
    configs = cpp_data.configs()
    procs = {}
    for name in CPP_CONFIGS:
        export_cpp.export(configs[name], root / name, robots.load("hyq").chain)
        procs[name] = cpp_data.compile_driver(root / name, root / name / "detect_csv")
    for name, proc in procs.items():
        out = proc.communicate()[0]
        assert proc.returncode == 0, f"compiling {name} failed:\n{out}"
    return {name: root / name / "detect_csv" for name in CPP_CONFIGS}


def _sim7(samples=N_CPP):
    """sim7 foot level (true contact, IMU) plus its attitude and its torques."""
    sim = cpp_data.sim_logs(samples)
    with np.load(cpp_data.SIM_DATASET / "chunk_00000.npz") as d:
        row = list(d["rollout_index"]).index(7)
        quat = np.asarray(d["base_quat_w"][row][:samples], np.float64)
    torques = {k: sim["sim7_joints"][k] for k in ("q", "qd", "tau")}
    return {**sim["sim7_feet"], "base_quat_w": 1.5 * quat} | torques  # not unit: normalised


def _drop(log, *keys):
    return {k: v for k, v in log.items() if k not in keys}


@needs_cpp
@pytest.mark.parametrize(
    "dropped,note,printed",
    [
        (
            ("gravity_b", "base_quat_w"),
            "attitude filter",
            "gravity from the gyro and accelerometer",
        ),
        (("gravity_b",), "base_quat_w", "gravity from base_quat_w"),
    ],
)
def test_cpp_estimator_gravity_fallbacks_equal_python(drivers, tmp_path, dropped, note, printed):
    from test_export_cpp import read_cpp, run_cpp, stream

    cfg = cpp_data.configs()["estimator_untuned"]
    log = _drop(_sim7(), "q", "qd", "tau", *dropped)  # contact given
    path = cpp_data.write_csv(tmp_path / "log.csv", log, (*cpp_data.CSV_KEYS, "base_quat_w"))
    notes = []
    py = logs.read_log(path, notes=notes)
    assert any(n.startswith("gravity_b:") and note in n for n in notes), notes
    res = run_cpp(drivers["estimator_untuned"], path, tmp_path / "flags.csv", "--signals")
    assert res.returncode == 0, res.stderr
    assert printed in res.stdout, res.stdout
    cols = read_cpp(tmp_path / "flags.csv")
    flags, sig = stream(cfg, py)
    np.testing.assert_array_equal(cols("slip").astype(bool), flags)
    assert flags.any()
    np.testing.assert_allclose(cols("slip_speed"), sig["slip_speed"], rtol=0, atol=1e-9)
    # the fallback matters: with level ground the signal is another one
    level = stream(cfg, {**py, "gravity_b": np.tile(LEVEL, (len(py["t"]), 1))})[1]
    assert np.abs(level["slip_speed"] - sig["slip_speed"]).max() > 1e-3


@needs_cpp
def test_cpp_contact_estimate_gravity_fallbacks_equal_python(drivers, tmp_path):
    """Contact from torques reads gravity: the IMU filter, or the accelerometer without a gyro."""
    from test_export_cpp import read_cpp, run_cpp

    log = _drop(_sim7(), "contact", "gravity_b", "base_quat_w")
    level_path = cpp_data.write_csv(tmp_path / "level.csv", _drop(log, "imu_gyro_b", "imu_acc_b"))
    level = np.linalg.norm(logs.read_log(level_path, contact_f_min=50.0)["grf_b"], axis=-1)
    for variant, printed in [
        (log, "gravity from the gyro and accelerometer"),
        (_drop(log, "imu_gyro_b"), "gravity from the accelerometer (low-pass)"),
    ]:
        path = cpp_data.write_csv(tmp_path / "log.csv", variant)
        py = logs.read_log(path, contact_f_min=50.0)  # thesis_untuned's F_min
        res = run_cpp(drivers["thesis_untuned"], path, tmp_path / "flags.csv", "--signals")
        assert res.returncode == 0, res.stderr
        assert printed in res.stdout, res.stdout
        grf = read_cpp(tmp_path / "flags.csv")("grf_norm")
        # Python's forces are batch JAX (XLA may fuse multiply-adds): equal to rounding
        np.testing.assert_allclose(grf, np.linalg.norm(py["grf_b"], axis=-1), rtol=1e-11)
        assert np.abs(level - grf).max() > 1e-3  # the gravity fallback is used
