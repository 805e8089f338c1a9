"""Issue 31 item 4: C MuJoCo as the referee of MJX's (and MuJoCo Warp's) label statistics.

The same rollouts (same seed and parameters) run through the C MuJoCo closed
loop (``jaxslip.model.csim.closed_loop``: the JAX planner and controller in a
Python loop, float64 physics; ``--workers`` processes in parallel, each on the
CPU) and through ``simulate.simulate_batch`` with each ``--physics``
(``mjx``, and ``warp`` where MuJoCo Warp imports). Per gait and leg, the rule
of ``jaxslip.referee`` (BENCHMARKS.md "Solver settings"): a candidate
passes when its slip fraction (slip-label samples / true-contact samples of
the valid rollouts) and its SPEC §8 events per valid rollout are within
±``--tol`` (10 %) of the referee's, and its walking success (valid fraction)
within ``--valid-pp`` (1) percentage point. With each ratio, a paired
bootstrap 95 % interval over rollouts and the referee's own sampling noise
(bootstrap relative SE): a fail inside the noise says "more rollouts", not
"another physics".

The referee is C MuJoCo with a converged solve (``--referee``, default
100 iterations x 50 line-search steps, tolerance 1e-12: C at the model's own
4 x 8 is far from converged in a closed loop, and it fails the rule against
the converged C itself; 2026-12-23, CPU, 16 rollouts x 4 s per gait: events
x1.5 to x11, 1 of 16 rollouts fallen per gait). ``--c-candidates`` (default
``model``: the model's setting) are C settings judged as candidates too;
the run's ``pass`` is that of the ``--physics`` candidates.

Rollouts: ``--scenario random`` (default) draws rollouts 0, 1, 2, ... of
``--seed`` and keeps the first ``--rollouts`` of each gait, so crawl and trot
have ``--rollouts`` each; a preset (``trot-one``, ...) runs ``--rollouts``
copies of its one layout (they differ only in sensor noise, which the closed
loop does not read: a smoke check). Each lasts ``--seconds``. The candidates
run the model's solver settings. A C rollout stops at its first fall (it is
invalid; its labels do not count). ``--deadline-s``: C rollouts not done by
then are dropped from every side (the comparison stays paired), for a device
call's time limit.

Writes JSON (``--out``): the statistics of each side, each candidate's verdict
and bootstrap intervals, paired per-rollout comparisons and counts, walls;
prints a table.

CPU (a 2-core machine, shared: 16 rollouts x 4 s per gait, MJX and C 4 x 8 vs C
100 x 50: 5.8 min, 2.2 of them MJX's compile for batch 32):

    JAX_PLATFORMS=cpu python benchmarks/referee.py --rollouts 16 --seconds 4 \\
        --out /tmp/exp/referee_cpu.json

GPU box (1 GPU, 16 cores; ``benchmarks/referee_device.sh`` stage 4): at least 256
rollouts x 10 s per gait, C on 15 worker processes beside the GPU's, MJX and Warp:

    python benchmarks/referee.py --rollouts 256 --seconds 10 --physics mjx warp \\
        --workers 15 --deadline-s 500 --out $OUT/referee.json
"""

import argparse
import concurrent.futures
import json
import multiprocessing
import os
import time

import numpy as np

FIELDS = ("slip_label", "contact_true")
_WORKER = {}  # the worker process's robot, model settings


# --- the C side: one rollout per task, in worker processes on the CPU ------------------------


def _worker_init(robot_name: str, warm_params, n_steps: int) -> None:
    """Each worker: JAX on one CPU thread (before JAX loads), the robot, its programs compiled."""
    os.environ["JAX_PLATFORMS"] = "cpu"
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        flags += " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    os.environ["XLA_FLAGS"] = flags.strip()
    from jaxslip import compile_cache, robots
    from jaxslip import referee as csim

    compile_cache.enable()
    robot = _WORKER["robot"] = robots.load(robot_name)
    # compile the control step and the event count now: the rollouts' walls are the loop's
    csim.closed_loop(robot, warm_params, 2)
    no = np.zeros((1, n_steps, 4), bool)
    csim.label_counts(no, no, [True], robot.timestep_s)


