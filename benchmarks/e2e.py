"""End-to-end wall time: simulate, tune and export in one ``jaxslip tune --simulate`` process.

Runs the command ``--runs`` times in fresh processes with one compilation
cache folder that starts empty: the first run is cold (it compiles and fills
the cache), the later ones are warm (they load the compiled programs).
Each run's wall time covers the whole process (imports, device start,
simulation, tuning, the exported config); ``stage_s`` is the split that
``jaxslip tune`` prints (simulate, load, tune, calibrate and validate).
Writes JSON to ``--out`` and each run's output to ``--logs``. ``--robot NAME|SPEC``
(default hyq) is passed on (``jaxslip tune --simulate random --robot``). Usage (GPU)::

    python benchmarks/e2e.py --rollouts 4096 --seconds 10 [--robot go1] --out e2e.json
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--rollouts", type=int, default=4096)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--cache", default=None, help="cache folder (emptied first)")
    ap.add_argument("--logs", default=None, help="folder for each run's output")
    ap.add_argument("--out", default=None)
    ap.add_argument("extra", nargs="*", help="more jaxslip tune arguments (after --)")
    args = ap.parse_args()

    work = tempfile.mkdtemp(prefix="jaxslip_e2e_")
    cache = args.cache or os.path.join(work, "cache")
    shutil.rmtree(cache, ignore_errors=True)
    env = {**os.environ, "JAXSLIP_CACHE_DIR": cache, "PYTHONUNBUFFERED": "1"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    result = {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "robot": args.robot, "runs": []}
    for k in range(args.runs):
        out = os.path.join(work, f"tuned_{k}.json")
        cmd = [sys.executable, "-m", "jaxslip.cli", "tune", "--simulate", "random",
               "--robot", args.robot, "--rollouts", str(args.rollouts),
               "--seconds", str(args.seconds),
               "--sim-batch", str(args.batch), "--out", out, *args.extra]  # fmt: skip
        log = os.path.join(args.logs or work, f"e2e_run{k}.log")
        os.makedirs(os.path.dirname(log), exist_ok=True)
        t0 = time.perf_counter()
        with open(log, "w") as f:  # streamed, so a run cut short leaves its progress
            f.write(f"start {time.time():.3f}\n")
            f.flush()
            proc = subprocess.run(cmd, env=env, stdout=f, stderr=subprocess.STDOUT, text=True)
        wall = time.perf_counter() - t0
        with open(log) as f:
            text = f.read()
        stages = re.findall(r"([\w ]+?):\s+100%.*?\[(\d+:\d+)<", text.replace("\r", "\n"))
        timing = re.search(r"^time: (.*)$", text, flags=re.M)  # jaxslip tune's stage times
        stage_s = dict(re.findall(r"([a-z ]+?) ([\d.]+) s", timing.group(1))) if timing else {}
        n_cache = sum(len(f) for _, _, f in os.walk(cache))
        run = {"run": k, "cache": "cold" if k == 0 else "warm", "wall_s": wall,
               "returncode": proc.returncode, "exported": os.path.exists(out),
               "cache_files_after": n_cache, "progress_bars": stages,
               "stage_s": {k.strip(): float(v) for k, v in stage_s.items()},
               "last_lines": text.strip().splitlines()[-4:]}  # fmt: skip
        result["runs"].append(run)
        print(json.dumps(run), flush=True)
        if args.out:
            with open(args.out, "w") as f:
                json.dump(result, f, indent=2)
    for r in result["runs"]:
        print(f"e2e {r['cache']}: {r['wall_s']:.1f} s (rc {r['returncode']}, "
              f"exported {r['exported']})")  # fmt: skip


if __name__ == "__main__":
    main()
