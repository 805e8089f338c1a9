"""The tuner's load stage: ``dataset.from_arrays`` on an in-memory dataset, against a baseline tree.

``jaxslip tune --simulate`` hands the simulated arrays to ``dataset.from_arrays``
(valid-rollout selection, finite checks, contact from torques on the device,
the scenario factors): issue 24's "load" stage. This times it on synthetic
arrays of the default record (``generate.RECORD_DEFAULT`` and the labels:
428 bytes per rollout and step) with ``--invalid`` rollouts marked invalid, for
the estimator's inputs (``contact_force_ratio`` included), in fresh processes,
alternately with the library at ``--against`` (a checkout, e.g. ``git worktree
add /tmp/base HEAD~1``): paired medians and their ratio, both measured in the
same run. Usage::

    python benchmarks/bench_load.py --rollouts 256 --steps 10000 --repeats 3 \\
        --against /tmp/base --out load.json
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

SHAPES = {
    "base_quat_w": (4,), "base_vel_w": (3,), "contact_true": (4,), "foot_mu": (4,),
    "foot_pos_b": (4, 3), "foot_pos_des_b": (4, 3), "foot_vel_b": (4, 3),
    "foot_vel_des_b": (4, 3), "gravity_b": (3,), "imu_acc_b": (3,), "imu_gyro_b": (3,),
    "q": (12,), "qd": (12,), "slip_label": (4,), "stance_planned": (4,), "tau": (12,),
}  # fmt: skip
BOOL = ("contact_true", "slip_label", "stance_planned")


def arrays(n: int, steps: int, invalid: int, seed: int = 0) -> dict:
    """Synthetic dataset arrays: the default record's keys, shapes and dtypes, finite values.

    Filled, not drawn (a 4096 x 10 s dataset is 17.5 GB): floats a constant per key, booleans
    a stance pattern of 600 ms in 1 s; ``invalid`` rollouts, drawn from ``seed``, are invalid.
    """
    rng = np.random.default_rng(seed)
    stance = (np.arange(steps) % 1000 < 600)[None, :, None]
    out = {}
    for i, (k, shape) in enumerate(SHAPES.items()):
        if k in BOOL:
            out[k] = np.empty((n, steps) + shape, bool)
            out[k][...] = stance
        else:
            out[k] = np.full((n, steps) + shape, 0.01 * (i + 1), np.float32)
    out["gravity_b"][..., 2] = -1.0
    valid = np.ones(n, bool)
    valid[rng.choice(n, size=invalid, replace=False)] = False
    out.update(valid=valid, t=np.arange(steps) * 1e-3, rollout_index=np.arange(n),
               gait=np.where(np.arange(n) % 2, "trot", "crawl"))  # fmt: skip
    return out


def one(n: int, steps: int, invalid: int, contact: str) -> dict:
    """One timed ``from_arrays`` (after one small warm-up call that compiles the contact chunks)."""
    import jax

    from jaxslip.detect import core, registry
    from jaxslip.tune import dataset

    det = registry.get("estimator")
    inputs = core.all_inputs(det)
    manifest = {}  # no robot recorded: robots.DEFAULT (HyQ)
    chunk = 4 if jax.default_backend() == "cpu" else 256
    warm = arrays(min(n, 2 * chunk), steps, 1, seed=1)
    dataset.from_arrays(warm, inputs, contact, manifest=manifest)  # compiles the chunk programs
    a = arrays(n, steps, invalid)
    t0 = time.perf_counter()
    loaded = dataset.from_arrays(a, inputs, contact, manifest=manifest)
    wall = time.perf_counter() - t0
    return {"load_s": wall, "n_valid": int(loaded.batch.label.shape[0]),
            "backend": jax.default_backend(), "jax": jax.__version__}  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=256)
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--invalid", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--contact", default="estimated", choices=("estimated", "true"),
                    help="true: no torque contact estimate, the host work alone")  # fmt: skip
    ap.add_argument("--against", default=None, help="baseline checkout (its jaxslip/ is imported)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(one(args.rollouts, args.steps, args.invalid, args.contact)))
        return
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    trees = {"head": here, **({"baseline": os.path.abspath(args.against)} if args.against else {})}
    runs = {name: [] for name in trees}
    for _ in range(args.repeats):
        for name, tree in trees.items():  # alternately: both see the same machine state
            path = os.pathsep.join([tree] + [p for p in [os.environ.get("PYTHONPATH")] if p])
            env = {**os.environ, "PYTHONPATH": path}  # the tree first: its jaxslip is imported
            cmd = [sys.executable, os.path.abspath(__file__), "--child",
                   "--rollouts", str(args.rollouts), "--steps", str(args.steps),
                   "--invalid", str(args.invalid), "--contact", args.contact]  # fmt: skip
            out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
            if out.returncode:
                sys.exit(f"{name}: {out.stderr[-2000:]}")
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(name, runs[name][-1], flush=True)
    med = {k: float(np.median([r["load_s"] for r in v])) for k, v in runs.items()}
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": platform.machine(),
        "cpus": os.cpu_count(), "rollouts": args.rollouts, "steps": args.steps,
        "invalid": args.invalid, "contact": args.contact, "bytes_per_rollout_step": 428,
        "runs": runs, "median_s": med,
        "head_over_baseline": med["head"] / med["baseline"] if "baseline" in med else None,
    }  # fmt: skip
    print(json.dumps({k: result[k] for k in ("median_s", "head_over_baseline")}))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