def parse_solver(text: str):
    """``"model"`` -> None (the model's own); ``"ITERS:LS[:TOL]"`` -> (iters, ls, tol or None)."""
    if text == "model":
        return None
    parts = text.split(":")
    return int(parts[0]), int(parts[1]), float(parts[2]) if len(parts) > 2 else None


def c_model(robot, c_solver):
    """A C model of the robot with ``c_solver`` (``parse_solver``; None: the model's own)."""
    model = robot.mj_model()
    if c_solver is not None:
        model.opt.iterations, model.opt.ls_iterations = c_solver[0], c_solver[1]
        if c_solver[2] is not None:
            model.opt.tolerance = c_solver[2]
    return model


def solver_of(robot, c_solver) -> dict:
    opt = c_model(robot, c_solver).opt
    return {"iterations": int(opt.iterations), "ls_iterations": int(opt.ls_iterations),
            "tolerance": float(opt.tolerance)}  # fmt: skip


def c_name(robot, c_solver) -> str:
    """``c 4x8`` and the like: the name of a C MuJoCo side."""
    s = solver_of(robot, c_solver)
    return f"c {s['iterations']}x{s['ls_iterations']}" + ("" if c_solver else " (model)")


def _c_rollout(params, n_steps: int, c_solver) -> dict:
    """One rollout in the C closed loop (a worker's task): its label counts."""
    from jaxslip import referee as csim

    robot = _WORKER["robot"]
    t0 = time.perf_counter()
    out = csim.closed_loop(robot, params, n_steps, c_model(robot, c_solver), stop_when_fallen=True)
    steps = int(out["ok"].size)
    if out["valid"]:
        counts = csim.label_counts(
            out["slip_label"][None], out["contact_true"][None], [True], robot.timestep_s
        )
        counts = {k: v[0] for k, v in counts.items()}
    else:  # fell: its labels do not count
        counts = {"valid": np.False_, **{k: np.zeros(4, np.int64) for k in csim.COUNT_KEYS[1:]}}
    return {**counts, "steps": steps, "wall_s": time.perf_counter() - t0}


# --- the rollouts --------------------------------------------------------------------------


def pick_rollouts(robot, scenario: str, seed: int, per_gait: int, seconds: float) -> np.ndarray:
    """Rollout indices of ``scenario``: ``random``, the first ``per_gait`` of each gait."""
    from jaxslip import generate
    from jaxslip import referee as csim
    from jaxslip.model import scenarios

    if scenario != "random":
        return np.arange(per_gait)
    found = {g: [] for g in csim.GAITS}
    block = max(4 * per_gait, 16)
    start = 0
    while any(len(v) < per_gait for v in found.values()):
        idx = np.arange(start, start + block)
        params = scenarios.rollout_params(robot, "random", seed, idx, seconds)
        for i, g in zip(idx, generate.gait_names(params), strict=True):
            if len(found[g]) < per_gait:
                found[g].append(int(i))
        start += block
    return np.sort(np.concatenate([np.asarray(v, np.int64) for v in found.values()]))


def run_candidate(robot, physics, model, params, keys, n_steps, chunk_steps, batch) -> dict:
    """``simulate_batch`` with ``physics``, ``batch`` rollouts at a time: per-rollout counts."""
    import jax
    import jax.numpy as jnp

    from jaxslip import referee as csim
    from jaxslip.model import simulate

    mx = simulate.make_model(robot, model, physics=physics)
    n = int(keys.shape[0])
    parts = []
    t0 = time.perf_counter()
    for first in range(0, n, batch):
        rows = np.arange(first, first + batch)
        rows = np.where(rows < n, rows, first)  # the last batch padded by repeats: no recompile
        p = jax.tree.map(lambda x, rows=rows: x[jnp.asarray(rows)], params)
        out = simulate.simulate_batch(
            robot, mx, p, keys[jnp.asarray(rows)], n_steps, chunk_steps, fields=FIELDS
        )
        c = csim.label_counts(
            out["slip_label"], out["contact_true"], out["valid"], robot.timestep_s
        )
        keep = min(batch, n - first)
        parts.append({k: v[:keep] for k, v in c.items()})
        print(f"  {physics}: {first + keep}/{n} rollouts, {time.perf_counter() - t0:.0f} s",
              flush=True)  # fmt: skip
    counts = {k: np.concatenate([p[k] for p in parts]) for k in csim.COUNT_KEYS}
    return {"counts": counts, "wall_s": time.perf_counter() - t0}


