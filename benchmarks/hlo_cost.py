"""CPU HLO size and speed of one simulation step and of the controller, old vs new.

Measures, in one process, for the working tree and (``--ref REV``) for the
package as it was at git revision REV:

* the optimised CPU HLO of one jitted ``simulate.step`` (one rollout), of
  one jitted ``controller.control`` and (for scale) of bare ``mjx.step``:
  instructions in all computations, in the non-fused computations (what runs
  as separate kernels / loops), and the number of fusions;
* ``--time-control``: the controller alone, a jitted scan of vmapped
  ``controller.control`` calls (batch ``--batch``), best of ``--repeats``;
* ``--time``: wall time of one batch-8, 500-step ``simulate.run_chunk_batch``
  chunk on the CPU, compile apart, best of ``--repeats`` after a warm-up
  chunk, the two versions interleaved;
* ``--check``: equivalence of the two versions on the same inputs, along a
  rollout of the working tree's simulator: at every step both versions'
  ``simulate.step`` and ``controller.control`` run on the same state, and the
  largest differences of every output are reported (absolute, and relative
  to the output's largest magnitude).

The old version is ``git archive REV jaxslip`` unpacked into a temporary
folder as package ``jaxslip_ref`` (imports rewritten), so both live side by
side. ``--robot NAME|SPEC`` (default hyq) is the robot of the rollouts. Each
package is called with its own signatures: one with ``jaxslip.robots`` (issue
19) takes its own ``Robot`` first, loaded by that package; an older one (HyQ
only, no robot argument) is called as it was, and then only ``--robot hyq``
can be compared. Usage (on one core: ``taskset -c 0`` or ``--cpus 0``)::

    taskset -c 0 python benchmarks/hlo_cost.py --ref REV --time --time-control --check \\
        --out benchmarks/results/hlo_cost_cpu.json
"""

import argparse
import functools
import importlib
import importlib.util
import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
INSTR = re.compile(r"^\s*(?:ROOT\s+)?%?[\w.\-]+\s*=\s*.*?\s([a-z][a-z0-9\-]*)\(")


def unpack_ref(rev: str, into: pathlib.Path) -> str:
    """Unpacks ``jaxslip`` at git revision ``rev`` as package ``jaxslip_ref`` under ``into``."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", rev, "jaxslip"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    pkg = into / "jaxslip_ref"
    (into / "jaxslip").rename(pkg)
    for path in pkg.rglob("*.py"):
        text = path.read_text()
        text = re.sub(r"^(\s*)from jaxslip([. ])", r"\1from jaxslip_ref\2", text, flags=re.M)
        text = re.sub(
            r"^(\s*)import jaxslip\b", r"\1import jaxslip_ref as jaxslip", text, flags=re.M
        )
        path.write_text(text)
    sys.path.insert(0, str(into))
    return "jaxslip_ref"


def modules(pkg: str, robot: str = "hyq") -> dict:
    """The simulation modules of package ``pkg`` (``jaxslip`` or ``jaxslip_ref``).

    ``"robot"``: the package's own ``Robot`` of ``robot`` when the package has
    the robot API (``pkg.robots.robot``, issue 19; an older tree
    may hold a ``robots/`` folder of model files only), else None (an older package: HyQ
    only, its functions take no robot).
    """
    names = ("controller", "gait", "scenarios", "simulate")
    mods = {n: importlib.import_module(f"{pkg}.model.{n}") for n in names}
    if importlib.util.find_spec(f"{pkg}.robots.robot") is not None:
        mods["robot"] = importlib.import_module(f"{pkg}.robots").load(robot)
    elif robot != "hyq":
        raise SystemExit(f"{pkg} predates the robot API (HyQ only): cannot run --robot {robot}")
    else:
        mods["robot"] = None
    return mods


def robot_args(mods: dict) -> tuple:
    """The leading robot argument of the package's model functions: (robot,) or () (older)."""
    return () if mods["robot"] is None else (mods["robot"],)


def bind(fn, mods: dict):
    """``fn`` with the package's robot bound first (unchanged for an older package)."""
    return functools.partial(fn, *robot_args(mods))


def hlo_counts(text: str) -> dict:
    """Instruction and fusion counts of an optimised HLO module's text.

    ``unfused_instructions`` leaves out the bodies of fusions (``%fused_*``
    and the single-op ``%wrapped_*`` computations the CPU backend makes).
    """
    total = top = fusions = 0
    fused = False
    for line in text.splitlines():
        if line and not line[0].isspace():  # computation header (or HloModule line)
            fused = line.lstrip("%").startswith(("fused", "wrapped"))
            continue
        m = INSTR.match(line)
        if not m:
            continue
        total += 1
        top += not fused
        fusions += m.group(1) == "fusion"
    return {"instructions": total, "unfused_instructions": top, "fusions": fusions}


