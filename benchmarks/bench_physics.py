"""Bare physics throughput of HyQ: MJX (JAX), cheaper MJX solves, MuJoCo Warp, C MuJoCo.

Issue 24's measurement half: can another implementation of the same physics (MuJoCo
Warp through MJX 3.17's ``impl="warp"``) or a cheaper solve of the same contacts in
MJX run HyQ's step at >= 5 M steps/s at 8192 parallel worlds?

Self-contained on purpose (mujoco, mujoco.mjx, jax, numpy; warp-lang when present):
it does not import jaxslip, so it can run against any checkout. The model is HyQ's
MJCF from git (``git show HEAD:jaxslip/model/hyq.xml > .bench_assets/hyq.xml``);
``--model`` points at it, and when the file is missing the script runs that
``git show`` itself.

What is measured: ``steps`` vmapped ``mjx.step`` calls in one jitted ``lax.scan``
(a chunk), from the standing pose (feet 0.5 mm into the ground, C ``mj_forward``),
sensor stage off (``mjDSBL_SENSOR``, as the library's rollout model), all traced under
``jax.default_matmul_precision("highest")`` (the library's setting). steps/s =
worlds x steps / wall time of one chunk, best (and median) of ``--repeats`` chunks
after a warm-up chunk, each chunk continuing from the last one's state. Compile time
apart: ``compile_s`` (XLA lower + compile) and ``first_call_s`` (the warm-up chunk,
which for Warp includes its kernels' JIT compilation and CUDA-graph capture).

Control (``--ctrl``): ``zero`` (the bare baseline of ``bench_simulate.py --bare``: the
legs fold until the joint limits hold them), or ``pd``: a joint PD about the nominal
stance inside the scan (Kp 2000, Kd 20, clipped to +-150 Nm; C MuJoCo keeps the
robot standing with it), which keeps four foot contacts and no limit rows.

Variants (``impl[-modifier...]``), each the shipped model (elliptic cones, Newton
4 iterations x 8 line-search steps, Euler) with:

* ``mjx``: nothing else (MJX's JAX implementation);
* ``warp``: MuJoCo Warp through ``mjx.put_model(..., impl="warp")`` (needs warp-lang);
* ``-cg``: ``opt.solver = CG`` (same iterations);
* ``-pyramidal``: ``opt.cone = PYRAMIDAL``;
* ``-pairs``: explicit ``<contact><pair>`` foot-ground (feet contype 0: no broad phase);
* ``-noflags``: ``opt.disableflags`` for stages this model does not use
  (``NOFLAGS``: spring, frictionloss, filterparent, midphase, refsafe, clampctrl,
  eulerdamp; ``-noeulerdamp`` for eulerdamp alone);
* ``-fric``: per-world foot friction written into the model every step inside the vmap
  (``geom_friction``, or ``pair_friction`` with ``-pairs``), as the library's rollout
  does from its patch map; world i's mu = 0.3 + 0.7 i / B, +0.05 on odd steps (with zero
  control the low-friction worlds splay and fall, so the state differs from ``mjx``'s);
* ``-fricsame``: the same write, of mu = 1 + at most 2e-6 (the model's own friction): the
  cost of the per-world field with the physics of the unmodified model.

Accuracy, per run: world 0's qpos after all chunks against C MuJoCo (float64) stepping
the same model variant, control and friction sequence (``qpos_err_vs_c``; with zero
control the folding legs make this grow with the steps). ``model_check``: each variant's
C model against the default C model over ``--check-steps`` steps of the PD stance
(whether the cheaper setting changes the physics of a standing robot).

C MuJoCo (``--c-rollouts``): ``mujoco.rollout`` of the default model, zero control,
``--c-threads`` threads (default: all cores), same start state.

Examples:

    # CPU check
    python benchmarks/bench_physics.py --variants mjx mjx-cg warp --batches 8 --side-batches 8 \\
        --steps 50 --repeats 2 --c-rollouts 64 --out /tmp/bench_physics_cpu.json
    # GPU
    python benchmarks/bench_physics.py --variants mjx mjx-cg mjx-pyramidal mjx-pairs mjx-noflags \\
        mjx-fric --sweep mjx --batches 1024 4096 8192 16384 65536 --side-batches 8192 --out b.json
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import copy
import datetime
import functools
import importlib.metadata
import io
import json
import os
import pathlib
import platform
import re
import subprocess
import sys
import time
import traceback

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_MODEL = REPO / ".bench_assets" / "hyq.xml"

Q_NOMINAL = np.array([-0.1, 0.75, -1.5, -0.1, 0.75, -1.5, -0.1, -0.75, 1.5, -0.1, -0.75, 1.5])
FOOT_GEOMS = ("lf_foot", "rf_foot", "lh_foot", "rh_foot")
FOOT_RADIUS_M = 0.02175
INITIAL_PENETRATION_M = 5e-4
KP, KD, TAU_MAX = 2000.0, 20.0, 150.0
MATMUL_PRECISION = "highest"
MODIFIERS = ("cg", "pyramidal", "pairs", "noflags", "noeulerdamp", "fric", "fricsame")


def _noflags():
    import mujoco

    b = mujoco.mjtDisableBit
    return (
        b.mjDSBL_SPRING
        | b.mjDSBL_FRICTIONLOSS
        | b.mjDSBL_FILTERPARENT
        | b.mjDSBL_MIDPHASE
        | b.mjDSBL_REFSAFE
        | b.mjDSBL_CLAMPCTRL
        | b.mjDSBL_EULERDAMP
    )


# ---------------------------------------------------------------- model and variants


def load_xml(path: pathlib.Path) -> str:
    if path.exists():
        return path.read_text()
    out = subprocess.run(
        ["git", "-C", str(REPO), "show", "HEAD:jaxslip/model/hyq.xml"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(out)
    return out


def parse_variant(name: str) -> tuple[str, frozenset]:
    impl, *mods = name.split("-")
    if impl not in ("mjx", "warp"):
        raise SystemExit(f"variant {name}: implementation must be mjx or warp")
    bad = [m for m in mods if m not in MODIFIERS]
    if bad:
        raise SystemExit(f"variant {name}: unknown modifiers {bad} (known: {MODIFIERS})")
    return impl, frozenset(mods)


def pairs_xml(xml: str) -> str:
    """Foot-ground contacts as explicit pairs; the feet leave the broad phase."""
    xml2, n = re.subn(
        r'(<default class="foot">\s*<geom )contype="1"', r'\1contype="0"', xml, count=1
    )
    if n != 1:
        raise RuntimeError('pairs: the foot default class\'s contype="1" was not found')
    pairs = "".join(
        f'<pair geom1="{g}" geom2="ground" condim="3" friction="1 1 0.005 0.0001 0.0001" />'
        for g in FOOT_GEOMS
    )
    return xml2.replace("</worldbody>", f"</worldbody>\n  <contact>{pairs}</contact>", 1)


def c_model(xml: str, mods: frozenset):
    import mujoco

    m = mujoco.MjModel.from_xml_string(pairs_xml(xml) if "pairs" in mods else xml)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    if "cg" in mods:
        m.opt.solver = mujoco.mjtSolver.mjSOL_CG
    if "pyramidal" in mods:
        m.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    if "noflags" in mods:
        m.opt.disableflags |= _noflags()
    if "noeulerdamp" in mods:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    return m


def standing_qpos(m) -> np.ndarray:
    import mujoco

    d = mujoco.MjData(m)
    d.qpos[7:] = Q_NOMINAL
    d.qpos[2] = 0.0
    mujoco.mj_kinematics(m, d)
    z_feet = np.array([d.geom(g).xpos[2] for g in FOOT_GEOMS])
    z = -z_feet.mean() + FOOT_RADIUS_M - INITIAL_PENETRATION_M
    return np.r_[0.0, 0.0, z, 1.0, 0.0, 0.0, 0.0, Q_NOMINAL]


def standing_data(m):
    import mujoco

    d = mujoco.MjData(m)
    d.qpos[:] = standing_qpos(m)
    mujoco.mj_forward(m, d)
    return d


def rows_per_world(m) -> tuple[int, int]:
    """(contacts, constraint rows) one world can have: one contact per foot sphere."""
    import mujoco

    ncon = len(FOOT_GEOMS)
    per = 4 if m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else 3
    return ncon, ncon * per + int(m.jnt_limited.sum())


def friction_of(world: np.ndarray, batch: int, t: np.ndarray, same: bool = False):
    """Foot friction of each world at step t (``-fric``; ``-fricsame``: the model's own 1.0
    plus at most 2e-6, so the per-world write costs what it costs while the physics stays
    that of the shipped model)."""
    if same:
        return 1.0 + 1e-6 * (world / max(batch, 1)) * (1 + t % 2)
    return 0.3 + 0.7 * world / max(batch, 1) + 0.05 * (t % 2)


# ---------------------------------------------------------------- C MuJoCo references


def c_trajectory(m, mods, ctrl: str, nsteps: int, batch: int, forces: bool = False):
    """World 0's qpos after ``nsteps`` C steps of the same variant (float64).

    ``forces``: also (4,) each foot's normal force of the last step's solve.
    """
    import mujoco

    m = copy.copy(m)
    d = standing_data(m)
    foot_ids = [m.geom(g).id for g in FOOT_GEOMS]
    for k in range(nsteps):
        if "fric" in mods or "fricsame" in mods:
            mu = friction_of(np.zeros(1), batch, np.array(k), "fricsame" in mods)[0]
            if "pairs" in mods:
                m.pair_friction[:, :2] = mu
            else:
                m.geom_friction[foot_ids, 0] = mu
        if ctrl == "pd":
            d.ctrl[:] = np.clip(KP * (Q_NOMINAL - d.qpos[7:]) - KD * d.qvel[6:], -TAU_MAX, TAU_MAX)
        mujoco.mj_step(m, d)
    if not forces:
        return d.qpos.copy()
    return d.qpos.copy(), c_foot_normal_forces(m, d)


def c_foot_normal_forces(m, d) -> np.ndarray:
    import mujoco

    out = np.zeros(len(FOOT_GEOMS))
    ground = m.geom("ground").id
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = c.geom[1] if c.geom[0] == ground else c.geom[0]
        if c.dist <= 0:
            mujoco.mj_contactForce(m, d, i, f6)
            out[FOOT_GEOMS.index(m.geom(g).name)] = f6[0]
    return out


def model_check(xml: str, variants: list[str], steps: int) -> dict:
    """Each variant's C model against the default C model, PD stance and zero control."""
    out = {}
    for ctrl in ("pd", "zero"):
        ref = c_trajectory(c_model(xml, frozenset()), frozenset(), ctrl, steps, 1)
        for v in variants:
            _, mods = parse_variant(v)
            mods = mods - {"fric", "fricsame"}
            q = c_trajectory(c_model(xml, mods), mods, ctrl, steps, 1)
            out.setdefault("-".join(sorted(mods)) or "default", {})[ctrl] = float(
                np.abs(q - ref).max()
            )
    return {"steps": steps, "max_abs_qpos_diff_vs_default_c": out}


