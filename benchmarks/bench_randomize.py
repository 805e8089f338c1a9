"""What the sim-to-real factors cost in simulation speed (issue 22: <= 10 % against ``random``).

One process, one device: the full rollout of the ``random`` scenario at ``--batch``
rollouts, nominal (today's program) against ``--randomize`` (default ``all``: every
per-rollout factor active, so the model fields, the torque lag's state, the joint
friction and the tilted gravity are in the step), both compiled first, then timed in
alternation ``--repeats`` times (``simulate.simulate_batch``, ``--steps`` steps, one
chunk); the ratio is the median of the paired ratios. The host-side factors (IMU
delay, bias walks, the log's clock) run in ``jaxslip.generate`` after the chunk and
are timed apart, per rollout-second, on the nominal result.

  python benchmarks/bench_randomize.py [--batch 64] [--steps 1000] [--repeats 5]
      [--randomize all] [--robot hyq] [--out results.json]
"""

import argparse
import json
import platform
import statistics
import time

import jax
import numpy as np

from jaxslip import data, generate, robots
from jaxslip.model import randomize, scenarios, sensors, simulate


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--randomize", default="all")
    p.add_argument("--robot", default="hyq")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    robot = robots.load(args.robot)
    mx = simulate.make_model(robot)
    idx = np.arange(args.batch)
    keys = scenarios.sim_keys(0, idx)
    rand = randomize.parse(args.randomize)
    programs = {
        "nominal": scenarios.rollout_params(robot, "random", 0, idx, 10.0),
        "randomized": scenarios.rollout_params(robot, "random", 0, idx, 10.0, randomization=rand),
    }

    def run(params):
        return simulate.simulate_batch(robot, mx, params, keys, args.steps, args.steps,
                                       devices=1, fields=generate.RECORD_DEFAULT)  # fmt: skip

    compile_s, results = {}, {}
    for name, params in programs.items():
        t0 = time.perf_counter()
        results[name] = run(params)
        compile_s[name] = time.perf_counter() - t0
        print(f"{name}: first call (compile + run) {compile_s[name]:.1f} s", flush=True)
    times = {name: [] for name in programs}
    for _ in range(args.repeats):
        for name, params in programs.items():
            t0 = time.perf_counter()
            run(params)
            times[name].append(time.perf_counter() - t0)
    ratios = [r / n for r, n in zip(times["randomized"], times["nominal"], strict=True)]
    steps = args.batch * args.steps
    rate = {k: steps / statistics.median(v) for k, v in times.items()}

    # host side: every host factor on the nominal chunk, per rollout-second
    arrays = {k: v.copy() for k, v in results["nominal"].items()}
    arrays["rollout_index"] = idx
    host = {"imu_delay_s": np.full(args.batch, 0.003, np.float32),
            "acc_bias_walk": np.full(args.batch, 0.01, np.float32),
            "gyro_bias_walk": np.full(args.batch, 0.001, np.float32)}  # fmt: skip
    t0 = time.perf_counter()
    sensors.imu_degrade(arrays, host, robot.timestep_s, 0)
    rows, _ = sensors.log_clock(arrays["t"], 500.0, 1e-4, 0.01, 0)
    for k, v in arrays.items():
        if k not in ("t", "valid", "rollout_index"):
            np.ascontiguousarray(v[:, rows])
    host_s = time.perf_counter() - t0
    rollout_s = args.batch * args.steps * robot.timestep_s
    result = {
        "robot": robot.ref,
        "batch": args.batch,
        "steps": args.steps,
        "randomize": args.randomize,
        "active": list(rand.active),
        "compile_and_first_s": compile_s,
        "times_s": times,
        "steps_per_s": rate,
        "ratio_randomized_over_nominal_median": statistics.median(ratios),
        "ratios": ratios,
        "host_factors_s_per_rollout_second": host_s / rollout_s,
        "device": str(jax.devices()[0]),
        "platform": platform.platform(),
        "versions": data.versions(),
        "date": time.strftime("%Y-%m-%d"),
    }
    print(f"nominal {rate['nominal']:.0f} steps/s, randomized {rate['randomized']:.0f} steps/s; "
          f"time ratio randomized / nominal (median of {args.repeats} pairs) "
          f"{result['ratio_randomized_over_nominal_median']:.3f} "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f}); host factors "
          f"{1e3 * result['host_factors_s_per_rollout_second']:.2f} ms per rollout-s")  # fmt: skip
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
