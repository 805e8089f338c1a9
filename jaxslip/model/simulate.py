"""Batched rollouts of a robot in MuJoCo MJX: planner, controller, ice, sensors, labels.

One rollout is ``lax.scan`` over ``step``, the closed loop: the planner gives
desired feet, the controller computes torques from the true state, each foot
geom's friction is set from the patch map under it, and ``mjx.step``
advances the physics by 1 ms — in MJX's JAX implementation or in MuJoCo Warp,
whichever the model was made with (``make_model(robot, physics=...)``;
``jaxslip.model.physics`` holds what differs between the two, the rest of the
step is the same code). The step keeps only raw quantities (``Raw``:
true state, sensor readings, commands, contact forces, the noise key); what
the closed loop does not need — sensor noise, kinematics of the measured
joints, contact-point velocities, labels — is computed from them after the
scan, for the whole chunk at once (``records``), and only for the record
fields asked for. ``vmap`` batches rollouts at the edge; long rollouts run in
time chunks (``run_chunk_batch``) so that host memory holds one chunk at a
time, and each chunk's copy to the host overlaps the next chunk's simulation.

Everything recorded at step k refers to the same instant t_k: the state
before the physics step, the torque applied during it, and the contact forces
the solver found for it.

The robot (``jaxslip.robots.Robot``) is the first, static argument of every
function: its joint map (qpos, qvel and ctrl indices), limits, timestep and
defaults are Python constants of the compiled program.

What a step records and how it is derived after the scan is
``jaxslip.model.records`` (``Record``, ``record``). Simulating a scenario into a
dataset is ``jaxslip.generate``; nothing here writes files.
"""

import concurrent.futures
import copy
import functools
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip import sharding
from jaxslip.model import controller, gait, kinematics, labels, randomize, sensors, terrain
from jaxslip.model import physics as phys
from jaxslip.model._mjx import mjx
from jaxslip.model.records import (  # noqa: F401 - Record, imu_readings, _upright: re-exported
    RECORD_FIELDS,
    Raw,
    Record,
    _take,
    _upright,
    imu_readings,
    joints_of,
    record,
)
from jaxslip.robots.robot import Robot

# Every float32 matrix product of a rollout in full float32. JAX's default lets
# an Ampere/Hopper GPU use TF32 (10-bit mantissa) in ``dot``: on the H100 most
# trot rollouts then fell or diverged (experiments/results/gpu_estimator), and
# TF32 emulated on the CPU does the same (experiments/precision_check.py); on
# the CPU the setting changes nothing. mujoco_playground sets the same.
MATMUL_PRECISION = "highest"
INITIAL_PENETRATION_M = 5e-4


class RolloutParams(NamedTuple):
    """Everything that defines one rollout (arrays; vmap over a leading axis)."""

    gait: gait.GaitParams
    ctrl: controller.ControllerParams
    terrain: terrain.Terrain
    noise: sensors.SensorNoise
    init_xy_w: jax.Array  # (2,) trunk start position in W [m]
    init_yaw: jax.Array  # () trunk heading at start [rad]
    # the rollout's sim-to-real factors (``randomize.draw``; {}: the nominal robot,
    # sensors and ground: none of them is in the compiled program)
    factors: dict = {}


class SimState(NamedTuple):
    """Carried through the scan."""

    data: mjx.Data
    ctrl: controller.ControllerState
    key: jax.Array
    step: jax.Array  # () int32
    contact: jax.Array  # (4,) bool, true foot contacts found by the last step
    # {"tau_lag": (12,)} the torque lag's state when ``torque_lag_s`` is active; else {}
    actuators: dict = {}


class _Ids(NamedTuple):
    foot_geoms: np.ndarray  # (4,) geom ids of the feet
    contact_of_foot: np.ndarray  # (4,) MJX (JAX implementation) contact slot of each foot
    # for ``randomize.model_fields``:
    trunk: int  # body id of the trunk
    links: np.ndarray  # body ids below the trunk (the legs)
    dofs: np.ndarray  # dof ids of the 12 leg joints, jaxslip order


