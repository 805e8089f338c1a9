"""Two processes x 1 device against 1 process x 2 devices, on one machine, in one run (issue 23).

The same work, two ways: a job of two processes (``jax.distributed`` on
localhost, one CPU device each, gloo collectives; ``sharding.initialize``)
and one process with two devices (``XLA_FLAGS=--xla_force_host_platform_device_count=2``).
Per layout, in each process:

* **simulate**: ``generate.generate_dataset`` of ``--rollouts`` rollouts x
  ``--seconds`` in chunks of ``--batch`` (job: chunk c on process c mod 2; one
  process: two chunks at once, one per device), once to compile (seed 0) and
  once timed (seed 1, same shapes);
* **sweep**: ``sweep.grid_metrics`` of the thesis detector over a grid of
  ``--points`` points on a synthetic dataset (``tests/_tune_data``) with the
  rollouts split over both devices (job: ``sharding.job_mesh``, collectives
  between the processes; one process: its two devices), compiled once and
  timed over ``--repeats`` calls.

Writes one JSON (``--out``) with both layouts' times and their ratio
(job / one process: above 1, the job is slower). On the GPU hosts the
comparison is 1 process per GPU against 1 process with all GPUs (the
multi-GPU issue's business). Usage::

    python benchmarks/bench_processes.py --out benchmarks/results/bench_processes_cpu.json

The box the numbers come from is recorded (``host``, ``cpu_count``, load
averages before and after): a shared machine's load moves them.
"""

import argparse
import json
import os
import pathlib
import platform
import socket
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def worker(args) -> None:
    """One process of a layout: simulate twice, sweep; prints one JSON line."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    sys.path.insert(0, str(ROOT / "tests"))
    from jaxslip import sharding

    if args.port:
        sharding.initialize(f"localhost:{args.port}", 2, args.process_id)
    import jax
    import numpy as np
    from _tune_data import write_dataset

    from jaxslip import generate
    from jaxslip.detect import core, thesis
    from jaxslip.tune import dataset, sweep

    out = pathlib.Path(args.work)
    sim = dict(scenario="random", rollouts=args.rollouts, seconds=args.seconds, batch=args.batch)
    times = {}
    for label, seed in (("simulate_first_s", 0), ("simulate_s", 1)):
        t0 = time.perf_counter()
        generate.generate_dataset(out / f"sim{seed}", seed=seed, **sim)
        times[label] = time.perf_counter() - t0
    synth = out / "synth"
    if jax.process_index() == 0:
        write_dataset(synth, seed=3, rollouts=args.sweep_rollouts, samples=2000)
    while not (synth / "manifest.json").exists():
        time.sleep(0.1)
    while not json.loads((synth / "manifest.json").read_text() or "{}").get("complete"):
        time.sleep(0.1)  # process 0 writes it (the manifest appears at the start, incomplete)
    loaded = dataset.load(synth, thesis.DETECTOR.inputs, "true")
    mesh = sharding.job_mesh()
    side = int(np.ceil(np.sqrt(args.points)))
    grid = sweep.parameter_grid(
        thesis.DETECTOR,
        core.make_params(thesis.DETECTOR),
        margin_m=np.linspace(0.1, 1.0, side),
        eps_p=np.linspace(0.0, 0.01, side),
    )
    ev, masks = sweep.place_rollouts(loaded.batch, None, mesh)
    points = grid.points[: args.points]
    t0 = time.perf_counter()
    jax.block_until_ready(sweep.grid_metrics(grid, points, ev, bin_masks=masks, mesh=mesh))
    times["sweep_first_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(args.repeats):
        jax.block_until_ready(sweep.grid_metrics(grid, points, ev, bin_masks=masks, mesh=mesh))
    times["sweep_s"] = (time.perf_counter() - t0) / args.repeats
    record = {
        "process": jax.process_index(),
        "processes": jax.process_count(),
        "devices": mesh.devices.size,
        "local_devices": len(jax.local_devices()),
        **times,
    }
    print("RESULT " + json.dumps(record), flush=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _launch(args, work: pathlib.Path, extra_env: dict, job: list[str]) -> subprocess.Popen:
    env = {
        **os.environ,
        "JAX_PLATFORMS": "cpu",
        "JAXSLIP_CACHE_DIR": "off",
        **extra_env,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    cmd = [
        sys.executable,
        __file__,
        "--worker",
        "--work",
        str(work),
        *job,
        "--rollouts",
        str(args.rollouts),
        "--seconds",
        str(args.seconds),
        "--batch",
        str(args.batch),
        "--points",
        str(args.points),
        "--repeats",
        str(args.repeats),
        "--sweep-rollouts",
        str(args.sweep_rollouts),
    ]
    work.mkdir(parents=True, exist_ok=True)
    log = open(work / f"log{job[-1] if job else ''}.txt", "w")  # a file: a pipe could fill up
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    proc.log_path = log.name
    log.close()
    return proc


def _results(procs, timeout: float) -> list[dict]:
    out = []
    for p in procs:
        p.wait(timeout=timeout)
        text = pathlib.Path(p.log_path).read_text(errors="replace")
        lines = [ln for ln in text.splitlines() if ln.startswith("RESULT ")]
        if p.returncode != 0 or not lines:
            raise SystemExit(f"worker failed ({p.returncode}):\n{text[-3000:]}")
        out.append(json.loads(lines[-1][len("RESULT ") :]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="JSON to write")
    ap.add_argument("--rollouts", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--batch", type=int, default=4, help="rollouts per chunk (2 chunks at once)")
    ap.add_argument("--points", type=int, default=16, help="sweep grid points per call")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweep-rollouts", type=int, default=16)
    ap.add_argument("--timeout", type=float, default=1800)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    ap.add_argument("--port", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--process-id", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        # one layout after the other, so they do not share the cores
        flags = (
            os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
        ).strip()
        t0 = time.perf_counter()
        one = _results([_launch(args, tmp / "one", {"XLA_FLAGS": flags}, [])], args.timeout)
        one_wall = time.perf_counter() - t0
        port = str(_free_port())
        t0 = time.perf_counter()
        job = _results(
            [
                _launch(args, tmp / "job", {}, ["--port", port, "--process-id", str(k)])
                for k in (0, 1)
            ],
            args.timeout,
        )
        job_wall = time.perf_counter() - t0
    keys = ("simulate_first_s", "simulate_s", "sweep_first_s", "sweep_s")
    slowest = {k: max(r[k] for r in job) for k in keys}  # the job ends with its last process
    record = {
        "date": time.strftime("%Y-%m-%d"),
        "host": platform.node(),
        "cpu_count": os.cpu_count(),
        "load_avg_before": load_before,
        "load_avg_after": os.getloadavg(),
        "settings": {
            k: getattr(args, k)
            for k in ("rollouts", "seconds", "batch", "points", "repeats", "sweep_rollouts")
        },
        "one_process_two_devices": {**one[0], "wall_s": one_wall},
        "two_processes_one_device": {"per_process": job, **slowest, "wall_s": job_wall},
        "ratio_job_over_one": {k: slowest[k] / one[0][k] for k in keys}
        | {"wall_s": job_wall / one_wall},
    }
    text = json.dumps(record, indent=2)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
