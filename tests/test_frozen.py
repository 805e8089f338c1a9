"""Every detector's outputs equal those of the code before the detector protocol (issue 11).

``tests/frozen/reference.npz`` holds the outputs of revision 3a20be7 (written by
``tests/frozen/make_frozen.py`` run at that revision) on the synthetic logs, on a
small dataset that revision simulated (``tests/frozen/sim_dataset``: inputs
stored, so later simulator changes do not move them) and on a synthetic dataset.
The new code computes the same things through the protocol: runtime batch and
streaming flags, evaluation flags in float64, Focchi rules, tuner calibration,
hard flags, soft losses, sweep counts. Hard flags must be identical; signals and
thresholds equal to float64 (float32 for the tuner) rounding. Event-level metrics are
compared under the old event rule (no early detections) and, for the ones SPEC §9's
early-detection rule moves, against ``tests/frozen/early_rule.json``.
"""

import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
from frozen.make_frozen import CONFIGS, GPU_TUNED, STRIDE, dataset_logs, synthetic_logs

from jaxslip import data
from jaxslip.detect import core, focchi, metrics, runtime, thesis
from jaxslip.tune import dataset, evaluate, sweep, tuner
from jaxslip.tune import loss as loss_mod

HERE = pathlib.Path(__file__).resolve().parent / "frozen"
SIM = HERE / "sim_dataset"
# the event-level metrics SPEC §9's early-detection rule changes (its "note" says why)
EARLY_RULE = {
    k: np.array(v, float)
    for k, v in json.loads((HERE / "early_rule.json").read_text()).items()
    if k.startswith("ds/")
}

# event metrics: counts are exact; the stance minutes and latencies are float32 sums (JAX),
# whose order is the compiler's (the tests compile at another LLVM level: conftest.py)
METRICS_RTOL = 1e-6


ALL_SAMPLES = {
    k: np.array(v, float)
    for k, v in json.loads((HERE / "all_samples_rule.json").read_text()).items()
    if k.startswith("ds/")
}


def _old_false_alarms(m, batch, dt) -> float:
    """The metric before 2026-12-23 from a stance-only (``valid=stance``) ``Metrics``."""
    import jax

    events = jax.vmap(jax.vmap(metrics.slip_events, in_axes=(1, None)), in_axes=(0, None))(
        jnp.asarray(batch.label), dt)  # (N, 4, T)  # fmt: skip
    stance = np.asarray(batch.stance)
    outside_min = np.sum(stance & ~np.swapaxes(np.asarray(events), 1, 2)) * dt / 60.0
    rises = float(m.false_alarms_stance_per_min) * np.sum(stance) * dt / 60.0
    return (rises + float(m.short_slip_detections)) / outside_min


@pytest.fixture(scope="module")
def ref():
    with np.load(HERE / "reference.npz") as npz:
        return {k: npz[k] for k in npz.files}


@pytest.fixture(scope="module")
def configs():
    out = {k: runtime.validate_config(v, k) for k, v in CONFIGS.items()}
    out["gpu"] = runtime.load_config(GPU_TUNED)  # a schema-1 config tuned before the change
    return out


@pytest.fixture(scope="module")
def logs():
    return synthetic_logs() | dataset_logs(SIM)