@functools.cache
def _ids(robot: Robot) -> _Ids:
    model = robot.mj_model()
    foot_geoms = np.array([model.geom(g).id for g in robot.foot_geoms])
    trunk = model.body(robot.trunk_body).id

    def below_trunk(b):
        while b > 0:
            b = int(model.body_parentid[b])
            if b == trunk:
                return True
        return False

    links = np.array([b for b in range(model.nbody) if below_trunk(b)], np.int64)
    return _Ids(
        foot_geoms=foot_geoms,
        contact_of_foot=phys.mjx_contact_slots(robot),
        trunk=int(trunk),
        links=links,
        dofs=np.asarray(robot.dof_index, np.int64),
    )


def make_model(
    robot: Robot, model: mujoco.MjModel | None = None, physics: str = phys.DEFAULT
) -> mjx.Model:
    """The MJX model the rollouts step (the robot's MJCF unless ``model`` is given).

    MuJoCo's sensor stage is switched off (``mjDSBL_SENSOR``): the rollout
    reads the same quantities from the state instead (``imu_readings``), so
    MJX skips its sensor passes, among them the post-constraint RNE that the
    accelerometer needs. ``model`` itself is not changed.

    ``physics`` picks the implementation (``jaxslip.model.physics``): ``"mjx"``
    (MJX's JAX implementation) or ``"warp"`` (MuJoCo Warp; needs warp-lang,
    runs a batch on one device). The rollout reads it back from the model.
    """
    model = copy.copy(robot.mj_model() if model is None else model)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    return phys.put_model(model, physics)


def delivered_torque(mx: mjx.Model, ctrl: jax.Array, index) -> jax.Array:
    """The torques the robot's motors deliver for ``ctrl``: MuJoCo's ``actuator_force``.

    A robot's actuators are gear-1 torque motors (``robots.build`` refuses others),
    so their force is the control clipped to ``ctrlrange`` (and ``forcerange``):
    computed here, equal bit for bit to MJX's ``actuator_force``, rather than read
    back from the step, whose read-out under MuJoCo Warp on a GPU held ~0 (issue 31:
    ``tau`` p99 2.5 Nm with Warp, 103 Nm with MJX, every other record equal).

    Args:
      mx: the model the step ran with.
      ctrl: (nu,) the step's controls.
      index: (12,) the robot's actuators (``Robot.actuator_index``), jaxslip's joint order.

    Returns:
      (12,) delivered joint torques [Nm].
    """
    index = np.asarray(index)
    u = ctrl[index]
    lo, hi = jnp.asarray(mx.actuator_ctrlrange)[index].T
    u = jnp.where(np.asarray(mx.actuator_ctrllimited)[index], jnp.clip(u, lo, hi), u)
    f_lo, f_hi = jnp.asarray(mx.actuator_forcerange)[index].T
    return jnp.where(np.asarray(mx.actuator_forcelimited)[index], jnp.clip(u, f_lo, f_hi), u)


def _ctrl(robot: Robot, tau: jax.Array, nu: int) -> jax.Array:
    """MuJoCo's ctrl (nu,) of joint torques (12,) in jaxslip's order."""
    if robot.actuator_index == tuple(range(nu)):
        return tau
    return jnp.zeros(nu, tau.dtype).at[np.asarray(robot.actuator_index)].set(tau)


def initial_qpos(robot: Robot, init_xy_w: jax.Array, init_yaw: jax.Array) -> jax.Array:
    """Nominal standing pose, feet touching the ground, at a position and heading."""
    half = 0.5 * init_yaw
    quat = jnp.array([jnp.cos(half), 0.0, 0.0, jnp.sin(half)])
    # feet 0.5 mm into the ground: in contact in float32 too (a foot exactly at
    # dist 0 rounds to either side), too little to kick the legs out
    z = robot.nominal_height_m - INITIAL_PENETRATION_M
    base = jnp.concatenate([init_xy_w, jnp.array([z])])
    q = jnp.asarray(robot.q_nominal, jnp.float32)
    if robot.qpos_index == tuple(range(7, 19)) and _nq(robot) == 19:
        return jnp.concatenate([base, quat, q])
    qpos0 = jnp.asarray(robot.mj_model().qpos0, jnp.float32)
    qpos = qpos0.at[:3].set(base).at[3:7].set(quat)
    return qpos.at[np.asarray(robot.qpos_index)].set(q)


@functools.cache
def _nq(robot: Robot) -> int:
    return int(robot.mj_model().nq)


