"""Batched HyQ rollouts in MuJoCo MJX: planner, controller, ice, sensors, labels.

One rollout is ``lax.scan`` over ``step``: the planner gives desired feet, the
controller computes torques from the true state, each foot geom's friction is
set from the patch map under it, ``mjx.step`` advances the physics by 1 ms,
and the step's sensor readings (with noise) and ground-truth labels are
recorded. ``vmap`` batches rollouts at the edge; long rollouts run in time
chunks (``run_chunk``) so that host memory holds one chunk at a time.

Everything recorded at step k refers to the same instant t_k: the state
before the physics step, the torque applied during it, and the contact forces
the solver found for it.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip import sharding
from jaxslip.model import controller, gait, hyq, kinematics, labels, sensors, terrain
from jaxslip.model._mjx import mjx

FALL_HEIGHT_M = 0.4
FALL_ANGLE_RAD = 0.5
INITIAL_PENETRATION_M = 5e-4


class RolloutParams(NamedTuple):
    """Everything that defines one rollout (arrays; vmap over a leading axis)."""

    gait: gait.GaitParams
    ctrl: controller.ControllerParams
    terrain: terrain.Terrain
    noise: sensors.SensorNoise
    init_xy_w: jax.Array  # (2,) trunk start position in W [m]
    init_yaw: jax.Array  # () trunk heading at start [rad]


class SimState(NamedTuple):
    """Carried through the scan."""

    data: mjx.Data
    ctrl: controller.ControllerState
    key: jax.Array
    step: jax.Array  # () int32
    contact: jax.Array  # (4,) bool, true foot contacts found by the last step


class Record(NamedTuple):
    """Per-step outputs of one rollout (names as in the dataset, SPEC §10)."""

    q: jax.Array  # (12,) measured joint angles [rad]
    qd: jax.Array  # (12,) measured joint velocities [rad/s]
    tau: jax.Array  # (12,) measured joint torques [Nm]
    q_des: jax.Array  # (12,) [rad]
    qd_des: jax.Array  # (12,) [rad/s]
    foot_pos_b: jax.Array  # (4, 3) from measured q [m]
    foot_vel_b: jax.Array  # (4, 3) from measured q, qd [m/s]
    foot_pos_des_b: jax.Array  # (4, 3) [m]
    foot_vel_des_b: jax.Array  # (4, 3) [m/s]
    imu_gyro_b: jax.Array  # (3,) [rad/s]
    imu_acc_b: jax.Array  # (3,) [m/s^2]
    gravity_b: jax.Array  # (3,) measured unit gravity direction in B
    stance_planned: jax.Array  # (4,) bool
    contact_true: jax.Array  # (4,) bool
    contact_force_n: jax.Array  # (4,) true normal force [N]
    foot_vel_w: jax.Array  # (4, 3) true contact-point velocity in W [m/s]
    slip_label: jax.Array  # (4,) bool
    foot_mu: jax.Array  # (4,) friction coefficient under each foot
    base_pos_w: jax.Array  # (3,) true [m]
    base_quat_w: jax.Array  # (4,) true (w, x, y, z)
    base_vel_w: jax.Array  # (3,) true [m/s]


class _Ids(NamedTuple):
    foot_geoms: np.ndarray  # (4,) geom ids of the feet
    contact_of_foot: np.ndarray  # (4,) index into data contacts for each foot
    gyro: slice
    acc: slice
    jointpos: slice
    jointvel: slice
    torque: slice


@functools.cache
def _ids() -> _Ids:
    model = hyq.hyq_model()
    foot_geoms = np.array([model.geom(g).id for g in hyq.FOOT_GEOMS])
    # MJX's contact slots, in order; with only sphere-plane pairs there is one
    # collision group and one slot per foot. tests/test_simulate.py checks this
    # mapping against the geoms of the contacts after a real step.
    from mujoco.mjx._src import collision_driver

    groups = collision_driver._geom_groups(model)
    geom_pairs = [pair[:2] for group in groups.values() for pair in group]
    ground = model.geom(hyq.GROUND_GEOM).id
    contact_of_foot = []
    for g in foot_geoms:
        hits = [i for i, pair in enumerate(geom_pairs) if set(pair) == {g, ground}]
        if len(hits) != 1:
            raise RuntimeError(f"expected one foot-ground contact slot for geom {g}: {hits}")
        contact_of_foot.append(hits[0])

    def rows(first, last):
        a = model.sensor(first).adr[0]
        b = model.sensor(last).adr[0] + model.sensor(last).dim[0]
        return slice(int(a), int(b))

    return _Ids(
        foot_geoms=foot_geoms,
        contact_of_foot=np.asarray(contact_of_foot),
        gyro=rows("imu_gyro", "imu_gyro"),
        acc=rows("imu_acc", "imu_acc"),
        jointpos=rows("lf_haa_pos", "rh_kfe_pos"),
        jointvel=rows("lf_haa_vel", "rh_kfe_vel"),
        torque=rows("lf_haa_torque", "rh_kfe_torque"),
    )


def make_model(model: mujoco.MjModel | None = None) -> mjx.Model:
    """The MJX model of HyQ (the shipped MJCF unless ``model`` is given)."""
    return mjx.put_model(hyq.hyq_model() if model is None else model)


def initial_qpos(init_xy_w: jax.Array, init_yaw: jax.Array) -> jax.Array:
    """Nominal standing pose, feet touching the ground, at a position and heading."""
    half = 0.5 * init_yaw
    quat = jnp.array([jnp.cos(half), 0.0, 0.0, jnp.sin(half)])
    # feet 0.5 mm into the ground: in contact in float32 too (a foot exactly at
    # dist 0 rounds to either side), too little to kick the legs out
    z = hyq.nominal_base_height() - INITIAL_PENETRATION_M
    base = jnp.concatenate([init_xy_w, jnp.array([z])])
    return jnp.concatenate([base, quat, jnp.asarray(hyq.Q_NOMINAL, jnp.float32)])


@functools.cache
def _standing_data() -> mjx.Data:
    """MJX data of the nominal standing pose at the origin, after C ``mj_forward``."""
    model = hyq.hyq_model()
    data = mujoco.MjData(model)
    # concrete values even when first called inside a jit trace (the result is
    # cached; a cached tracer would leak into later traces)
    with jax.ensure_compile_time_eval():
        data.qpos[:] = np.asarray(initial_qpos(jnp.zeros(2), jnp.float32(0.0)))
        mujoco.mj_forward(model, data)
        return mjx.put_data(model, data)


def init(mx: mjx.Model, params: RolloutParams, key: jax.Array) -> SimState:
    """Start state of one rollout: standing still, feet on the ground.

    The data comes from C MuJoCo's ``mj_forward`` at the origin (no MJX
    forward to compile); only ``qpos`` is moved to the rollout's start
    position and heading. Joint-space bias forces, the only derived quantity
    the first control step reads, do not depend on position or heading; all
    others are recomputed by the first ``mjx.step``.
    """
    del mx
    data = _standing_data()
    data = data.replace(qpos=initial_qpos(params.init_xy_w, params.init_yaw))
    return SimState(
        data=data,
        ctrl=controller.init_state(jnp.asarray(hyq.Q_NOMINAL, jnp.float32)),
        key=key,
        step=jnp.array(0, jnp.int32),
        contact=jnp.ones(4, bool),
    )


def _robot_state(data: mjx.Data, contact: jax.Array) -> controller.RobotState:
    return controller.RobotState(
        base_pos_w=data.qpos[:3],
        base_quat_w=data.qpos[3:7],
        base_vel_w=data.qvel[:3],
        base_angvel_b=data.qvel[3:6],
        q=data.qpos[7:],
        qd=data.qvel[6:],
        bias_legs=data.qfrc_bias[6:],
        contact=contact,
    )


def _upright(quat: jax.Array, height: jax.Array) -> jax.Array:
    w, x, y, z = quat
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    return (
        (height > FALL_HEIGHT_M)
        & (jnp.abs(roll) < FALL_ANGLE_RAD)
        & (jnp.abs(pitch) < FALL_ANGLE_RAD)
    )


def step(
    mx: mjx.Model, params: RolloutParams, state: SimState, v_slip: float = labels.V_SLIP_MPS
) -> tuple[SimState, Record]:
    """Advances one rollout by one 1 ms physics step and records it."""
    ids = _ids()
    data = state.data
    t = state.step.astype(jnp.float32) * mx.opt.timestep
    robot = _robot_state(data, state.contact)
    ref = gait.gait_reference(params.gait, t)
    kin = kinematics.leg_kinematics(robot.q)  # shared by controller, friction and labels
    ctrl_state, cmd = controller.control(
        params.ctrl, state.ctrl, robot, ref, params.gait.base_height_m, kin
    )

    # friction under each foot from the patch map
    rot = controller.quat_to_mat(robot.base_quat_w)
    feet_w = robot.base_pos_w + kin.foot_pos @ rot.T
    mu_feet = terrain.friction_at(params.terrain, feet_w[:, :2])
    friction = mx.geom_friction.at[ids.foot_geoms, 0].set(mu_feet)
    mx_step = mx.replace(geom_friction=friction)
    new_data = mjx.step(mx_step, data.replace(ctrl=cmd.tau))

    # ground truth at t_k (forces from the solve of this step)
    efc_adr = new_data._impl.contact.efc_address[ids.contact_of_foot]
    normal = jnp.where(efc_adr >= 0, new_data._impl.efc_force[efc_adr], 0.0)
    dist = new_data._impl.contact.dist[ids.contact_of_foot]
    normal = jnp.where(dist <= 0.0, normal, 0.0)
    foot_vel_w = labels.contact_point_velocities_w(
        robot.base_quat_w, robot.base_vel_w, robot.base_angvel_b, robot.q, robot.qd, kin
    )
    contact, slip = labels.slip_labels(normal, foot_vel_w, v_slip)

    # sensors at t_k
    sd = new_data.sensordata
    key, key_noise = jax.random.split(state.key)
    gravity_b = rot.T @ jnp.array([0.0, 0.0, -1.0])
    meas = sensors.measure(
        key_noise,
        params.noise,
        q=sd[ids.jointpos],
        qd=sd[ids.jointvel],
        tau=sd[ids.torque],
        gyro_b=sd[ids.gyro],
        acc_b=sd[ids.acc],
        gravity_b=gravity_b,
    )
    kin_meas = kinematics.leg_kinematics(meas.q)
    record = Record(
        q=meas.q,
        qd=meas.qd,
        tau=meas.tau,
        q_des=cmd.q_des,
        qd_des=cmd.qd_des,
        foot_pos_b=kin_meas.foot_pos,
        foot_vel_b=kinematics.foot_velocities(meas.q, meas.qd, kin_meas),
        foot_pos_des_b=cmd.foot_pos_des_b,
        foot_vel_des_b=cmd.foot_vel_des_b,
        imu_gyro_b=meas.imu_gyro_b,
        imu_acc_b=meas.imu_acc_b,
        gravity_b=meas.gravity_b,
        stance_planned=ref.stance,
        contact_true=contact,
        contact_force_n=normal,
        foot_vel_w=foot_vel_w,
        slip_label=slip,
        foot_mu=mu_feet,
        base_pos_w=robot.base_pos_w,
        base_quat_w=robot.base_quat_w,
        base_vel_w=robot.base_vel_w,
    )
    new_state = SimState(
        data=new_data, ctrl=ctrl_state, key=key, step=state.step + 1, contact=contact
    )
    return new_state, record


def run_chunk(
    mx: mjx.Model,
    params: RolloutParams,
    state: SimState,
    n_steps: int,
    v_slip: float = labels.V_SLIP_MPS,
) -> tuple[SimState, Record]:
    """``n_steps`` steps of one rollout; records are stacked on a leading time axis."""

    def body(s, _):
        return step(mx, params, s, v_slip)

    return jax.lax.scan(body, state, None, length=n_steps)


@functools.partial(jax.jit, static_argnames=("n_steps", "v_slip"))
def run_chunk_batch(
    mx: mjx.Model,
    params: RolloutParams,
    state: SimState,
    n_steps: int,
    v_slip: float = labels.V_SLIP_MPS,
) -> tuple[SimState, Record]:
    """``run_chunk`` vmapped over a leading rollout axis of params and state."""
    return jax.vmap(run_chunk, in_axes=(None, 0, 0, None, None))(mx, params, state, n_steps, v_slip)


@jax.jit
def init_batch(mx: mjx.Model, params: RolloutParams, keys: jax.Array) -> SimState:
    """``init`` vmapped over a leading rollout axis."""
    return jax.vmap(init, in_axes=(None, 0, 0))(mx, params, keys)


def _to_numpy(record: Record) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in record._asdict().items()}


def simulate_batch(
    mx: mjx.Model,
    params: RolloutParams,
    keys: jax.Array,
    n_steps: int,
    chunk_steps: int = 1000,
    v_slip: float = labels.V_SLIP_MPS,
    on_chunk=None,
    devices: sharding.Devices = None,
) -> dict[str, np.ndarray]:
    """Simulates a batch of rollouts for ``n_steps`` steps; returns host arrays.

    Time runs in chunks of ``chunk_steps`` (one compiled function, reused);
    each chunk's records are moved to the host before the next starts.

    The rollout axis is split over a 1-D mesh of ``devices``
    (``jaxslip.sharding``): the batch is padded to a multiple of the device
    count with repeats of its first rollout, and the padding is dropped from
    the output. Each rollout is computed on its own (``vmap``), but its float
    values may differ in the last bits with the batch size each device
    compiles for, on one device as on several; ``generate_dataset`` keeps
    that size fixed (one chunk per device).

    Args:
      mx: MJX model.
      params: RolloutParams with a leading batch axis B.
      keys: (B,) PRNG keys for the per-step sensor noise.
      n_steps: steps per rollout (1 ms each).
      chunk_steps: steps per compiled chunk.
      v_slip: label threshold [m/s].
      on_chunk: optional callback ``on_chunk(steps_done)`` for progress.
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices).

    Returns:
      dict of (B, n_steps, ...) arrays named as ``Record`` fields, ``valid``
      (B,) and ``t`` (n_steps,).
    """
    mesh = sharding.rollout_mesh(devices)
    n = int(keys.shape[0])
    params, keys = sharding.pad_rollouts((params, keys), sharding.padded_size(n, mesh))
    mx = sharding.replicate(mx, mesh)
    params, keys = sharding.shard_rollouts((params, keys), mesh)
    # commit every leaf to the mesh, and put the state back there after each
    # chunk: other placements (uncommitted constants from init, the shardings
    # XLA picks for the outputs) would make the next chunk call recompile
    state = sharding.shard_rollouts(init_batch(mx, params, keys), mesh)
    parts = []
    done = 0
    while done < n_steps:
        state, rec = run_chunk_batch(mx, params, state, chunk_steps, v_slip)
        state = sharding.shard_rollouts(state, mesh)
        parts.append({k: v[:n] for k, v in _to_numpy(jax.device_get(rec)).items()})
        done += chunk_steps
        if on_chunk is not None:
            on_chunk(min(done, n_steps))
    out = {k: np.concatenate([p[k] for p in parts], axis=1)[:, :n_steps] for k in parts[0]}
    # a rollout is valid if it never fell or diverged during the recorded steps;
    # the last chunk may run past n_steps, so recompute from the records
    upright = np.asarray(
        jax.vmap(jax.vmap(_upright))(
            jnp.asarray(out["base_quat_w"]), jnp.asarray(out["base_pos_w"][..., 2])
        )
    )
    finite = np.all(np.isfinite(out["base_pos_w"]), axis=-1) & np.all(
        np.isfinite(out["q"]), axis=-1
    )
    out["valid"] = np.all(upright & finite, axis=1)
    out["t"] = np.arange(n_steps) * hyq.TIMESTEP_S
    return out


def generate_dataset(
    out_dir,
    scenario: str,
    rollouts: int,
    seconds: float,
    seed: int,
    batch: int = 8,
    chunk_steps: int = 1000,
    v_slip: float = labels.V_SLIP_MPS,
    noise_scale: float = 1.0,
    on_progress=None,
    devices: sharding.Devices = None,
) -> dict:
    """Simulates a scenario and writes it as a dataset (``jaxslip.data``).

    Rollouts run in batches of ``batch``; each batch is one chunk on disk,
    written atomically. Rerunning with the same arguments resumes: chunks
    already on disk are skipped. The last batch is padded to ``batch`` with
    repeats (so nothing recompiles) and the padding is dropped.

    With several devices, each simulates one batch (chunk) at a time, so D
    devices run D chunks at once. Every device then runs the program one
    device runs on ``batch`` rollouts, and the chunks on disk are the same,
    bit for bit, on any number of devices (the same seed gives the same
    rollouts; a run may be resumed on other devices). The manifest's
    ``device`` records the devices used (``devices_used``).

    Args:
      out_dir: dataset directory.
      scenario: a name of ``scenarios.SCENARIOS``.
      rollouts: number of rollouts N.
      seconds: duration of each rollout [s].
      seed: dataset seed; rollout i depends only on (seed, i).
      batch: rollouts per chunk, simulated at once on each device.
      chunk_steps: physics steps per compiled time chunk.
      v_slip: slip label threshold [m/s].
      noise_scale: multiplies the sensor noise levels (``scenarios.rollout_params``).
      on_progress: optional callback ``on_progress(rollout_steps_done, total)``.
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices).

    Returns:
      The final manifest (dict).
    """
    from jaxslip import data as dataset
    from jaxslip.model import scenarios

    mesh = sharding.rollout_mesh(devices)
    n_steps = int(round(seconds / hyq.TIMESTEP_S))
    config = {
        # float32 results differ with the batch size at round-off level (XLA
        # compiles per shape), so the batch is part of the identity: a resume
        # with another --batch is refused instead of mixing layouts
        "batch_rollouts": int(batch),
        "chunk_steps": chunk_steps,
        "noise_scale": noise_scale,
        "timestep_s": hyq.TIMESTEP_S,
        "gait_defaults": {"stand_s": gait.STAND_S, "ramp_s": gait.RAMP_S},
    }
    if scenario == "random":
        import dataclasses

        config["random_ranges"] = dataclasses.asdict(scenarios.RandomRanges())
    header = {
        "scenario": scenario,
        "seed": int(seed),
        "rollouts": int(rollouts),
        "seconds": float(seconds),
        "config": config,
        "labels": {
            "v_slip": float(v_slip),
            "f_contact_min_n": labels.F_CONTACT_MIN_N,
            "fall_height_m": FALL_HEIGHT_M,
            "fall_angle_rad": FALL_ANGLE_RAD,
        },
        "versions": dataset.versions(),
        "device": dataset.device_info(mesh),
    }
    writer = dataset.DatasetWriter(out_dir, header)
    mx = make_model()
    total = rollouts * n_steps
    n_batches = -(-rollouts // batch)

    def chunk_rollouts(b):
        first = b * batch
        idx = np.arange(first, first + batch)
        return np.where(idx < rollouts, idx, first), min(batch, rollouts - first)  # pad: repeat

    done = 0  # rollouts on disk
    todo = []
    for b in range(n_batches):
        if writer.has_chunk(b):
            done += chunk_rollouts(b)[1]
            if on_progress is not None:
                on_progress(done * n_steps, total)
        else:
            todo.append(b)
    # one chunk per device at a time: every device simulates exactly ``batch``
    # rollouts, the program one device runs, so the chunks are the same on any
    # number of devices; a short group repeats its first chunk (results dropped)
    n_dev = mesh.devices.size
    for g in range(0, len(todo), n_dev):
        group = todo[g : g + n_dev]
        chunks = [chunk_rollouts(b) for b in group]
        padded = chunks + [chunks[0]] * (n_dev - len(group))
        # params and keys chunk by chunk, exactly as on one device
        params = jax.tree.map(
            lambda *x: jnp.concatenate(x),
            *(scenarios.rollout_params(scenario, seed, i, seconds, noise_scale) for i, _ in padded),
        )
        keys = jnp.concatenate([scenarios.sim_keys(seed, i) for i, _ in padded])
        count = sum(c for _, c in chunks)

        def progress(steps, done=done, count=count):
            if on_progress is not None:
                on_progress(done * n_steps + count * steps, total)

        out = simulate_batch(mx, params, keys, n_steps, chunk_steps, v_slip, progress, mesh)
        for j, (b, (idx, c)) in enumerate(zip(group, chunks, strict=True)):
            arrays = {k: (v if k == "t" else v[j * batch : j * batch + c]) for k, v in out.items()}
            arrays["rollout_index"] = idx[:c].astype(np.int64)
            writer.write_chunk(b, arrays)
        done += count
    return writer.finish()
