"""Step time of the exported C++ detector against ``StreamingDetector.step``, one run, this CPU.

Run: ``JAX_PLATFORMS=cpu python benchmarks/bench_cpp.py [--out RESULTS.jsonl]``.

For the thesis detector and the estimator (configs as ``bench_detect.py``'s), on the
frozen sim rollout 7 (trot, the most slips) tiled to 24 000 samples (24 s at 1 kHz), as
a foot-level CSV with the simulator's contact and as a joint-level CSV whose contact
comes from the torques:

* C++ (``benchmarks/bench_cpp_step.cpp``, ``g++ -O2 -std=c++17``): every step after
  2000 warm-up steps timed alone with ``steady_clock`` (p50, p99, mean; the clock pair's
  own cost is printed), and batch passes over the whole log with one clock pair per pass
  (best and median of 7, per step);
* Python: ``runtime.StreamingDetector.step`` fed from ``jaxslip.logs.read_log`` of the
  same CSV (for the joint-level log the reader computed feet and contact in batch JAX
  beforehand, so this is the stepper alone), timed as ``bench_detect.latencies``
  (``perf_counter_ns`` per step after 2000 warm-up steps, garbage collector on); and, for
  the joint-level log, the per-sample cost a Python loop would really pay: an AOT-compiled
  float64 XLA call for the feet (and desired feet) and the contact from q, qd, tau,
  gravity, then the stepper.

Prints one JSON line per measurement (and a summary table) with the date, CPU model and
load average; C++/Python ratios compare the same detector and log.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import _export_cpp_data as cpp_data  # noqa: E402

from jaxslip import logs, robots  # noqa: E402
from jaxslip.detect import core, export_cpp, registry, runtime  # noqa: E402
from jaxslip.model import contact, kinematics  # noqa: E402

HYQ = robots.load("hyq")

N_WARM = 2000
TILES = 6  # 6 x 4000 samples: 22 000 timed steps after the warm-up
ROLLOUT = "sim7"
BATCH_REPEATS = 7


def detector_config(name):
    det = registry.get(name)
    values = {"thesis": {"eps_v": 0.5, "eps_p": 0.005}}.get(name, {})
    return runtime.make_config(det, core.make_params(det, **values), 50.0)


def tiled(log, reps):
    """``log`` repeated ``reps`` times, time stamps continued (same dt at the seams)."""
    t = log["t"]
    period = t[-1] - t[0] + (t[1] - t[0])
    out = {k: np.concatenate([v] * reps) for k, v in log.items() if k != "t"}
    out["t"] = np.concatenate([t + i * period for i in range(reps)])
    return out


def latencies_us(step, samples):
    """p50, p99, mean [µs] of ``step(sample)`` after N_WARM warm-up calls (bench_detect's way)."""
    for s in samples[:N_WARM]:
        step(s)
    out = np.empty(len(samples) - N_WARM)
    clock = time.perf_counter_ns
    for i, s in enumerate(samples[N_WARM:]):
        t0 = clock()
        step(s)
        out[i] = clock() - t0
    return [*(np.percentile(out, [50, 99]) / 1e3), out.mean() / 1e3]


def python_stream(cfg, log):
    keys = ("t", "contact", *cfg.det.inputs)
    samples = [{k: log[k][i] for k in keys} for i in range(log["t"].shape[0])]
    return latencies_us(runtime.StreamingDetector(cfg).step, samples)


def python_joint_loop(cfg, log):
    """Per sample: one AOT XLA call (feet, desired feet, contact from torques), then the stepper."""
    f_min = cfg.contact_f_min
    with jax.enable_x64(True):

        def front(q, qd, q_des, qd_des, tau, gravity_b):
            kin, kin_d = kinematics.leg_kinematics(HYQ, q), kinematics.leg_kinematics(HYQ, q_des)
            _, alpha = contact.estimate_contact(HYQ, q, qd, tau, gravity_b, f_min)
            return (kin.foot_pos, kinematics.foot_velocities(HYQ, q, qd, kin), kin_d.foot_pos,
                    kinematics.foot_velocities(HYQ, q_des, qd_des, kin_d), alpha)  # fmt: skip

        names = ("q", "qd", "q_des", "qd_des", "tau", "gravity_b")
        compiled = jax.jit(front).lower(*(log[k][0] for k in names)).compile()
        det = runtime.StreamingDetector(cfg)
        imu = {k: log[k] for k in ("imu_gyro_b", "imu_acc_b", "gravity_b")}

        def step(i):
            pos, vel, pos_d, vel_d, alpha = compiled(*(log[k][i] for k in names))
            feet = {"foot_pos_b": pos, "foot_vel_b": vel, "foot_pos_des_b": pos_d,
                    "foot_vel_des_b": vel_d, "contact": alpha}  # fmt: skip
            sample = {"t": log["t"][i], **{k: np.asarray(v) for k, v in feet.items()},
                      **{k: v[i] for k, v in imu.items()}}  # fmt: skip
            return det.step(sample)

        return latencies_us(step, list(range(log["t"].shape[0])))


def cpu_info():
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    model = next((ln.split(":", 1)[1].strip() for ln in lscpu.splitlines()
                  if "Model name" in ln), platform.processor())  # fmt: skip
    cxx = subprocess.run([cpp_data.compiler(), "--version"], capture_output=True, text=True)
    return {"date": time.strftime("%Y-%m-%d %H:%M"), "cpu": model, "cores": os.cpu_count(),
            "python": platform.python_version(), "jax": jax.__version__,
            "cxx": cxx.stdout.splitlines()[0], "cxxflags": "-O2 -std=c++17",
            "loadavg_start": os.getloadavg()}  # fmt: skip


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--out", help="also append the JSON lines to this file")
    args = parser.parse_args()
    rows = [cpu_info()]
    print(json.dumps(rows[0]), flush=True)
    sim = cpp_data.sim_logs()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        csvs = {level: cpp_data.write_csv(tmp / f"{level}.csv",
                                          tiled(sim[f"{ROLLOUT}_{level}"], TILES))
                for level in ("feet", "joints")}  # fmt: skip
        for name in ("thesis", "estimator"):
            cfg = detector_config(name)
            export_cpp.export(cfg, tmp / name, HYQ.chain)
            exe = tmp / name / "bench_cpp_step"
            subprocess.run([cpp_data.compiler(), "-O2", "-std=c++17", f"-I{tmp / name}",
                            str(ROOT / "benchmarks" / "bench_cpp_step.cpp"), "-o", str(exe)],
                           check=True)  # fmt: skip
            for level, path in csvs.items():
                res = subprocess.run([str(exe), str(path), str(N_WARM), str(BATCH_REPEATS)],
                                     capture_output=True, text=True, check=True)  # fmt: skip
                row = json.loads(res.stdout)
                log = logs.read_log(path, contact_f_min=cfg.contact_f_min)
                p50, p99, mean = python_stream(cfg, log)
                row.update(python_stream_p50_us=p50, python_stream_p99_us=p99,
                           python_stream_mean_us=mean)  # fmt: skip
                if level == "joints":
                    p50, p99, mean = python_joint_loop(cfg, log)
                    row.update(python_joint_loop_p50_us=p50, python_joint_loop_p99_us=p99,
                               python_joint_loop_mean_us=mean,
                               ratio_joint_loop_p50=p50 * 1e3 / row["step_p50_ns"])  # fmt: skip
                row["ratio_p50"] = row["python_stream_p50_us"] * 1e3 / row["step_p50_ns"]
                row["ratio_mean"] = row["python_stream_mean_us"] * 1e3 / row["step_mean_ns"]
                rows.append(row)
                print(json.dumps(row), flush=True)
    rows.append({"loadavg_end": os.getloadavg()})
    print(json.dumps(rows[-1]))
    print(f"\n{'detector':10s} {'level':6s} {'C++ p50/p99/mean [us]':>24s} {'batch [us]':>11s} "
          f"{'stream p50/p99/mean [us]':>26s} {'ratio':>6s} {'joint loop p50/p99':>19s} "
          f"{'ratio':>6s}")  # fmt: skip
    for r in rows[1:-1]:
        loop = (
            f"{r['python_joint_loop_p50_us']:9.1f}{r['python_joint_loop_p99_us']:10.1f} "
            f"{r['ratio_joint_loop_p50']:6.0f}"
            if "ratio_joint_loop_p50" in r
            else ""
        )
        print(f"{r['detector']:10s} {r['level']:6s} "
              f"{r['step_p50_ns'] / 1e3:8.3f}{r['step_p99_ns'] / 1e3:8.3f}"
              f"{r['step_mean_ns'] / 1e3:8.3f} {r['batch_best_ns'] / 1e3:11.3f} "
              f"{r['python_stream_p50_us']:8.2f}{r['python_stream_p99_us']:9.2f}"
              f"{r['python_stream_mean_us']:9.2f} {r['ratio_p50']:6.0f} {loop}")  # fmt: skip
    if args.out:
        with open(args.out, "a") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)


if __name__ == "__main__":
    main()
