"""The thesis detector's low-pass recovers from corrupt foot samples (issue 30; SPEC §10).

Before: one 1e200 or NaN in a leg's foot velocity or position turned that leg's filtered
ΔV̄ / ΔP into NaN for good (the leg never flagged again). Now a ΔV̄ or ΔP that is not
finite or beyond ``thesis.MAX_SIGNAL`` holds the filter's output (y_k = y_{k−1}), in all
three implementations: JAX batch (``runtime.detect_log``, both low-pass methods), the
Python streaming runtime (``runtime.StreamingDetector``) and the exported C++ (``g++``,
as ``tests/test_export_cpp.py``). On the stored rollout ``sim7_feet`` with the two thesis
configs of ``tests/_export_cpp_data.py`` (20 Hz low-pass, and none), after a single
spike the flags from 1 s after it equal those of the clean log; the three implementations
agree on the corrupted log as well. The C++ gets the spike from a small driver
(``INJECT_CPP``, detect_csv's reader, then the sample edited: the CSV reader refuses NaN),
the style of ``tests/test_filter_recovery.py``.
"""

import math
import subprocess

import _export_cpp_data as cpp_data
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslip import robots
from jaxslip.detect import core, export_cpp, runtime, signals, thesis

CONFIGS = {k: v for k, v in cpp_data.configs().items() if k.startswith("thesis")}
LOG_NAME = "sim7_feet"  # the rollout with the most slips
START = 1000  # the corrupted sample (t = 1 s at 1 kHz)
SETTLE = 1000  # samples after it from which the flags must equal the clean log's
VALUES = {"1e20": 1e20, "1e200": 1e200, "nan": math.nan}
KEYS = {"foot_vel_b": "vel", "foot_pos_b": "pos"}  # -> INJECT_CPP's key

INJECT_CPP = r"""
// inject LOG.csv OUT.csv vel|pos ROW VALUE: the exported detector over the log, with x of
// LF's foot velocity or position set to VALUE at row ROW; writes per sample the 4 flags,
// then filtered dV and dP of the 4 legs.
#define JAXSLIP_DETECT_CSV_NO_MAIN
#include "detect_csv.cpp"

#include <cstdlib>

int main(int argc, char** argv) {
  if (argc != 6) return 2;
  jaxslip_csv::CsvLog log(argv[1]);
  const bool vel = std::string(argv[3]) == "vel";
  const long row = std::atol(argv[4]);
  const double value = std::strtod(argv[5], nullptr);  // also "nan"
  std::FILE* out = std::fopen(argv[2], "w");
  if (out == nullptr) return 2;
  jaxslip::Detector d;
  jaxslip::Sample s;
  for (long k = 0; log.next(s); ++k) {
    if (k == row) (vel ? s.foot_vel_b[0] : s.foot_pos_b[0])[0] = value;
    const unsigned bits = d.step_bits(s);
    std::fprintf(out, "%u,%u,%u,%u", bits & 1u, bits >> 1 & 1u, bits >> 2 & 1u, bits >> 3 & 1u);
    for (int i = 0; i < jaxslip::kNumLegs; ++i) std::fprintf(out, ",%.17g", d.dv_bar()[i]);
    for (int i = 0; i < jaxslip::kNumLegs; ++i) std::fprintf(out, ",%.17g", d.dp()[i]);
    std::fprintf(out, "\n");
  }
  return std::fclose(out) == 0 ? 0 : 2;
}
"""


def corrupt(log, key, value):
    """``log`` with LF's x of ``key`` set to ``value`` at START (a copy)."""
    out = {k: np.array(v) for k, v in log.items()}
    out[key][START, 0, 0] = value
    return out


def stream(log, config):
    """``runtime.StreamingDetector``'s flags and its stepper's (ΔV̄, ΔP), sample by sample."""
    det = runtime.StreamingDetector(config)
    keys = core.input_keys(config.det, log)
    flags, sig = [], []
    for i in range(len(log["t"])):
        flags.append(det.step({k: log[k][i] for k in keys}))
        sig.append(det.stepper.dv_bar + det.stepper.dp)
    return np.array(flags), np.array(sig)


@pytest.fixture(scope="module")
def log():
    return cpp_data.sim_logs()[LOG_NAME]


@pytest.fixture(scope="module")
def clean(log):
    return {name: runtime.detect_log(log, config) for name, config in CONFIGS.items()}


@pytest.fixture(scope="module")
def cpp(tmp_path_factory, log):
    """({config name: inject driver}, CSV of the log) of the exported thesis configs."""
    if cpp_data.compiler() is None:
        pytest.skip("no C++ compiler (g++ or c++) on PATH")
    root = tmp_path_factory.mktemp("thesis_recovery_cpp")
    procs, exes = [], {}
    for name, config in CONFIGS.items():
        (root / name).mkdir()
        export_cpp.export(config, root / name, robots.load("hyq").chain)
        (root / name / "inject.cpp").write_text(INJECT_CPP)
        exes[name] = root / name / "inject"
        cmd = [cpp_data.compiler(), *cpp_data.CXXFLAGS, f"-I{root / name}",
               str(root / name / "inject.cpp"), "-o", str(exes[name])]  # fmt: skip
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True))  # fmt: skip
    csv = cpp_data.write_csv(root / "log.csv", log)
    for proc in procs:
        out = proc.communicate()[0]
        assert proc.returncode == 0, out
    return exes, csv


