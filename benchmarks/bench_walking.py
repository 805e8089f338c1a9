"""Walking quality and success per gait (issue 14), GPU or CPU.

Simulates, one compiled chunk at a time, randomised rollouts of each gait on uniform
ground (the ``random`` scenario's gait, speed, heading, period, step height,
duty and ground friction draws, its ice patches removed) and, optionally,
``random`` rollouts with their ice, and reports per group:

* success: share of rollouts that never fall (``simulate._upright``) or
  diverge;
* trunk attitude: 99th percentile of |roll|, |pitch| and of |angle - the
  rollout's mean| [deg]; standard deviation of the roll and pitch rates
  (true angular velocity in B) [rad/s];
* trunk horizontal speed |v_xy| of the trunk origin in W, median and 99th
  percentile [m/s] (SPEC §7: the crawl moves at <= 0.05 m/s);
* foot touchdown speed: the contact point's velocity in W at the first
  step of each true contact, horizontal and vertical, median and 99th
  percentile [m/s];
* slip labels (SPEC §8) as a fraction of true contact samples, per leg: on
  uniform ground every label is a false one;
* ``random`` with ice: valid share, label fraction on and off ice, and how
  well the thesis signals separate slipping from gripping stance samples
  (AUC of low-passed ΔV̄ with m 0.3 and of ΔP, best AND-rule F1), computed
  as ``experiments/stance_gains.py`` does.

Samples before ``--skip-s`` (the stand, the speed ramp and the first steps)
are left out of every statistic except success. Each chunk runs the library's
rollout (``simulate.run_chunk``) recording only ``COMPACT_FIELDS`` and reduces
them to these quantities on the device, so it is not a throughput
measurement; ``--throughput B`` times the full rollout of the ``random``
scenario as ``bench_simulate.py`` does (compile apart, best of 3 chunks of
``--chunk`` steps after a warm-up chunk), for the package on ``PYTHONPATH``.

``--robot NAME|SPEC`` (default hyq) picks the robot; every robot-sized quantity is
the robot's (``robot.defaults``: the ``random`` ranges, the trot speed bins, which
split the robot's trot speed range in four; the fall height; the timestep).

Usage (GPU): ``python benchmarks/bench_walking.py --per-gait 1024 --ice 512
--variant k5:moment_scale_per_m=5 --variant-trot 512 --variant-ice 512
--throughput 8192 --out walking.json``; a small CPU check:
``python benchmarks/bench_walking.py --robot go1 --per-gait 4 --ice 0 --seconds 5``.
"""

import argparse
import importlib.util
import json
import pathlib
import time
import types
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

M_DV = 0.3  # ΔV̄ margin m of the thesis (eq. 4.2.3) for the separability numbers
ICE_MU = 0.3  # a foot on ground below this friction is on ice
SPEED_BINS = 4  # trot: the robot's trot speed range split in this many bins


class Compact(NamedTuple):
    """Per-step quantities kept by the walking scan (one rollout, one step)."""

    roll: jax.Array  # () trunk roll [rad]
    pitch: jax.Array  # () trunk pitch [rad]
    rate_rp_b: jax.Array  # (2,) true roll and pitch rates (angular velocity in B) [rad/s]
    speed_xy: jax.Array  # () trunk origin horizontal speed in W [m/s]
    ok: jax.Array  # () bool, upright and finite
    contact: jax.Array  # (4,) bool, true contact
    slip: jax.Array  # (4,) bool, slip label
    touchdown_vel_w: jax.Array  # (4, 2) horizontal / vertical contact-point speed at touchdown
    touchdown: jax.Array  # (4,) bool, first step of a contact
    on_ice: jax.Array  # (4,) bool, friction under the foot < 0.3
    dv_raw: jax.Array  # (4,) unfiltered ΔV̄ with m = M_DV (measured signals)
    dp_raw: jax.Array  # (4,) unfiltered ΔP [m]