@functools.cache
def _standing_data(robot: Robot, sizes: tuple[int, int] | None = None) -> mjx.Data:
    """MJX data of the nominal standing pose at the origin, after C ``mj_forward``.

    ``sizes``: ``physics.data_sizes`` (None: MJX's JAX implementation).
    """
    model = robot.mj_model()
    data = mujoco.MjData(model)
    # concrete values even when first called inside a jit trace (the result is
    # cached; a cached tracer would leak into later traces)
    with jax.ensure_compile_time_eval():
        data.qpos[:] = np.asarray(initial_qpos(robot, jnp.zeros(2), jnp.float32(0.0)))
        mujoco.mj_forward(model, data)
        return phys.put_data(model, data, sizes)


def init(
    robot: Robot, mx: mjx.Model, params: RolloutParams, key: jax.Array, n_worlds: int = 1
) -> SimState:
    """Start state of one rollout: standing still, feet on the ground.

    The data comes from C MuJoCo's ``mj_forward`` at the origin (no MJX
    forward to compile); only ``qpos`` is moved to the rollout's start
    position and heading. Joint-space bias forces, the only derived quantity
    the first control step reads, do not depend on position or heading; all
    others are recomputed by the first ``mjx.step``.

    ``n_worlds`` (static): how many rollouts one step call advances (the
    ``vmap``'s batch on one device); MuJoCo Warp sizes its contact list, shared
    by all of them, for that many (``physics.data_sizes``); MJX ignores it.
    """
    data = _standing_data(robot, phys.data_sizes(robot, mx, n_worlds))
    qpos = initial_qpos(robot, params.init_xy_w, params.init_yaw)
    if "foot_radius_scale" in params.factors:  # the same penetration with the other feet
        scale = params.factors["foot_radius_scale"]
        qpos = qpos.at[2].add((scale - 1.0) * robot.foot_radius_m)
    data = data.replace(qpos=qpos)
    actuators = {}
    if "torque_lag_s" in params.factors:
        actuators["tau_lag"] = jnp.zeros(12, jnp.float32)
    return SimState(
        data=data,
        ctrl=controller.init_state(jnp.asarray(robot.q_nominal, jnp.float32)),
        key=key,
        step=jnp.array(0, jnp.int32),
        contact=jnp.ones(4, bool),
        actuators=actuators,
    )


def _robot_state(robot: Robot, data: mjx.Data, contact: jax.Array) -> controller.RobotState:
    q, qd = joints_of(robot, data.qpos, data.qvel)
    return controller.RobotState(
        base_pos_w=data.qpos[:3],
        base_quat_w=data.qpos[3:7],
        base_vel_w=data.qvel[:3],
        base_angvel_b=data.qvel[3:6],
        q=q,
        qd=qd,
        bias_legs=_take(data.qfrc_bias, robot.dof_index),
        contact=contact,
    )


def step(
    robot: Robot, mx: mjx.Model, params: RolloutParams, state: SimState
) -> tuple[SimState, Raw]:
    """Advances one rollout by one physics step (the robot's timestep): the closed loop only.

    Its parts run under ``jax.named_scope`` (planner, controller, friction,
    physics), so a profile can tell them apart (``benchmarks/bench_simulate.py``);
    its matrix products in full float32 (``MATMUL_PRECISION``).
    """
    with jax.default_matmul_precision(MATMUL_PRECISION):
        return _step(robot, mx, params, state)