def inputs(mods: dict, batch: int):
    """Model, batched params and states of ``batch`` random rollouts, and rollout 0's."""
    import jax
    import numpy as np

    sim, scen = mods["simulate"], mods["scenarios"]
    r = robot_args(mods)
    mx = sim.make_model(*r)
    idx = np.arange(batch)
    params = scen.rollout_params(*r, "random", 0, idx, seconds=10.0)
    state = sim.init_batch(*r, mx, params, scen.sim_keys(0, idx))
    state = jax.device_put(state, jax.devices()[0])
    one = jax.tree.map(lambda x: x[0], (params, state))
    return mx, params, state, one


def static_costs(mods: dict, bare: bool = False) -> dict:
    """HLO counts of one jitted ``simulate.step`` and one ``controller.control``.

    With ``bare``, also of ``mjx.step`` alone on the same model and state.
    """
    import jax

    sim, ctrl, gait = mods["simulate"], mods["controller"], mods["gait"]
    mx, _, _, (p1, s1) = inputs(mods, 1)
    t0 = time.perf_counter()
    step_text = jax.jit(bind(sim.step, mods)).lower(mx, p1, s1).compile().as_text()
    step_compile = time.perf_counter() - t0
    truth = bind(sim._robot_state, mods)(s1.data, s1.contact)
    ref = bind(gait.gait_reference, mods)(p1.gait, jax.numpy.float32(1.0))
    args = (p1.ctrl, s1.ctrl, truth, ref, p1.gait.base_height_m)
    ctrl_text = jax.jit(bind(ctrl.control, mods)).lower(*args).compile().as_text()
    out = {
        "step": {**hlo_counts(step_text), "compile_s": step_compile},
        "control": hlo_counts(ctrl_text),
    }
    if bare:  # the physics alone, for scale (independent of the version)
        from jaxslip.model._mjx import mjx

        data = s1.data.replace(ctrl=s1.data.ctrl * 0.0)
        out["bare_mjx_step"] = hlo_counts(jax.jit(mjx.step).lower(mx, data).compile().as_text())
    return out


def compiled_chunk(mods: dict, batch: int, chunk: int):
    """Compiled ``run_chunk_batch`` and its inputs; compile time."""
    mx, params, state, _ = inputs(mods, batch)
    t0 = time.perf_counter()
    fn = mods["simulate"].run_chunk_batch.lower(*robot_args(mods), mx, params, state, chunk)
    fn = fn.compile()
    return fn, (mx, params, state), time.perf_counter() - t0


def timings(versions: dict, batch: int, chunk: int, repeats: int) -> dict:
    """Best-of-``repeats`` chunk times of each version, interleaved."""
    import jax

    runs = {}
    for name, mods in versions.items():
        fn, (mx, params, state), compile_s = compiled_chunk(mods, batch, chunk)
        state = jax.block_until_ready(fn(mx, params, state))[0]  # warm-up
        runs[name] = {"fn": fn, "args": [mx, params, state], "compile_s": compile_s, "t": []}
    for _ in range(repeats):
        for r in runs.values():
            mx, params, state = r["args"]
            t0 = time.perf_counter()
            state = jax.block_until_ready(r["fn"](mx, params, state))[0]
            r["t"].append(time.perf_counter() - t0)
            r["args"][2] = state
    return {
        name: {
            "batch": batch,
            "chunk_steps": chunk,
            "compile_s": r["compile_s"],
            "chunk_s": r["t"],
            "chunk_s_best": min(r["t"]),
            "steps_per_s": batch * chunk / min(r["t"]),
        }
        for name, r in runs.items()
    }


def control_timings(versions: dict, batch: int, n_steps: int, repeats: int) -> dict:
    """Best-of-``repeats`` time of ``n_steps`` vmapped ``controller.control`` calls alone.

    A jitted scan over precomputed planner references (walking, t from 1 s),
    the robot standing in its initial state, the controller state carried.
    """
    import jax
    import jax.numpy as jnp

    runs = {}
    for name, mods in versions.items():
        mx, params, state, _ = inputs(mods, batch)
        robot = jax.vmap(bind(mods["simulate"]._robot_state, mods))(state.data, state.contact)
        t = 1.0 + jnp.arange(n_steps, dtype=jnp.float32) * float(mx.opt.timestep)
        plan = jax.vmap(bind(mods["gait"].gait_reference, mods), (0, None))
        refs = jax.vmap(plan, (None, 0))(params.gait, t)
        ctrl = bind(mods["controller"].control, mods)

        @jax.jit
        def run(c, refs, params=params, robot=robot, ctrl=ctrl):
            def body(c, ref):
                c, cmd = jax.vmap(ctrl)(params.ctrl, c, robot, ref, params.gait.base_height_m)
                return c, cmd.tau

            return jax.lax.scan(body, c, refs)

        t0 = time.perf_counter()
        jax.block_until_ready(run(state.ctrl, refs))
        first = time.perf_counter() - t0
        runs[name] = {"run": run, "c": state.ctrl, "refs": refs, "first_s": first, "t": []}
    for _ in range(repeats):
        for r in runs.values():
            t0 = time.perf_counter()
            jax.block_until_ready(r["run"](r["c"], r["refs"]))
            r["t"].append(time.perf_counter() - t0)
    return {
        name: {"batch": batch, "steps": n_steps, "compile_and_first_s": r["first_s"],
               "s": r["t"], "s_best": min(r["t"]),
               "us_per_robot_step": 1e6 * min(r["t"]) / (batch * n_steps)}
        for name, r in runs.items()
    }  # fmt: skip


