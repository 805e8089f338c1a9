"""Simulation speed, solver settings and where the step's time goes (issues 3, 13).

Measures, in one process, on the first device:

* steps/s of the *full* rollout (planner, controller, per-foot patch friction,
  sensors with noise, labels, the record) of the ``random`` scenario against
  batch size (``--batches``), compile time apart, peak device memory;
* bare ``mjx.step`` of the same model (``--bare``), the same-run baseline;
* for each solver setting ``--solvers ITERS:LS ...`` (Newton iterations x
  line-search steps): full and bare steps/s at ``--solver-batch``, and C
  MuJoCo (``mujoco.rollout``, ``--c-threads`` threads) replaying the MJX
  rollout's torques with the same setting;
* ``--study N``: N rollouts x ``--study-seconds`` of ``random`` (same seeds for
  every setting in ``--study-solvers``): valid fraction per gait, per-leg
  slip-label fraction of true-contact samples and SPEC §8 event counts; the
  per-rollout counts go to ``--study-out`` (npz) for the paired comparison;
* ``--tf32``: the full rollout and bare ``mjx.step`` at ``--solver-batch`` once more
  at JAX's default matmul precision (TF32 products on Ampere/Hopper GPUs; the library
  asks for full float32, ``simulate.MATMUL_PRECISION``), to show what that costs;
* ``--profile``: a ``jax.profiler`` trace of one chunk at ``--solver-batch``
  for each setting in ``--profile-solvers``; kernel time (GPU) or XLA thunk
  time (CPU) summed by the ``jax.named_scope`` of each op (``simulate.step``:
  planner, controller, friction, physics; after the scan: record).
  On a GPU, XLA runs most kernels inside command buffers (CUDA graphs), which
  the trace does not split by op (2026-12-15, H100: 67 % of the kernel time);
  ``--no-command-buffers`` turns them off for the whole process
  (``XLA_FLAGS=--xla_gpu_enable_command_buffer=``), so run it as a profile-only
  call: it changes the timings too.

Every program is compiled up front, several at once in threads (XLA compiles
release the GIL), and only then timed, one at a time. Writes JSON to
``--out`` and prints a short table last. GPU usage (one call):

    python benchmarks/bench_simulate.py --ref-dir REF --ref-batches 8192 \
        --batches 1024 4096 8192 16384 65536 131072 --bare 8192 --solvers default \
        --bare-sensors-on default --c-threads 16 --study 4096 --study-solvers default 4:4 \
        --profile --out bench.json

``--robot NAME|SPEC`` (default hyq): the robot of every rollout and model.

``--ref-dir REF``: a folder holding an older revision's ``jaxslip`` as package
``jaxslip_ref`` (``hlo_cost.unpack_ref``), timed beside the working tree and lowered
at the working tree's matmul precision, so the two differ in code only. Bare steps
use that precision too. Each package is called with its own signatures
(``robot_args``): one with ``jaxslip_ref.robots.robot`` (issue 19) gets its own ``Robot``
first; an older one (HyQ only) is called without, and then only ``--robot hyq``
can be compared.
"""

import argparse
import collections
import concurrent.futures
import functools
import glob
import gzip
import json
import os
import re
import sys
import tempfile
import threading
import time

if "--no-command-buffers" in sys.argv:  # must reach XLA before its GPU client starts
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_gpu_enable_command_buffer="
    ).strip()

import jax  # noqa: E402
import jax.numpy as jnp
import numpy as np

DEFAULT_SOLVER = None  # the shipped model's setting
ROBOT = "hyq"  # the robot (a shipped name or a spec path): main sets it from --robot


@functools.cache
def robot_for(pkg="jaxslip"):
    """The ``Robot`` of ``ROBOT`` from package ``pkg``; None for a package before issue 19.

    A package without ``pkg.robots.robot`` is HyQ only and its functions take no robot.
    """
    import importlib
    import importlib.util

    if importlib.util.find_spec(f"{pkg}.robots.robot") is None:
        if ROBOT != "hyq":
            raise SystemExit(f"{pkg} predates the robot API (HyQ only): cannot run --robot {ROBOT}")
        return None
    return importlib.import_module(f"{pkg}.robots").load(ROBOT)


