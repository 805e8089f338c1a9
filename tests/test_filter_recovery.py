"""The estimator's filter recovers from corrupt IMU samples (issue 30; SPEC §11).

Before: one gyro sample of 1e20 rad/s diverged the filter for the rest of a log, one of
1e200 (or a NaN) blinded it for good. Now (``jaxslip.estimate._filter``'s recovery) an
IMU sample that is not finite or beyond the physical bounds is rejected, an innovation
that is not finite or absurd gets weight 0, and a diverged state is reset from leg
odometry. On the stored sim rollouts (``tests/frozen/sim_dataset``, foot level with the
simulator's contact) and the shipped ``hyq`` estimator config, after each corruption
below the flags from 1 s after it onward equal those of the clean log, in all three
implementations: JAX batch (``runtime.detect_log``), the Python streaming runtime
(``runtime.StreamingDetector``) and the exported C++ (``g++``, as
``tests/test_export_cpp.py``), whose flags and recovery outputs equal Python's on the
corrupted log too. The C++ gets the corruption from a small driver (``INJECT_CPP``,
detect_csv's reader, then the sample edited: the CSV reader refuses NaN) and, for a
finite spike, from the CSV itself through ``detect_csv --signals``.
"""

import math
import subprocess

import _export_cpp_data as cpp_data
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslip import estimate, robots
from jaxslip.detect import core, export_cpp, runtime

CONFIG = runtime.load_config("hyq")  # the shipped estimator config
LOG_NAMES = ("sim3_feet", "sim7_feet")  # sim7: the rollout with the most slips
START = 1000  # first corrupted sample (t = 1 s at 1 kHz)
SETTLE = 1000  # samples after the corruption's end from which the flags must be equal
RECOVERY = ("filter_reset", "filter_imu_rejected", "filter_rejected")
# name -> (key, value, samples, mode): x[START:START+samples, 0] (foot_vel_b: [..., 0, 0], LF's
# x) = value ("set") or += value ("add")
CASES = {
    "gyro_1e20": ("imu_gyro_b", 1e20, 1, "set"),
    "gyro_1e200": ("imu_gyro_b", 1e200, 1, "set"),
    "gyro_nan": ("imu_gyro_b", math.nan, 1, "set"),
    "acc_1e20": ("imu_acc_b", 1e20, 1, "set"),
    "acc_inf": ("imu_acc_b", math.inf, 1, "set"),
    "acc_nan": ("imu_acc_b", math.nan, 1, "set"),
    "foot_vel_1e200": ("foot_vel_b", 1e200, 1, "set"),  # one leg's innovation: rejected
    "foot_vel_nan": ("foot_vel_b", math.nan, 1, "set"),
    # within the bounds (< 20 g) but 0.2 s long: the state diverges and is reset
    "acc_150_for_0.2s": ("imu_acc_b", 150.0, 200, "add"),
}
CPP_KEYS = {"imu_gyro_b": "gyro", "imu_acc_b": "acc", "foot_vel_b": "foot"}  # INJECT_CPP's

INJECT_CPP = r"""
// inject LOG.csv OUT.csv gyro|acc|foot ROW COUNT set|add VALUE: the exported detector over
// the log, with x[0] of the gyro, the accelerometer or LF's foot velocity set to (or
// increased by) VALUE for COUNT rows from ROW;
// writes per sample: 4 flags, filter_reset, filter_imu_rejected, 4 filter_rejected.
#define JAXSLIP_DETECT_CSV_NO_MAIN
#include "detect_csv.cpp"

#include <cstdlib>

int main(int argc, char** argv) {
  if (argc != 8) return 2;
  jaxslip_csv::CsvLog log(argv[1]);
  const std::string key = argv[3];
  const bool add = std::string(argv[6]) == "add";
  const long row = std::atol(argv[4]), count = std::atol(argv[5]);
  const double value = std::strtod(argv[7], nullptr);  // also "nan", "inf"
  std::FILE* out = std::fopen(argv[2], "w");
  if (out == nullptr) return 2;
  jaxslip::Detector d;
  jaxslip::Sample s;
  for (long k = 0; log.next(s); ++k) {
    if (k >= row && k < row + count) {
      double* x = key == "gyro" ? s.imu_gyro_b : key == "acc" ? s.imu_acc_b : s.foot_vel_b[0];
      x[0] = add ? x[0] + value : value;
    }
    const unsigned bits = d.step_bits(s);
    std::fprintf(out, "%u,%u,%u,%u,%d,%d", bits & 1u, bits >> 1 & 1u, bits >> 2 & 1u,
                 bits >> 3 & 1u, d.filter_reset() ? 1 : 0, d.filter_imu_rejected() ? 1 : 0);
    for (int i = 0; i < jaxslip::kNumLegs; ++i)
      std::fprintf(out, ",%d", d.filter_rejected()[i] ? 1 : 0);
    std::fprintf(out, "\n");
  }
  return std::fclose(out) == 0 ? 0 : 2;
}
"""