def c_rollout(xml: str, n_rollouts: int, nsteps: int, threads: int) -> dict:
    import mujoco
    from mujoco import rollout

    m = c_model(xml, frozenset())
    d = standing_data(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    init = np.tile(state, (n_rollouts, 1))
    ctrl = np.zeros((n_rollouts, nsteps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(threads)]
    rollout.rollout(m, datas, init[:2], ctrl[:2, :10])  # warm-up
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        rollout.rollout(m, datas, init, ctrl)
        times.append(time.perf_counter() - t0)
    return {
        "variant": "c-mujoco",
        "rollouts": n_rollouts,
        "steps": nsteps,
        "threads": threads,
        "wall_s": min(times),
        "steps_per_s": n_rollouts * nsteps / min(times),
    }


# ---------------------------------------------------------------- MJX / Warp jobs


class Job:
    """One (variant, batch): model, start data, the jitted chunk, its timings."""

    def __init__(self, args, xml, variant, batch):
        import jax
        import jax.numpy as jnp
        import mujoco
        from mujoco import mjx

        self.variant, self.batch, self.args = variant, batch, args
        self.impl, self.mods = parse_variant(variant)
        self.m = c_model(xml, self.mods)
        d = standing_data(self.m)
        kw = {}
        if self.impl == "warp":
            ncon, njmax = rows_per_world(self.m)
            kw = {"naconmax": ncon * batch, "njmax": njmax + args.njmax_slack}
            self.sizes = {"naconmax": kw["naconmax"], "njmax": kw["njmax"]}
        else:
            self.sizes = {}
        impl = "jax" if self.impl == "mjx" else "warp"
        self.mx = mjx.put_model(self.m, impl=impl)
        if self.impl == "warp" and not args.warp_warn:
            # Warp's kernels printf a warning for every world whose line search runs out
            # of its 8 steps (MJX's JAX implementation runs them silently); off
            o = self.mx.opt
            self.mx = self.mx.replace(opt=o.replace(_impl=o._impl.replace(warn_overflow=0)))
        if self.impl == "warp":
            oi = self.mx.opt._impl
            self.sizes.update(
                graph_mode=str(oi.graph_mode),
                warn_overflow=int(oi.warn_overflow),
                graph_conditional=bool(oi.graph_conditional),
                broadphase=int(oi.broadphase),
            )
        d1 = mjx.put_data(self.m, d, impl=impl, **kw)
        self.d = jax.jit(lambda d1, k: jax.vmap(lambda _: d1)(k))(d1, jnp.arange(batch))
        self.world = jnp.arange(batch, dtype=jnp.float32)
        self.fn = jax.jit(self._chunk_fn(), **self._jit_kw())
        self.foot_ids = np.array([self.m.geom(g).id for g in FOOT_GEOMS])
        self.result = {
            "variant": variant,
            "batch": batch,
            "chunk_steps": args.steps,
            "ctrl": args.ctrl,
            **self.sizes,
        }
        del mujoco

    def _jit_kw(self):
        # MJX's own Warp benchmark (mjx/warp/testspeed.py) compiles with this option
        if self.impl == "warp" and self.args.warp_graph_opt:
            return {"compiler_options": {"xla_gpu_graph_min_graph_size": 1}}
        return {}

    def _chunk_fn(self):
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        steps, batch, mods, ctrl = self.args.steps, self.batch, self.mods, self.args.ctrl
        pairs = "pairs" in mods
        foot_ids = (
            None if pairs else jnp.asarray([self.m.geom(g).id for g in FOOT_GEOMS], jnp.int32)
        )
        q0 = jnp.asarray(Q_NOMINAL, jnp.float32)

        def one(mx, d, world, t):
            if "fric" in mods or "fricsame" in mods:
                mu = friction_of(world, batch, t, "fricsame" in mods)
                if pairs:
                    mx = mx.replace(pair_friction=mx.pair_friction.at[:, :2].set(mu))
                else:
                    mx = mx.replace(geom_friction=mx.geom_friction.at[foot_ids, 0].set(mu))
            if ctrl == "pd":
                tau = KP * (q0 - d.qpos[7:]) - KD * d.qvel[6:]
                d = d.replace(ctrl=jnp.clip(tau, -TAU_MAX, TAU_MAX))
            return mjx.step(mx, d)

        def chunk(mx, d, world, t0):
            def body(carry, _):
                d, t = carry
                d = jax.vmap(one, in_axes=(None, 0, 0, None))(mx, d, world, t)
                return (d, t + 1), None

            with jax.default_matmul_precision(MATMUL_PRECISION):
                (d, t), _ = jax.lax.scan(body, (d, t0), None, length=steps)
            return d, t

        return chunk

    def lower(self):
        import jax.numpy as jnp

        t0 = time.perf_counter()
        self.lowered = self.fn.lower(self.mx, self.d, self.world, jnp.int32(0))
        self.result["lower_s"] = time.perf_counter() - t0

    def compile(self):
        t0 = time.perf_counter()
        self.compiled = self.lowered.compile()
        self.result["xla_compile_s"] = time.perf_counter() - t0
        self.result["compile_s"] = self.result["lower_s"] + self.result["xla_compile_s"]
        return self

    def run(self):
        import jax
        import jax.numpy as jnp

        args = self.args
        d, t = self.d, jnp.int32(0)
        times = []
        for k in range(1 + args.repeats):
            t_start = time.perf_counter()
            d, t = self.compiled(self.mx, d, self.world, t)
            jax.block_until_ready(d)
            dt = time.perf_counter() - t_start
            if k == 0:
                self.result["first_call_s"] = dt
            else:
                times.append(dt)
        best, med = min(times), float(np.median(times))
        r = self.result
        r.update(
            chunk_s_best=best,
            chunk_s_median=med,
            steps_per_s=self.batch * args.steps / best,
            steps_per_s_median=self.batch * args.steps / med,
            total_steps=int(t),
        )
        qpos = np.asarray(d.qpos)
        r["finite"] = bool(np.isfinite(qpos).all())
        r["min_base_height_m"] = float(np.nanmin(qpos[:, 2]))
        ref, ref_f = c_trajectory(self.m, self.mods, args.ctrl, int(t), self.batch, forces=True)
        r["qpos_err_vs_c"] = float(np.abs(qpos[0] - ref).max())
        r["foot_normal_n_world0_c"] = ref_f.tolist()
        if self.impl == "warp":
            im = d._impl
            r["nacon_last"] = int(np.asarray(im.nacon).reshape(-1)[0])
            r["nefc_max_last"] = int(np.asarray(im.nefc).max())
            bits = int(np.bitwise_or.reduce(np.asarray(im.overflow).reshape(-1).astype(np.int64)))
            r["overflow_last"] = bits
            r["overflow_names"] = overflow_names(bits)
            fn = jax.jit(jax.vmap(functools.partial(warp_foot_normal_forces, self.foot_map())))
            forces = np.asarray(fn(d))
            r["foot_normal_n_world0"] = forces[0].tolist()
            r["foot_normal_n_mean"] = forces.mean(axis=0).tolist()
        else:
            r["nefc_rows"] = int(d._impl.efc_force.shape[-1])
            fn = jax.jit(
                jax.vmap(
                    functools.partial(
                        mjx_foot_normal_forces, self.foot_map(), "pyramidal" in self.mods
                    )
                )
            )
            forces = np.asarray(fn(d))
            r["foot_normal_n_world0"] = forces[0].tolist()
            r["foot_normal_n_mean"] = forces.mean(axis=0).tolist()
        r["memory_gib"] = memory_gib()
        self.d = None  # free the batch
        return r

    def foot_map(self):
        g2f = -np.ones(self.m.ngeom, np.int32)
        g2f[self.foot_ids] = np.arange(len(FOOT_GEOMS))
        return g2f, self.m.geom("ground").id


def overflow_names(bits: int) -> list[str]:
    try:
        from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType
    except Exception:  # noqa: BLE001
        return []
    return [o.name for o in OverflowType if o.value and o.value & bits and o.name != "ALL"]


def mjx_foot_normal_forces(foot_map, pyramidal, d):
    """(4,) each foot's normal force in one world of MJX (JAX) Data, as the library reads it.

    MJX's JAX implementation has a fixed contact slot per candidate pair;
    ``contact.efc_address`` is its first constraint row (elliptic: the normal;
    pyramidal: the sum of its 4 edge rows).
    """
    import jax.numpy as jnp

    g2f, ground = foot_map
    con = d._impl.contact
    adr = con.efc_address
    f = d._impl.efc_force
    if pyramidal:
        normal = sum(f[jnp.clip(adr + k, 0, f.shape[0] - 1)] for k in range(4))
    else:
        normal = f[jnp.clip(adr, 0, f.shape[0] - 1)]
    normal = jnp.where((adr >= 0) & (con.dist <= 0), normal, 0.0)
    g = con.geom
    foot = jnp.asarray(g2f)[jnp.where(g[:, 0] == ground, g[:, 1], g[:, 0])]
    hit = foot[:, None] == jnp.arange(len(FOOT_GEOMS))[None]
    return jnp.sum(jnp.where(hit, normal[:, None], 0.0), axis=0)


def warp_foot_normal_forces(foot_map, d):
    """(4,) each foot's contact normal force in one world of MJX-Warp Data (inside vmap).

    Warp's contacts are one list shared by all worlds (``contact__*``, naconmax long,
    not batched; ``contact__worldid`` says whose); its constraint rows are per world
    (``efc__*``, (nworld, njmax)). Each contact row holds its contact's index in
    ``efc__id``. Elliptic cones: a contact's first row (``contact__efc_address[c, 0]``)
    is its normal force; pyramidal cones: the normal force is the sum of its edge
    rows' forces (as ``mj_contactForce``). Rows past ``nefc`` are stale and masked.
    """
    import jax.numpy as jnp
    import mujoco

    g2f, ground = foot_map
    im = d._impl
    rows = jnp.arange(im.efc__force.shape[-1])
    elliptic = im.efc__type == int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC)
    pyramidal = im.efc__type == int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL)
    c = jnp.where(elliptic | pyramidal, im.efc__id, 0)
    first = im.contact__efc_address[c, 0] == rows
    valid = (pyramidal | (elliptic & first)) & (rows < im.nefc) & (im.contact__dist[c] <= 0)
    g = im.contact__geom[c]
    foot = jnp.asarray(g2f)[jnp.where(g[:, 0] == ground, g[:, 1], g[:, 0])]
    hit = (foot[:, None] == jnp.arange(len(FOOT_GEOMS))[None]) & valid[:, None]
    return jnp.sum(jnp.where(hit, im.efc__force[:, None], 0.0), axis=0)