def test_schema1_config_loads_as_thesis_and_round_trips(configs, tmp_path):
    cfg = configs["gpu"]
    raw = json.loads(GPU_TUNED.read_text())
    assert raw["schema_version"] == 1 and cfg.detector == "thesis"
    np.testing.assert_array_equal(cfg.params.eps_v, raw["eps_v"])
    assert float(cfg.params.margin_m) == raw["margin_m"]
    runtime.save_config(cfg, tmp_path / "v2.json")
    again = runtime.load_config(tmp_path / "v2.json")
    assert json.loads((tmp_path / "v2.json").read_text())["schema_version"] == 2
    for a, b in zip(again.params, cfg.params, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("cname", ["c1", "c3", "gpu"])
def test_runtime_batch_and_streaming_equal_frozen(ref, configs, logs, cname, tmp_path):
    cfg = configs[cname]
    if cname == "gpu":  # the re-saved schema-2 file gives the same flags
        runtime.save_config(cfg, tmp_path / "gpu.json")
        cfg = runtime.load_config(tmp_path / "gpu.json")
    for name, log in logs.items():
        for mode, calibration in (("config", "config"), ("percentile", "log")):
            out = runtime.detect_log(log, cfg, calibration)
            key = f"log/{name}/{cname}/{mode}"
            np.testing.assert_array_equal(out["slip"], ref[f"{key}/slip"], err_msg=key)
            np.testing.assert_allclose(out["eps_v"], ref[f"{key}/eps_v"], rtol=1e-12)
            if mode == "config":  # signals stored at every STRIDE-th sample
                for k in ("dv_bar", "dp"):
                    np.testing.assert_allclose(
                        out[k][::STRIDE], ref[f"{key}/{k}"], rtol=1e-12, atol=1e-15
                    )
        det = runtime.StreamingDetector(cfg)
        keys = ("t", "contact", *cfg.det.inputs)
        stream = np.array([det.step({k: log[k][i] for k in keys}) for i in range(len(log["t"]))])
        np.testing.assert_array_equal(stream, ref[f"log/{name}/{cname}/stream/slip"])


def _compact(directory, out):
    """A copy of a dataset as the compact record stores it (issue 31): without the feet in B
    (derived from q and qd on reading, ``data.DERIVED``), ``data.STORED_HALF`` as float16."""
    out.mkdir()
    half = lambda k, v: v.astype(np.float16) if k in data.STORED_HALF else v  # noqa: E731
    for src in directory.glob("chunk_*.npz"):
        with np.load(src) as npz:
            np.savez(out / src.name, **{k: half(k, npz[k]) for k in npz.files
                                        if k not in data.DERIVED})  # fmt: skip
    (out / "manifest.json").write_bytes((directory / "manifest.json").read_bytes())
    return out


@pytest.mark.parametrize("name,contact", [("sim", "estimated"), ("sim_compact", "estimated"),
                                          ("synthetic", "true")])  # fmt: skip
def test_dataset_paths_equal_frozen(ref, configs, name, contact, tmp_path):
    # float64 sums of float32 inputs: equal to float64 rounding; the compact record's derived
    # feet differ from the recorded ones in the last float32 bits (flags and metrics equal)
    rtol64, rtol32 = (1e-6, 1e-6) if name == "sim_compact" else (1e-12, 1e-6)
    if name == "sim":
        directory = SIM
    elif name == "sim_compact":  # the compact record gives the same flags (issue 31)
        directory = _compact(SIM, tmp_path / "compact")
        name = "sim"
    else:
        from _tune_data import write_dataset

        directory = tmp_path / "synthetic"
        write_dataset(directory, seed=3, rollouts=6, samples=1500)
    inputs = tuple(dict.fromkeys(thesis.DETECTOR.inputs + focchi.MULTI_LEG.inputs))
    loaded = dataset.load(directory, inputs, contact, 50.0, extra_keys=("base_vel_w",))
    batch = loaded.batch
    r = lambda key: ref[f"ds/{name}/{key}"]  # noqa: E731
    np.testing.assert_array_equal(batch.log["contact"], r("contact"))

    # evaluation, float64, as the runtime runs it
    values = lambda m: np.array([np.nan if m[k] is None else m[k]  # noqa: E731
                                 for k in evaluate.METRIC_KEYS])  # fmt: skip
    dt = float(batch.t[1] - batch.t[0])
    flags_config = {}
    for cname, cfg in configs.items():
        for mode, calibration in (("config", "config"), ("percentile", "log")):
            flags = evaluate.detector_flags(cfg.det, cfg.params, batch, calibration)
            np.testing.assert_array_equal(flags, r(f"{cname}/{mode}/slip"), err_msg=cname + mode)
            if mode == "config":
                flags_config[cname] = flags
        # metrics: the old event rule (no early detections) over true-stance samples only (the
        # metric before 2026-12-23) gives the frozen numbers; SPEC §9's early-detection rule
        # moves c3's event-level ones (early_rule.json says which and why)
        old_rule = metrics.detection_metrics(
            flags_config[cname],
            batch.label,
            batch.stance,
            dt,
            metrics.MERGE_GAP_S,
            metrics.MIN_DURATION_S,
            0.0,
            valid=batch.stance,
        )[1]
        got = values(evaluate.metrics_dict(old_rule))
        frozen = r(f"{cname}/metrics")
        np.testing.assert_allclose(got[:6], frozen[:6], rtol=METRICS_RTOL, equal_nan=True)
        # the old false alarms: stance rises outside events (short-slip ones included) per
        # stance-minute outside events; the new split counts the same rises
        np.testing.assert_allclose(_old_false_alarms(old_rule, batch, dt), frozen[6],
                                   rtol=METRICS_RTOL)  # fmt: skip
        # SPEC §9 since 2026-12-23, every sample (all_samples_rule.json: a snapshot of this
        # code, its note says how it was made; tied to the old numbers by the two checks above)
        key = f"ds/{name}/{cname}/metrics"
        got = values(evaluate.evaluate_config(cfg, batch))
        np.testing.assert_allclose(got, ALL_SAMPLES[key], rtol=METRICS_RTOL, equal_nan=True,
                                   err_msg=key)  # fmt: skip

    # Focchi's rules through the protocol
    one = focchi.ONE_LEG
    for eps in (0.4, 0.04):
        flags = evaluate.detector_flags(one, core.make_params(one, eps=eps), batch)
        np.testing.assert_array_equal(flags, r(f"one_leg/{eps:g}/slip"))
    if name == "sim":  # its integrator starts at rest, as the simulated rollouts do
        assert np.all(loaded.extra["base_vel_w"][:, 0] == 0.0)
        multi = focchi.MULTI_LEG
        flags = evaluate.detector_flags(multi, core.make_params(multi, eps=1.0), batch)
        np.testing.assert_array_equal(flags, r("multi_leg/1/slip"))

    # the tuner's pieces (float32)
    det = thesis.DETECTOR
    params = core.make_params(det, margin_m=0.25, eps_v_percentile=90.0, eps_p=0.004,
                              lowpass_cutoff_hz=25.0)  # fmt: skip
    tb = tuner._to_jax(batch)
    cal = tuner.calibrate(det, params, tb)
    np.testing.assert_allclose(cal.eps_v, r("tuner/eps_v"), rtol=rtol32)
    np.testing.assert_allclose(tuner.calibrate_float64(det, params, batch).eps_v,
                               r("tuner/eps_v64"), rtol=rtol64)  # fmt: skip
    np.testing.assert_array_equal(loss_mod.hard_flags(det, tb, cal), r("tuner/hard"))
    scale = tuner.signal_scales(det, params, tb)
    np.testing.assert_allclose(scale, r("tuner/scales"), rtol=2 * rtol32)
    u = core.to_unconstrained(det, params)
    stance_only = tb._replace(valid=tb.stance)  # the loss before 2026-12-23: true stance only
    for kind in loss_mod.LOSSES:
        value, _ = loss_mod.loss(det, u, params, stance_only, jnp.float32(0.05), scale, kind)
        np.testing.assert_allclose(value, r(f"tuner/loss_{kind}"), rtol=2e-4)
        every, _ = loss_mod.loss(det, u, params, tb, jnp.float32(0.05), scale, kind)
        assert np.isfinite(every)
        if contact == "estimated":  # SPEC §9: flags in true swing count now
            assert every != value

    # sweep counts
    g = sweep.parameter_grid(det, None, margin_m=(0.1, 0.3), eps_v_percentile=(80.0, 95.0),
                             eps_p=(0.0, 0.01), lowpass_cutoff_hz=(20.0,))  # fmt: skip
    np.testing.assert_array_equal(g.points, r("sweep/points"))
    for mode in ("calibrated", "percentile"):  # counted over true stance, as before 2026-12-23
        m = sweep.grid_metrics(g, g.points, batch._replace(valid=batch.stance), eps_v_mode=mode)
        np.testing.assert_array_equal(np.asarray(m.tp)[:, 0], r(f"sweep/{mode}/tp"))
        np.testing.assert_array_equal(np.asarray(m.fp)[:, 0], r(f"sweep/{mode}/fp"))
        np.testing.assert_allclose(np.asarray(m.f1)[:, 0], r(f"sweep/{mode}/f1"), rtol=1e-6)
