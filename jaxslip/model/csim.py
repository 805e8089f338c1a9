"""C MuJoCo as the referee of the MJX and MuJoCo Warp rollouts (issue 31).

``closed_loop`` is the C MuJoCo counterpart of ``simulate`` for any robot:
the same planner and controller (the jitted JAX functions, in full float32
as ``simulate.step``), each foot geom's friction set from the patch map
under it exactly as ``simulate.step`` does, and the same ground truth: the
normal force of each foot from ``mj_contactForce`` after the step, the
contact-point velocity before it, the SPEC §8 labels from both, and the same
fall rule (``simulate.record``'s ``ok``). It steps one rollout in a Python
loop, float64, the solver settings of the C model it is given.

The label-statistics rule (BENCHMARKS.md "Solver settings"; one rule, one
place, read by ``benchmarks/solver_labels.py``, ``benchmarks/referee.py`` and
the tests) is here too, since C MuJoCo is what it referees against:

* ``label_counts``: per rollout, from (N, T, 4) labels: valid, slip-label and
  true-contact samples, SPEC §8 events per leg;
* ``label_statistics``: per gait and leg, the slip fraction (slip-label
  samples / true-contact samples of the valid rollouts), SPEC §8 events per
  valid rollout, and the walking success (valid fraction);
* ``referee_verdict``: a candidate passes when, per gait and leg, its slip
  fraction and its events per rollout are within ``1 ± tol`` (10 %) of the
  reference's, and its valid fraction within ``valid_pp`` (1) percentage
  point of the reference's;
* ``paired_bootstrap``: the rule's ratios with a paired bootstrap 95 %
  interval over rollouts, and the reference's own sampling noise.

Importing this module loads MJX (through ``jaxslip.model.simulate``).
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.detect import metrics
from jaxslip.model import controller, gait, kinematics, labels, simulate, terrain
from jaxslip.robots.robot import Robot

LEGS = ("LF", "RF", "LH", "RH")
GAITS = ("crawl", "trot")
#: The rule's defaults: ±10 % on every per-gait, per-leg ratio, 1 percentage point
#: of walking success (BENCHMARKS.md "Solver settings" says why).
TOLERANCE = 0.10
VALID_PP = 1.0
#: Per-rollout counts ``label_counts`` returns (and ``label_statistics`` reads).
COUNT_KEYS = ("valid", "slip_samples", "contact_samples", "events")
_SLACK = 1e-9  # a ratio of exactly 1 ± tol passes (float rounding of the ratio)


# --- the closed loop in C MuJoCo -----------------------------------------------------------


def foot_geom_ids(robot: Robot, model: mujoco.MjModel) -> list[int]:
    """The geom ids of the robot's four feet in ``model`` (LF, RF, LH, RH)."""
    return [model.geom(g).id for g in robot.foot_geoms]


def foot_normal_forces(
    robot: Robot, model: mujoco.MjModel, data: mujoco.MjData, foot_ids=None
) -> np.ndarray:
    """Each foot's normal force from its contacts with anything, from ``mj_contactForce``.

    Args:
      robot: the robot.
      model: the C model.
      data: its data after a step (the step's contacts and their forces).
      foot_ids: ``foot_geom_ids(robot, model)`` if already known.

    Returns:
      (4,) normal forces [N] (contacts with dist <= 0 only, as MJX's read-out).
    """
    foot_ids = foot_geom_ids(robot, model) if foot_ids is None else foot_ids
    out = np.zeros(4)
    force = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for leg, g in enumerate(foot_ids):
            if g in (c.geom1, c.geom2) and c.dist <= 0:
                mujoco.mj_contactForce(model, data, i, force)
                out[leg] += force[0]
    return out