def _step(
    robot: Robot, mx: mjx.Model, params: RolloutParams, state: SimState
) -> tuple[SimState, Raw]:
    """``step`` under the caller's matmul precision."""
    ids = _ids(robot)
    data = state.data
    factors = params.factors
    t = state.step.astype(jnp.float32) * mx.opt.timestep
    truth = _robot_state(robot, data, state.contact)
    with jax.named_scope("planner"):
        ref = gait.gait_reference(robot, params.gait, t)
    with jax.named_scope("controller"):
        kin = kinematics.leg_kinematics(robot, truth.q)  # shared by the controller and friction
        ctrl_state, cmd = controller.control(
            robot, params.ctrl, state.ctrl, truth, ref, params.gait.base_height_m, kin,
            gravity_w=randomize.slope_gravity_w(robot.gravity_mps2, factors),
        )  # fmt: skip
    tau, actuators = cmd.tau, state.actuators
    if any(f in factors for f in randomize.ACTUATOR_FACTORS):
        tau, lag = randomize.actuate(
            robot.torque_limit_nm, robot.timestep_s, factors, cmd.tau,
            actuators.get("tau_lag", cmd.tau), state.step == 0,
        )  # fmt: skip
        if "tau_lag" in actuators:
            actuators = {"tau_lag": lag}

    with jax.named_scope("friction"):  # under each foot, from the patch map
        rot = controller.quat_to_mat(truth.base_quat_w)
        feet_w = truth.base_pos_w + kin.foot_pos @ rot.T
        mu_feet = terrain.friction_at(params.terrain, feet_w[:, :2])
        friction = mx.geom_friction.at[ids.foot_geoms, 0].set(mu_feet)
    with jax.named_scope("physics"):
        ctrl = _ctrl(robot, tau, data.ctrl.shape[-1])
        fields = randomize.model_fields(ids, mx, factors, robot.gravity_mps2)
        stepped = data.replace(ctrl=ctrl)
        friction_nm = randomize.joint_friction_nm(robot.torque_limit_nm, truth.qd, factors)
        if friction_nm is not None:
            stepped = stepped.replace(
                qfrc_applied=stepped.qfrc_applied.at[ids.dofs].set(friction_nm)
            )
        mx_step = mx.replace(geom_friction=friction, **fields)
        new_data = mjx.step(mx_step, stepped)

    # true normal force of each foot at t_k (from the solve of this step)
    normal = phys.foot_normal_forces(robot, new_data)

    key, key_noise = jax.random.split(state.key)
    raw = Raw(
        qpos=data.qpos,
        qvel=data.qvel,
        actuator_force=randomize.sensor_torque(
            delivered_torque(mx_step, ctrl, robot.actuator_index), factors
        ),  # at t_k, as qacc
        base_acc_w=new_data.qacc[:3],
        noise_key=key_noise,
        q_des=cmd.q_des,
        qd_des=cmd.qd_des,
        foot_pos_des_b=cmd.foot_pos_des_b,
        foot_vel_des_b=cmd.foot_vel_des_b,
        stance_planned=ref.stance,
        contact_force_n=normal,
        foot_mu=mu_feet,
    )
    new_state = SimState(
        data=new_data,
        ctrl=ctrl_state,
        key=key,
        step=state.step + 1,
        contact=labels.contact_labels(normal, robot.defaults.label_contact_min_n),
        actuators=actuators,
    )
    return new_state, raw


def _check_fields(fields) -> tuple[str, ...]:
    fields = tuple(fields)
    unknown = [f for f in fields if f not in RECORD_FIELDS]
    if unknown:
        raise ValueError(f"unknown record fields {unknown}; expected some of {RECORD_FIELDS}")
    return fields


def run_chunk(
    robot: Robot,
    mx: mjx.Model,
    params: RolloutParams,
    state: SimState,
    n_steps: int,
    v_slip: float = labels.V_SLIP_MPS,
    fields: tuple[str, ...] = RECORD_FIELDS,
    half: tuple[str, ...] = (),
) -> tuple[SimState, dict[str, jax.Array], jax.Array]:
    """``n_steps`` steps of one rollout.

    Args:
      robot: the robot (static).
      mx: MJX model.
      params: the rollout's parameters.
      state: its state.
      n_steps: steps to run.
      v_slip: label threshold [m/s].
      fields: the ``Record`` fields to return (the others are not computed).
      half: those of ``fields`` returned as float16 (a dataset's storage,
        ``jaxslip.data.STORED_HALF``); ``ok`` is judged on the float32 record.

    Returns:
      (state, records, ok): records maps each of ``fields`` to its
      (n_steps, ...) array; ok (n_steps,) bool is ``record``'s.
    """

    def body(s, _):
        return step(robot, mx, params, s)

    state, raw = jax.lax.scan(body, state, None, length=n_steps)
    with jax.named_scope("record"), jax.default_matmul_precision(MATMUL_PRECISION):
        rec, ok = jax.vmap(record, in_axes=(None, None, 0, None, None))(
            robot, params.noise, raw, v_slip, params.factors
        )
    out = {f: getattr(rec, f) for f in fields}
    return state, {f: v.astype(jnp.float16) if f in half else v for f, v in out.items()}, ok