def robot_args(pkg="jaxslip"):
    """The leading robot argument of ``pkg``'s model functions: (robot,) or () (older)."""
    robot = robot_for(pkg)
    return () if robot is None else (robot,)


def _sync(tree):
    jax.block_until_ready(tree)
    return tree


def memory_gib():
    try:
        stats = jax.devices()[0].memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU backends have no stats
        return {}
    return {k: stats[k] / 2**30 for k in ("peak_bytes_in_use", "bytes_limit") if k in stats}


def parse_solver(s):
    if s in (None, "default"):
        return None
    i, ls = s.split(":")
    return int(i), int(ls)


def solver_name(solver):
    if solver is None:
        m = robot_for().mj_model()
        return f"{m.opt.iterations}:{m.opt.ls_iterations}"
    return f"{solver[0]}:{solver[1]}"


def c_model(solver):
    m = robot_for().mj_model()
    if solver is not None:
        m.opt.iterations, m.opt.ls_iterations = solver
    return m


def mjx_model(solver):
    from jaxslip.model import simulate

    return simulate.make_model(robot_for(), c_model(solver))


def rollout_args(mx, batch, seed=0, seconds=10.0, pkg="jaxslip"):
    import importlib

    scenarios = importlib.import_module(f"{pkg}.model.scenarios")
    simulate = importlib.import_module(f"{pkg}.model.simulate")
    r = robot_args(pkg)
    idx = np.arange(batch)
    params = scenarios.rollout_params(*r, "random", seed, idx, seconds=seconds)
    keys = scenarios.sim_keys(seed, idx)
    state = jax.device_put(simulate.init_batch(*r, mx, params, keys), jax.devices()[0])
    return params, state


def lower_full(mx, params, state, chunk, fields=None, pkg="jaxslip", precision="library"):
    """The full rollout chunk; ``fields`` None: the package's own default (old: all 21).

    ``precision``: "library" lowers with the package as it is (the working tree runs
    its matrix products at ``simulate.MATMUL_PRECISION``; the old package, which sets
    none, under that same setting, so the two differ in code only); None: JAX's
    default (TF32 products on Ampere/Hopper GPUs), to show what the setting costs.
    Callers hold ``LOWER_LOCK`` (the working tree's setting is a module global).
    """
    import importlib

    from jaxslip.model import simulate as lib_simulate

    simulate = importlib.import_module(f"{pkg}.model.simulate")
    kw = {} if fields is None else {"fields": tuple(fields)}
    prec = lib_simulate.MATMUL_PRECISION if precision == "library" else precision
    saved = lib_simulate.MATMUL_PRECISION
    lib_simulate.MATMUL_PRECISION = prec
    try:
        with jax.default_matmul_precision(prec):
            return simulate.run_chunk_batch.lower(*robot_args(pkg), mx, params, state, chunk, **kw)
    finally:
        lib_simulate.MATMUL_PRECISION = saved


LOWER_LOCK = threading.Lock()


def bare_fn(chunk, precision="library"):
    """``chunk`` vmapped ``mjx.step``s; matrix products as the rollout's (see lower_full)."""
    from jaxslip.model import simulate
    from jaxslip.model._mjx import mjx

    prec = simulate.MATMUL_PRECISION if precision == "library" else precision

    @jax.jit
    def run(mx, d):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(mx, d), None

        with jax.default_matmul_precision(prec):
            return jax.lax.scan(body, d, None, length=chunk)[0]

    return run


def bare_data(batch):
    from jaxslip.model import simulate

    data = simulate._standing_data(robot_for())
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), data)
    return data.replace(ctrl=jnp.zeros(data.ctrl.shape, jnp.float32))


def time_chunks(compiled, args, chunks, warmup, carry_state):
    """Runs ``compiled`` warmup + chunks times; returns (best, median, last output)."""
    out = None
    times = []
    for k in range(warmup + chunks):
        t0 = time.perf_counter()
        out = _sync(compiled(*args))
        dt = time.perf_counter() - t0
        args = carry_state(args, out)
        if k >= warmup:
            times.append(dt)
    return min(times), float(np.median(times)), out, args