@functools.cache
def _policy(robot: Robot):
    """One jitted control step of ``simulate.step``, for the state C MuJoCo gives.

    (params, ctrl_state, qpos, qvel, qfrc_bias, contact, t) ->
    (ctrl_state, [tau (12), foot mu (4), contact-point velocities in W (12),
    upright (1)] as one float32 vector: one transfer to the host per step).
    """

    @jax.jit
    def policy(params, ctrl_state, qpos, qvel, bias, contact, t):
        with jax.default_matmul_precision(simulate.MATMUL_PRECISION):
            q, qd = simulate.joints_of(robot, qpos, qvel)
            truth = controller.RobotState(
                base_pos_w=qpos[:3],
                base_quat_w=qpos[3:7],
                base_vel_w=qvel[:3],
                base_angvel_b=qvel[3:6],
                q=q,
                qd=qd,
                bias_legs=simulate._take(bias, robot.dof_index),
                contact=contact,
            )
            ref = gait.gait_reference(robot, params.gait, t)
            kin = kinematics.leg_kinematics(robot, q)
            ctrl_state, cmd = controller.control(
                robot, params.ctrl, ctrl_state, truth, ref, params.gait.base_height_m, kin
            )
            rot = controller.quat_to_mat(truth.base_quat_w)
            feet_w = truth.base_pos_w + kin.foot_pos @ rot.T
            mu = terrain.friction_at(params.terrain, feet_w[:, :2])
            vel_w = labels.contact_point_velocities_w(
                robot, truth.base_quat_w, truth.base_vel_w, truth.base_angvel_b, q, qd, kin
            )
            upright = simulate._upright(robot, truth.base_quat_w, truth.base_pos_w[2])
            out = jnp.concatenate(
                [cmd.tau, mu, vel_w.reshape(-1), upright.astype(jnp.float32)[None]]
            )
        return ctrl_state, out.astype(jnp.float32)

    return policy


