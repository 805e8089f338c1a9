"""Simulation speed and walking success (issue 3).

Measures, in one process:

* physics steps/s of the *full* rollout (planner, controller, per-foot patch
  friction, sensors with noise, labels, everything recorded) for the
  ``random`` scenario at several batch sizes; compile time apart; peak device
  memory;
* C MuJoCo (``mujoco.rollout``, N threads) on the same model with the MJX
  rollout's torques replayed open-loop, same number of steps;
* walking success: ``--walk`` randomised rollouts per gait on uniform ground
  (no ice, mu ~ U(0.6, 1.2)) for ``--walk-seconds``, and their slip-label
  fraction (false slips on non-slippery ground).

Writes JSON to ``--out`` and prints a table. Usage (GPU):

    python benchmarks/bench_simulate.py --batches 1024 4096 8192 --walk 1024 --out bench.json
"""

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np


def _sync(tree):
    jax.block_until_ready(tree)
    return tree


def peak_memory_gib():
    try:
        stats = jax.devices()[0].memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU backends have no stats
        return None
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 2**30


def throughput(mx, batch, chunk, repeats, seed=0):
    from jaxslip.model import scenarios, simulate

    idx = np.arange(batch)
    params = scenarios.rollout_params("random", seed, idx, seconds=10.0)
    keys = scenarios.sim_keys(seed, idx)
    state = jax.device_put(simulate.init_batch(mx, params, keys), jax.devices()[0])
    t0 = time.perf_counter()
    compiled = simulate.run_chunk_batch.lower(mx, params, state, chunk).compile()
    compile_s = time.perf_counter() - t0
    state, rec = _sync(compiled(mx, params, state))  # warm-up (also leaves the standing phase)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, rec = _sync(compiled(mx, params, state))
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    host = jax.device_get(rec)
    transfer_s = time.perf_counter() - t0
    best = min(times)
    return (
        {
            "batch": batch,
            "chunk_steps": chunk,
            "compile_s": compile_s,
            "chunk_s_best": best,
            "chunk_s_median": float(np.median(times)),
            "steps_per_s": batch * chunk / best,
            "steps_per_s_median": batch * chunk / float(np.median(times)),
            "record_bytes_per_chunk": int(sum(x.nbytes for x in jax.tree.leaves(host))),
            "device_to_host_s": transfer_s,
            "peak_memory_gib": peak_memory_gib(),
        },
        host,
        state,
    )


def bare_physics(mx, batch, chunk, repeats):
    """Baseline in the same run: ``mjx.step`` alone (constant torques, no planner,
    controller, friction lookup, sensors or recording) from the standing pose."""
    from mujoco import mjx

    from jaxslip.model import hyq, simulate

    data = simulate._standing_data()
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), data)
    ctrl = jnp.broadcast_to(jnp.asarray(hyq.Q_NOMINAL * 0.0, jnp.float32), (batch, 12))
    data = data.replace(ctrl=ctrl)

    @jax.jit
    def run(d):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(mx, d), None

        return jax.lax.scan(body, d, None, length=chunk)[0]

    t0 = time.perf_counter()
    compiled = run.lower(data).compile()
    compile_s = time.perf_counter() - t0
    data = _sync(compiled(data))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        data = _sync(compiled(data))
        times.append(time.perf_counter() - t0)
    return {"batch": batch, "compile_s": compile_s, "steps_per_s": batch * chunk / min(times)}