def roll_pitch(quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Roll and pitch (ZYX Euler angles) of a quaternion (w, x, y, z) [rad]."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def _compact_of_record(robot, rec, prev_contact):
    """``Compact`` of one rollout's recorded chunk (T, ...) from ``run_chunk``.

    The roll and pitch rates are the gyro's (exact with ``sensors.ideal()``,
    which ``walking_params`` gives the uniform-ground groups); touchdowns need
    the contact of the step before the chunk, ``prev_contact`` (4,).
    """
    from jaxslip.model import simulate

    rec = types.SimpleNamespace(**rec)  # a run_chunk record dict
    roll, pitch = roll_pitch(rec.base_quat_w)
    finite = jnp.all(jnp.isfinite(rec.base_pos_w), -1) & jnp.all(jnp.isfinite(rec.q), -1)
    upright = jax.vmap(lambda q, h: simulate._upright(robot, q, h))
    ok = upright(rec.base_quat_w, rec.base_pos_w[:, 2]) & finite
    vd, v = rec.foot_vel_des_b, rec.foot_vel_b
    dv = jnp.sqrt((((vd - v) / (jnp.abs(vd) + M_DV)) ** 2).sum(-1))
    dp = jnp.abs(
        jnp.linalg.norm(rec.foot_pos_des_b, axis=-1) - jnp.linalg.norm(rec.foot_pos_b, axis=-1)
    )
    vel = rec.foot_vel_w
    before = jnp.concatenate([prev_contact[None], rec.contact_true[:-1]], 0)
    return Compact(
        roll=roll,
        pitch=pitch,
        rate_rp_b=rec.imu_gyro_b[:, :2],
        speed_xy=jnp.linalg.norm(rec.base_vel_w[:, :2], axis=-1),
        ok=ok,
        contact=rec.contact_true,
        slip=rec.slip_label,
        touchdown_vel_w=jnp.stack([jnp.linalg.norm(vel[..., :2], axis=-1), vel[..., 2]], -1),
        touchdown=rec.contact_true & ~before,
        on_ice=rec.foot_mu < ICE_MU,
        dv_raw=dv,
        dp_raw=dp,
    )


def _init(robot, mx, params, keys):
    from jaxslip.model import simulate

    return simulate.init_batch(robot, mx, params, keys)


# the record fields ``_compact_of_record`` reads
COMPACT_FIELDS = (
    "base_quat_w", "base_pos_w", "base_vel_w", "q", "foot_pos_b", "foot_vel_b",
    "foot_pos_des_b", "foot_vel_des_b", "foot_vel_w", "contact_true", "slip_label",
    "foot_mu", "imu_gyro_b",
)  # fmt: skip


def _compact_chunk(robot, mx, params, state, n_steps):
    """``n_steps`` of one rollout (``simulate.run_chunk``) reduced to ``Compact``."""
    from jaxslip.model import simulate

    prev = state.contact
    state, rec, _ = simulate.run_chunk(robot, mx, params, state, n_steps, fields=COMPACT_FIELDS)
    return state, _compact_of_record(robot, rec, prev)


def compile_walk(robot, mx, params, keys, chunk):
    """Compiled ``chunk``-step rollout + ``Compact`` over the batch; returns (fn, state, s)."""
    state = _init(robot, mx, params, keys)
    fn = jax.jit(
        jax.vmap(lambda p, s: _compact_chunk(robot, mx, p, s, chunk), in_axes=(0, 0)),
        donate_argnums=1,
    )
    t0 = time.perf_counter()
    compiled = fn.lower(params, state).compile()
    return compiled, state, time.perf_counter() - t0


def walking_params(
    robot, seed: int, n_per_gait: int, n_ice: int, seconds: float, variants=(), batch: int = 0
):
    """Rollout params: trot and crawl on uniform ground, then ``random`` with ice.

    Args:
      robot: the robot (its ``random`` ranges: ``RandomRanges.for_robot``).
      seed: scenario seed (rollout i of a group is rollout i of that seed).
      n_per_gait: uniform-ground rollouts per gait.
      n_ice: ``random`` rollouts with their ice.
      seconds: rollout duration.
      variants: (name, {controller field: value}, n_trot, n_ice) tuples: the
        same trot and ``random`` rollouts again with other controller values.
      batch: if larger than the groups, more ``random`` rollouts (group
        ``random_more``, indices from n_ice on) fill the batch to this size.

    Returns:
      (RolloutParams with a leading axis, keys, group names (B,)).
    """
    from jaxslip.model import scenarios

    parts, keys, groups = [], [], []

    def add(name, params, idx, ctrl=None):
        if ctrl:
            c = params.ctrl._replace(
                **{k: jnp.full_like(getattr(params.ctrl, k), v) for k, v in ctrl.items()}
            )
            params = params._replace(ctrl=c)
        parts.append(params)
        keys.append(scenarios.sim_keys(seed, idx))
        groups.extend([name] * len(idx))

    def uniform(p_trot, n):
        idx = np.arange(n)
        ranges = scenarios.RandomRanges.for_robot(robot, p_trot=p_trot)
        p = scenarios.rollout_params(robot, "random", seed, idx, seconds=seconds, ranges=ranges)
        terrain = p.terrain._replace(patch_active=jnp.zeros_like(p.terrain.patch_active))
        # noise-free sensors (the dynamics do not depend on them): the gyro
        # then reads the true angular velocity
        noise = jax.tree.map(jnp.zeros_like, p.noise)
        return p._replace(terrain=terrain, noise=noise), idx

    def ice(n, first=0):
        idx = np.arange(first, first + n)
        return scenarios.rollout_params(robot, "random", seed, idx, seconds=seconds), idx

    if n_per_gait:
        add("trot", *uniform(1.0, n_per_gait))
        add("crawl", *uniform(0.0, n_per_gait))
    if n_ice:
        add("random_ice", *ice(n_ice))
    for name, ctrl, n_trot, n_ice_v in variants:
        if n_trot:
            add(f"trot@{name}", *uniform(1.0, n_trot), ctrl)
        if n_ice_v:
            add(f"random_ice@{name}", *ice(n_ice_v), ctrl)
    if batch > len(groups):
        add("random_more", *ice(batch - len(groups), first=n_ice))
    params = jax.tree.map(lambda *x: jnp.concatenate(x), *parts)
    return params, jnp.concatenate(keys), np.asarray(groups)


def _keep(out, done: int, skip: int, chunk: int, parts: list, ok):
    """Appends chunk ``out`` (host ``Compact``) after ``skip`` to ``parts``; returns ``ok``."""
    ok_c = out.ok.all(axis=1)
    lo = max(skip - done, 0)
    if lo < chunk:
        parts.append(jax.tree.map(lambda x: x[:, lo:], out))
    return ok_c if ok is None else ok & ok_c


def run_walk(
    robot, mx, params, keys, seconds: float, chunk: int, skip_s: float, sub_batch: int = 0
):
    """Simulates the batch; returns host arrays of ``Compact`` after ``skip_s`` and ``ok``.

    ``sub_batch`` > 0 runs the rollouts in slices of that many (the last one
    padded with repeats), one compiled function for all: on the 2-core CPU a
    batch of 384 hung (every thread waiting on a futex, 2026-12-15); MJX's
    Newton solver factorises with LAPACK (``cho_factor``) batched over the
    rollouts, the kind of call the README's CPU deadlock note is about.
    """
    n = int(keys.shape[0])
    size = n if sub_batch <= 0 else min(sub_batch, n)
    n_steps = int(round(seconds / robot.timestep_s))
    skip = int(round(skip_s / robot.timestep_s))
    compiled = None
    recs, oks, compile_s, sim_s = [], [], 0.0, 0.0
    for first in range(0, n, size):
        idx = np.minimum(np.arange(first, first + size), n - 1)
        p, k = jax.tree.map(lambda x, idx=idx: x[idx], (params, keys))
        if compiled is None:
            compiled, state, compile_s = compile_walk(robot, mx, p, k, chunk)
        else:
            state = _init(robot, mx, p, k)
        parts, ok = [], None
        t0 = time.perf_counter()
        done = 0
        while done < n_steps:
            state, out = compiled(p, state)
            ok = _keep(jax.device_get(out), done, skip, chunk, parts, ok)
            done += chunk
        sim_s += time.perf_counter() - t0
        keep = min(size, n - first)
        recs.append(jax.tree.map(lambda *x, keep=keep: np.concatenate(x, axis=1)[:keep], *parts))
        oks.append(ok[:keep])
    rec = jax.tree.map(lambda *x: np.concatenate(x, axis=0), *recs)
    timing = {"compile_s": compile_s, "simulate_s": sim_s, "steps": done, "sub_batch": size}
    return rec, np.concatenate(oks), timing


def run_full(robot, mx, params, keys, seconds: float, chunk: int, skip_s: float):
    """The full rollout (``simulate.run_chunk_batch``, ``COMPACT_FIELDS``) over the batch.

    Times every chunk (the throughput of exactly this batch, compile apart)
    and reduces each chunk's record to ``Compact`` on the device.
    """
    from jaxslip.model import simulate

    batch = int(keys.shape[0])
    state = simulate.init_batch(robot, mx, params, keys)
    t0 = time.perf_counter()
    compiled = simulate.run_chunk_batch.lower(
        robot, mx, params, state, chunk, fields=COMPACT_FIELDS
    ).compile()
    compile_s = time.perf_counter() - t0
    reduce = jax.jit(jax.vmap(lambda r, p: _compact_of_record(robot, r, p)))
    n_steps = int(round(seconds / robot.timestep_s))
    skip = int(round(skip_s / robot.timestep_s))
    parts, ok, times = [], None, []
    prev = jnp.ones((batch, 4), bool)  # every foot stands at the start
    done = 0
    while done < n_steps:
        t1 = time.perf_counter()
        state, rec, _ = jax.block_until_ready(compiled(mx, params, state))
        times.append(time.perf_counter() - t1)
        out = jax.device_get(reduce(rec, prev))
        prev = rec["contact_true"][:, -1]
        del rec
        ok = _keep(out, done, skip, chunk, parts, ok)
        done += chunk
    record = jax.tree.map(lambda *x: np.concatenate(x, axis=1), *parts)
    # the first chunk includes XLA's first-run overheads; as bench_simulate
    # (best of the chunks after a warm-up)
    steady = times[1:] if len(times) > 1 else times
    timing = {
        "compile_s": compile_s,
        "batch": batch,
        "chunk_steps": chunk,
        "chunk_s": times,
        "steps_per_s": batch * chunk / min(steady),
        "steps_per_s_median": batch * chunk / float(np.median(steady)),
        "steps": done,
    }
    return record, ok, timing


def _stance_gains():
    path = pathlib.Path(__file__).resolve().parents[1] / "experiments" / "stance_gains.py"
    spec = importlib.util.spec_from_file_location("stance_gains", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pct(x, q):
    return float(np.percentile(x, q)) if x.size else None


def speed_bins(robot) -> list[tuple[float, float]]:
    """The trot's commanded-speed bins: the robot's trot speed range in ``SPEED_BINS`` parts."""
    lo, hi = robot.defaults.trot_speed_mps
    edges = np.linspace(lo, hi, SPEED_BINS + 1)
    return [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def group_metrics(
    rec: Compact,
    ok: np.ndarray,
    speed_cmd: np.ndarray,
    ice: bool,
    separability: bool = True,
    bins=(),
    dt: float = 1e-3,
) -> dict:
    """Statistics of one group (rollouts on the leading axis) over its valid rollouts.

    ``separability``: for ice groups also the AUCs and the best AND-rule F1
    (sorts of every stance sample: ~40 s per 512 rollouts on a 2-core CPU).
    ``bins``: (low, high) commanded forward speeds [m/s] to split the attitude by
    (``speed_bins``; uniform-ground trot groups). ``dt``: the sample period [s].
    """
    res = {"rollouts": int(len(ok)), "valid": int(ok.sum()), "success_rate": float(ok.mean())}
    r = jax.tree.map(lambda x: x[ok], rec)
    if not ok.any():
        return res
    deg = np.degrees
    for name in ("roll", "pitch"):
        a = getattr(r, name)
        res[f"{name}_abs_p99_deg"] = _pct(deg(np.abs(a)), 99)
        res[f"{name}_dev_p99_deg"] = _pct(deg(np.abs(a - a.mean(1, keepdims=True))), 99)
    res["roll_rate_std_rps"] = float(r.rate_rp_b[..., 0].std())
    res["pitch_rate_std_rps"] = float(r.rate_rp_b[..., 1].std())
    res["speed_xy_p50_mps"] = _pct(r.speed_xy, 50)
    res["speed_xy_p99_mps"] = _pct(r.speed_xy, 99)
    td = r.touchdown
    res["touchdowns"] = int(td.sum())
    res["touchdown_speed_h_p50_mps"] = _pct(r.touchdown_vel_w[..., 0][td], 50)
    res["touchdown_speed_h_p99_mps"] = _pct(r.touchdown_vel_w[..., 0][td], 99)
    res["touchdown_speed_down_p50_mps"] = _pct(-r.touchdown_vel_w[..., 1][td], 50)
    res["touchdown_speed_down_p99_mps"] = _pct(-r.touchdown_vel_w[..., 1][td], 99)
    contact = r.contact.sum((0, 1))
    if ice:
        on = r.on_ice & r.contact
        off = ~r.on_ice & r.contact
        res["slip_frac_of_ice_contact"] = float((r.slip & on).sum() / max(on.sum(), 1))
        res["slip_frac_off_ice_contact"] = float((r.slip & off).sum() / max(off.sum(), 1))
        res["ice_contact_frac"] = float(on.sum() / max(r.contact.sum(), 1))
        res["slip_labels_on_ice_share"] = float((r.slip & r.on_ice).sum() / max(r.slip.sum(), 1))
        res["slip_samples"] = int(r.slip.sum())
        if not separability:
            return res
        sg = _stance_gains()
        dv = sg.lowpass(r.dv_raw, 20.0, dt)
        dp = sg.lowpass(r.dp_raw, 20.0, dt)
        mask = r.contact.reshape(-1)
        pos = r.slip.reshape(-1)[mask]
        res["auc_dv_m0.3"] = sg.auc(dv.reshape(-1)[mask], pos)
        res["auc_dp"] = sg.auc(dp.reshape(-1)[mask], pos)
        f1, ea, eb = sg.best_and_f1(dv.reshape(-1)[mask], dp.reshape(-1)[mask], pos)
        res["best_and_f1"] = {"f1": f1, "eps_v": ea, "eps_p_m": eb}
    else:
        res["false_slip_frac_of_contact_per_leg"] = (
            r.slip.sum((0, 1)) / np.maximum(contact, 1)
        ).tolist()
        res["false_slip_frac_of_contact"] = float(r.slip.sum() / max(contact.sum(), 1))
        # trot: attitude by commanded forward speed (the robot's trot range in bins)
        sp = speed_cmd[ok]
        by = {}
        for k, (lo, hi) in enumerate(bins):
            last = k == len(bins) - 1  # the top of the range falls in the last bin
            sel = (sp >= lo) & ((sp < hi) | (last & (sp <= hi)))
            if sel.sum() == 0:
                continue
            by[f"{lo:.3g}-{hi:.3g}"] = {
                "rollouts": int(sel.sum()),
                "roll_abs_p99_deg": _pct(deg(np.abs(r.roll[sel])), 99),
                "pitch_abs_p99_deg": _pct(deg(np.abs(r.pitch[sel])), 99),
                "roll_rate_std_rps": float(r.rate_rp_b[sel, :, 0].std()),
                "speed_xy_p99_mps": _pct(r.speed_xy[sel], 99),
            }
        res["by_speed_cmd_mps"] = by
    return res


def throughput(robot, mx, batch: int, chunk: int, repeats: int = 3, seed: int = 0) -> dict:
    """Full-rollout steps/s of the ``random`` scenario (bench_simulate's protocol)."""
    from jaxslip.model import scenarios, simulate

    idx = np.arange(batch)
    params = scenarios.rollout_params(robot, "random", seed, idx, seconds=10.0)
    keys = scenarios.sim_keys(seed, idx)
    state = simulate.init_batch(robot, mx, params, keys)
    t0 = time.perf_counter()
    compiled = simulate.run_chunk_batch.lower(robot, mx, params, state, chunk).compile()
    compile_s = time.perf_counter() - t0
    state, _, _ = jax.block_until_ready(compiled(mx, params, state))  # warm-up chunk
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state, _, _ = jax.block_until_ready(compiled(mx, params, state))
        times.append(time.perf_counter() - t0)
    return {
        "batch": batch,
        "chunk_steps": chunk,
        "compile_s": compile_s,
        "chunk_s": times,
        "steps_per_s": batch * chunk / min(times),
        "steps_per_s_median": batch * chunk / float(np.median(times)),
    }


def _variant(text: str):
    """NAME:FIELD=VALUE[,FIELD=VALUE...] -> (name, {field: value})."""
    name, _, fields = text.partition(":")
    return name, {k: float(v) for k, v in (f.split("=") for f in fields.split(","))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robot", default="hyq", help="a shipped robot (hyq, go1) or a robot spec file"
    )
    parser.add_argument("--per-gait", type=int, default=4, help="uniform-ground rollouts per gait")
    parser.add_argument("--ice", type=int, default=0, help="`random` rollouts with ice")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--skip-s", type=float, default=2.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--chunk", type=int, default=500)
    parser.add_argument(
        "--sub-batch", type=int, default=0, help="walking scan in slices of N rollouts (CPU: 32)"
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        help="NAME:FIELD=VALUE,...: the trot and ice rollouts again with other controller values",
    )
    parser.add_argument("--variant-trot", type=int, default=0, help="trot rollouts per variant")
    parser.add_argument("--variant-ice", type=int, default=0, help="ice rollouts per variant")
    parser.add_argument(
        "--full",
        type=int,
        default=0,
        help="simulate the groups with the full rollout, filled with `random` rollouts to this "
        "batch, and time its chunks (throughput of the new controller on that batch)",
    )
    parser.add_argument(
        "--no-separability", action="store_true", help="ice groups: no AUC / best-F1 (slow)"
    )
    parser.add_argument("--throughput", type=int, nargs="*", default=[], help="batch sizes")
    parser.add_argument("--throughput-first", action="store_true", help="time before walking")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from jaxslip import data, robots
    from jaxslip.model import simulate

    robot = robots.load(args.robot)
    mx = simulate.make_model(robot)
    result = {
        "robot": robot.ref,
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "versions": data.versions(),
        "device": data.device_info(),
        "args": vars(args),
        "throughput": [],
    }

    def save():
        if args.out:
            pathlib.Path(args.out).write_text(json.dumps(result, indent=2) + "\n")

    def run_throughput():
        for b in args.throughput:
            r = throughput(robot, mx, b, args.chunk)
            result["throughput"].append(r)
            print(json.dumps(r), flush=True)
            save()

    if args.throughput_first:
        run_throughput()
    variants = [(*_variant(v), args.variant_trot, args.variant_ice) for v in args.variant]
    if args.per_gait or args.ice or variants:
        params, keys, groups = walking_params(
            robot, args.seed, args.per_gait, args.ice, args.seconds, variants, args.full
        )
        if args.full:
            rec, ok, timing = run_full(
                robot, mx, params, keys, args.seconds, args.chunk, args.skip_s
            )
        else:
            rec, ok, timing = run_walk(
                robot, mx, params, keys, args.seconds, args.chunk, args.skip_s, args.sub_batch
            )
        result["walk_timing"] = timing
        print(json.dumps(timing), flush=True)
        speed = np.asarray(params.gait.vel_cmd_b[:, 0])
        for name in dict.fromkeys(groups):
            sel = groups == name
            if name == "random_more":  # walking success only
                okm = ok[sel]
                result[name] = {
                    "rollouts": int(len(okm)),
                    "valid": int(okm.sum()),
                    "success_rate": float(okm.mean()),
                }
                continue
            sub = jax.tree.map(lambda x, sel=sel: x[sel], rec)
            result[name] = group_metrics(
                sub,
                ok[sel],
                speed[sel],
                name.startswith("random_ice"),
                separability=not args.no_separability,
                bins=speed_bins(robot) if name.startswith("trot") else (),
                dt=robot.timestep_s,
            )
            save()
    if not args.throughput_first:
        run_throughput()
    save()
    print_table(result)


def print_table(result: dict) -> None:
    rows = [
        ("success_rate", "{:.4f}"),
        ("roll_abs_p99_deg", "{:.2f}"),
        ("pitch_abs_p99_deg", "{:.2f}"),
        ("roll_dev_p99_deg", "{:.2f}"),
        ("pitch_dev_p99_deg", "{:.2f}"),
        ("roll_rate_std_rps", "{:.3f}"),
        ("pitch_rate_std_rps", "{:.3f}"),
        ("speed_xy_p50_mps", "{:.3f}"),
        ("speed_xy_p99_mps", "{:.3f}"),
        ("touchdown_speed_h_p99_mps", "{:.3f}"),
        ("touchdown_speed_down_p99_mps", "{:.3f}"),
    ]
    names = [n for n, v in result.items() if isinstance(v, dict) and "success_rate" in v]
    if "robot" in result:
        print(f"robot {result['robot']['name']} ({result['robot']['digest']})")
    if names:
        print(f"{'metric':30s}" + "".join(f"{n[:15]:>16s}" for n in names))
        for key, fmt in rows:
            vals = [result[n].get(key) for n in names]
            cells = "".join(f"{fmt.format(v) if v is not None else '-':>16s}" for v in vals)
            print(f"{key:30s}" + cells)
        for n in names:
            if "false_slip_frac_of_contact_per_leg" in result[n]:
                leg = result[n]["false_slip_frac_of_contact_per_leg"]
                print(
                    f"{n} false slip % per leg: "
                    + " ".join(f"{100 * x:.3f}" for x in leg)
                    + f" (all legs {100 * result[n]['false_slip_frac_of_contact']:.3f})"
                )
            if "slip_frac_of_ice_contact" in result[n]:
                ri = result[n]
                on, off = ri["slip_frac_of_ice_contact"], ri["slip_frac_off_ice_contact"]
                line = f"{n}: valid {ri['valid']}/{ri['rollouts']}, slip on ice {on:.3f}, "
                line += f"off ice {off:.4f}"
                if "auc_dv_m0.3" in ri:
                    line += f", AUC dV {ri['auc_dv_m0.3']:.3f}, AUC dP {ri['auc_dp']:.3f}"
                    line += f", best F1 {ri['best_and_f1']['f1']:.3f}"
                print(line)
    for r in result.get("throughput", []):
        print(
            f"throughput batch {r['batch']}: {r['steps_per_s']:.0f} steps/s "
            f"(compile {r['compile_s']:.1f} s)"
        )


if __name__ == "__main__":
    main()