@functools.partial(jax.jit, static_argnames=("robot", "n_steps", "v_slip", "fields", "half"))
def run_chunk_batch(
    robot: Robot,
    mx: mjx.Model,
    params: RolloutParams,
    state: SimState,
    n_steps: int,
    v_slip: float = labels.V_SLIP_MPS,
    fields: tuple[str, ...] = RECORD_FIELDS,
    half: tuple[str, ...] = (),
) -> tuple[SimState, dict[str, jax.Array], jax.Array]:
    """``run_chunk`` vmapped over a leading rollout axis of params and state."""
    return jax.vmap(run_chunk, in_axes=(None, None, 0, 0, None, None, None, None))(
        robot, mx, params, state, n_steps, v_slip, _check_fields(fields), tuple(half)
    )


_CHUNK_STATIC = ("robot", "n_steps", "v_slip", "fields", "half")
# the same program, compiled with the options MuJoCo Warp wants on a GPU
_run_chunk_batch_warp_gpu = jax.jit(
    run_chunk_batch.__wrapped__,
    static_argnames=_CHUNK_STATIC,
    compiler_options=phys.WARP_GPU_COMPILER_OPTIONS,
)


def chunk_runner(mx: mjx.Model):
    """``run_chunk_batch``, compiled with the options ``mx``'s physics wants here."""
    if phys.compiler_options(mx):
        return _run_chunk_batch_warp_gpu
    return run_chunk_batch


@functools.partial(jax.jit, static_argnames=("robot",))
def init_batch(robot: Robot, mx: mjx.Model, params: RolloutParams, keys: jax.Array) -> SimState:
    """``init`` vmapped over a leading rollout axis (all of it stepped at once)."""
    n_worlds = int(keys.shape[0])
    return jax.vmap(init, in_axes=(None, None, 0, 0, None))(robot, mx, params, keys, n_worlds)