def closed_loop(
    robot: Robot,
    params: simulate.RolloutParams,
    n_steps: int,
    model: mujoco.MjModel | None = None,
    set_foot_friction: bool = True,
    push=None,
    on_step=None,
    stop_when_fallen: bool = False,
) -> dict[str, np.ndarray]:
    """One rollout in C MuJoCo with the JAX planner and controller in the loop.

    Step k is ``simulate.step``'s: the controller reads the true state at t_k
    (float32, the contact flags of the last step's normal forces), each foot
    geom's friction is set from the patch map under it, C MuJoCo steps, and
    the foot normal forces of that step's solve (``foot_normal_forces``)
    give the next contact flags. The records refer to t_k as
    ``simulate.simulate_batch``'s do.

    Args:
      robot: the robot (its planner, controller, joint and actuator maps).
      params: unbatched ``simulate.RolloutParams`` without sim-to-real factors
        (``factors`` empty: the C model is the nominal robot).
      n_steps: steps to run.
      model: the C model (default: ``robot.mj_model()``; its solver settings
        are the referee's). Its foot friction is changed in place.
      set_foot_friction: set the foot geoms' friction from the patch map each
        step (the simulator's mechanism); False for models with real tiled patches.
      push: optional (start_step, stop_step, force_w (3,)) applied to the trunk.
      on_step: optional ``on_step(k, data, mu)``, called with the step's inputs
        set, just before ``mj_step``.
      stop_when_fallen: stop after the first step whose record is not fine
        (the rollout is then invalid; the arrays are that much shorter).

    Returns:
      dict of per-step arrays (T = the steps run): qpos, qvel (T, nq / nv), the
      state at t_k; tau (T, 12), the commanded joint torques; contact_force_n
      (T, 4); foot_vel_w (T, 4, 3), the contact-point velocities; foot_mu (T, 4);
      foot_pos_w (T, 4, 3), MuJoCo's foot geom centres when the step starts
      (from the previous step's kinematics; the first, from ``mj_forward``);
      contact_true, slip_label (T, 4) bool, SPEC §8; ok (T,) bool, the step's
      record is fine (upright, finite, no MuJoCo divergence reset); and valid
      () bool, every step was fine and all ``n_steps`` ran.

    Raises:
      ValueError: ``params`` has sim-to-real factors, or ``n_steps`` < 1.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, not {n_steps}")
    if params.factors:
        raise ValueError(
            f"the C closed loop simulates the nominal robot; params has factors "
            f"{sorted(params.factors)}"
        )
    model = robot.mj_model() if model is None else model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(simulate.initial_qpos(robot, params.init_xy_w, params.init_yaw))
    mujoco.mj_forward(model, data)
    policy = _policy(robot)
    params = jax.device_put(params)  # once, not at every step
    foot_ids = foot_geom_ids(robot, model)
    act = np.asarray(robot.actuator_index)
    trunk = model.body(robot.trunk_body).id
    f_min = robot.defaults.label_contact_min_n
    dt = np.float32(model.opt.timestep)
    bad_qacc = mujoco.mjtWarning.mjWARN_BADQACC
    ctrl_state = controller.init_state(jnp.asarray(robot.q_nominal, jnp.float32))
    contact = np.ones(4, bool)
    names = ("qpos", "qvel", "tau", "contact_force_n", "foot_vel_w", "foot_mu", "foot_pos_w", "ok")
    rec = {k: [] for k in names}
    for k in range(n_steps):
        ctrl_state, out = policy(
            params,
            ctrl_state,
            data.qpos.astype(np.float32),
            data.qvel.astype(np.float32),
            data.qfrc_bias.astype(np.float32),
            contact,
            np.float32(k) * dt,
        )
        out = np.asarray(out)
        tau, mu, vel_w, upright = out[:12], out[12:16], out[16:28].reshape(4, 3), out[28] > 0.5
        if set_foot_friction:
            model.geom_friction[foot_ids, 0] = mu
        data.ctrl[:] = 0.0
        data.ctrl[act] = tau
        data.xfrc_applied[:] = 0.0
        if push is not None and push[0] <= k < push[1]:
            data.xfrc_applied[trunk, :3] = push[2]
        rec["qpos"].append(data.qpos.copy())
        rec["qvel"].append(data.qvel.copy())
        rec["foot_pos_w"].append(data.geom_xpos[foot_ids].copy())
        if on_step is not None:
            on_step(k, data, mu)
        resets = data.warning[bad_qacc].number
        mujoco.mj_step(model, data)
        normal = foot_normal_forces(robot, model, data, foot_ids)
        contact = normal > f_min
        ok = bool(
            upright
            and data.warning[bad_qacc].number == resets  # no reset after a divergence
            and np.isfinite(out).all()
            and np.isfinite(normal).all()
            and np.isfinite(rec["qpos"][-1]).all()
            and np.isfinite(rec["qvel"][-1]).all()
        )
        rec["tau"].append(tau)
        rec["contact_force_n"].append(normal)
        rec["foot_vel_w"].append(vel_w)
        rec["foot_mu"].append(mu)
        rec["ok"].append(ok)
        if stop_when_fallen and not ok:
            break
    arrays = {k: np.asarray(v) for k, v in rec.items()}
    t_run = len(rec["ok"])
    contact_true, slip = labels.slip_labels(arrays["contact_force_n"], arrays["foot_vel_w"], f_min)
    arrays["contact_true"] = np.asarray(contact_true)
    arrays["slip_label"] = np.asarray(slip)
    arrays["valid"] = np.bool_(t_run == n_steps and arrays["ok"].all())
    return arrays


# --- the label-statistics rule -------------------------------------------------------------


@functools.partial(jax.jit, static_argnames="dt")
def _event_counts(slip: jax.Array, dt: float) -> jax.Array:
    """(N, T, 4) slip labels -> (N, 4) SPEC §8 event counts."""
    ev = jax.vmap(jax.vmap(lambda s: metrics.slip_events(s, dt), in_axes=1, out_axes=1))(slip)
    starts = ev & ~jnp.concatenate([jnp.zeros_like(ev[:, :1]), ev[:, :-1]], axis=1)
    return starts.sum(1, dtype=jnp.int32)


def label_counts(slip_label, contact_true, valid, dt: float) -> dict[str, np.ndarray]:
    """Per-rollout label counts of N rollouts (what ``label_statistics`` reads).

    Args:
      slip_label: (N, T, 4) bool slip labels.
      contact_true: (N, T, 4) bool true contacts.
      valid: (N,) bool, the rollout never fell or diverged.
      dt: sample interval [s] (SPEC §8 events merge gaps and drop short runs in time).

    Returns:
      dict of ``COUNT_KEYS``: valid (N,) bool; slip_samples, contact_samples,
      events (N, 4) int64, per leg.
    """
    slip_label = np.asarray(slip_label, bool)
    return {
        "valid": np.asarray(valid, bool).reshape(-1),
        "slip_samples": slip_label.sum(1, dtype=np.int64),
        "contact_samples": np.asarray(contact_true, bool).sum(1, dtype=np.int64),
        "events": np.asarray(_event_counts(slip_label, float(dt)), np.int64),
    }


def gaits_of(arrays: dict) -> np.ndarray:
    """(N,) gait names ("crawl" / "trot") from ``gait`` (datasets) or ``is_trot`` (studies)."""
    if "gait" in arrays:
        return np.asarray(arrays["gait"]).astype(str)
    if "is_trot" in arrays:
        return np.where(np.asarray(arrays["is_trot"], bool), "trot", "crawl")
    raise KeyError("the arrays name no gait per rollout (a 'gait' or an 'is_trot' array)")


def _counts_of(arrays: dict, dt: float | None) -> dict:
    if all(k in arrays for k in COUNT_KEYS):
        return arrays
    if dt is None:
        t = np.asarray(arrays["t"])
        dt = float(t[1] - t[0])
    return label_counts(arrays["slip_label"], arrays["contact_true"], arrays["valid"], dt)


def _rule_values(counts: dict, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(slip fraction (4,), events per valid rollout (4,), valid fraction) of ``rows``.

    ``rows`` may repeat (a bootstrap draw): a repeated rollout counts as often.
    """
    valid = np.asarray(counts["valid"], bool)[rows]
    v = rows[valid]
    slip = np.asarray(counts["slip_samples"])[v].sum(0)
    contact = np.asarray(counts["contact_samples"])[v].sum(0)
    events = np.asarray(counts["events"])[v].sum(0)
    return slip / np.maximum(contact, 1), events / max(v.size, 1), float(valid.mean())