def _paired(cand: dict, ref: dict, gaits: np.ndarray) -> dict:
    """Per gait: rollouts with the same valid flag, mean |events difference| per leg."""
    from jaxslip import referee as csim

    out = {}
    for g in csim.GAITS:
        sel = gaits == g
        if not sel.any():
            continue
        both = sel & cand["valid"] & ref["valid"]
        diff = np.abs(cand["events"][both] - ref["events"][both])
        out[g] = {
            "same_valid_fraction": float((cand["valid"][sel] == ref["valid"][sel]).mean()),
            "valid_on_both": int(both.sum()),
            "events_abs_diff_mean": (diff.mean(0) if both.any() else np.zeros(4)).tolist(),
        }
    return out


REFEREE = "100:50:1e-12"  # a converged C solve (benchmarks/solver_agreement.py's REFERENCE)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--scenario", default="random")
    ap.add_argument("--rollouts", type=int, default=4, help="per gait")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--physics", nargs="*", default=None,
                    help="candidates (default: mjx, and warp where it imports)")  # fmt: skip
    ap.add_argument("--referee", default=REFEREE,
                    help="the C referee's solver, ITERS:LS[:TOL] or model")  # fmt: skip
    ap.add_argument(
        "--c-candidates",
        nargs="*",
        default=["model"],
        help="C MuJoCo settings judged as candidates too (ITERS:LS[:TOL] or model)",
    )
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--batch", type=int, default=None, help="candidate rollouts at once (all)")
    ap.add_argument("--chunk-steps", type=int, default=1000)
    ap.add_argument("--tol", type=float, default=None)
    ap.add_argument("--valid-pp", type=float, default=None)
    ap.add_argument("--boot", type=int, default=500)
    ap.add_argument("--deadline-s", type=float, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    from jaxslip import compile_cache

    compile_cache.enable()
    import jax

    from jaxslip import data, generate, robots
    from jaxslip import referee as csim
    from jaxslip.model import physics as phys
    from jaxslip.model import scenarios

    tol = csim.TOLERANCE if args.tol is None else args.tol
    valid_pp = csim.VALID_PP if args.valid_pp is None else args.valid_pp
    if args.physics is None:
        args.physics = ["mjx"] + ([] if phys.warp_missing() else ["warp"])
    for p in args.physics:
        phys.check(p)
    robot = robots.load(args.robot)
    referee = parse_solver(args.referee)
    c_sides = {c_name(robot, referee): referee}
    for text in args.c_candidates:
        c_sides.setdefault(c_name(robot, parse_solver(text)), parse_solver(text))
    ref_name = next(iter(c_sides))
    n_steps = int(round(args.seconds / robot.timestep_s))
    chunk = min(args.chunk_steps, n_steps)
    if n_steps % chunk:
        raise SystemExit(f"--seconds: {n_steps} steps, not a multiple of --chunk-steps {chunk}")
    indices = pick_rollouts(robot, args.scenario, args.seed, args.rollouts, args.seconds)
    params = scenarios.rollout_params(robot, args.scenario, args.seed, indices, args.seconds)
    keys = scenarios.sim_keys(args.seed, indices)
    gaits = generate.gait_names(params)
    n = indices.size
    print(f"{n} rollouts ({', '.join(f'{(gaits == g).sum()} {g}' for g in csim.GAITS)}) x "
          f"{args.seconds} s of {args.scenario}, seed {args.seed}; referee {ref_name}; C on "
          f"{args.workers} workers: {list(c_sides)}; candidates {args.physics}",
          flush=True)  # fmt: skip

    # C first, in the workers, rollout by rollout (every C side of a rollout together); the
    # candidates meanwhile, here
    one = [jax.tree.map(lambda x, i=i: np.asarray(x[i]), params) for i in range(n)]
    pool = concurrent.futures.ProcessPoolExecutor(
        args.workers, mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init, initargs=(args.robot, one[0], n_steps),
    )  # fmt: skip
    t_c = time.perf_counter()
    futures = {pool.submit(_c_rollout, p, n_steps, solver): (name, i)
               for i, p in enumerate(one) for name, solver in c_sides.items()}  # fmt: skip

    model = robot.mj_model()  # the candidates' solver: the model's
    runs = {}
    for p in args.physics:
        print(f"{p}: {n} rollouts", flush=True)
        runs[p] = run_candidate(robot, p, model, params, keys, n_steps, chunk, args.batch or n)
        print(f"{p}: {runs[p]['wall_s']:.1f} s", flush=True)

    c_rows = {name: [None] * n for name in c_sides}
    remaining = None
    if args.deadline_s is not None:
        remaining = max(args.deadline_s - (time.perf_counter() - t_start), 0.0)
    total = len(futures)
    try:
        for k, f in enumerate(concurrent.futures.as_completed(futures, timeout=remaining)):
            name, i = futures[f]
            c_rows[name][i] = f.result()
            if (k + 1) % max(total // 10, 1) == 0 or k + 1 == total:
                print(f"  C: {k + 1}/{total} rollouts, {time.perf_counter() - t_c:.0f} s",
                      flush=True)  # fmt: skip
    except concurrent.futures.TimeoutError:
        print("deadline: C rollouts not done are dropped from every side", flush=True)
    pool.shutdown(wait=False, cancel_futures=True)
    c_wall = time.perf_counter() - t_c
    done = np.array([all(c_rows[name][i] is not None for name in c_sides) for i in range(n)])
    if not done.any():
        raise SystemExit("no C rollout finished before the deadline")
    g_done = gaits[done]
    counts = {}
    c_info = {}
    for name, rows in c_rows.items():
        rows = [r for r, d in zip(rows, done, strict=True) if d]
        counts[name] = {**{k: np.stack([r[k] for r in rows]) for k in csim.COUNT_KEYS},
                        "gait": g_done}  # fmt: skip
        steps = int(sum(r["steps"] for r in rows))
        cpu_s = sum(r["wall_s"] for r in rows)
        c_info[name] = {"steps_run": steps, "cpu_s_per_step": cpu_s / max(steps, 1)}
    for p, run in runs.items():
        counts[p] = {**{k: v[done] for k, v in run["counts"].items()}, "gait": g_done}
    ref = counts[ref_name]
    ref_stats = csim.label_statistics(ref)
    cand_names = list(runs) + [name for name in c_sides if name != ref_name]
    boot = csim.paired_bootstrap({c: counts[c] for c in cand_names}, ref, args.boot, seed=0)
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "versions": data.versions(),
        "device": data.device_info(),
        "robot": robot.ref,
        "scenario": args.scenario,
        "seed": args.seed,
        "seconds": args.seconds,
        "rollouts_per_gait": args.rollouts,
        "rollouts_compared": int(done.sum()),
        "tolerance": tol,
        "valid_pp": valid_pp,
        "referee": {
            "name": ref_name,
            "what": "C MuJoCo closed loop (jaxslip.model.csim.closed_loop), float64",
            "solver": solver_of(robot, referee),
            "workers": args.workers,
            "c_wall_s": c_wall,
            **c_info[ref_name],
            "statistics": ref_stats,
        },
        "reference_noise": boot["reference_noise"],
        "candidates": {},
        "per_rollout": {"index": indices[done].tolist(), "gait": g_done.tolist()},
        "pass": True,
    }
    for name in cand_names:
        stats = csim.label_statistics(counts[name])
        verdict = csim.referee_verdict(stats, ref_stats, tol, valid_pp)
        entry = {"statistics": stats, "verdict": verdict, "bootstrap": boot["candidates"][name],
                 "paired": _paired(counts[name], ref, g_done)}  # fmt: skip
        if name in runs:
            entry.update(physics=name, wall_s=runs[name]["wall_s"])
        else:
            entry.update(physics="c", solver=solver_of(robot, c_sides[name]), **c_info[name])
        result["candidates"][name] = entry
        if name in runs:  # the verdict asked for: the simulator's physics against C
            result["pass"] = result["pass"] and verdict["pass"]
    for name, c in counts.items():
        result["per_rollout"][name] = {k: np.asarray(c[k]).tolist() for k in csim.COUNT_KEYS}
    result["wall_s"] = time.perf_counter() - t_start
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    print_table(result)
    return 0


def _r(x, ci=None) -> str:
    s = "inf" if x is None else f"{x:.2f}"
    if ci is not None:
        lo, hi = ("inf" if v is None else f"{v:.2f}" for v in ci)
        s += f" [{lo}, {hi}]"
    return s


def print_table(result: dict) -> None:
    """The verdict table: per candidate, gait and leg, C's value, the candidate's, ratio [CI]."""
    from jaxslip import referee as csim

    ref = result["referee"]
    print(f"\nreferee: {ref['name']} (tolerance {ref['solver']['tolerance']:g}), "
          f"{result['rollouts_compared']} rollouts x {result['seconds']} s; rule: ratios within "
          f"±{100 * result['tolerance']:.0f} %, valid within {result['valid_pp']} pp")  # fmt: skip
    for name, c in result["candidates"].items():
        v = c["verdict"]
        print(f"\n{name} vs {ref['name']}: {'PASS' if v['pass'] else 'FAIL'}")
        for g, st in ref["statistics"].items():
            cs, vg, b, noise = (c["statistics"][g], v["gaits"][g], c["bootstrap"][g],
                                result["reference_noise"][g])  # fmt: skip
            print(f"  {g} ({st['rollouts']} rollouts): valid {100 * st['valid_fraction']:.1f} % / "
                  f"{100 * cs['valid_fraction']:.1f} % ({vg['valid_fraction_diff_pp']:+.1f} pp)"
                  f"{'' if vg['pass'] else '  FAIL'}")  # fmt: skip
            ci = "ratio [95 % CI]"
            print(f"    leg {'slip C':>8s} {'relSE':>6s} {'slip':>8s} {ci:>22s}"
                  f" {'ev C':>6s} {'relSE':>6s} {'ev':>6s} {ci:>22s}")  # fmt: skip
            for i, leg in enumerate(csim.LEGS):
                print(f"    {leg:3s} {st['slip_fraction'][i]:8.4f}"
                      f" {noise['slip_fraction_rel_se'][i]:6.2f} {cs['slip_fraction'][i]:8.4f}"
                      f" {_r(vg['slip_fraction_ratio'][i], b['slip_fraction_ratio_ci95'][i]):>22s}"
                      f" {st['events_per_rollout'][i]:6.2f} {noise['events_rel_se'][i]:6.2f}"
                      f" {cs['events_per_rollout'][i]:6.2f}"
                      f" {_r(vg['events_ratio'][i], b['events_ratio_ci95'][i]):>22s}")  # fmt: skip
    print()
    for name, c in result["candidates"].items():
        fails = [f"{g}: {f}" for g, e in c["verdict"]["gaits"].items() for f in e["failures"]]
        print(
            f"{name} vs {ref['name']}: {'PASS' if c['verdict']['pass'] else 'FAIL'}"
            + ("" if not fails else f" ({len(fails)} fails: " + "; ".join(fails) + ")")
        )
    walls = ", ".join(f"{n}: {c['wall_s']:.0f} s" for n, c in result["candidates"].items()
                      if "wall_s" in c)  # fmt: skip
    print(
        f"C: {ref['c_wall_s']:.0f} s wall on {ref['workers']} workers, "
        f"{1e3 * ref['cpu_s_per_step']:.2f} ms per step; {walls}; total "
        f"{result['wall_s']:.0f} s"
    )


if __name__ == "__main__":
    raise SystemExit(main())