def full_throughput(compiled, mx, params, state, batch, chunk, repeats, warmup):
    def carry(args, out):
        return (args[0], args[1], out[0])

    best, med, last, _ = time_chunks(compiled, (mx, params, state), repeats, warmup, carry)
    t0 = time.perf_counter()
    host = jax.device_get(last[1])
    d2h = time.perf_counter() - t0
    if not isinstance(host, dict):  # the old package's Record
        host = host._asdict()
    return {
        "batch": batch,
        "chunk_steps": chunk,
        "chunk_s_best": best,
        "chunk_s_median": med,
        "steps_per_s": batch * chunk / best,
        "steps_per_s_median": batch * chunk / med,
        "record_bytes_per_chunk": int(sum(x.nbytes for x in jax.tree.leaves(host))),
        "device_to_host_s": d2h,
        "memory_gib_after": memory_gib(),
    }, host


def bare_throughput(compiled, mx, batch, chunk, repeats):
    def carry(args, out):
        return (args[0], out)

    best, med, _, _ = time_chunks(compiled, (mx, bare_data(batch)), repeats, 1, carry)
    return {
        "batch": batch,
        "chunk_steps": chunk,
        "steps_per_s": batch * chunk / best,
        "steps_per_s_median": batch * chunk / med,
    }


def c_rollout(host_rec, solver, n_threads, n_rollouts):
    """C MuJoCo open-loop replay of the recorded torques from the recorded start states."""
    import mujoco
    from mujoco import rollout

    robot = robot_for()
    model = c_model(solver)
    n = min(n_rollouts, host_rec["tau"].shape[0])
    # the joint torques (n, T, 12) in jaxslip's order as MuJoCo's ctrl (n, T, nu)
    tau = np.zeros((n, host_rec["tau"].shape[1], model.nu))
    tau[..., list(robot.actuator_index)] = host_rec["tau"][:n]
    qpos0 = np.tile(model.qpos0, (n, 1))
    qpos0[:, :3] = host_rec["base_pos_w"][:n, 0]
    qpos0[:, 3:7] = host_rec["base_quat_w"][:n, 0]
    qpos0[:, list(robot.qpos_index)] = host_rec["q"][:n, 0]
    d = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    init = np.zeros((n, mujoco.mj_stateSize(model, spec)))
    for i in range(n):
        d.qpos[:] = qpos0[i]
        d.qvel[:] = 0.0
        mujoco.mj_getState(model, d, init[i], spec)
    datas = [mujoco.MjData(model) for _ in range(n_threads)]
    rollout.rollout(model, datas, init[:2], tau[:2, :10])  # warm-up, thread pool
    t0 = time.perf_counter()
    rollout.rollout(model, datas, init, tau)
    wall = time.perf_counter() - t0
    return {
        "solver": solver_name(solver),
        "rollouts": n,
        "steps": int(tau.shape[1]),
        "threads": n_threads,
        "wall_s": wall,
        "steps_per_s": n * tau.shape[1] / wall,
    }


# --- label study -------------------------------------------------------------------------


STUDY_FIELDS = ("slip_label", "contact_true")


@jax.jit
def _chunk_stats(rec, ok):
    """Per rollout of one chunk: fine throughout, slip and contact sample counts."""
    return (
        ok.all(axis=1),
        rec["slip_label"].sum(axis=1, dtype=jnp.int32),
        rec["contact_true"].sum(axis=1, dtype=jnp.int32),
        rec["slip_label"],
    )


@functools.partial(jax.jit, static_argnames="dt")
def _event_counts(slip, dt):
    """(N, T, 4) labels, sample period dt [s] -> (N, 4) SPEC §8 event counts and samples."""
    from jaxslip.detect import metrics

    ev = jax.vmap(jax.vmap(lambda s: metrics.slip_events(s, dt), in_axes=1, out_axes=1))(slip)
    starts = ev & ~jnp.concatenate([jnp.zeros_like(ev[:, :1]), ev[:, :-1]], axis=1)
    return starts.sum(1, dtype=jnp.int32), ev.sum(1, dtype=jnp.int32)


def study(compiled, mx, params, state, n_chunks):
    t0 = time.perf_counter()
    n = params.init_yaw.shape[0]
    ok = np.ones(n, bool)
    slip = np.zeros((n, 4), np.int64)
    contact = np.zeros((n, 4), np.int64)
    labels = []
    for _ in range(n_chunks):
        state, rec, ok_steps = compiled(mx, params, state)
        o, s, c, lab = _chunk_stats(rec, ok_steps)
        del rec
        ok &= np.asarray(o)
        slip += np.asarray(s)
        contact += np.asarray(c)
        labels.append(lab)
    dt = float(mx.opt.timestep)
    events, event_samples = _event_counts(jnp.concatenate(labels, axis=1), dt)
    return {
        "wall_s": time.perf_counter() - t0,
        "valid": ok,
        "slip_samples": slip,
        "contact_samples": contact,
        "events": np.asarray(events),
        "event_samples": np.asarray(event_samples),
    }