def label_statistics(arrays: dict, dt: float | None = None) -> dict[str, dict]:
    """The rule's statistics per gait and leg.

    Args:
      arrays: per rollout, either the counts of ``label_counts`` (``COUNT_KEYS``)
        or the time series ``slip_label``, ``contact_true`` (N, T, 4) and
        ``valid`` (N,) (a dataset's arrays, ``simulate_batch``'s output); and
        the gait of each rollout, ``gait`` (N,) names or ``is_trot`` (N,) bool.
      dt: the time series' sample interval [s] (default: from ``t``).

    Returns:
      {gait: stats} for each gait with rollouts: rollouts, valid_rollouts,
      valid_fraction (walking success); per leg (LF, RF, LH, RH) slip_fraction
      (slip-label samples / true-contact samples of the valid rollouts),
      events_per_rollout (SPEC §8 events per valid rollout), and the sums
      they come from (slip_samples, contact_samples, events).
    """
    counts = _counts_of(arrays, dt)
    gaits = gaits_of(arrays)
    valid = np.asarray(counts["valid"], bool)
    out = {}
    for name in GAITS:
        rows = np.flatnonzero(gaits == name)
        if rows.size == 0:
            continue
        frac, events, valid_fraction = _rule_values(counts, rows)
        v = rows[valid[rows]]
        out[name] = {
            "rollouts": int(rows.size),
            "valid_rollouts": int(v.size),
            "valid_fraction": valid_fraction,
            "slip_fraction": frac.tolist(),
            "events_per_rollout": events.tolist(),
            "slip_samples": np.asarray(counts["slip_samples"])[v].sum(0).tolist(),
            "contact_samples": np.asarray(counts["contact_samples"])[v].sum(0).tolist(),
            "events": np.asarray(counts["events"])[v].sum(0).tolist(),
        }
    return out


