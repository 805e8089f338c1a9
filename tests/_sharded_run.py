"""Runs simulation, tuning and sweeps on two CPU devices; tests/test_sharding.py compares.

Run as ``python tests/_sharded_run.py OUT`` with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (XLA reads it before JAX
starts, so it needs its own process). Writes ``OUT/sim/`` (a dataset simulated
on 2 devices), ``OUT/sim_batch.npz`` (``simulate_batch`` of 3 rollouts padded
to 4), ``OUT/results.npz`` (tuner and sweep quantities unsharded and sharded,
as ``NAME.one`` and ``NAME.two``, both computed here) and ``OUT/info.json``
(device records of the manifest, ``jaxslip tune`` and ``jaxslip sweep``, and
the sweep's results). One MJX compile (2 devices × 2 rollouts).
"""

import json
import os
import pathlib
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from _tune_data import write_dataset  # noqa: E402

from jaxslip import cli, compile_cache, files, generate, robots, sharding  # noqa: E402
from jaxslip.detect import core, runtime, thesis  # noqa: E402
from jaxslip.model import scenarios, simulate  # noqa: E402
from jaxslip.tune import dataset, loss, sweep, tuner  # noqa: E402

compile_cache.enable()  # the test run's cache (conftest.py passes JAXSLIP_CACHE_DIR on)
SIM = dict(scenario="random", rollouts=3, seconds=0.06, seed=11, batch=2, chunk_steps=60)
DET = thesis.DETECTOR
START = core.make_params(DET, margin_m=0.3, eps_v_percentile=90.0, eps_p=0.004)
GRID = {"margin_m": (0.2, 0.5), "eps_v_percentile": (90.0, 95.0), "eps_p": (0.0, 0.004),
        "lowpass_cutoff_hz": (20.0,)}  # fmt: skip


def simulate_two(out: pathlib.Path) -> dict:
    """The dataset on 2 devices (2 chunks at once), and ``simulate_batch`` padding 3 to 4."""
    manifest = generate.generate_dataset(out / "sim", **SIM, devices=2)
    # rollouts 0, 1, 2 with the dataset's params (computed chunk by chunk), padded
    # to 4 inside simulate_batch: device 1 runs rollout 2 and a copy of rollout 0
    hyq = robots.load("hyq")
    kw = (hyq, SIM["scenario"], SIM["seed"])
    p01 = scenarios.rollout_params(*kw, np.array([0, 1]), SIM["seconds"])
    p2 = scenarios.rollout_params(*kw, np.array([2, 2]), SIM["seconds"])
    prm = jax.tree.map(lambda a, b: jnp.concatenate([a, b[:1]]), p01, p2)
    keys = scenarios.sim_keys(SIM["seed"], np.array([0, 1, 2]))
    n_steps = int(round(SIM["seconds"] * 1000))
    rec = simulate.simulate_batch(
        hyq, simulate.make_model(hyq), prm, keys, n_steps, SIM["chunk_steps"], devices=2,
        fields=generate.record_fields("default"),  # what the dataset holds
    )  # fmt: skip
    np.savez(out / "sim_batch.npz", **rec)
    return manifest["device"]


def tuner_checks(res: dict, train: dataset.Batch, val: dataset.Batch, mesh) -> None:
    """Loss and gradient on a minibatch split 2 + 1, and a short tune: unsharded vs sharded."""
    tb = tuner._to_jax(train)
    scales = tuner.signal_scales(DET, START, tb)
    u = core.to_unconstrained(DET, START)
    index = jnp.arange(3)  # 3 rollouts over 2 devices: an uneven split

    for name, batch, m in (("one", tb, None), ("two", sharding.replicate(tb, mesh), mesh)):

        @jax.jit
        def objective(u, batch=batch, m=m):
            sub = tuner.split(tuner.take_jax(batch, index), m)
            return loss.loss(DET, u, START, sub, jnp.float32(0.1), scales)

        (value, params), grad = jax.value_and_grad(objective, has_aux=True)(u)
        res[f"loss.{name}"] = np.asarray(value)
        res[f"loss_eps_v.{name}"] = np.asarray(params.eps_v)
        res[f"grad.{name}"] = np.array([np.asarray(grad[k]) for k in core.tunable_names(DET)])
    cfg = tuner.TunerConfig(steps=4, eval_every=2, patience=3, batch_rollouts=3, seed=1)
    for name, devices in (("one", 1), ("two", 2)):
        r = tuner.tune(DET, train, val, START, cfg, devices=devices)
        res[f"tune_tunable.{name}"] = np.array(
            [float(getattr(r.params, k)) for k in core.tunable_names(DET)]
        )
        res[f"tune_eps_v.{name}"] = np.asarray(r.params.eps_v)
        res[f"tune_loss.{name}"] = np.asarray(r.history["loss"])
        res[f"tune_val_f1.{name}"] = np.asarray(r.history["val_f1"])
        res[f"tune_best_step.{name}"] = np.asarray(r.best_step)


