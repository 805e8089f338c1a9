"""Freezes every detector's outputs of the pre-redesign code (issue 11), for test_frozen.py.

Run ONCE at git revision 3a20be7 (before the detector protocol), from the repo root:

    python tests/frozen/make_frozen.py

It writes

* ``tests/frozen/sim_dataset/``: a small dataset simulated by that revision (``random``,
  seed 0, 4 s; the rollouts with the most slip of each gait), with only the arrays the
  detectors, tuner and evaluation read, compressed;
* ``tests/frozen/reference.npz``: the outputs of the old code on that dataset, on the
  synthetic foot-level logs of ``tests/_detect_data.py`` and on a synthetic dataset of
  ``tests/_tune_data.py``: runtime batch flags and signals (config and percentile ε_v),
  streaming flags, evaluate's float64 batch flags, the Focchi rules' flags, the tuner's
  float32 hard flags, soft loss and calibrated ε_v, and sweep metrics.

The new code must reproduce them (``tests/test_frozen.py``); this script keeps the old API
calls on record and is not meant to run on later revisions.
"""

import json
import pathlib
import shutil
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from _detect_data import synthetic_log  # noqa: E402
from _tune_data import write_dataset  # noqa: E402

KEEP = (
    "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b", "q", "qd", "tau",
    "gravity_b", "imu_gyro_b", "imu_acc_b", "base_quat_w", "base_vel_w", "contact_true",
    "slip_label", "stance_planned", "foot_mu", "valid", "rollout_index", "t",
)  # fmt: skip

CONFIGS = {
    "c1": {"schema_version": 1, "margin_m": 0.3, "eps_v": [0.5, 0.6, 0.7, 0.8],
           "eps_v_percentile": 99.0, "eps_p": 0.03, "lowpass_cutoff_hz": 20.0,
           "contact_f_min": 50.0, "provenance": {}},
    "c3": {"schema_version": 1, "margin_m": 0.1, "eps_v": [0.3, 0.3, 0.4, 0.4],
           "eps_v_percentile": 90.0, "eps_p": 0.0, "lowpass_cutoff_hz": None,
           "contact_f_min": 50.0, "provenance": {}},
}  # fmt: skip
STRIDE = 37  # stored signals: every STRIDE-th sample
GPU_TUNED = HERE.parent.parent / "experiments" / "results" / "gpu_sweep" / "tuned.json"


