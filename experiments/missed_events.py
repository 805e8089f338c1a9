"""Which slip events does a config miss, and why? (SPEC §8 events, SPEC §9 detection rule.)

Runs CONFIG on the valid rollouts of DATA as the evaluation does and sorts every slip
event: detected (a flag rises inside it, or rose at most 20 ms before it and stays up
into it: SPEC §9, ``metrics.event_detection``), flagged but with the flag up at its start
since earlier than that (no rise inside: not counted), or never flagged; for the
never-flagged ones it prints their duration and how much of them the torque-estimated
contact covers. Result 2026-12-15 (``runs/tuned48_tied.json`` on ``runs/heldout64``,
before the early-detection rule): BENCHMARKS.md.

  python experiments/missed_events.py CONFIG DATA [--gait crawl|trot]
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.detect import metrics, runtime
from jaxslip.tune import dataset, evaluate


def event_outcomes(flags, label, dt: float):
    """Per sample of (T,) streams: at each SPEC §8 event start, its length [samples],
    whether SPEC §9 counts it detected, whether early, and the share of it flagged (NaN
    elsewhere); the evaluation's own rule (``metrics.event_detection``)."""
    d = metrics.event_detection(flags, label, dt)
    c = metrics._stream_counts(flags, label, label, dt, metrics.MERGE_GAP_S,
                               metrics.MIN_DURATION_S)  # fmt: skip
    length = jnp.where(d.event_start, d.event_end - jnp.arange(label.shape[0]) + 1, 0)
    return length, d.detected, d.early, c.flagged_fraction


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("data")
    ap.add_argument("--gait", choices=dataset.GAITS, help="this gait's rollouts only")
    args = ap.parse_args()
    cfg = runtime.load_config(args.config)
    inputs = tuple(dict.fromkeys((*cfg.det.inputs, "imu_gyro_b")))
    loaded = dataset.load(args.data, inputs, "estimated", cfg.contact_f_min)
    batch = dataset.select_gait(loaded, args.gait).batch
    flags = np.asarray(evaluate.detector_flags(cfg.det, cfg.params, batch, "config"))
    label, alpha = np.asarray(batch.label), np.asarray(batch.log["contact"])
    dt = float(np.asarray(batch.t[1] - batch.t[0]))
    per_stream = jax.jit(jax.vmap(jax.vmap(lambda f, y: event_outcomes(f, y, dt), in_axes=1)))
    length, detected, early, fraction = (np.asarray(x) for x in per_stream(flags, label))
    start = length > 0  # (N, 4, T)
    kinds = {"detected": int((start & detected).sum()),
             "of which early (flag up <= 20 ms before the start)": int((start & early).sum()),
             "up since > 20 ms before the start": int((start & ~detected & (fraction > 0)).sum()),
             "never flagged": int((start & (fraction == 0)).sum())}  # fmt: skip
    missed = [(leg, length[n, leg, k] * dt * 1e3, alpha[n, k : k + length[n, leg, k], leg].mean())
              for n, leg, k in zip(*np.nonzero(start & (fraction == 0)), strict=True)]  # fmt: skip
    print(f"{int(start.sum())} events:", kinds)
    if missed:
        m = np.array(missed)
        print(f"never flagged: duration median {np.median(m[:, 1]):.0f} ms "
              f"(p90 {np.percentile(m[:, 1], 90):.0f}); estimated contact on for < half of the "
              f"event in {int((m[:, 2] < 0.5).sum())}; per leg "
              f"{[int((m[:, 0] == leg).sum()) for leg in range(4)]}")  # fmt: skip


if __name__ == "__main__":
    main()