def summarise_study(s, is_trot):
    out = {}
    for name, sel in (("crawl", ~is_trot), ("trot", is_trot)):
        v = sel & s["valid"]
        out[name] = {
            "rollouts": int(sel.sum()),
            "valid_fraction": float(s["valid"][sel].mean()),
            "slip_fraction_of_contact_per_leg": (
                s["slip_samples"][v].sum(0) / np.maximum(s["contact_samples"][v].sum(0), 1)
            ).tolist(),
            "events_per_valid_rollout_per_leg": (s["events"][v].sum(0) / max(v.sum(), 1)).tolist(),
            "contact_fraction_per_leg": (
                s["contact_samples"][v].sum(0) / max(v.sum(), 1) / s["n_steps"]
            ).tolist(),
        }
    return out


# --- profile -----------------------------------------------------------------------------

# jax.named_scope names in simulate.step / run_chunk (first match wins), then
# the source files of the old package's ops
_SCOPES = (
    ("physics", "physics (mjx.step)"),
    ("controller", "controller"),
    ("planner", "gait planner"),
    ("friction", "friction lookup"),
    ("record", "record (sensors, labels, after the scan)"),
)


def _hlo_scopes(hlo_text):
    """HLO instruction name -> its metadata op_name (the JAX name stack)."""
    out = {}
    pat = re.compile(r"%?([\w.\-]+) = .*?metadata=\{[^}]*?op_name=\"([^\"]+)\"")
    for line in hlo_text.splitlines():
        m = pat.search(line.strip())
        if m:
            out[m.group(1)] = m.group(2)
    return out


def _category(op_name):
    if op_name is None:
        return "unattributed"
    # name-stack segments, with vmap(...) / jit(...) wrappers peeled off
    segments = set()
    for seg in op_name.split("/"):
        while "(" in seg and seg.endswith(")"):
            seg = seg[seg.index("(") + 1 : -1]
        segments.add(seg)
    for key, name in _SCOPES:
        if key in segments:
            return name
    if "while" in segments:
        return "closed loop, other (state, noise key, scan)"
    return "other"


def profile_chunk(compiled, args, hlo_text):
    """Device kernel time of one call, by category of source file."""
    from jax.profiler import ProfileData

    d = tempfile.mkdtemp()
    _sync(compiled(*args))
    t0 = time.perf_counter()
    jax.profiler.start_trace(d)
    _sync(compiled(*args))
    jax.profiler.stop_trace()
    wall = time.perf_counter() - t0
    path = glob.glob(d + "/**/*.xplane.pb", recursive=True)[0]
    pd = ProfileData.from_file(path)
    sources = _hlo_scopes(hlo_text)
    lines = {}
    planes = []
    on_gpu = any("GPU" in p.name for p in pd.planes)
    for plane in pd.planes:
        planes.append(plane.name)
        # GPU: the device's kernel lines; CPU: the host threads that run XLA's thunks
        if on_gpu and "GPU" not in plane.name:
            continue
        if not on_gpu and plane.name != "/host:CPU":
            continue
        for line in plane.lines:
            if not on_gpu and "XLA" not in line.name and "PjRt" not in line.name:
                continue
            by_cat = collections.Counter()
            by_kernel = collections.Counter()
            count = collections.Counter()
            n_events = 0
            for ev in line.events:
                stats = dict(ev.stats)
                if not on_gpu and "hlo_op" not in stats:
                    continue
                op = stats.get("hlo_op") or ev.name
                if op.startswith(("while", "conditional", "call")):
                    continue  # containers: their children are counted
                src = sources.get(op)
                by_cat[_category(src)] += ev.duration_ns
                by_kernel[(op, src)] += ev.duration_ns
                count[op] += 1
                n_events += 1
            total = sum(by_cat.values())
            lines[f"{plane.name} | {line.name}"] = {
                "events": n_events,
                "total_s": total * 1e-9,
                "by_category_s": {k: v * 1e-9 for k, v in by_cat.most_common()},
                "by_category_share": {k: v / max(total, 1) for k, v in by_cat.most_common()},
                "top_kernels": [
                    {"op": op, "source": src, "s": t * 1e-9, "calls": count[op]}
                    for (op, src), t in by_kernel.most_common(30)
                ],
            }
    busiest = max(lines.values(), key=lambda x: x["events"]) if lines else {}
    return {
        "wall_s": wall,
        "planes": planes,
        "lines": lines,
        "kernel_events": busiest.get("events", 0),
        "device_kernel_s": busiest.get("total_s", 0.0),
        "by_category_share": busiest.get("by_category_share", {}),
    }


