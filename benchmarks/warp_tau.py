"""Issue 31 item 0: a Warp and an MJX dataset of one seed, field by field.

Per key: |x| percentiles (p50, p99, max) of each dataset's valid rollouts and their ratio
Warp / MJX; valid counts. ``tau`` is the recorded joint torque (``simulate.delivered_torque``
since 2026-12-23: computed from the controls, not read back from the step).

    python benchmarks/warp_tau.py MJX_DIR WARP_DIR --json OUT.json
"""

import argparse
import json

import numpy as np

from jaxslip import data


def stats(directory) -> dict:
    arrays = data.load_rollouts(directory)
    valid = arrays["valid"].astype(bool)
    out = {"rollouts": int(valid.size), "valid": int(valid.sum())}
    for key, a in sorted(arrays.items()):
        if a.dtype.kind != "f" or a.ndim < 3:
            continue
        x = np.abs(a[valid]).ravel()
        out[key] = {q: float(np.percentile(x, p)) for q, p in (("p50", 50), ("p99", 99))}
        out[key]["max"] = float(x.max())
        out[key]["finite"] = bool(np.all(np.isfinite(x)))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("mjx")
    p.add_argument("warp")
    p.add_argument("--json", required=True)
    args = p.parse_args(argv)
    m, w = stats(args.mjx), stats(args.warp)
    print(f"valid: MJX {m['valid']} / {m['rollouts']}, Warp {w['valid']} / {w['rollouts']}")
    print(f"{'key':16s} {'MJX p99':>10s} {'Warp p99':>10s} {'ratio':>7s} {'MJX max':>10s} "
          f"{'Warp max':>10s}")  # fmt: skip
    for key in m:
        if isinstance(m[key], dict) and key in w:
            a, b = m[key], w[key]
            ratio = b["p99"] / a["p99"] if a["p99"] else float("nan")
            print(f"{key:16s} {a['p99']:10.4g} {b['p99']:10.4g} {ratio:7.3f} {a['max']:10.4g} "
                  f"{b['max']:10.4g}")  # fmt: skip
    with open(args.json, "w") as f:
        json.dump({"mjx": m, "warp": w}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
