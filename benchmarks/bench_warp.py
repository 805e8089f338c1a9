"""The full rollout on MuJoCo Warp against MJX (issue 24): throughput, labels, reproducibility.

Measures, in one process, on the first device, through the library (``simulate.make_model(robot,
physics=...)``, ``simulate.init_batch``, ``simulate.chunk_runner``: planner, controller,
per-foot patch friction, sensors with noise, labels, the record of ``generate.RECORD_DEFAULT``),
for each implementation in ``--physics`` (default: warp mjx):

1. *Throughput* of the full rollout of ``random`` (seed 0) against batch size (``--batches``):
   ``--chunk`` steps per timed call, best and median of ``--repeats`` calls after one warm-up
   call, each from the last one's state (the warm-up of Warp's first program also loads
   Warp's kernels: ``first_call_s``); compile time apart; peak device memory.
2. *Bare physics* at ``--bare`` worlds: vmapped ``mjx.step`` of the same model from the
   standing pose, zero control (as ``bench_simulate.py --bare``), same process: full/bare.
3. *Reproducibility*: the ``--repro`` batch's first 5 chunks run twice from the same start
   state; every recorded array compared bit for bit (Warp fills its contact list with
   atomics: is the rollout still the same from run to run?).
4. *Label study* (BENCHMARKS.md "Solver settings"): ``--study`` rollouts x ``--study-seconds``
   of ``random`` (seed 1; the same rollouts for each implementation), 1000-step chunks:
   valid fraction per gait, per gait and leg the slip-label fraction of true-contact samples
   and SPEC §8 events per valid rollout, and the rule: each within ±``--tol`` (10 %) of MJX's,
   the valid fraction within ``--valid-pp`` (1) percentage point. Per-rollout counts go to
   ``--study-out`` (npz, the format of ``solver_labels.py``: ``python
   benchmarks/solver_labels.py STUDY.npz --ref mjx`` adds paired bootstrap intervals).

Every program is compiled first (lowered in this thread, each compiled in a thread as soon as
it is lowered; Warp's first call, which loads its kernels, overlaps the remaining compiles),
then timed one at a time. The JSON (``--out``) is rewritten after every stage, so a run stopped
at its time limit keeps what it finished; ``--budget-s`` skips the stages that would start
after it.

GPU (one H100, about 5-7 minutes with a cold cache; warp-lang and mujoco 3.17 installed):

    python benchmarks/bench_warp.py --batches 1024 4096 8192 16384 65536 --bare 8192 \\
        --repro 1024 --study 4096 --out $OUT/bench_warp.json --study-out $OUT/study.npz

CPU check (minutes; Warp's kernels compile once, about 84 s, into the cache):

    python benchmarks/bench_warp.py --batches 2 --chunk 20 --repeats 1 --bare 2 --repro 2 \\
        --study 2 --study-seconds 0.05 --study-chunk 25 --out /tmp/bench_warp_cpu.json
"""

import argparse
import concurrent.futures
import datetime
import importlib.metadata
import json
import os
import pathlib
import platform
import subprocess
import sys
import time
import traceback

import numpy as np

LEGS = ("LF", "RF", "LH", "RH")
STUDY_FIELDS = ("slip_label", "contact_true")


def versions() -> dict:
    import jax

    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "warp-lang", "numpy",
                 "jax-cuda12-plugin", "jax-cuda13-plugin"):  # fmt: skip
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    dev = jax.devices()[0]
    out["device"] = f"{dev.platform}: {getattr(dev, 'device_kind', '')}"
    try:
        smi = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True, text=True, timeout=20,
        )  # fmt: skip
        if smi.returncode == 0:
            out["nvidia_smi"] = smi.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    try:
        out["git"] = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10,
            cwd=pathlib.Path(__file__).resolve().parents[1],
        ).stdout.strip()  # fmt: skip
    except OSError:
        pass
    return out


def peak_gib():
    import jax

    try:
        stats = jax.devices()[0].memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU backends have no stats
        return None
    return stats.get("peak_bytes_in_use", 0) / 2**30