def memory_gib():
    import jax

    try:
        stats = jax.devices()[0].memory_stats() or {}
        return stats.get("peak_bytes_in_use", 0) / 2**30
    except Exception:  # noqa: BLE001
        return None


# ---------------------------------------------------------------- environment


def versions() -> dict:
    import jax

    out = {"python": platform.python_version()}
    for name in (
        "jax",
        "jaxlib",
        "mujoco",
        "mujoco-mjx",
        "warp-lang",
        "numpy",
        "jax-cuda12-plugin",
        "jax-cuda13-plugin",
    ):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    dev = jax.devices()[0]
    out["device"] = f"{dev.platform}: {getattr(dev, 'device_kind', '')}"
    out["device_count"] = jax.device_count()
    try:
        smi = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=20,
        )
        if smi.returncode == 0:
            out["nvidia_smi"] = smi.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    out["cpu_count"] = os.cpu_count()
    return out


def warp_available() -> tuple[bool, str]:
    try:
        import warp  # noqa: F401
    except Exception as e:  # noqa: BLE001
        return False, f"warp-lang does not import: {e!r}"
    return True, ""


def write(path, result):
    if path:
        pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(path).write_text(json.dumps(result, indent=1, default=str))


def table(result) -> str:
    runs = [r for r in result["runs"] if "steps_per_s" in r]
    base = {r["batch"]: r["steps_per_s"] for r in runs if r["variant"] == "mjx"}
    c = result.get("c_mujoco", {}).get("steps_per_s")
    lines = [
        f"device {result['versions']['device']}  ctrl {result['args']['ctrl']}  "
        f"chunk {result['args']['steps']} steps, best of {result['args']['repeats']}",
        f"{'variant':24s} {'batch':>6s} {'M steps/s':>9s} {'median':>7s} {'compile':>8s} "
        f"{'1st call':>8s} {'vs mjx':>6s} {'vs C':>6s} {'qpos err':>9s}",
    ]
    for r in sorted(runs, key=lambda r: (r["variant"] != "mjx", r["variant"], r["batch"])):
        b = base.get(r["batch"])
        lines.append(
            f"{r['variant']:24s} {r['batch']:6d} {r['steps_per_s'] / 1e6:9.4g} "
            f"{r['steps_per_s_median'] / 1e6:7.4g} {r['compile_s']:8.1f} {r['first_call_s']:8.1f} "
            f"{(r['steps_per_s'] / b) if b else float('nan'):6.2f} "
            f"{(r['steps_per_s'] / c) if c else float('nan'):6.1f} {r['qpos_err_vs_c']:9.2e}"
        )
    for r in result["runs"]:
        if "error" in r:
            lines.append(f"{r['variant']:24s} {str(r['batch']):>6s} FAILED: {r['error'][:120]}")
    if c:
        cr = result["c_mujoco"]
        lines.append(
            f"C MuJoCo, {cr['threads']} threads, {cr['rollouts']} x {cr['steps']}: "
            f"{c / 1e6:.3f} M steps/s"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", type=pathlib.Path, default=DEFAULT_MODEL)
    p.add_argument("--variants", nargs="*", default=["mjx"])
    p.add_argument(
        "--sweep",
        nargs="*",
        default=["mjx", "warp"],
        help="variants run at every --batches size (the others at --side-batches)",
    )
    p.add_argument("--batches", type=int, nargs="*", default=[1024, 4096, 8192, 16384, 65536])
    p.add_argument("--side-batches", type=int, nargs="*", default=[8192])
    p.add_argument("--steps", type=int, default=200, help="steps per timed chunk")
    p.add_argument("--repeats", type=int, default=3, help="timed chunks after the warm-up")
    p.add_argument("--ctrl", choices=("zero", "pd"), default="zero")
    p.add_argument(
        "--workers",
        type=int,
        default=max(1, (os.cpu_count() or 2) - 1),
        help="concurrent XLA compilations",
    )
    p.add_argument("--c-rollouts", type=int, default=2048, help="0: no C MuJoCo run")
    p.add_argument("--c-steps", type=int, default=200)
    p.add_argument("--c-threads", type=int, default=os.cpu_count())
    p.add_argument("--check-steps", type=int, default=1000, help="0: no model_check")
    p.add_argument(
        "--njmax-slack", type=int, default=4, help="Warp: rows per world beyond the maximum"
    )
    p.add_argument(
        "--no-warp-graph-opt",
        dest="warp_graph_opt",
        action="store_false",
        help="Warp: jit without testspeed's xla_gpu_graph_min_graph_size=1",
    )
    p.add_argument(
        "--warp-warn",
        action="store_true",
        help="Warp: keep its in-kernel overflow warnings (line search, contacts)",
    )
    p.add_argument("--warp-cache", default=os.environ.get("WARP_CACHE_PATH", "/tmp/warp_cache"))
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)

    os.environ.setdefault("WARP_CACHE_PATH", args.warp_cache)
    with contextlib.redirect_stdout(io.StringIO()):  # "Failed to import warp" when absent
        from mujoco import mjx  # noqa: F401
    have_warp, why = warp_available()
    if have_warp:
        import warp as wp

        wp.config.kernel_cache_dir = args.warp_cache
        wp.config.quiet = True

    xml = load_xml(args.model)
    result = {
        "what": "bare HyQ physics throughput (benchmarks/bench_physics.py)",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "argv": sys.argv[1:] if argv is None else argv,
        "args": {k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in vars(args).items()},
        "versions": versions(),
        "warp_available": have_warp,
        "runs": [],
    }
    if not have_warp:
        result["warp_missing"] = why
    print(json.dumps(result["versions"]), flush=True)

    jobs_spec = []
    for v in args.variants:
        impl, _ = parse_variant(v)
        if impl == "warp" and not have_warp:
            result["runs"].append({"variant": v, "batch": None, "error": why})
            continue
        for b in args.batches if v in args.sweep else args.side_batches:
            jobs_spec.append((v, b))

    if args.check_steps:
        t0 = time.perf_counter()
        result["model_check"] = model_check(xml, args.variants, args.check_steps)
        print(
            f"model_check ({time.perf_counter() - t0:.1f} s):",
            json.dumps(result["model_check"]["max_abs_qpos_diff_vs_default_c"]),
            flush=True,
        )
    if args.c_rollouts:
        result["c_mujoco"] = c_rollout(xml, args.c_rollouts, args.c_steps, args.c_threads)
        print("C MuJoCo:", json.dumps(result["c_mujoco"]), flush=True)
        write(args.out, result)

    # lower in this thread (tracing; Warp registers its FFI targets), compile concurrently
    jobs = []
    for v, b in jobs_spec:
        try:
            job = Job(args, xml, v, b)
            job.lower()
            jobs.append(job)
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            result["runs"].append({"variant": v, "batch": b, "error": repr(e)})
    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(args.workers) as pool:
        futures = {pool.submit(j.compile): j for j in jobs}
        for f in concurrent.futures.as_completed(futures):
            j = futures[f]
            try:
                f.result()
                print(f"compiled {j.variant} {j.batch}: {j.result['compile_s']:.1f} s", flush=True)
            except Exception as e:  # noqa: BLE001
                traceback.print_exc()
                j.result["error"] = repr(e)
    result["compile_wall_s"] = time.perf_counter() - t0
    print(f"all compiled in {result['compile_wall_s']:.1f} s ({args.workers} workers)", flush=True)

    # run in the order of --variants, each from its smallest batch (Warp's kernels
    # compile at a variant's first call)
    jobs.sort(key=lambda j: (args.variants.index(j.variant), j.batch))
    for j in jobs:
        if "error" in j.result:
            result["runs"].append(j.result)
            continue
        try:
            r = j.run()
            print(
                f"{j.variant} {j.batch}: {r['steps_per_s'] / 1e6:.3f} M steps/s (median "
                f"{r['steps_per_s_median'] / 1e6:.3f}), first call {r['first_call_s']:.1f} s, "
                f"qpos err vs C {r['qpos_err_vs_c']:.2e}",
                flush=True,
            )
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            j.result["error"] = repr(e)
        result["runs"].append(j.result)
        j.compiled = j.lowered = None
        write(args.out, result)

    result["table"] = table(result)
    write(args.out, result)
    print()
    print(result["table"])


if __name__ == "__main__":
    main()