def test_export_writes_the_bound(tmp_path):
    export_cpp.export(CONFIGS["thesis_untuned"], tmp_path, robots.load("hyq").chain)
    header = (tmp_path / export_cpp.HEADER).read_text()
    assert f"/* max_signal */ {thesis.MAX_SIGNAL!r}" in header


@pytest.mark.parametrize("value", tuple(VALUES))
@pytest.mark.parametrize("key", tuple(KEYS))
@pytest.mark.parametrize("config_name", tuple(CONFIGS))
def test_flags_recover_in_jax_python_and_cpp(log, clean, cpp, tmp_path, config_name, key, value):
    config = CONFIGS[config_name]
    ref = clean[config_name]
    bad = corrupt(log, key, VALUES[value])
    after = START + 1 + SETTLE
    batch = runtime.detect_log(bad, config)
    held = "dv_bar" if key == "foot_vel_b" else "dp"  # the signal the spike reaches
    for name in ("dv_bar", "dp"):
        assert np.isfinite(batch[name]).all(), name
        if name == held:  # the spike's sample holds LF's previous output
            assert batch[name][START, 0] == batch[name][START - 1, 0]
            np.testing.assert_array_equal(batch[name][:START], ref[name][:START])
            np.testing.assert_array_equal(batch[name][:, 1:], ref[name][:, 1:])  # other legs
        else:  # untouched
            np.testing.assert_array_equal(batch[name], ref[name])
    np.testing.assert_array_equal(batch["slip"][after:], ref["slip"][after:], err_msg="JAX")
    assert batch["slip"][after:, 0].any()  # LF flags again: more than zeros compared
    flags, sig = stream(bad, config)
    np.testing.assert_array_equal(flags, batch["slip"], err_msg="StreamingDetector vs JAX")
    exes, csv = cpp
    out = tmp_path / "inject.csv"
    argv = [exes[config_name], csv, out, KEYS[key], START, repr(VALUES[value])]
    res = subprocess.run([str(a) for a in argv], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    tab = np.loadtxt(out, delimiter=",", ndmin=2)
    np.testing.assert_array_equal(tab[:, :4].astype(bool), flags, err_msg="C++ vs Python")
    np.testing.assert_allclose(tab[:, 4:], sig, rtol=1e-12, atol=1e-15, err_msg="C++ signals")


@pytest.mark.parametrize("method", signals.LOWPASS_METHODS[1:])
@pytest.mark.parametrize("cutoff", [20.0, math.inf])
def test_lowpass_holds_invalid_samples_in_both_methods(rng, method, cutoff):
    """Non-finite or beyond-bound samples hold, in chunks too; the rest unchanged to the bit."""
    x = rng.normal(size=(300, 4, 2))
    bad = x.copy()
    bad[0, 0, 0] = math.nan  # the first sample: the output starts from 0
    bad[50, 1, 0], bad[51, 1, 0], bad[120, 2, 1], bad[200, 3, 1] = 1e200, math.inf, 2e6, -1e7
    t = np.arange(300) * 1e-3
    bound = np.array([1e6, 1e6])
    with jax.enable_x64(True):
        run = jax.jit(signals.lowpass_resume, static_argnames="method")
        ref, _ = run(x, t, cutoff, None, method=method, max_abs=bound)
        y, _ = run(bad, t, cutoff, None, method=method, max_abs=bound)
        y1, c = run(bad[:100], t[:100], cutoff, None, method=method, max_abs=bound)
        y2, _ = run(bad[100:], t[100:], cutoff, c, method=method, max_abs=bound)
        y, ref, chunked = np.asarray(y), np.asarray(ref), np.concatenate([y1, y2])
        np.testing.assert_array_equal(np.asarray(signals.lowpass(x, t, cutoff, method=method)),
                                      ref)  # fmt: skip
    assert y[0, 0, 0] == 0.0
    for k, i, j in ((50, 1, 0), (51, 1, 0), (120, 2, 1), (200, 3, 1)):
        if method == "scan":  # exactly; the associative tree rounds y_k and y_{k-1} apart
            assert y[k, i, j] == y[k - 1, i, j]
        np.testing.assert_allclose(y[k, i, j], y[k - 1, i, j], rtol=1e-13)
    np.testing.assert_allclose(chunked, y, rtol=1e-12, atol=1e-15)
    if math.isinf(cutoff):  # no filter: the last valid sample
        assert y[51, 1, 0] == bad[49, 1, 0]
        np.testing.assert_array_equal(y[1:50], bad[1:50])
    # the other channels are untouched, to the bit
    np.testing.assert_array_equal(y[:, 0, 1], ref[:, 0, 1])


def test_lowpass_gradients_finite_through_a_held_sample(rng):
    """A NaN sample held by the filter gets gradient 0; the cut-off's gradient stays finite."""
    x = rng.normal(size=(200, 2))
    x[80, 0] = math.nan
    t = np.arange(200) * 1e-3
    with jax.enable_x64(True):
        g_x, g_fc = jax.grad(lambda x, fc: jnp.sum(signals.lowpass(x, t, fc)), (0, 1))(
            jnp.asarray(x), 20.0
        )
        g_x, g_fc = np.asarray(g_x), float(g_fc)
    assert np.isfinite(g_x).all() and g_x[80, 0] == 0.0 and np.isfinite(g_fc)