def equivalence(new: dict, old: dict, batch: int, n_steps: int) -> dict:
    """Largest differences between the two versions' step and control outputs."""
    import jax
    import jax.numpy as jnp

    sim_new, sim_old = new["simulate"], old["simulate"]
    mx, params, state, _ = inputs(new, batch)

    def one(params, s):
        s_next, rec = bind(sim_new.step, new)(mx, params, s)
        if hasattr(sim_new, "record"):  # since issue 13: step keeps raw values only
            rec = bind(sim_new.record, new)(params.noise, rec)[0]
        _, rec_old = bind(sim_old.step, old)(mx, params, sim_old.SimState(*s))
        if hasattr(sim_old, "record"):
            rec_old = bind(sim_old.record, old)(params.noise, rec_old)[0]
        t = s.step.astype(jnp.float32) * mx.opt.timestep
        robot = bind(sim_new._robot_state, new)(s.data, s.contact)
        ref = bind(new["gait"].gait_reference, new)(params.gait, t)
        h = params.gait.base_height_m
        c_new = bind(new["controller"].control, new)(params.ctrl, s.ctrl, robot, ref, h)
        c_old = bind(old["controller"].control, old)(params.ctrl, s.ctrl, robot, ref, h)
        outs = {f"record.{k}": (getattr(rec, k), getattr(rec_old, k)) for k in rec._fields}
        for k, (a, b) in zip(("state", "command"), zip(c_new, c_old, strict=True), strict=True):
            for f in a._fields:
                outs[f"control.{k}.{f}"] = (getattr(a, f), getattr(b, f))
        diff = {
            k: (jnp.max(jnp.abs(a.astype(jnp.float32) - b.astype(jnp.float32))),
                jnp.max(jnp.abs(b.astype(jnp.float32))))
            for k, (a, b) in outs.items()
        }  # fmt: skip
        return s_next, diff

    @jax.jit
    def run(state):
        return jax.lax.scan(lambda s, _: jax.vmap(one)(params, s), state, None, length=n_steps)[1]

    diffs = jax.device_get(run(state))
    out = {}
    for k, (d, scale) in diffs.items():
        d_max, s_max = float(d.max()), float(scale.max())
        out[k] = {"max_abs": d_max, "max_rel": d_max / max(s_max, 1e-30)}
    return out


def main() -> None:
    """Command line: see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ref", help="git revision to compare with (e.g. HEAD)")
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--time", action="store_true", help="time a run_chunk_batch chunk")
    ap.add_argument("--time-control", action="store_true", help="time the controller alone")
    ap.add_argument("--check", action="store_true", help="compare outputs with --ref")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--control-steps", type=int, default=2000)
    ap.add_argument("--no-hlo", action="store_true", help="skip the HLO counts")
    ap.add_argument("--check-steps", type=int, default=1500)
    ap.add_argument("--check-batch", type=int, default=4)
    ap.add_argument("--cpus", help="CPU ids to pin to, e.g. 0 (as taskset -c 0)")
    ap.add_argument("--out", help="JSON file to write")
    args = ap.parse_args()
    if args.cpus is not None:
        os.sched_setaffinity(0, {int(c) for c in args.cpus.split(",")})
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax

    tmp = tempfile.TemporaryDirectory()
    versions = {"new": modules("jaxslip", args.robot)}
    if args.ref:
        ref_pkg = unpack_ref(args.ref, pathlib.Path(tmp.name))
        versions[f"ref {args.ref}"] = modules(ref_pkg, args.robot)
    result = {
        "robot": args.robot,
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "cpus": sorted(os.sched_getaffinity(0)),
        "load_average": os.getloadavg(),
        "hlo": {},
    }
    for name, mods in versions.items():
        if args.no_hlo:
            break
        result["hlo"][name] = static_costs(mods, bare=name == "new")
        print(name, json.dumps(result["hlo"][name]), flush=True)
    if args.time_control:
        result["time_control"] = control_timings(
            versions, args.batch, args.control_steps, args.repeats
        )
        for name, r in result["time_control"].items():
            print(f"{name}: control alone {r['s_best']:.3f} s best "
                  f"({r['us_per_robot_step']:.2f} us per robot step)", flush=True)  # fmt: skip
    if args.time:
        result["time"] = timings(versions, args.batch, args.chunk, args.repeats)
        for name, r in result["time"].items():
            print(f"{name}: chunk {r['chunk_s_best']:.3f} s best, {r['steps_per_s']:.0f} steps/s, "
                  f"compile {r['compile_s']:.1f} s", flush=True)  # fmt: skip
    if args.check and args.ref:
        old = versions[f"ref {args.ref}"]
        result["check"] = equivalence(versions["new"], old, args.check_batch, args.check_steps)
        for k, v in result["check"].items():
            print(f"  {k:40s} max abs {v['max_abs']:.3g}  rel {v['max_rel']:.3g}")
    result["load_average_end"] = os.getloadavg()
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