class Full:
    """One (physics, batch) full-rollout program of ``random`` and its start state."""

    def __init__(self, robot, physics, batch, chunk, fields, seed=0, seconds=10.0):
        from jaxslip.model import scenarios, simulate

        self.robot, self.physics, self.batch, self.chunk = robot, physics, batch, chunk
        self.mx = simulate.make_model(robot, physics=physics)
        idx = np.arange(batch)
        self.params = scenarios.rollout_params(robot, "random", seed, idx, seconds)
        keys = scenarios.sim_keys(seed, idx)
        self.state0 = simulate.init_batch(robot, self.mx, self.params, keys)
        t0 = time.perf_counter()
        fn = simulate.chunk_runner(self.mx)
        self.lowered = fn.lower(robot, self.mx, self.params, self.state0, chunk, fields=fields)
        self.result = {"physics": physics, "batch": batch, "chunk_steps": chunk,
                       "lower_s": time.perf_counter() - t0}  # fmt: skip

    def compile(self):
        t0 = time.perf_counter()
        self.compiled = self.lowered.compile()
        self.result["compile_s"] = self.result["lower_s"] + time.perf_counter() - t0
        return self

    def __call__(self, state):
        return self.compiled(self.mx, self.params, state)


def throughput(job: Full, repeats: int) -> dict:
    import jax

    state, times = job.state0, []
    ok = None
    for k in range(1 + repeats):
        t0 = time.perf_counter()
        state, rec, ok = job(state)
        jax.block_until_ready((state, rec, ok))
        dt = time.perf_counter() - t0
        if k == 0:
            job.result["first_call_s"] = dt
        else:
            times.append(dt)
        del rec
    best, med = min(times), float(np.median(times))
    steps = job.batch * job.chunk
    job.result.update(
        chunk_s_best=best, chunk_s_median=med, steps_per_s=steps / best,
        steps_per_s_median=steps / med, valid_fraction_after=float(np.asarray(ok).all(1).mean()),
        peak_memory_gib=peak_gib(),
    )  # fmt: skip
    return job.result


def reproducibility(job: Full, n_chunks: int = 5) -> dict:
    """Two runs of ``n_chunks`` chunks from the same start state, compared bit for bit."""
    import jax

    runs = []
    for _ in range(2):
        state, recs = job.state0, []
        for _ in range(n_chunks):
            state, rec, ok = job(state)
            recs.append(jax.device_get((rec, ok)))
        runs.append(recs)
    fields = {}
    for key in runs[0][0][0]:
        a = np.concatenate([r[0][key] for r in runs[0]], axis=1)
        b = np.concatenate([r[0][key] for r in runs[1]], axis=1)
        diff = a != b
        rollouts = diff.reshape(diff.shape[0], -1).any(1)
        entry = {"equal": bool(not diff.any()), "rollouts_differing": int(rollouts.sum())}
        if diff.any():
            entry["first_step_differing"] = int(np.argmax(diff.reshape(*diff.shape[:2], -1)
                                                         .any(-1).any(0)))  # fmt: skip
            if a.dtype != bool:
                entry["max_abs_diff"] = float(np.nanmax(np.abs(a.astype(float) - b)))
        fields[key] = entry
    return {
        "physics": job.physics, "batch": job.batch, "steps": n_chunks * job.chunk,
        "all_equal": all(v["equal"] for v in fields.values()), "fields": fields,
    }  # fmt: skip


def bare(robot, physics, batch, chunk, repeats):
    """Vmapped ``mjx.step`` of the rollout's model from the standing pose, zero control."""
    import jax
    import jax.numpy as jnp

    from jaxslip.model import physics as phys
    from jaxslip.model import simulate
    from jaxslip.model._mjx import mjx

    mx = simulate.make_model(robot, physics=physics)
    d1 = simulate._standing_data(robot, phys.data_sizes(robot, mx, batch))
    d = jax.jit(lambda k: jax.vmap(lambda _: d1.replace(ctrl=jnp.zeros_like(d1.ctrl)))(k))(
        jnp.arange(batch)
    )

    def run(mx, d):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(mx, d), None

        with jax.default_matmul_precision(simulate.MATMUL_PRECISION):
            return jax.lax.scan(body, d, None, length=chunk)[0]

    t0 = time.perf_counter()
    fn = jax.jit(run, compiler_options=phys.compiler_options(mx)).lower(mx, d).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for k in range(1 + repeats):
        t0 = time.perf_counter()
        d = jax.block_until_ready(fn(mx, d))
        if k:
            times.append(time.perf_counter() - t0)
    return {"physics": physics, "batch": batch, "chunk_steps": chunk, "compile_s": compile_s,
            "steps_per_s": batch * chunk / min(times),
            "steps_per_s_median": batch * chunk / float(np.median(times))}  # fmt: skip


