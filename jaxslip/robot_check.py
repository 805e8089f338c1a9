"""``jaxslip robot check``: bring a robot and see whether jaxslip can use it (SPEC §13).

``check(spec)`` loads a robot spec (or a shipped robot's name), prints what was
read and derived, and checks, saying plainly what fails:

1. **kinematics**: the chain's foot positions and Jacobians against MuJoCo's
   ``site_xpos`` and ``mj_jacSite`` at random joint angles within the limits
   (float64; pass ≤ ``KIN_TOL_M``);
2. **stand** (MJX, the library's rollout): 2 s standing on flat ground — upright,
   trunk near its nominal height, the four feet carry the weight, and the
   contact estimate from torques sees all four feet;
3. **walk**: a few seconds of crawl and of trot on uniform ground at the middle
   of the robot's speed ranges — upright, trunk level in trot, speed tracked,
   next to no slip labels on non-slippery ground.

Library code: it reports through ``out`` (a print-like callable) and returns
whether every check passed; ``jaxslip.cli`` prints and sets the exit status.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from jaxslip import robots, schema
from jaxslip.robots.robot import Robot

KIN_TOL_M = 1e-6
KIN_SAMPLES = 200
STAND_S = 2.0
#: Pass marks of the stand and the walks (the targets of issue 19 for Go1).
LIMITS = {
    "stand_height_rel": 0.10,  # |trunk height - nominal| / nominal at the end of the stand
    "stand_angle_deg": 2.0,  # |roll|, |pitch| during the stand
    "stand_weight_rel": 0.05,  # |sum of normal forces - m g| / m g, last second
    "stand_contact": 0.95,  # share of stand samples whose contact estimate has all four feet
    "trot_angle_p99_deg": 2.0,  # trot |roll|, |pitch| 99th percentile after the ramp
    "speed_rel": 0.3,  # |forward travel / time - command| / command after the ramp
    "false_labels": 0.001,  # slip labels on non-slippery ground / contact samples
    # contact estimate (SPEC §3, the robot's default ``contact.default_contact_params``)
    # against the simulator's contact, after the ramp (issue 29's targets)
    "contact_stance": 0.99,  # share of true-stance samples estimated in contact
    "contact_swing": 0.97,  # share of true-swing samples estimated in swing
}


@dataclasses.dataclass
class _Report:
    out: Callable[[str], None]
    failed: list

    def line(self, text: str = "") -> None:
        self.out(text)

    def result(self, name: str, ok: bool, detail: str) -> None:
        self.out(f"  [{'pass' if ok else 'FAIL'}] {name}: {detail}")
        if not ok:
            self.failed.append(name)


def describe(robot: Robot, out: Callable[[str], None]) -> None:
    """Prints a robot's numbers and defaults (derived, and the spec's overrides)."""
    out(f"robot {robot.name} (digest {robot.digest})")
    out(f"  mass {robot.mass_kg:.3f} kg, CoM in B at the nominal pose "
        f"{np.array2string(robot.com_nominal_b, precision=4)} m")  # fmt: skip
    out(f"  nominal trunk height {robot.nominal_height_m:.4f} m, leg length (thigh + shank) "
        f"{robot.leg_length_m:.4f} m, foot radius {robot.foot_radius_m:.4f} m")  # fmt: skip
    out(
        f"  timestep {robot.timestep_s:g} s, gravity {robot.gravity_mps2:g} m/s^2; "
        f"the model as prepared: {'; '.join(robot.spec_changes) or 'the MJCF as it is'}"
    )
    from jaxslip.model import gait

    feet = gait.nominal_feet_b(robot)
    for i, leg in enumerate(schema.LEGS):
        j = slice(3 * i, 3 * i + 3)
        limits = ", ".join(
            f"[{lo:.3g}, {hi:.3g}]"
            for lo, hi in zip(robot.joint_lower[j], robot.joint_upper[j], strict=True)
        )
        out(f"  {leg}: joints {', '.join(robot.joint_names[j])}; nominal "
            f"{np.array2string(robot.q_nominal[j], precision=3)} rad; limits {limits}; torque "
            f"{np.array2string(robot.torque_limit_nm[j], precision=3)} Nm; foot "
            f"{robot.foot_sites[i]} at {np.array2string(feet[i], precision=4)} m in B")  # fmt: skip
    overrides = robot.spec.get("defaults", {})
    out("  defaults (derived by the formula; * = the spec's override):")
    for f in dataclasses.fields(robot.defaults):
        value = getattr(robot.defaults, f.name)
        mark = "*" if f.name in overrides else " "
        derived = robot.derived[f.name]
        extra = f"  (formula {_fmt(derived)})" if f.name in overrides else ""
        out(f"   {mark} {f.name} = {_fmt(value)}{extra}")


def _fmt(v) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
    return f"{v:.4g}"


def kinematics_error(robot: Robot, samples: int = KIN_SAMPLES, seed: int = 0):
    """Largest foot-position [m] and Jacobian [m/rad] error of the chain against MuJoCo.

    Random joint angles uniform within the limits, trunk at the origin; MuJoCo's
    ``site_xpos`` and ``mj_jacSite`` (translational rows, the legs' joint
    columns) against ``kinematics.leg_kinematics`` in float64.
    """
    import jax
    import mujoco

    from jaxslip.model import kinematics

    model = robot.mj_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.joint_lower, robot.joint_upper, (samples, 12))
    sites = [model.site(s).id for s in robot.foot_sites]
    ref_pos = np.zeros((samples, 4, 3))
    ref_jac = np.zeros((samples, 4, 3, 3))
    jacp = np.zeros((3, model.nv))
    for k, q in enumerate(qs):
        data.qpos[:7] = (0, 0, 0, 1, 0, 0, 0)
        data.qpos[list(robot.qpos_index)] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for i, s in enumerate(sites):
            ref_pos[k, i] = data.site_xpos[s]
            mujoco.mj_jacSite(model, data, jacp, None, s)
            ref_jac[k, i] = jacp[:, list(robot.dof_index[3 * i : 3 * i + 3])]
    with jax.enable_x64(True):
        kin = jax.jit(lambda q: kinematics.leg_kinematics(robot, q))(qs)
        pos, jac = np.asarray(kin.foot_pos), np.asarray(kin.jac)
    return float(np.max(np.abs(pos - ref_pos))), float(np.max(np.abs(jac - ref_jac)))


def _angles_deg(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, x, y, z = (quat[..., i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return np.degrees(roll), np.degrees(pitch)


def walk(robot: Robot, seconds: float, seed: int = 0) -> dict:
    """Stand, crawl and trot on uniform ground (μ 1, no noise): one batch of three rollouts.

    The stand is a crawl whose slot is so long that no leg lifts in the time
    simulated; crawl and trot run at the middle of the robot's speed ranges.

    Returns:
      dict of the three rollouts' records (``simulate.simulate_batch``), with
      the commanded speeds.
    """
    import jax
    import jax.numpy as jnp

    from jaxslip.model import scenarios, simulate

    d = robot.defaults
    crawl_v = float(np.mean(d.crawl_speed_mps))
    trot_v = float(np.mean(d.trot_speed_mps))
    stand = scenarios.uniform_ground(robot, "crawl", 0.0, 1.0, period_s=1e4)
    crawl = scenarios.uniform_ground(robot, "crawl", crawl_v, 1.0)
    trot = scenarios.uniform_ground(robot, "trot", trot_v, 1.0)
    params = jax.tree.map(lambda *x: jnp.concatenate(x), stand, crawl, trot)
    keys = scenarios.sim_keys(seed, np.arange(3))
    n_steps = int(round(max(seconds, STAND_S) / robot.timestep_s))
    fields = ("q", "qd", "tau", "gravity_b", "contact_true", "contact_force_n", "slip_label",
              "base_pos_w", "base_quat_w", "base_vel_w")  # fmt: skip
    mx = simulate.make_model(robot)
    out = simulate.simulate_batch(robot, mx, params, keys, n_steps, chunk_steps=n_steps,
                                  fields=fields)  # fmt: skip
    out["contact_est"] = estimate_contact(robot, out)
    out["speed_cmd"] = np.array([0.0, crawl_v, trot_v])
    return out


def estimate_contact(robot: Robot, walked: dict, contact_model=None) -> np.ndarray:
    """(3, T, 4) contact estimate of ``walk``'s rollouts (SPEC §3; default model: the robot's)."""
    import jax

    from jaxslip.model import contact

    model = contact.default_contact_params(robot) if contact_model is None else contact_model
    t = np.arange(walked["q"].shape[1]) * robot.timestep_s
    log = {"t": t, **{k: walked[k] for k in ("q", "qd", "tau", "gravity_b")}}
    return np.asarray(jax.jit(lambda x: contact.estimate_log(robot, model, x)[0])(log))


def contact_agreement(contact_est: np.ndarray, contact_true: np.ndarray) -> tuple[float, float]:
    """(share of true-stance samples estimated in contact, of true-swing ones in swing).

    SPEC §9's ``detect.metrics.contact_agreement``, pooled, as floats.
    """
    from jaxslip.detect import metrics

    stance, swing = metrics.contact_agreement(contact_est, contact_true)["pooled"]
    return float(stance), float(swing)


def check(spec, seconds: float = 4.0, walk_too: bool = True, out=print, *, walk=None) -> bool:
    """Loads, describes and checks a robot (module docstring); True when everything passes.

    Args:
      spec: a spec file (TOML/JSON) or a shipped robot's name.
      seconds: length of each walk [s].
      walk_too: also stand and walk it (MJX: compiles for a minute on a CPU).
      out: where the report goes (a print-like callable).
      walk: alias of ``walk_too`` (the CLI's name).

    Raises:
      InputError: the spec or MJCF is unusable (the message names the field).
    """
    if walk is not None:
        walk_too = walk
    robot = robots.load(spec)
    rep = _Report(out, [])
    describe(robot, rep.line)
    rep.line("checks:")
    e_pos, e_jac = kinematics_error(robot)
    rep.result("kinematics", e_pos <= KIN_TOL_M and e_jac <= KIN_TOL_M,
               f"foot positions {e_pos:.2e} m, Jacobians {e_jac:.2e} m/rad from MuJoCo's "
               f"sites ({KIN_SAMPLES} random poses; pass <= {KIN_TOL_M:g})")  # fmt: skip
    if walk_too:
        _walk_checks(robot, seconds, rep)
    rep.line("all checks pass" if not rep.failed else f"failed: {', '.join(rep.failed)}")
    return not rep.failed


def _walk_checks(robot: Robot, seconds: float, rep: _Report, walked: dict | None = None,
                 contact_model=None) -> None:  # fmt: skip
    from jaxslip.model import gait

    r = walk(robot, seconds) if walked is None else walked
    if contact_model is not None:
        r = {**r, "contact_est": estimate_contact(robot, r, contact_model)}
    dt = robot.timestep_s
    lim = LIMITS
    n_stand = int(round(STAND_S / dt))
    valid = r["valid"]
    roll, pitch = _angles_deg(r["base_quat_w"])
    h = r["base_pos_w"][0, n_stand - 1, 2]
    weight = robot.mass_kg * robot.gravity_mps2
    last = slice(n_stand - int(round(1.0 / dt)), n_stand)
    fz = r["contact_force_n"][0, last].sum(-1).mean()
    all4 = r["contact_est"][0, :n_stand].all(-1).mean()
    ang = max(np.abs(roll[0, :n_stand]).max(), np.abs(pitch[0, :n_stand]).max())
    rep.result(
        "stand",
        bool(valid[0]) and abs(h / robot.nominal_height_m - 1) <= lim["stand_height_rel"]
        and ang <= lim["stand_angle_deg"] and abs(fz / weight - 1) <= lim["stand_weight_rel"]
        and all4 >= lim["stand_contact"],
        f"{'upright' if valid[0] else 'FELL'}; trunk {h:.3f} m (nominal "
        f"{robot.nominal_height_m:.3f}); |roll|,|pitch| <= {ang:.2f} deg; normal forces "
        f"{fz:.1f} N for m g {weight:.1f} N; contact estimate sees all four feet in "
        f"{100 * all4:.1f} % of samples",
    )  # fmt: skip
    after = slice(int(round((gait.STAND_S + gait.RAMP_S) / dt)), None)
    for k, name in ((1, "crawl"), (2, "trot")):
        v = np.linalg.norm(r["base_vel_w"][k, after, :2], axis=-1)
        x = r["base_pos_w"][k, after, 0]  # heading +x; the crawl also sways sideways
        forward = (x[-1] - x[0]) / (dt * (len(x) - 1))
        cmd = r["speed_cmd"][k]
        contact = r["contact_true"][k, after]
        false = r["slip_label"][k, after].sum() / max(contact.sum(), 1)
        a99 = max(np.percentile(np.abs(roll[k, after]), 99),
                  np.percentile(np.abs(pitch[k, after]), 99))  # fmt: skip
        ok = bool(valid[k]) and abs(forward / cmd - 1) <= lim["speed_rel"] and (
            false <= lim["false_labels"])  # fmt: skip
        if name == "trot":
            ok = ok and a99 <= lim["trot_angle_p99_deg"]
        stance, swing = contact_agreement(r["contact_est"][k, after], contact)
        rep.result(
            f"{name} contact",
            stance >= lim["contact_stance"] and swing >= lim["contact_swing"],
            f"the contact estimate agrees with the simulator's in {100 * stance:.2f} % of "
            f"stance samples (pass >= {100 * lim['contact_stance']:g}) and {100 * swing:.2f} % "
            f"of swing samples (pass >= {100 * lim['contact_swing']:g})",
        )  # fmt: skip
        rep.result(
            name,
            ok,
            f"{'upright' if valid[k] else 'FELL'} for {r['t'][-1] + dt:.1f} s; forward speed "
            f"{forward:.3f} m/s for {cmd:.3f} commanded (|v| p99 {np.percentile(v, 99):.3f}); "
            f"|roll|,|pitch| p99 {a99:.2f} deg; false slip labels "
            f"{100 * false:.3f} % of contact",
        )
    if any(math.isnan(x) for x in (h, fz)):
        rep.result("finite", False, "the simulation diverged (NaN)")


__all__ = [
    "LIMITS",
    "check",
    "contact_agreement",
    "describe",
    "estimate_contact",
    "kinematics_error",
    "walk",
]