def simulate_dataset(out: pathlib.Path) -> None:
    from jaxslip import data
    from jaxslip.model import simulate

    with tempfile.TemporaryDirectory() as tmp:
        simulate.generate_dataset(tmp, "random", 8, 4.0, 0, batch=8, chunk_steps=1000)
        d = data.load_rollouts(tmp)
        manifest = data.load_manifest(tmp)
    legs = d["stance_planned"].mean(axis=(1, 2)) * 4
    slips = d["slip_label"].sum(axis=(1, 2))
    keep = []
    for trot in (False, True):
        idx = np.flatnonzero(d["valid"] & ((legs < 3) == trot))
        keep += list(idx[np.argsort(-slips[idx])][:2])
    keep = np.sort(np.asarray(keep))
    print("kept rollouts", keep, "slip samples", slips[keep], "stance legs", legs[keep])
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    arrays = {k: (d[k] if k == "t" else d[k][keep]) for k in KEEP}
    np.savez_compressed(out / data.chunk_name(0), **arrays)
    manifest.update(
        rollouts=int(len(keep)),
        chunks=[
            {
                "index": 0,
                "file": data.chunk_name(0),
                "rollouts": int(len(keep)),
                "first_rollout": int(arrays["rollout_index"][0]),
                "valid": int(arrays["valid"].sum()),
            }
        ],  # fmt: skip
        counts={"rollouts": int(len(keep)), "valid": int(arrays["valid"].sum()), "invalid": 0},
        note="tests/frozen/make_frozen.py at 3a20be7: rollouts of a random seed-0 4 s dataset",
    )
    (out / data.MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")


def synthetic_logs() -> dict:
    return {
        "crawl": synthetic_log(np.random.default_rng(11), n=1500, slip=(300, 700)),
        "trot_nonuniform": synthetic_log(
            np.random.default_rng(12), n=1500, gait="trot", slip=(500, 800), uniform=False
        ),
        "long": synthetic_log(np.random.default_rng(13), n=9000, uniform=False, slip=(2000, 5000)),
    }


def runtime_outputs(ref: dict, name: str, log: dict, configs: dict) -> None:
    from jaxslip.detect import runtime

    for cname, cfg in configs.items():
        for mode in ("config", "percentile"):
            out = runtime.detect_log(log, cfg, mode)
            for k in ("slip", "dv_bar", "dp", "eps_v"):
                ref[f"log/{name}/{cname}/{mode}/{k}"] = out[k]
        det = runtime.StreamingDetector(cfg)
        stream = np.zeros((log["t"].shape[0], 4), bool)
        for k in range(log["t"].shape[0]):
            keys = ("t", "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b", "contact")
            stream[k] = det.step({key: log[key][k] for key in keys})
        ref[f"log/{name}/{cname}/stream/slip"] = stream


def dataset_outputs(ref: dict, name: str, directory, configs: dict, contact: str) -> None:
    import jax.numpy as jnp

    from jaxslip.tune import dataset, evaluate, sweep, tuner
    from jaxslip.tune import loss as loss_mod
    from jaxslip.tune import params as params_mod

    loaded = dataset.load(directory, contact, 50.0, extra_keys=(
        "imu_gyro_b", "imu_acc_b", "base_quat_w", "base_vel_w"))  # fmt: skip
    batch = loaded.batch
    ref[f"ds/{name}/contact"] = np.asarray(batch.contact)
    for cname, cfg in configs.items():
        for mode in ("config", "percentile"):
            ref[f"ds/{name}/{cname}/{mode}/slip"] = evaluate.config_flags(cfg, batch, mode)
        m = evaluate.evaluate_config(cfg, batch)
        ref[f"ds/{name}/{cname}/metrics"] = np.array(
            [np.nan if m[k] is None else m[k] for k in evaluate.METRIC_KEYS], np.float64
        )
    for eps in (0.4, 0.04):
        ref[f"ds/{name}/one_leg/{eps:g}/slip"] = evaluate.baseline_flags({}, batch, "one_leg", eps)
    ref[f"ds/{name}/multi_leg/1/slip"] = evaluate.baseline_flags(
        loaded.extra, batch, "multi_leg", 1.0
    )
    tun = params_mod.make_tunable(0.25, 90.0, 0.004, 25.0)
    eps_v = tuner.calibrate(tun, batch)
    ref[f"ds/{name}/tuner/eps_v"] = np.asarray(eps_v)
    ref[f"ds/{name}/tuner/eps_v64"] = tuner.calibrate_float64(tun, batch)
    ref[f"ds/{name}/tuner/hard"] = np.asarray(loss_mod.hard_flags(batch, tun, eps_v))
    scales = tuner.signal_scales(tun, batch)
    ref[f"ds/{name}/tuner/scales"] = np.asarray(scales)
    for kind in loss_mod.LOSSES:
        value, _ = loss_mod.loss(tun, batch, jnp.float32(0.05), scales, kind)
        ref[f"ds/{name}/tuner/loss_{kind}"] = np.asarray(value)
    points = sweep.parameter_grid(
        margin_m=(0.1, 0.3), eps_v_percentile=(80.0, 95.0), eps_p=(0.0, 0.01),
        lowpass_cutoff_hz=(20.0,),
    )  # fmt: skip
    ref[f"ds/{name}/sweep/points"] = points
    for mode in ("calibrated", "percentile"):
        m = sweep.grid_metrics(points, batch, eps_v_mode=mode)
        ref[f"ds/{name}/sweep/{mode}/f1"] = np.asarray(m.f1)[:, 0]
        ref[f"ds/{name}/sweep/{mode}/tp"] = np.asarray(m.tp)[:, 0]
        ref[f"ds/{name}/sweep/{mode}/fp"] = np.asarray(m.fp)[:, 0]


def dataset_logs(directory) -> dict:
    from jaxslip import data, robots
    from jaxslip.model import contact as contact_mod

    d = data.load_rollouts(directory)
    logs = {}
    for i, r in enumerate(d["rollout_index"]):
        log = {k: d[k][i].astype(np.float64) for k in (
            "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")}  # fmt: skip
        log["t"] = d["t"]
        _, est = contact_mod.estimate_contact(  # HyQ: the only robot at 3a20be7
            robots.load("hyq"), d["q"][i], d["qd"][i], d["tau"][i], d["gravity_b"][i], 50.0
        )
        log["contact"] = np.asarray(est)
        logs[f"sim{int(r)}"] = log
    return logs


def main() -> None:
    from jaxslip.detect import runtime

    configs = {k: runtime.validate_config(v, k) for k, v in CONFIGS.items()}
    configs["gpu"] = runtime.load_config(GPU_TUNED)
    sim_dir = HERE / "sim_dataset"
    if not (sim_dir / "manifest.json").exists():
        simulate_dataset(sim_dir)
    ref: dict = {}
    logs = synthetic_logs() | dataset_logs(sim_dir)
    for name, log in logs.items():
        runtime_outputs(ref, name, log, configs)
    dataset_outputs(ref, "sim", sim_dir, configs, "estimated")
    with tempfile.TemporaryDirectory() as tmp:
        write_dataset(tmp, seed=3, rollouts=6, samples=1500)
        dataset_outputs(ref, "synthetic", tmp, configs, "true")
    # signals of the config mode only (the percentile mode has the same), at every
    # STRIDE-th sample: enough to pin the formulas, 50x smaller
    ref = {k: v[::STRIDE] if k.endswith(("/dv_bar", "/dp")) else v for k, v in ref.items()
           if not (k.endswith(("/dv_bar", "/dp")) and "/percentile/" in k)}  # fmt: skip
    np.savez_compressed(HERE / "reference.npz", **ref)
    print(f"wrote {len(ref)} arrays to {HERE / 'reference.npz'}")


if __name__ == "__main__":
    main()