def study(job: Full, n_chunks: int) -> dict:
    """Per rollout: valid, slip and contact samples per leg, SPEC §8 events per leg."""
    import jax
    import jax.numpy as jnp

    from jaxslip.detect import metrics

    dt = job.robot.timestep_s

    @jax.jit
    def chunk_stats(rec, ok):
        return (ok.all(axis=1), rec["slip_label"].sum(1, dtype=jnp.int32),
                rec["contact_true"].sum(1, dtype=jnp.int32))  # fmt: skip

    @jax.jit
    def events(slip):
        ev = jax.vmap(jax.vmap(lambda s: metrics.slip_events(s, dt), in_axes=1, out_axes=1))(slip)
        starts = ev & ~jnp.concatenate([jnp.zeros_like(ev[:, :1]), ev[:, :-1]], axis=1)
        return starts.sum(1, dtype=jnp.int32)

    t0 = time.perf_counter()
    n = job.batch
    valid = np.ones(n, bool)
    slip = np.zeros((n, 4), np.int64)
    contact = np.zeros((n, 4), np.int64)
    labels = []
    state = job.state0
    for _ in range(n_chunks):
        state, rec, ok = job(state)
        o, s, c = chunk_stats(rec, ok)
        labels.append(rec["slip_label"])
        valid &= np.asarray(o)
        slip += np.asarray(s)
        contact += np.asarray(c)
        del rec
    ev = np.asarray(events(jnp.concatenate(labels, axis=1)))
    return {"valid": valid, "slip_samples": slip, "contact_samples": contact, "events": ev,
            "wall_s": time.perf_counter() - t0}  # fmt: skip