def simulate_batch(
    robot: Robot,
    mx: mjx.Model,
    params: RolloutParams,
    keys: jax.Array,
    n_steps: int,
    chunk_steps: int = 1000,
    v_slip: float = labels.V_SLIP_MPS,
    on_chunk=None,
    devices: sharding.Devices = None,
    fields: tuple[str, ...] = RECORD_FIELDS,
    to_host: bool = True,
    half: tuple[str, ...] = (),
) -> dict[str, np.ndarray]:
    """Simulates a batch of rollouts for ``n_steps`` steps; returns host arrays.

    Time runs in chunks of ``chunk_steps`` (one compiled function, reused).
    Each chunk's copy to the host is started as soon as the chunk is
    dispatched, ahead of chunk k + 1, and chunk k's records are written into
    the output arrays (field by field, in threads) while chunk k + 1
    simulates. On the H100 (2026-12-15)
    a 1000-step chunk of 4096 rollouts took 4 s against 2.7 s of simulation,
    as if copy and assembly did not overlap it; this change is not yet
    measured there.

    The rollout axis is split over a 1-D mesh of ``devices``
    (``jaxslip.sharding``): the batch is padded to a multiple of the device
    count with repeats of its first rollout, and the padding is dropped from
    the output. Each rollout is computed on its own (``vmap``), but its float
    values may differ in the last bits with the batch size each device
    compiles for, on one device as on several; ``jaxslip.generate`` keeps
    that size fixed (one chunk per device).

    Args:
      robot: the robot (static).
      mx: MJX model (``make_model(robot, physics=...)``; a MuJoCo Warp model
        runs on one device only).
      params: RolloutParams with a leading batch axis B.
      keys: (B,) PRNG keys for the per-step sensor noise.
      n_steps: steps per rollout (``robot.timestep_s`` each).
      chunk_steps: steps per compiled chunk.
      v_slip: label threshold [m/s].
      on_chunk: optional callback ``on_chunk(steps_done)`` for progress.
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices; MuJoCo Warp: one, ``physics.rollout_devices``).
      fields: the ``Record`` fields to return (default: all of them).
      to_host: False: the records stay where they were simulated (JAX arrays on the
        devices, the time chunks joined there), for a consumer on the device
        (``jaxslip.on_device.Simulation``); ``valid`` and ``t`` are host arrays either way.
      half: fields returned as float16 (``run_chunk``).

    Returns:
      dict of (B, n_steps, ...) arrays named as ``Record`` fields, ``valid``
      (B,) (the rollout never fell or diverged) and ``t`` (n_steps,).
    """
    fields = _check_fields(fields)
    mesh = sharding.rollout_mesh(phys.rollout_devices(phys.implementation_of(mx), devices))
    run = chunk_runner(mx)
    n = int(keys.shape[0])
    params, keys = sharding.pad_rollouts((params, keys), sharding.padded_size(n, mesh))
    mx = sharding.replicate(mx, mesh)
    params, keys = sharding.shard_rollouts((params, keys), mesh)
    # commit every leaf to the mesh, and put the state back there after each
    # chunk: other placements (uncommitted constants from init, the shardings
    # XLA picks for the outputs) would make the next chunk call recompile
    state = sharding.shard_rollouts(init_batch(robot, mx, params, keys), mesh)
    out: dict[str, np.ndarray] = {}
    ok_all = np.ones(n, bool)

    def put(k, v, first, stop):
        if k not in out:
            out[k] = np.empty((n, n_steps) + v.shape[2:], v.dtype)
        out[k][:, first:stop] = v[:n, : stop - first]

    def collect(pending, pool):
        rec, ok, first = pending
        stop = min(first + chunk_steps, n_steps)
        # field by field in threads (numpy's copies release the GIL): a chunk of 4096
        # rollouts x 1000 steps is 1.75 GB of fresh host pages to fill
        for f in [pool.submit(put, k, v, first, stop) for k, v in jax.device_get(rec).items()]:
            f.result()
        ok_all[:] &= np.all(np.asarray(ok)[:n, : stop - first], axis=1)
        if on_chunk is not None:
            on_chunk(stop)

    if not to_host:
        return _on_device(robot, run, mx, params, state, mesh, n, n_steps, chunk_steps, v_slip,
                          fields, half, on_chunk)  # fmt: skip
    pending = None
    with concurrent.futures.ThreadPoolExecutor(min(8, os.cpu_count() or 1)) as pool:
        for first in range(0, n_steps, chunk_steps):
            state, rec, ok = run(robot, mx, params, state, chunk_steps, v_slip, fields, half)
            state = sharding.shard_rollouts(state, mesh)
            # start this chunk's copy to the host now, queued before the next chunk's
            # kernels, so that collecting it later does not wait for that chunk
            for leaf in jax.tree.leaves((rec, ok)):
                leaf.copy_to_host_async()
            if pending is not None:
                collect(pending, pool)  # the chunk just dispatched runs meanwhile
            pending = (rec, ok, first)
        if pending is not None:
            collect(pending, pool)
    out["valid"] = ok_all
    out["t"] = np.arange(n_steps) * robot.timestep_s
    return out


def _on_device(robot, run, mx, params, state, mesh, n, n_steps, chunk_steps, v_slip, fields,
               half, on_chunk) -> dict:  # fmt: skip
    """``simulate_batch(to_host=False)``: the time chunks joined on the devices."""
    parts, ok_all, stops = [], [], []
    for first in range(0, n_steps, chunk_steps):
        state, rec, ok = run(robot, mx, params, state, chunk_steps, v_slip, fields, half)
        state = sharding.shard_rollouts(state, mesh)
        stops.append(min(first + chunk_steps, n_steps))
        parts.append({k: v[:, : stops[-1] - first] for k, v in rec.items()})
        ok_all.append(jnp.all(ok[:, : stops[-1] - first], axis=1))
        if on_chunk is not None and len(stops) > 1:  # the chunk before is done (this one queued)
            ok_all[-2].block_until_ready()
            on_chunk(stops[-2])
    if on_chunk is not None:
        ok_all[-1].block_until_ready()
        on_chunk(stops[-1])
    out = {k: jnp.concatenate([p[k] for p in parts], axis=1)[:n] for k in parts[0]}
    out["valid"] = np.asarray(functools.reduce(jnp.logical_and, ok_all))[:n]
    out["t"] = np.arange(n_steps) * robot.timestep_s
    return out