def sweep_checks(res: dict, loaded: dataset.Loaded, train, val, mesh) -> None:
    """grid_metrics in every ε_v mode, with bins, and with separate calibration rollouts."""
    grid = sweep.parameter_grid(DET, None, **GRID)
    fixed = grid._replace(base=grid.base._replace(eps_v=jnp.array([0.5, 0.6, 0.7, 0.8])))
    bins = sweep.factor_bins(loaded.factors, ("gait",))
    masks = np.stack([m for _, _, m in bins])
    cases = {
        "calibrated": (grid, dict(evaluate=loaded.batch, bin_masks=masks)),
        "percentile": (grid, dict(evaluate=loaded.batch, bin_masks=masks,
                                  eps_v_mode="percentile")),
        "config": (fixed, dict(evaluate=loaded.batch, eps_v_mode="config")),
        "calib": (grid, dict(evaluate=val, calib=train)),
    }  # fmt: skip
    for case, (g, kw) in cases.items():
        for name, m in (("one", None), ("two", mesh)):
            out = sweep.grid_metrics(g, g.points, **kw, mesh=m)
            for field, value in out._asdict().items():
                res[f"sweep_{case}_{field}.{name}"] = np.asarray(value)


def cli_runs(out: pathlib.Path, data_dir: pathlib.Path) -> dict:
    """``jaxslip tune`` and ``jaxslip sweep --devices 2`` (the sweep: the "calibrated" case)."""
    tuned = out / "tuned.json"
    args = ["tune", "--data", str(data_dir), "--out", str(tuned), "--allow-zero-f1",
            "--contact", "true", "--steps", "2", "--eval-every", "2", "--batch-rollouts", "3",
            "--devices", "2"]  # fmt: skip
    assert cli.main(args) == 0
    sw = out / "sweep"
    args = ["sweep", "--data", str(data_dir), "--out", str(sw), "--contact", "true",
            "--margin", "0.2,0.5", "--percentile", "90,95", "--eps-p", "0,0.004",
            "--cutoff", "20", "--factors", "gait", "--block", "8", "--devices", "2"]  # fmt: skip
    assert cli.main(args) == 0
    return {
        "tune": runtime.load_config(tuned).provenance["device"],
        "sweep": json.loads((sw / "provenance.json").read_text()),
        "sweep_results": {k: v.tolist() for k, v in sweep.read_results(sw / "results.csv").items()},
    }


def main(out: pathlib.Path) -> None:
    """Runs everything and writes the results."""
    start = time.perf_counter()

    def done(what):
        print(f"[{time.perf_counter() - start:6.1f} s] {what}", flush=True)

    assert len(jax.local_devices()) == 2, jax.local_devices()
    out.mkdir(parents=True, exist_ok=True)
    info = {"sim_device": simulate_two(out)}
    done("simulate")
    mesh = sharding.rollout_mesh(2)
    data_dir = out / "synth"
    write_dataset(data_dir, seed=3, rollouts=7, samples=600)
    loaded = dataset.load(data_dir, DET.inputs, "true")
    # the split jaxslip tune makes (val_fraction 0.25): its programs are reused
    tr, va = dataset.split_rollouts(7, 0.25, 0)
    train, val = dataset.take(loaded.batch, tr), dataset.take(loaded.batch, va)
    res = {}
    tuner_checks(res, train, val, mesh)
    done("tuner")
    sweep_checks(res, loaded, train, val, mesh)
    done("sweep")
    info |= cli_runs(out, data_dir)
    done("cli")
    np.savez(out / "results.npz", **res)
    files.write_json(out / "info.json", info)


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]))