def ratio(cur, ref) -> np.ndarray:
    """The ratio cur / ref elementwise; 1 where both are 0, inf where only ref is 0."""
    cur, ref = np.asarray(cur, float), np.asarray(ref, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = cur / ref
    return np.where(ref > 0, r, np.where(cur > 0, np.inf, 1.0))


def finite_or_none(x) -> list:
    """A flat list of floats, None where not finite (JSON has no inf)."""
    return [None if not np.isfinite(v) else float(v) for v in np.ravel(x)]


def referee_verdict(
    candidate: dict, reference: dict, tol: float = TOLERANCE, valid_pp: float = VALID_PP
) -> dict:
    """The rule: does a candidate's ``label_statistics`` match the reference's?

    Per gait and leg, the candidate's slip fraction and events per rollout
    must each be within ``1 ± tol`` of the reference's (a leg where both are 0
    has ratio 1; where only the reference's is 0, the ratio is infinite: a
    fail), and per gait its valid fraction within ``valid_pp`` percentage
    points of the reference's. A gait one side has and the other lacks fails.

    Args:
      candidate: ``label_statistics`` of the candidate (MJX, Warp, a solver setting).
      reference: ``label_statistics`` of the reference (the C closed loop) on the
        same rollouts.
      tol: relative tolerance of the per-leg ratios.
      valid_pp: tolerance of the valid fraction [percentage points].

    Returns:
      {"pass", "tolerance", "valid_pp", "gaits": {gait: {"pass",
      "slip_fraction_ratio" (4, None: infinite), "events_ratio" (4),
      "valid_fraction_diff_pp" (candidate - reference), "failures" (list of
      what failed, in words)}}}.
    """
    gaits = {}
    for name in [g for g in GAITS if g in candidate or g in reference]:
        if name not in candidate or name not in reference:
            missing = "candidate" if name not in candidate else "reference"
            gaits[name] = {"pass": False, "failures": [f"no {missing} rollouts of {name}"]}
            continue
        c, r = candidate[name], reference[name]
        r_slip = ratio(c["slip_fraction"], r["slip_fraction"])
        r_ev = ratio(c["events_per_rollout"], r["events_per_rollout"])
        diff_pp = 100.0 * (c["valid_fraction"] - r["valid_fraction"])
        failures = [
            f"{what} {leg}: ratio {x:.3f}"
            for what, rs in (("slip fraction", r_slip), ("events per rollout", r_ev))
            for leg, x in zip(LEGS, rs, strict=True)
            if not abs(x - 1.0) <= tol + _SLACK
        ]
        if not abs(diff_pp) <= valid_pp + _SLACK:
            failures.append(f"valid fraction: {diff_pp:+.2f} pp")
        gaits[name] = {
            "pass": not failures,
            "slip_fraction_ratio": finite_or_none(r_slip),
            "events_ratio": finite_or_none(r_ev),
            "valid_fraction_diff_pp": diff_pp,
            "failures": failures,
        }
    return {
        "pass": bool(gaits) and all(g["pass"] for g in gaits.values()),
        "tolerance": tol,
        "valid_pp": valid_pp,
        "gaits": gaits,
    }


def paired_bootstrap(
    candidates: dict[str, dict], reference: dict, boot: int = 500, seed: int = 0
) -> dict:
    """The rule's ratios with a paired bootstrap over rollouts, and the reference's noise.

    Every candidate and the reference hold the same rollouts in the same order
    (same seeds); a draw resamples rollouts of one gait with replacement and
    takes the same rows of each. The draws are made per gait, crawl first, from
    one ``numpy.random.default_rng(seed)``, and shared by every candidate.

    Args:
      candidates: {name: per-rollout counts (``label_counts`` plus ``gait`` or
        ``is_trot``)}.
      reference: the reference's counts, same rollouts.
      boot: bootstrap draws.
      seed: seed of the draws.

    Returns:
      {"reference_noise": {gait: {"slip_fraction_rel_se", "events_rel_se"}} (4 each:
      bootstrap standard error / value, what another seed would change),
      "candidates": {name: {gait: {"slip_fraction_ratio_ci95", "events_ratio_ci95"}}}
      (4 [lo, hi] pairs each, None where infinite)}.
    """
    rng = np.random.default_rng(seed)
    gaits = gaits_of(reference)
    out = {"reference_noise": {}, "candidates": {name: {} for name in candidates}}
    for name in GAITS:
        idx = np.flatnonzero(gaits == name)
        if idx.size == 0:
            continue
        draws = [rng.choice(idx, idx.size) for _ in range(boot)]
        ref_b = [_rule_values(reference, b) for b in draws]
        ref = _rule_values(reference, idx)
        se = [np.std([r[j] for r in ref_b], 0) / np.maximum(ref[j], 1e-12) for j in (0, 1)]
        out["reference_noise"][name] = {
            "slip_fraction_rel_se": se[0].tolist(),
            "events_rel_se": se[1].tolist(),
        }
        for cname, counts in candidates.items():
            cur_b = [_rule_values(counts, b) for b in draws]
            rs = np.array([ratio(c[0], r[0]) for c, r in zip(cur_b, ref_b, strict=True)])
            re_ = np.array([ratio(c[1], r[1]) for c, r in zip(cur_b, ref_b, strict=True)])
            with np.errstate(invalid="ignore"):  # inf - inf between two infinite draws
                ci = [np.percentile(x, [2.5, 97.5], axis=0).T for x in (rs, re_)]
            out["candidates"][cname][name] = {
                "slip_fraction_ratio_ci95": [finite_or_none(x) for x in ci[0]],
                "events_ratio_ci95": [finite_or_none(x) for x in ci[1]],
            }
    return out


__all__ = [
    "COUNT_KEYS",
    "GAITS",
    "LEGS",
    "TOLERANCE",
    "VALID_PP",
    "closed_loop",
    "finite_or_none",
    "foot_geom_ids",
    "foot_normal_forces",
    "gaits_of",
    "label_counts",
    "label_statistics",
    "paired_bootstrap",
    "ratio",
    "referee_verdict",
]
