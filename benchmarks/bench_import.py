"""Import time of the runtime (issue 20): ``import jaxslip.detect.runtime`` now vs a revision.

Runs ``python -c "import jaxslip.detect.runtime"`` as fresh processes, alternating the
working tree and a reference checkout (``--ref-dir``, e.g. a ``git worktree`` of the
revision before the change), ``--runs`` times each after one warm-up, and prints the
median wall times and the median of the pairwise ratios; also whether each imported
``mujoco``. Usage::

    git worktree add /tmp/base 3666ce5
    python benchmarks/bench_import.py --ref-dir /tmp/base --runs 15 --out import.json
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time

HERE = pathlib.Path(__file__).resolve().parents[1]
PROBE = (
    "import sys, time; t = time.perf_counter(); import jaxslip.detect.runtime; "
    "print(time.perf_counter() - t, any(m.split('.')[0] == 'mujoco' for m in sys.modules))"
)


def run(tree: pathlib.Path, code: str) -> tuple[float, float, bool]:
    env = {**os.environ, "PYTHONPATH": str(tree), "JAX_PLATFORMS": "cpu"}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, cwd=tree).stdout.split()  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, float(out[0]), out[1] == "True"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ref-dir", required=True, type=pathlib.Path, help="reference checkout")
    p.add_argument("--runs", type=int, default=11)
    p.add_argument("--out", type=pathlib.Path, help="JSON of the medians and ratios")
    args = p.parse_args()
    trees = {"working tree": HERE, "reference": args.ref_dir.resolve()}
    for tree in trees.values():
        run(tree, PROBE)  # warm-up: page cache, .pyc files
    rows = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():
            rows[name].append(run(tree, PROBE))
    res = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "cpu": platform.processor() or platform.machine(),
        "load": os.getloadavg(),
        "python": platform.python_version(),
        "runs": args.runs,
    }
    for name, r in rows.items():
        res[name] = {
            "process_wall_s": statistics.median(x[0] for x in r),
            "import_s": statistics.median(x[1] for x in r),
            "imports_mujoco": r[0][2],
        }
    ratios = [a[1] / b[1] for a, b in zip(rows["working tree"], rows["reference"], strict=True)]
    res["import_ratio_median"] = statistics.median(ratios)
    res["import_ratio_min_max"] = (min(ratios), max(ratios))
    if args.out:
        args.out.write_text(json.dumps(res, indent=2) + "\n")
    for name in trees:
        r = res[name]
        print(
            f"{name:13s} import {1e3 * r['import_s']:7.1f} ms, "
            f"process {r['process_wall_s']:.2f} s, imports mujoco: {r['imports_mujoco']}"
        )
    print(
        f"ratio (working tree / reference), median of {args.runs} pairs: "
        f"{res['import_ratio_median']:.2f} (min {min(ratios):.2f}, max {max(ratios):.2f})"
    )


if __name__ == "__main__":
    main()
