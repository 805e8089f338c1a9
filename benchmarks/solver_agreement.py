"""How much the solver setting changes one physics step: MJX and C MuJoCo vs a converged solve.

States come from closed-loop C MuJoCo rollouts of the thesis presets (the JAX
planner and controller in the loop, per-foot patch friction, a converged
solver: 100 Newton iterations, 50 line-search steps, tolerance 1e-12),
sampled every ``--every`` steps after the stand phase, with their real warm
starts. From each state, one step is taken by

* MJX with each setting ``--solvers ITERS:LS`` (float32, vmapped), and
* C MuJoCo with the same setting (float64),

and compared with the converged C step: the contact-point velocity of each
foot in W after the step (what the slip label thresholds at 0.05 m/s), each
foot's normal contact force, and the generalised velocity change
(relative error |dv - dv_ref| / |dv_ref|). Writes JSON to ``--out``; prints
a table. ``--robot NAME|SPEC`` (default hyq): the robot (its presets, its contact
threshold ``label_contact_min_n`` for "in contact"). CPU is enough:

    JAX_PLATFORMS=cpu python benchmarks/solver_agreement.py --solvers 4:8 1:4 1:5 2:4
"""

import argparse
import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

REFERENCE = (100, 50, 1e-12)
ROBOT = "hyq"  # the robot (a shipped name or a spec path): main sets it from --robot


@functools.cache
def robot_of():
    from jaxslip import robots

    return robots.load(ROBOT)


def c_model(iters, ls, tol=None):
    m = robot_of().mj_model()
    m.opt.iterations, m.opt.ls_iterations = iters, ls
    if tol is not None:
        m.opt.tolerance = tol
    return m


def foot_normal_forces(model, data):
    """(4,) normal force of each foot's contacts with anything, from mj_contactForce."""
    from jaxslip.model import csim

    return csim.foot_normal_forces(robot_of(), model, data)


def closed_loop(params, n_steps, model, on_step):
    """One rollout in C MuJoCo with the JAX planner/controller in the loop.

    ``jaxslip.model.csim.closed_loop`` of the robot; ``on_step(k, data, mu)``
    is called with the step's inputs set, just before ``mj_step``.
    """
    from jaxslip.model import csim

    csim.closed_loop(robot_of(), params, n_steps, model, on_step=on_step)


def sample_states(scenario, seconds, every, start_s):
    """Closed loop in C (converged solver); full states at every ``every``-th step."""
    from jaxslip.model import scenarios

    robot = robot_of()
    params = scenarios.rollout_params(robot, scenario, 0, np.arange(1), noise_scale=0.0)
    params = jax.tree.map(lambda x: x[0], params)
    start = int(round(start_s / robot.timestep_s))
    out = []

    def keep(k, data, mu):
        if k >= start and k % every == 0:
            out.append({"qpos": data.qpos.copy(), "qvel": data.qvel.copy(),
                        "warm": data.qacc_warmstart.copy(), "ctrl": data.ctrl.copy(),
                        "mu": np.asarray(mu, np.float64).copy()})  # fmt: skip

    closed_loop(params, int(round(seconds / robot.timestep_s)), c_model(*REFERENCE), keep)
    return out


def c_step(model, state):
    """One C step from ``state``; (qvel after, foot contact-point vel W (4,3), normals (4,))."""
    feet = [model.geom(g).id for g in robot_of().foot_geoms]
    model.geom_friction[feet, 0] = state["mu"]
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = state["qpos"], state["qvel"], state["ctrl"]
    d.qacc_warmstart[:] = state["warm"]
    mujoco.mj_step(model, d)
    return d.qpos.copy(), d.qvel.copy(), foot_normal_forces(model, d)


def foot_vel_w(qpos, qvel):
    from jaxslip.model import labels, simulate

    robot = robot_of()

    def one(p, v):
        q, qd = simulate.joints_of(robot, p, v)
        return labels.contact_point_velocities_w(robot, p[3:7], v[:3], v[3:6], q, qd)

    f = jax.jit(jax.vmap(one))
    return np.asarray(f(jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32)))