def hlo_counts(text):
    return {
        "fusions": len(re.findall(r"= [^=]*? fusion\(", text)),
        "while_loops": len(re.findall(r" while\(", text)),
        "custom_calls": len(re.findall(r" custom-call\(", text)),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    parser.add_argument("--batches", type=int, nargs="*", default=[16], help="full rollout curve")
    parser.add_argument("--chunk", type=int, default=250)
    parser.add_argument("--big-chunk", type=int, default=100, help="chunk for batches > 16384")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--record", default="default", help="fields of the curve: default/all")
    parser.add_argument("--bare", type=int, nargs="*", default=[], help="bare mjx.step batches")
    parser.add_argument("--solvers", nargs="*", default=[], help="ITERS:LS settings")
    parser.add_argument("--solver-batch", type=int, default=8192)
    parser.add_argument("--ref-dir", default=None, help="folder holding package jaxslip_ref")
    parser.add_argument("--ref-batches", type=int, nargs="*", default=[])
    parser.add_argument("--ref-all", action="store_true", help="also the new code, all fields")
    parser.add_argument("--c-threads", type=int, default=os.cpu_count())
    parser.add_argument("--c-rollouts", type=int, default=2048)
    parser.add_argument("--c-solvers", nargs="*", default=None, help="default: --solvers")
    parser.add_argument(
        "--bare-sensors-on", nargs="*", default=[], help="settings of bare steps with sensors"
    )
    parser.add_argument("--study", type=int, default=0, help="rollouts (0: skip)")
    parser.add_argument("--study-seconds", type=float, default=10.0)
    parser.add_argument("--study-solvers", nargs="*", default=None)
    parser.add_argument("--study-out", default=None)
    parser.add_argument(
        "--tf32", action="store_true", help="also full and bare at JAX's default precision"
    )
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--profile-solvers", nargs="*", default=None)
    parser.add_argument(
        "--no-command-buffers", action="store_true",
        help="XLA GPU command buffers off (op-level profile; changes timings)",
    )  # fmt: skip
    parser.add_argument("--hlo-out", default=None, help="folder for gzipped optimised HLO")
    parser.add_argument("--workers", type=int, default=8, help="concurrent compiles")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    if args.profile and args.solver_batch not in args.batches:  # the profiled program is one
        parser.error(f"--profile runs the full program at --solver-batch {args.solver_batch}: "
                     f"give that batch in --batches (got {args.batches})")  # fmt: skip
    t_start = time.perf_counter()
    global ROBOT
    ROBOT = args.robot

    from jaxslip import data, generate
    from jaxslip.model import gait as gait_mod
    from jaxslip.model._mjx import mjx

    curve_fields = generate.record_fields(args.record)
    solvers = [parse_solver(s) for s in args.solvers] or [None]
    study_solvers = (
        solvers if args.study_solvers is None else [parse_solver(s) for s in args.study_solvers]
    )
    prof_solvers = (
        [None] if args.profile_solvers is None else [parse_solver(s) for s in args.profile_solvers]
    )
    robot = robot_for()
    steps_per_s = int(round(1.0 / robot.timestep_s))  # simulated steps per simulated second
    result = {
        "robot": robot.ref,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "argv": vars(args),
        "versions": data.versions(),
        "device": data.device_info(),
        "default_solver": solver_name(None),
        "curve_fields": list(curve_fields),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }

    def save():
        if args.out:
            with open(args.out, "w") as f:
                json.dump(result, f, indent=2, default=str)

    simulate_ids()
    c_solvers = solvers if args.c_solvers is None else [parse_solver(x) for x in args.c_solvers]
    models = {
        s: mjx_model(s)
        for s in set(solvers)
        | set(study_solvers)
        | {None}
        | {parse_solver(x) for x in args.bare_sensors_on}
    }
    sb = args.solver_batch
    jobs = {}  # name -> dict(lower=thunk, args=(mx, params, state), batch, chunk, kind)

    def add_full(name, sv, batch, chunk, fields, pkg="jaxslip", mx=None, seed=0, seconds=10.0,
                 precision="library"):  # fmt: skip
        label = solver_name(sv) if mx is None else f"{mx.opt.iterations}:{mx.opt.ls_iterations}"
        mx = models[sv] if mx is None else mx
        p, st = rollout_args(mx, batch, seed, seconds, pkg)
        jobs[name] = {
            "lower": lambda: lower_full(mx, p, st, chunk, fields, pkg, precision),
            "args": (mx, p, st), "batch": batch, "chunk": chunk, "solver": label,
        }  # fmt: skip

    def add_bare(name, sv, batch, sensors=False, precision="library"):
        # the rollout's model has MuJoCo's sensor stage off; sensors=True: as shipped
        mx = mjx.put_model(c_model(sv)) if sensors else models[sv]
        jobs[name] = {
            "lower": lambda: bare_fn(args.chunk, precision).lower(mx, bare_data(batch)),
            "args": (mx,), "batch": batch, "chunk": args.chunk, "solver": solver_name(sv),
        }  # fmt: skip

    if args.ref_dir:
        import importlib
        import sys

        sys.path.insert(0, args.ref_dir)
        ref_sim = importlib.import_module("jaxslip_ref.model.simulate")
        ref_mx = ref_sim.make_model(*robot_args("jaxslip_ref"))
        for b in args.ref_batches:
            add_full(f"ref full {b}", None, b, args.chunk, None, "jaxslip_ref", ref_mx)
        if sb in args.ref_batches and args.ref_all:
            add_full(f"new all {sb}", None, sb, args.chunk, simulate_fields_all())
    for b in sorted(args.batches):
        add_full(f"full {b}", None, b, args.chunk if b <= 16384 else args.big_chunk, curve_fields)
    for b in sorted(args.bare):
        add_bare(f"bare {solver_name(None)} {b}", None, b)
    for sv in [parse_solver(x) for x in args.bare_sensors_on]:
        add_bare(f"bare sensors-on {solver_name(sv)} {sb}", sv, sb, sensors=True)
    for sv in solvers:
        if sv is not None:
            add_full(f"full {solver_name(sv)} {sb}", sv, sb, args.chunk, curve_fields)
        if f"bare {solver_name(sv)} {sb}" not in jobs:
            add_bare(f"bare {solver_name(sv)} {sb}", sv, sb)
    if args.tf32:  # JAX's default matmul precision: what the library's setting costs
        add_full(f"full tf32 {sb}", None, sb, args.chunk, curve_fields, precision=None)
        add_bare(f"bare tf32 {sb}", None, sb, precision=None)
    study_chunk = min(steps_per_s, int(round(args.study_seconds * steps_per_s)))
    if args.study:
        for sv in study_solvers:
            add_full(f"study {solver_name(sv)}", sv, args.study, study_chunk, STUDY_FIELDS,
                     seed=1, seconds=args.study_seconds)  # fmt: skip
    print(f"{len(jobs)} programs; arguments ready at {time.perf_counter() - t_start:.1f} s",
          flush=True)  # fmt: skip

    compiled, compile_s = {}, {}

    def build(name):
        t0 = time.perf_counter()
        with LOWER_LOCK:  # tracing is serial (module globals); compiles overlap
            lowered = jobs[name]["lower"]()
        c = lowered.compile()
        return name, c, time.perf_counter() - t0

    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(args.workers) as pool:
        for name, c, dt in pool.map(build, list(jobs)):
            compiled[name], compile_s[name] = c, dt
            print(f"compiled {name} in {dt:.1f} s", flush=True)
    result["compile_all_wall_s"] = time.perf_counter() - t0
    result["compile_s_concurrent"] = compile_s
    result["hlo_counts"] = {
        n: hlo_counts(c.as_text()) for n, c in compiled.items() if not n.startswith("study")
    }
    save()

    def full(name, warmup=None):
        j = jobs[name]
        warm = args.warmup if j["batch"] <= 16384 else 1
        r, host = full_throughput(compiled[name], *j["args"], j["batch"], j["chunk"],
                                  args.repeats, warm if warmup is None else warmup)  # fmt: skip
        r["solver"], r["program"] = j["solver"], name
        print(json.dumps(r), flush=True)
        return r, host

    def bare(name):
        j = jobs[name]
        r = bare_throughput(compiled[name], j["args"][0], j["batch"], j["chunk"], args.repeats)
        r["solver"], r["program"] = j["solver"], name
        print(json.dumps(r), flush=True)
        return r

    # old package vs working tree, one after the other on the same device
    def c_replay(host):
        """C MuJoCo replays the torques of ``host`` (all fields) at each solver setting."""
        result["c_mujoco"] = {}
        for sv in c_solvers if args.c_rollouts else []:
            rc = c_rollout(host, sv, args.c_threads, args.c_rollouts)
            result["c_mujoco"][solver_name(sv)] = rc
            print(json.dumps(rc), flush=True)

    result["reference"] = []
    for b in args.ref_batches if args.ref_dir else []:
        r, host_ref = full(f"ref full {b}")
        result["reference"].append(r)
        if f"new all {b}" not in jobs and f"full {b}" in jobs:
            r2, _ = full(f"full {b}")
            result["reference"].append(r2)
            c_replay(host_ref)  # the old run's torques
        del host_ref
        if f"new all {b}" in jobs:
            r2, host = full(f"new all {b}")
            result["reference"].append(r2)
            c_replay(host)  # these torques
            del host
        save()
    result["bare_physics"] = [bare(f"bare {solver_name(None)} {b}") for b in sorted(args.bare)]
    result["bare_physics"] += [bare(n) for n in jobs if n.startswith("bare sensors-on")]
    save()
    result["throughput"] = []
    for b in sorted(args.batches):
        try:
            r, host = full(f"full {b}")
            del host
        except Exception as e:  # noqa: BLE001 - out of memory at the largest batches is data
            r = {"batch": b, "program": f"full {b}", "error": repr(e)[:500]}
            print("failed:", json.dumps(r), flush=True)
        result["throughput"].append(r)
        save()
    if args.study:
        n_chunks = int(round(args.study_seconds * steps_per_s / study_chunk))
        sp = jobs[f"study {solver_name(study_solvers[0])}"]["args"][1]
        is_trot = np.asarray(sp.gait.gait) == gait_mod.TROT
        per_rollout = {"is_trot": is_trot}
        result["study"] = {}
        for sv in study_solvers:
            name = solver_name(sv)
            j = jobs[f"study {name}"]
            st = study(compiled[f"study {name}"], *j["args"], n_chunks)
            st["n_steps"] = n_chunks * study_chunk
            result["study"][name] = {"wall_s": st["wall_s"], **summarise_study(st, is_trot)}
            for k in ("valid", "slip_samples", "contact_samples", "events", "event_samples"):
                per_rollout[f"{name}/{k}"] = st[k]
            print(name, json.dumps(result["study"][name]), flush=True)
            save()
            if args.study_out:
                np.savez_compressed(args.study_out, **per_rollout)
    for sv in prof_solvers if args.profile else []:
        name = f"full {solver_name(sv)} {sb}" if sv is not None else f"full {sb}"
        try:
            pr = profile_chunk(compiled[name], jobs[name]["args"], compiled[name].as_text())
            print(
                name,
                json.dumps({k: pr[k] for k in ("device_kernel_s", "wall_s", "by_category_share")}),
                flush=True,
            )
        except Exception as e:  # noqa: BLE001 - the profile is optional
            pr = {"error": repr(e)}
            print("profile failed:", repr(e), flush=True)
        result.setdefault("profile", {})[solver_name(sv)] = pr
        if args.hlo_out:
            os.makedirs(args.hlo_out, exist_ok=True)
            fn = os.path.join(args.hlo_out, f"hlo_{solver_name(sv).replace(':', 'x')}.txt.gz")
            with gzip.open(fn, "wt") as f:
                f.write(compiled[name].as_text())
        save()
    result["solvers"] = []
    for sv in solvers:
        name = f"full {solver_name(sv)} {sb}" if sv is not None else f"full {sb}"
        r = next((x for x in result["throughput"] if x["program"] == name and "error" not in x),
                 None)  # fmt: skip
        if r is None and name not in jobs:
            continue  # no full program at this batch (--batches without it)
        if r is None:
            r, _ = full(name)
        rb = bare(f"bare {solver_name(sv)} {sb}")
        rc = result.get("c_mujoco", {}).get(solver_name(sv))
        row = {"solver": solver_name(sv), "batch": sb, "full_steps_per_s": r["steps_per_s"],
               "bare_steps_per_s": rb["steps_per_s"],
               "full_over_bare": r["steps_per_s"] / rb["steps_per_s"], "full": r, "bare": rb,
               "c_mujoco": rc}  # fmt: skip
        result["solvers"].append(row)
        save()
    if args.tf32:
        rf, _ = full(f"full tf32 {sb}")
        rb = bare(f"bare tf32 {sb}")
        result["tf32"] = {"full": rf, "bare": rb}
        save()
    result["memory_gib_end"] = memory_gib()
    result["total_wall_s"] = time.perf_counter() - t_start
    save()
    print_table(result, args)


def simulate_ids():
    from jaxslip.model import simulate

    simulate._ids(robot_for())


def simulate_fields_all():
    from jaxslip.model import simulate

    return simulate.RECORD_FIELDS


def print_table(result, args):
    sb = args.solver_batch
    for r in result.get("reference", []):
        print(f"{r['program']:22s} {r['steps_per_s']:12.0f} steps/s")
    for c in result.get("c_mujoco", {}).values():
        print(f"C MuJoCo ({c['threads']} threads, {c['solver']}): {c['steps_per_s']:.0f} steps/s")
    print(f"\nfull rollout (solver {result['default_solver']}, record {args.record})")
    print("batch  chunk  steps/s(best)  median      peak_GiB  record_GB  d2h_s")
    for r in result.get("throughput", []):
        if "error" in r:
            print(f"{r['batch']:6d} failed: {r['error'][:80]}")
            continue
        print(
            f"{r['batch']:6d} {r['chunk_steps']:5d} {r['steps_per_s']:14.0f} "
            f"{r['steps_per_s_median']:10.0f}  "
            f"{r['memory_gib_after'].get('peak_bytes_in_use', 0):8.2f}"
            f"  {r['record_bytes_per_chunk'] / 1e9:8.2f}  {r['device_to_host_s']:.2f}"
        )
    for r in result.get("bare_physics", []):
        print(f"{r['program']:28s} {r['steps_per_s']:14.0f}")
    print(f"\nsolver  full@{sb}  bare@{sb}  full/bare  C")
    for r in result.get("solvers", []):
        c = (r["c_mujoco"] or {}).get("steps_per_s", float("nan"))
        print(
            f"{r['solver']:6s} {r['full_steps_per_s']:10.0f} {r['bare_steps_per_s']:10.0f} "
            f"{r['full_over_bare']:6.2f} {c:10.0f}"
        )
    if "tf32" in result:
        t = result["tf32"]
        print(
            f"JAX default precision (TF32 on GPU) at {sb}: full {t['full']['steps_per_s']:.0f}, "
            f"bare {t['bare']['steps_per_s']:.0f} steps/s"
        )
    for name, st in result.get("study", {}).items():
        for g in ("crawl", "trot"):
            x = st[g]
            print(
                f"study {name} {g}: valid {x['valid_fraction']:.4f} slip% "
                + " ".join(f"{100 * v:.3f}" for v in x["slip_fraction_of_contact_per_leg"])
                + " ev/rollout "
                + " ".join(f"{v:.2f}" for v in x["events_per_valid_rollout_per_leg"])
            )
    for name, pr in result.get("profile", {}).items():
        if "by_category_share" in pr:
            shares = ", ".join(f"{k} {100 * v:.1f}%" for k, v in pr["by_category_share"].items())
            print(
                f"profile {name}: kernel {pr['device_kernel_s']:.3f} s / "
                f"wall {pr['wall_s']:.3f} s; {shares}"
            )
    print(
        f"total {result['total_wall_s']:.1f} s; compile phase {result['compile_all_wall_s']:.1f} s"
    )


if __name__ == "__main__":
    main()
