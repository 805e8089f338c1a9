"""Dataset bytes per rollout-second: the default record, compressed, and every field.

Simulates one small dataset per setting with ``jaxslip simulate`` (same seed) and reports
its chunk bytes per rollout-second and the command's wall time; ``--baseline TREE`` runs
the same ``default`` command with another checkout of jaxslip (e.g. a ``git worktree``
of the revision before, for the ratio in the same run)::

    git worktree add /tmp/before 3e5d03e
    python benchmarks/bench_bytes.py --rollouts 8 --seconds 2 --baseline /tmp/before \\
        --out bytes.json
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

SETTINGS = {"default": [], "default --compress": ["--compress"], "all": ["--record", "all"]}


def simulate(tree: str | None, flags: list[str], out: pathlib.Path, args) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.path.abspath(tree)
    cmd = [sys.executable, "-m", "jaxslip.cli", "simulate", "--scenario", "random",
           "--rollouts", str(args.rollouts), "--seconds", str(args.seconds), "--seed", "7",
           "--batch", str(args.rollouts), "--out", str(out), *flags]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    chunks = sum(p.stat().st_size for p in out.glob("chunk_*.npz"))
    rollout_s = args.rollouts * args.seconds
    return {"bytes": chunks, "kb_per_rollout_s": chunks / rollout_s / 1e3, "wall_s": wall}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--baseline", metavar="TREE", help="another jaxslip checkout: its default")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    work = pathlib.Path(tempfile.mkdtemp(prefix="jaxslip_bytes_"))
    result = {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "rollouts": args.rollouts,
              "seconds": args.seconds, "settings": {}}  # fmt: skip
    runs = [(name, None, flags) for name, flags in SETTINGS.items()]
    if args.baseline:
        runs.insert(0, ("baseline default", args.baseline, []))
    for i, (name, tree, flags) in enumerate(runs):
        r = simulate(tree, flags, work / f"d{i}", args)
        result["settings"][name] = r
        print(f"{name:20s} {r['kb_per_rollout_s']:7.1f} KB per rollout-second "
              f"({r['bytes']} B), simulate {r['wall_s']:.1f} s", flush=True)  # fmt: skip
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