def mjx_step(iters, ls, states):
    from jaxslip.model import simulate
    from jaxslip.model._mjx import mjx

    model = c_model(iters, ls)
    mx = mjx.put_model(model)
    ids = simulate._ids(robot_of())
    d0 = mujoco.MjData(model)

    def put(s):
        d0.qpos[:], d0.qvel[:], d0.ctrl[:] = s["qpos"], s["qvel"], s["ctrl"]
        d0.qacc_warmstart[:] = s["warm"]
        return mjx.put_data(model, d0)

    batch = jax.tree.map(lambda *x: jnp.stack(x), *[put(s) for s in states])
    mu = jnp.asarray(np.stack([s["mu"] for s in states]), jnp.float32)

    @jax.jit
    def step(mu, d):
        def one(m, d):
            fr = mx.geom_friction.at[ids.foot_geoms, 0].set(m)
            nd = mjx.step(mx.replace(geom_friction=fr), d)
            adr = nd._impl.contact.efc_address[ids.contact_of_foot]
            normal = jnp.where(adr >= 0, nd._impl.efc_force[adr], 0.0)
            normal = jnp.where(nd._impl.contact.dist[ids.contact_of_foot] <= 0.0, normal, 0.0)
            return nd.qpos, nd.qvel, normal

        return jax.vmap(one)(mu, d)

    t0 = time.perf_counter()
    out = jax.block_until_ready(step(mu, batch))
    return [np.asarray(x, np.float64) for x in out], time.perf_counter() - t0


def errors(qpos, qvel, normal, ref, states):
    v_ref = foot_vel_w(ref[0], ref[1])
    v = foot_vel_w(qpos, qvel)
    dv_ref = ref[1] - np.stack([s["qvel"] for s in states])
    rel = np.linalg.norm(qvel - ref[1], axis=-1) / np.maximum(np.linalg.norm(dv_ref, axis=-1), 1e-9)
    in_contact = ref[2] > robot_of().defaults.label_contact_min_n
    fv = np.linalg.norm((v - v_ref)[..., :2], axis=-1)[in_contact]
    fn = np.abs(normal - ref[2])[in_contact]
    from jaxslip.model import labels

    v_slip = labels.V_SLIP_MPS
    label_flip = (
        (np.linalg.norm(v[..., :2], axis=-1) > v_slip)
        != (np.linalg.norm(v_ref[..., :2], axis=-1) > v_slip)
    )[in_contact]

    def q(x):
        return {p: float(np.percentile(x, p)) for p in (50, 95, 99, 100)}

    return {
        "qvel_change_rel_error": q(rel),
        "foot_speed_error_mps_in_contact": q(fv),
        "normal_force_error_n_in_contact": q(fn),
        "slip_threshold_disagreement_fraction": float(label_flip.mean()),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--solvers", nargs="+", default=["4:8", "1:4", "1:5", "2:4"])
    ap.add_argument("--scenarios", nargs="+", default=["trot-one", "crawl-one"])
    ap.add_argument("--seconds", type=float, default=4.5)
    ap.add_argument("--start", type=float, default=0.5)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    global ROBOT
    ROBOT = args.robot

    from jaxslip import data as dataset

    t0 = time.perf_counter()
    states = []
    for sc in args.scenarios:
        states += sample_states(sc, args.seconds, args.every, args.start)
    print(f"{len(states)} states in {time.perf_counter() - t0:.1f} s", flush=True)
    ref_model = c_model(*REFERENCE)
    ref = [np.stack(x) for x in zip(*[c_step(ref_model, s) for s in states], strict=True)]
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "versions": dataset.versions(),
        "device": dataset.device_info(),
        "robot": robot_of().ref,
        "states": len(states),
        "scenarios": args.scenarios,
        "reference": {
            "iterations": REFERENCE[0],
            "ls_iterations": REFERENCE[1],
            "tolerance": REFERENCE[2],
        },
        "solvers": {},
    }
    for s in args.solvers:
        it, ls = (int(x) for x in s.split(":"))
        cm = c_model(it, ls)
        c = [np.stack(x) for x in zip(*[c_step(cm, st) for st in states], strict=True)]
        (mq, mv, mn), wall = mjx_step(it, ls, states)
        result["solvers"][s] = {
            "c_mujoco_vs_converged": errors(*c, ref, states),
            "mjx_vs_converged": errors(mq, mv, mn, ref, states),
            "mjx_vs_c_same_setting": errors(mq, mv, mn, c, states),
        }
        print(s, json.dumps(result["solvers"][s]), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=2))
    print(
        "\nsetting  who           foot-speed err p50/p99/max [mm/s]  normal err p50/p99 [N]"
        "  dv rel p50/p99  slip-threshold flips"
    )
    for s, r in result["solvers"].items():
        for who in ("mjx_vs_converged", "c_mujoco_vs_converged", "mjx_vs_c_same_setting"):
            e = r[who]
            fv, fn, rel = (
                e[k]
                for k in (
                    "foot_speed_error_mps_in_contact",
                    "normal_force_error_n_in_contact",
                    "qvel_change_rel_error",
                )
            )
            print(
                f"{s:6s} {who:22s} {1e3 * fv[50]:6.2f} {1e3 * fv[99]:7.2f} {1e3 * fv[100]:7.2f}"
                f"   {fn[50]:7.2f} {fn[99]:7.2f}   {rel[50]:.4f} {rel[99]:.4f}"
                f"   {e['slip_threshold_disagreement_fraction']:.4f}"
            )


if __name__ == "__main__":
    main()