def corrupt(log, case):
    """``log`` with CASES[case] applied (a copy)."""
    key, value, samples, mode = CASES[case]
    out = {k: np.array(v) for k, v in log.items()}
    at = (slice(START, START + samples), 0, 0)[: out[key].ndim]
    out[key][at] = out[key][at] + value if mode == "add" else value
    return out


def settled(case) -> int:
    """The first sample whose flags must equal the clean log's: 1 s after the corruption."""
    return START + CASES[case][2] + SETTLE


def stream_flags(log):
    """``runtime.StreamingDetector``'s flags, sample by sample."""
    det = runtime.StreamingDetector(CONFIG)
    keys = core.input_keys(CONFIG.det, log)
    return np.array([det.step({k: log[k][i] for k in keys}) for i in range(len(log["t"]))])


@pytest.fixture(scope="module")
def logs():
    return {k: v for k, v in cpp_data.sim_logs().items() if k in LOG_NAMES}


@pytest.fixture(scope="module")
def cpp(tmp_path_factory, logs):
    """(inject driver, detect_csv, {log name: CSV path}) of the exported ``hyq`` config."""
    if cpp_data.compiler() is None:
        pytest.skip("no C++ compiler (g++ or c++) on PATH")
    root = tmp_path_factory.mktemp("recovery_cpp")
    export_cpp.export(CONFIG, root, robots.load("hyq").chain)
    (root / "inject.cpp").write_text(INJECT_CPP)
    inject = [cpp_data.compiler(), *cpp_data.CXXFLAGS, f"-I{root}", str(root / "inject.cpp"),
              "-o", str(root / "inject")]  # fmt: skip
    procs = [
        subprocess.Popen(inject, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
        cpp_data.compile_driver(root, root / "detect_csv"),
    ]
    csv = {name: cpp_data.write_csv(root / f"{name}.csv", log) for name, log in logs.items()}
    for proc in procs:
        out = proc.communicate()[0]
        assert proc.returncode == 0, out
    return root / "inject", root / "detect_csv", csv


@pytest.fixture(scope="module")
def clean(logs):
    """name -> detect_log of the clean log (its flags are the reference)."""
    return {name: runtime.detect_log(log, CONFIG) for name, log in logs.items()}


def test_clean_logs_never_reject_or_reset(clean):
    for out in clean.values():
        for key in RECOVERY:
            assert not out[key].any(), key
        assert out["filter_rejected"].shape == out["slip"].shape
        n = out["slip"].shape[0]
        assert out["filter_reset"].shape == out["filter_imu_rejected"].shape == (n,)
        assert out["filter_reset"].dtype == out["filter_rejected"].dtype == bool


@pytest.mark.parametrize("case", tuple(CASES))
@pytest.mark.parametrize("log_name", LOG_NAMES)
def test_flags_recover_in_jax_python_and_cpp(logs, clean, cpp, tmp_path, log_name, case):
    ref = clean[log_name]["slip"]
    bad = corrupt(logs[log_name], case)
    after = settled(case)
    batch = runtime.detect_log(bad, CONFIG)
    assert np.isfinite(batch["base_vel_b"][after:]).all()
    assert np.abs(batch["base_vel_b"]).max() < 11.0  # never far beyond the 10 m/s bound
    np.testing.assert_array_equal(batch["slip"][after:], ref[after:], err_msg="JAX batch")
    assert batch["slip"][after:].any()  # more than zeros compared
    key, _, samples, _ = CASES[case]
    rows = slice(START, START + samples)
    if case.startswith("acc_150"):  # within the bounds: not rejected, but reset
        assert not batch["filter_imu_rejected"].any()
        assert batch["filter_reset"][rows].any() and not batch["filter_reset"][after:].any()
    elif key == "foot_vel_b":  # LF's innovation rejected at that sample, nothing else
        assert not batch["filter_imu_rejected"].any() and not batch["filter_reset"].any()
        np.testing.assert_array_equal(np.argwhere(batch["filter_rejected"]), [[START, 0]])
    else:  # the IMU sample and so every leg rejected, nothing else
        np.testing.assert_array_equal(np.flatnonzero(batch["filter_imu_rejected"]), [START])
        np.testing.assert_array_equal(np.flatnonzero(batch["filter_rejected"].any(1)), [START])
        assert batch["filter_rejected"][START].all() and not batch["filter_reset"].any()
    stream = stream_flags(bad)
    np.testing.assert_array_equal(stream, batch["slip"], err_msg="StreamingDetector vs JAX")
    inject, _, csv = cpp
    value, mode = CASES[case][1], CASES[case][3]
    out = tmp_path / "inject.csv"
    argv = [inject, csv[log_name], out, CPP_KEYS[key], START, samples, mode, repr(value)]
    res = subprocess.run([str(a) for a in argv], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    tab = np.loadtxt(out, delimiter=",", dtype=int, ndmin=2)
    np.testing.assert_array_equal(tab[:, :4].astype(bool), stream, err_msg="C++ vs Python")
    np.testing.assert_array_equal(tab[:, 4].astype(bool), batch["filter_reset"])
    np.testing.assert_array_equal(tab[:, 5].astype(bool), batch["filter_imu_rejected"])
    np.testing.assert_array_equal(tab[:, 6:].astype(bool), batch["filter_rejected"])


def test_detect_csv_reads_a_spike_and_writes_the_recovery(logs, clean, cpp, tmp_path):
    """A finite 1e200 rad/s in the CSV itself: detect_csv --signals' recovery columns."""
    _, detect_csv, _ = cpp
    bad = corrupt(logs["sim7_feet"], "gyro_1e200")
    path = cpp_data.write_csv(tmp_path / "spike.csv", bad)
    res = subprocess.run([str(detect_csv), str(path), str(tmp_path / "flags.csv"), "--signals"],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "flags.csv") as f:
        names = f.readline().strip().split(",")
    tab = np.loadtxt(tmp_path / "flags.csv", delimiter=",", skiprows=1)
    col = lambda name: tab[:, names.index(name)]  # noqa: E731
    legs = ("LF", "RF", "LH", "RH")
    slip = np.stack([col(f"slip_{leg}") for leg in legs], axis=1).astype(bool)
    batch = runtime.detect_log(bad, CONFIG)
    np.testing.assert_array_equal(slip, batch["slip"])
    np.testing.assert_array_equal(slip[settled("gyro_1e200") :],
                                  clean["sim7_feet"]["slip"][settled("gyro_1e200") :])  # fmt: skip
    np.testing.assert_array_equal(col("filter_reset").astype(bool), batch["filter_reset"])
    np.testing.assert_array_equal(col("filter_imu_rejected").astype(bool),
                                  batch["filter_imu_rejected"])  # fmt: skip
    rejected = np.stack([col(f"filter_rejected_{leg}") for leg in legs], axis=1).astype(bool)
    np.testing.assert_array_equal(rejected, batch["filter_rejected"])
    assert np.isfinite(col("slip_speed_LF")).all()


def _inputs(log):
    return estimate.inputs_from_log(
        log["t"], log["imu_gyro_b"], log["imu_acc_b"], log["gravity_b"], log["foot_pos_b"],
        log["foot_vel_b"], log["contact"], dtype=jnp.float64,
    )  # fmt: skip


@pytest.mark.parametrize("diverged", ["fast", "nan_cov", "inf_bias"])
def test_a_diverged_state_is_reset_from_leg_odometry(logs, diverged):
    """A state given diverged (1e8 m/s, NaN P, inf b_a) resets at the first sample, alike."""
    log = {k: v[:300] for k, v in logs["sim7_feet"].items()}
    params = estimate.FilterParams(sigma_bias=0.002)
    with jax.enable_x64(True):
        u = _inputs(log)
        good = estimate.init_state(params, dtype=jnp.float64)
        state = {
            "fast": good._replace(vel_b=jnp.array([1e8, 0.0, 0.0])),
            "nan_cov": good._replace(cov=good.cov.at[1, 2].set(jnp.nan)),
            "inf_bias": good._replace(bias_acc_b=jnp.array([0.0, jnp.inf, 0.0])),
        }[diverged]
        _, out = jax.jit(estimate.run)(u, params, state)
        _, ref = jax.jit(estimate.run)(u, params, good)
        out, ref = jax.tree.map(np.asarray, (out, ref))
    np.testing.assert_array_equal(np.flatnonzero(out.reset), [0])
    assert not out.imu_rejected.any() and not out.rejected.any()
    contact = log["contact"][0]
    z = np.asarray(estimate.leg_velocities_b(log["foot_pos_b"][0], log["foot_vel_b"][0],
                                             log["imu_gyro_b"][0]))  # fmt: skip
    odometry = z[contact].mean(0)  # the reset's velocity, then its update (dt = 0)
    assert np.abs(out.base_vel_b[0] - odometry).max() < 0.1
    np.testing.assert_allclose(out.base_vel_b[-100:], ref.base_vel_b[-100:], atol=1e-3)
    f = estimate.StreamingFilter(params, state=jax.tree.map(np.asarray, state))
    res = [f.step(*(np.asarray(x[k]) for x in u)) for k in range(len(log["t"]))]
    assert [r.reset for r in res] == out.reset.tolist()
    np.testing.assert_allclose([r.base_vel_b for r in res], out.base_vel_b, rtol=1e-9, atol=1e-12)


def test_no_plausible_odometry_keeps_the_diverged_state_until_there_is():
    """Reset waits for a sample with a stance leg whose z is plausible (and a valid IMU)."""
    params = estimate.FilterParams()
    n = 6
    contact = np.zeros((n, 4), bool)
    contact[3:] = True  # no stance leg before sample 3
    foot_vel = np.zeros((n, 4, 3))
    foot_vel[3, :, 0] = 1e3  # sample 3: every z absurd
    gyro = np.zeros((n, 3))
    gyro[4] = np.nan  # sample 4: IMU rejected
    u = estimate.FilterInputs(np.full(n, 1e-3), gyro, np.tile([0.0, 0.0, 9.81], (n, 1)),
                              np.tile([0.0, 0.0, -1.0], (n, 1)),
                              np.tile([0.3, 0.2, -0.5], (n, 4, 1)), foot_vel, contact)  # fmt: skip
    with jax.enable_x64(True):
        state = estimate.init_state(params, vel_b=[jnp.nan, 0.0, 0.0], dtype=jnp.float64)
        _, out = jax.jit(estimate.run)(u, params, state)
        out = jax.tree.map(np.asarray, out)
    assert out.reset.tolist() == [0, 0, 0, 0, 0, 1]
    assert out.imu_rejected.tolist() == [0, 0, 0, 0, 1, 0]
    assert np.isnan(out.base_vel_b[4]).all() and np.isfinite(out.base_vel_b[5]).all()
    np.testing.assert_allclose(out.base_vel_b[5], 0.0, atol=1e-12)  # feet at rest in B
    f = estimate.StreamingFilter(params, state=jax.tree.map(np.asarray, state))
    res = [f.step(*(np.asarray(x[k]) for x in u)) for k in range(n)]
    assert [r.reset for r in res] == out.reset.tolist()
    assert [r.imu_rejected for r in res] == out.imu_rejected.tolist()
    assert [list(r.rejected) for r in res] == out.rejected.tolist()
