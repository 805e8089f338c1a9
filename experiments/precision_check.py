"""Invalid rollouts per gait with full-float32 matrix products against JAX's default.

On the H100 most trot rollouts of ``experiments/gpu_estimator.py`` were invalid while
the CPU kept them all up. JAX's default precision lets Ampere/Hopper GPUs compute
float32 ``dot``s in TF32 (both operands rounded to a 10-bit mantissa, float32
accumulation); the CPU never does. This script simulates the first ``--rollouts``
rollouts of ``random`` (seed ``--seed``) twice, with ``simulate.MATMUL_PRECISION`` =
None (JAX's default) and = "highest" (the library's setting), and prints per gait how
many are invalid, plus the time of each chunk after the first (the first compiles).

* On a GPU: the real thing.
* On the CPU with ``--emulate-tf32``: every default-precision ``dot`` gets its float32
  operands rounded to TF32 (round to nearest even at mantissa bit 13) first, as the
  GPU does. Result 2026-12-15 (CPU, 16 rollouts, seed 1, 10 s; run under this script's
  earlier name ``tf32_emulation.py``): ``results/tf32_emulation.json``.

  python experiments/precision_check.py [--emulate-tf32] [--rollouts 16] [--seconds 10]
      [--seed 1] [--batch N] [--robot NAME|SPEC] [--out FILE.json]
"""

import argparse
import json
import time

import jax
import jax._src.lax.lax as lax_impl
import jax.numpy as jnp
import numpy as np

from jaxslip import data, generate
from jaxslip.model import simulate

_DOT = lax_impl.dot
ROUNDED = {"dots": 0}


def tf32(x: jax.Array) -> jax.Array:
    """float32 rounded to TF32's 10-bit mantissa (round to nearest even), still float32."""
    bits = jax.lax.bitcast_convert_type(x, jnp.uint32)
    lsb = (bits >> 13) & 1
    bits = (bits + jnp.uint32(0x0FFF) + lsb) & jnp.uint32(0xFFFFE000)
    return jax.lax.bitcast_convert_type(bits, jnp.float32)


def _dot_tf32(lhs, rhs, *args, precision=None, **kwargs):
    if lax_impl.canonicalize_precision(precision) is None:
        lhs, rhs = jnp.asarray(lhs), jnp.asarray(rhs)
        if lhs.dtype == jnp.float32 and rhs.dtype == jnp.float32:
            ROUNDED["dots"] += 1
            lhs, rhs = tf32(lhs), tf32(rhs)
    return _DOT(lhs, rhs, *args, precision=precision, **kwargs)


def run(precision, rollouts: int, seconds: float, seed: int, batch: int, robot="hyq") -> dict:
    """Simulates the rollouts with ``simulate.MATMUL_PRECISION = precision``; one result row."""
    simulate.MATMUL_PRECISION = precision
    jax.clear_caches()  # the precision is read while tracing
    ROUNDED["dots"] = 0
    stamps = []
    t0 = time.perf_counter()
    ds = generate.simulate_scenario(
        "random", rollouts, seconds, seed, batch=batch, robot=robot,
        on_progress=lambda done, total: stamps.append(time.perf_counter()),
    )  # fmt: skip
    gait = np.asarray(ds.arrays["gait"]).astype(str)
    valid = np.asarray(ds.arrays["valid"]).astype(bool)
    row = {
        "matmul_precision": str(precision),
        "dots_rounded_to_tf32": ROUNDED["dots"],
        "invalid": {g: int((~valid[gait == g]).sum()) for g in ("crawl", "trot")},
        "n": {g: int((gait == g).sum()) for g in ("crawl", "trot")},
        "wall_s": round(time.perf_counter() - t0, 1),
        "chunk_s": [round(b - a, 2) for a, b in zip(stamps, stamps[1:], strict=False)],
    }
    print(json.dumps(row), flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--emulate-tf32", action="store_true", help="CPU: round dots as TF32 does")
    ap.add_argument("--rollouts", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--batch", type=int, default=None, help="rollouts at once (default: all)")
    ap.add_argument("--out", default=None, help="JSON record, rewritten after each run")
    args = ap.parse_args()
    if args.emulate_tf32:
        x = jnp.asarray([1.0, 1.0 + 2.0**-11, 1.0 + 3 * 2.0**-11, 3.14159265], jnp.float32)
        assert np.allclose(np.asarray(tf32(x)), [1.0, 1.0, 1.0 + 2.0**-9, 3.140625]), tf32(x)
        lax_impl.dot = _dot_tf32
    record = {"date": time.strftime("%F %H:%M"), "versions": data.versions(),
              "device": data.device_info(), "args": vars(args), "rows": []}  # fmt: skip
    for precision in (None, "highest"):
        record["rows"].append(
            run(
                precision,
                args.rollouts,
                args.seconds,
                args.seed,
                args.batch or args.rollouts,
                args.robot,
            )  # fmt: skip
        )
        if args.out:
            with open(args.out, "w") as f:
                json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