def compare_study(per, is_trot, ref, tol, valid_pp) -> dict:
    """Per gait and leg: each implementation's label statistics and their ratio to ``ref``'s."""
    out = {"ref": ref, "tolerance": tol, "valid_pp": valid_pp, "physics": {}}
    for name, s in per.items():
        entry = {"pass": True}
        for gait, sel in (("crawl", ~is_trot), ("trot", is_trot)):
            if not sel.any():
                entry[gait] = {"rollouts": 0}
                continue

            def stats(x, sel=sel):
                v = sel & x["valid"]
                frac = x["slip_samples"][v].sum(0) / np.maximum(x["contact_samples"][v].sum(0), 1)
                ev = x["events"][v].sum(0) / max(int(v.sum()), 1)
                return frac, ev, float(x["valid"][sel].mean())

            frac, ev, val = stats(s)
            rfrac, rev, rval = stats(per[ref])
            with np.errstate(divide="ignore", invalid="ignore"):
                r_frac = np.where(rfrac > 0, frac / rfrac, np.where(frac > 0, np.inf, 1.0))
                r_ev = np.where(rev > 0, ev / rev, np.where(ev > 0, np.inf, 1.0))
            ok = bool(np.all(np.abs(r_frac - 1) <= tol) and np.all(np.abs(r_ev - 1) <= tol)
                      and abs(val - rval) * 100 <= valid_pp)  # fmt: skip
            entry["pass"] = entry["pass"] and ok
            entry[gait] = {
                "rollouts": int(sel.sum()), "valid_fraction": val, "valid_fraction_ref": rval,
                "slip_fraction_of_contact": frac.tolist(), "slip_fraction_ref": rfrac.tolist(),
                "slip_fraction_ratio": [None if not np.isfinite(x) else float(x) for x in r_frac],
                "events_per_valid_rollout": ev.tolist(), "events_ref": rev.tolist(),
                "events_ratio": [None if not np.isfinite(x) else float(x) for x in r_ev],
                "events_total": s["events"][sel & s["valid"]].sum(0).tolist(),
                "pass": ok,
            }  # fmt: skip
        same = (s["valid"] == per[ref]["valid"]) & np.all(s["events"] == per[ref]["events"], 1)
        entry["rollouts_with_the_same_valid_and_event_counts"] = float(same.mean())
        out["physics"][name] = entry
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--physics", nargs="*", default=["warp", "mjx"])
    p.add_argument("--batches", type=int, nargs="*", default=[1024, 4096, 8192, 16384, 65536])
    p.add_argument("--chunk", type=int, default=200, help="steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--bare", type=int, nargs="*", default=[8192], help="bare physics batches")
    p.add_argument("--repro", type=int, default=1024, help="reproducibility batch (0: skip)")
    p.add_argument("--study", type=int, default=4096, help="label study rollouts (0: skip)")
    p.add_argument("--study-seconds", type=float, default=10.0)
    p.add_argument("--study-chunk", type=int, default=1000)
    p.add_argument("--tol", type=float, default=0.10)
    p.add_argument("--valid-pp", type=float, default=1.0)
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1))
    p.add_argument("--budget-s", type=float, default=440.0, help="no stage starts after this")
    p.add_argument("--out", default=None)
    p.add_argument("--study-out", default=None)
    args = p.parse_args(argv)
    t_start = time.perf_counter()

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    from jaxslip import compile_cache, generate, robots
    from jaxslip.model import physics as phys

    cache = compile_cache.enable()  # JAXSLIP_CACHE_DIR; Warp's kernels in its warp/ folder
    for name in args.physics:
        phys.check(name)
    robot = robots.load("hyq")
    fields = generate.RECORD_DEFAULT
    result = {
        "what": "full rollout, MuJoCo Warp vs MJX (benchmarks/bench_warp.py)",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "argv": sys.argv[1:] if argv is None else argv, "args": vars(args),
        "versions": versions(), "cache": str(cache), "record_fields": list(fields),
        "throughput": [], "bare": [], "skipped": [],
    }  # fmt: skip
    print(json.dumps(result["versions"]), flush=True)

    def save():
        result["elapsed_s"] = time.perf_counter() - t_start
        if args.out:
            pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(args.out).write_text(json.dumps(result, indent=1, default=str))

    def over(stage):
        if time.perf_counter() - t_start > args.budget_s:
            result["skipped"].append(stage)
            print(f"skipped {stage}: past --budget-s", flush=True)
            save()
            return True
        return False

    # lower here, one program after another (tracing registers Warp's FFI targets); each is
    # compiled in a thread as soon as it is lowered
    import jax

    t0 = time.perf_counter()
    jobs, futures, failed = {}, {}, {}
    pool = concurrent.futures.ThreadPoolExecutor(args.workers)
    for name in args.physics:
        specs = [
            (("full", name, b), (b, args.chunk, fields, 0, 10.0)) for b in sorted(args.batches)
        ]
        if args.study:
            study_spec = (args.study, args.study_chunk, STUDY_FIELDS, 1, args.study_seconds)
            specs.append((("study", name, args.study), study_spec))
        for key, spec in specs:
            try:
                jobs[key] = Full(robot, name, *spec)
                futures[key] = pool.submit(jobs[key].compile)
            except Exception as e:  # noqa: BLE001
                traceback.print_exc()
                failed[key] = repr(e)
    result["lower_wall_s"] = time.perf_counter() - t0
    # Warp loads (on a fresh machine: compiles) its kernels at its first call: make that call
    # while the other programs compile
    warp_keys = sorted((k for k in futures if k[:2] == ("full", "warp")), key=lambda k: k[2])
    if warp_keys:
        k = warp_keys[0]
        try:
            futures[k].result()
            t1 = time.perf_counter()
            jax.block_until_ready(jobs[k](jobs[k].state0))
            result["warp_first_call_s"] = time.perf_counter() - t1
            print(f"Warp's first call ({k[2]} worlds): {result['warp_first_call_s']:.1f} s",
                  flush=True)  # fmt: skip
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            result["warp_first_call_error"] = repr(e)
    for key, f in futures.items():
        try:
            job = f.result()
            print(f"compiled {key[0]} {key[1]} {key[2]}: {job.result['compile_s']:.1f} s",
                  flush=True)  # fmt: skip
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            failed[key] = repr(e)
    pool.shutdown()
    for key, why in failed.items():
        jobs.pop(key, None)
        result["throughput" if key[0] == "full" else "skipped"].append(
            {"physics": key[1], "batch": key[2], "stage": key[0], "error": why}
        )
    result["compile_wall_s"] = time.perf_counter() - t0
    save()

    # 1. throughput, each implementation from its smallest batch
    for name in args.physics:
        for b in sorted(args.batches):
            if ("full", name, b) not in jobs or over(f"throughput {name} {b}"):
                continue
            try:
                r = throughput(jobs[("full", name, b)], args.repeats)
                print(f"full {name} {b}: {r['steps_per_s'] / 1e6:.3f} M steps/s (median "
                      f"{r['steps_per_s_median'] / 1e6:.3f}), first call {r['first_call_s']:.1f} s",
                      flush=True)  # fmt: skip
            except Exception as e:  # noqa: BLE001
                traceback.print_exc()
                r = {"physics": name, "batch": b, "error": repr(e)}
            result["throughput"].append(r)
            save()
    # 3. reproducibility (before the study: cheap)
    if args.repro:
        result["reproducibility"] = []
        for name in args.physics:
            job = jobs.get(("full", name, args.repro))
            if job is None or over(f"reproducibility {name}"):
                continue
            r = reproducibility(job)
            print(f"reproducible {name} {args.repro} x {r['steps']}: {r['all_equal']}", flush=True)
            result["reproducibility"].append(r)
            save()
    # 4. label study
    if args.study:
        per = {}
        n_chunks = int(round(args.study_seconds / robot.timestep_s / args.study_chunk))
        for name in args.physics:
            if ("study", name, args.study) not in jobs or over(f"study {name}"):
                continue
            per[name] = study(jobs[("study", name, args.study)], n_chunks)
            st = per[name]
            print(f"study {name}: {st['wall_s']:.1f} s, valid {st['valid'].mean():.4f}", flush=True)
        for j in [k for k in jobs if k[0] == "study"]:
            jobs.pop(j)
        if per:
            from jaxslip.model import scenarios

            params = scenarios.rollout_params(robot, "random", 1, np.arange(args.study),
                                              args.study_seconds)  # fmt: skip
            is_trot = generate.gait_names(params) == "trot"
            ref = "mjx" if "mjx" in per else next(iter(per))
            result["study"] = {
                "rollouts": args.study, "seconds": args.study_seconds, "seed": 1,
                "wall_s": {k: v["wall_s"] for k, v in per.items()},
                **compare_study(per, is_trot, ref, args.tol, args.valid_pp),
            }  # fmt: skip
            for name, e in result["study"]["physics"].items():
                print(f"study {name} vs {ref}: {'PASS' if e['pass'] else 'FAIL'}", flush=True)
                for gait in ("crawl", "trot"):
                    g = e[gait]
                    if not g["rollouts"]:
                        continue
                    print(f"  {gait}: valid {g['valid_fraction']:.4f} (ref "
                          f"{g['valid_fraction_ref']:.4f}) slip% "
                          + " ".join(f"{100 * x:.3f}" for x in g["slip_fraction_of_contact"])
                          + " events "
                          + " ".join(f"{x:.3f}" for x in g["events_per_valid_rollout"]),
                          flush=True)  # fmt: skip
            if args.study_out:
                flat = {"is_trot": is_trot}
                for name, s in per.items():
                    for k in ("valid", "slip_samples", "contact_samples", "events"):
                        flat[f"{name}/{k}"] = s[k]
                np.savez_compressed(args.study_out, **flat)
            save()
    jobs.clear()
    # 2. bare physics, same process
    for name in args.physics:
        for b in args.bare:
            if over(f"bare {name} {b}"):
                continue
            try:
                r = bare(robot, name, b, args.chunk, args.repeats)
                print(f"bare {name} {b}: {r['steps_per_s'] / 1e6:.3f} M steps/s", flush=True)
            except Exception as e:  # noqa: BLE001
                traceback.print_exc()
                r = {"physics": name, "batch": b, "error": repr(e)}
            result["bare"].append(r)
            save()
    save()
    print()
    print(f"{'physics':8s} {'batch':>6s} {'M steps/s':>9s} {'median':>7s} {'compile':>8s} "
          f"{'1st call':>8s} {'vs mjx':>6s}")  # fmt: skip
    base = {r["batch"]: r["steps_per_s"] for r in result["throughput"]
            if r.get("physics") == "mjx" and "steps_per_s" in r}  # fmt: skip
    for r in result["throughput"]:
        if "steps_per_s" not in r:
            print(f"{r['physics']:8s} {r['batch']:6d} FAILED {r.get('error', '')[:100]}")
            continue
        vs = r["steps_per_s"] / base[r["batch"]] if r["batch"] in base else float("nan")
        print(f"{r['physics']:8s} {r['batch']:6d} {r['steps_per_s'] / 1e6:9.3f} "
              f"{r['steps_per_s_median'] / 1e6:7.3f} {r['compile_s']:8.1f} "
              f"{r['first_call_s']:8.1f} {vs:6.2f}")  # fmt: skip
    for r in result["bare"]:
        if "steps_per_s" in r:
            print(f"bare {r['physics']} {r['batch']}: {r['steps_per_s'] / 1e6:.3f} M steps/s")
    print(f"elapsed {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