def c_rollout(host_rec, state, n_threads, n_rollouts):
    """C MuJoCo open-loop replay of the recorded torques from the recorded start states."""
    import mujoco
    from mujoco import rollout

    from jaxslip.model import hyq

    model = hyq.hyq_model()
    n = min(n_rollouts, host_rec.tau.shape[0])
    tau = np.asarray(host_rec.tau[:n], np.float64)  # (n, T, 12)
    qpos0 = np.concatenate(
        [host_rec.base_pos_w[:n, 0], host_rec.base_quat_w[:n, 0], host_rec.q[:n, 0]], axis=-1
    )
    d = mujoco.MjData(model)
    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((n, nstate))
    for i in range(n):
        d.qpos[:] = qpos0[i]
        d.qvel[:] = 0.0
        mujoco.mj_getState(model, d, init[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    datas = [mujoco.MjData(model) for _ in range(n_threads)]
    rollout.rollout(model, datas, init[:2], tau[:2, :10])  # warm-up, thread pool
    t0 = time.perf_counter()
    rollout.rollout(model, datas, init, tau)
    wall = time.perf_counter() - t0
    return {
        "rollouts": n,
        "steps": int(tau.shape[1]),
        "threads": n_threads,
        "wall_s": wall,
        "steps_per_s": n * tau.shape[1] / wall,
    }


def walking(mx, n_per_gait, seconds, chunk, seed=1):
    """Success rate per gait on uniform non-slippery ground, randomised gait parameters."""
    from jaxslip.model import gait, scenarios, simulate

    n = 2 * n_per_gait
    idx = np.arange(n)
    params = scenarios.rollout_params("random", seed, idx, seconds=seconds)
    is_trot = np.arange(n) < n_per_gait
    g = params.gait._replace(
        gait=jnp.where(is_trot, gait.TROT, gait.CRAWL).astype(jnp.int32),
    )
    # speeds from the gait's own range (the random draw picked one gait per rollout)
    rng = np.random.default_rng(seed)
    r = scenarios.RandomRanges()
    speed = np.where(is_trot, rng.uniform(*r.trot_speed_mps, n), rng.uniform(*r.crawl_speed_mps, n))
    period = np.where(is_trot, rng.uniform(*r.trot_period_s, n), rng.uniform(*r.crawl_period_s, n))
    height = np.where(
        is_trot, rng.uniform(*r.trot_step_height_m, n), rng.uniform(*r.crawl_step_height_m, n)
    )
    vel = np.asarray(g.vel_cmd_b).copy()
    vel[:, 0] = speed
    vel[~is_trot, 1] *= 0.2
    g = g._replace(
        vel_cmd_b=jnp.asarray(vel, jnp.float32),
        period_s=jnp.asarray(period, jnp.float32),
        step_height_m=jnp.asarray(height, jnp.float32),
    )
    t = params.terrain._replace(patch_active=jnp.zeros_like(params.terrain.patch_active))
    params = params._replace(gait=g, terrain=t)
    keys = scenarios.sim_keys(seed, idx)
    n_steps = int(seconds * 1000)
    t0 = time.perf_counter()
    state = jax.device_put(simulate.init_batch(mx, params, keys), jax.devices()[0])
    upright = np.ones(n, bool)
    slip = np.zeros((n, 4))
    stance = np.zeros((n, 4))
    done = 0
    while done < n_steps:
        state, rec = simulate.run_chunk_batch(mx, params, state, chunk)
        rec = jax.device_get(rec)
        ok = np.asarray(
            jax.vmap(jax.vmap(simulate._upright))(
                jnp.asarray(rec.base_quat_w), jnp.asarray(rec.base_pos_w[..., 2])
            )
        )
        upright &= ok.all(axis=1) & np.isfinite(rec.base_pos_w).all(axis=(1, 2))
        if done >= 1000:  # after the start transient
            slip += rec.slip_label.sum(1)
            stance += rec.contact_true.sum(1)
        done += chunk
    wall = time.perf_counter() - t0
    out = {"seconds": seconds, "rollouts_per_gait": n_per_gait, "wall_s": wall}
    for name, sel in (("trot", is_trot), ("crawl", ~is_trot)):
        out[name] = {
            "success_rate": float(upright[sel].mean()),
            "fallen": int((~upright[sel]).sum()),
            "slip_label_fraction_of_contact_per_leg": (
                slip[sel & upright].sum(0) / np.maximum(stance[sel & upright].sum(0), 1)
            ).tolist(),
        }
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="*", default=[16])
    parser.add_argument("--chunk", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--c-threads", type=int, default=os.cpu_count())
    parser.add_argument("--c-rollouts", type=int, default=256)
    parser.add_argument("--bare", type=int, nargs="*", default=[], help="bare mjx.step batches")
    parser.add_argument("--walk", type=int, default=0, help="rollouts per gait (0: skip)")
    parser.add_argument("--walk-seconds", type=float, default=10.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from jaxslip import data
    from jaxslip.model import simulate

    mx = simulate.make_model()
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "versions": data.versions(),
        "device": data.device_info(),
        "throughput": [],
    }
    result["bare_physics"] = []
    for b in args.bare:
        r = bare_physics(mx, b, args.chunk, args.repeats)
        result["bare_physics"].append(r)
        print(json.dumps(r), flush=True)
    host = None
    for b in args.batches:
        r, h, _ = throughput(mx, b, args.chunk, args.repeats)
        result["throughput"].append(r)
        print(json.dumps(r), flush=True)
        if host is None:
            host = h
    if host is not None and args.c_rollouts > 0:
        result["c_mujoco"] = c_rollout(host, None, args.c_threads, args.c_rollouts)
        print(json.dumps(result["c_mujoco"]), flush=True)
    if args.walk:
        result["walking"] = walking(mx, args.walk, args.walk_seconds, args.chunk)
        print(json.dumps(result["walking"]), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    print("\nbatch  compile_s  steps/s(best)  peak_GiB")
    for r in result["throughput"]:
        print(
            f"{r['batch']:6d} {r['compile_s']:9.1f} {r['steps_per_s']:14.0f}  "
            f"{r['peak_memory_gib']}"
        )
    if "c_mujoco" in result:
        c = result["c_mujoco"]
        print(f"C MuJoCo rollout ({c['threads']} threads): {c['steps_per_s']:.0f} steps/s")


if __name__ == "__main__":
    main()
