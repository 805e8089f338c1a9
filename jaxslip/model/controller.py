"""Walking controller: IK + joint PD + a trunk-wrench feed-forward.

In the spirit of HyQ's reactive controller framework (RCF): the planner's
desired feet in B are turned into joint targets by inverse kinematics and
tracked by joint PD; a feed-forward holds the trunk. A desired trunk wrench
(PD on trunk height, attitude and velocity, plus the robot's weight) is
distributed over the planned stance feet by weighted least squares, clipped to
the friction cone of an assumed friction coefficient, and applied as
tau = -J^T F. Where the wrench cannot be met (a trot's two diagonal feet make
no moment about the line between them) the moments come first
(``distribute_wrench``'s moment weight): the trunk stays level and the CoM
sways over the support line instead. The legs' own gravity and Coriolis
torques (``qfrc_bias``) are compensated, and so is the joints' viscous damping
(the model's, a share ``joint_damping_ff`` of it: the damped joints of a light
robot such as Go1 otherwise lag their targets and the feet land moving). Loaded
stance legs are compliant (HyQ: joint Kp 30 / Kd 4), so that a foot that cannot
take its force slides.
The controller sees the simulator's true state (a real robot has a state
estimator); the slip detector sees only the noisy sensors.

Swing legs (clean touchdowns and lift-offs on high-friction ground):
inertia feed-forward of the planned joint acceleration with the legs' own
joint-space inertia (``leg_inertia``), a velocity target relative to the
ground (true trunk motion), a target offset that keeps the foot fixed in W
where the planner wants it fixed although the trunk does not move exactly as
planned (and, while it descends, a target on the foot itself, so that the PD
does not pull a lagging foot forward at touchdown), a Raibert-style foothold
shift k (v - v_des) of the low-passed trunk velocity error, and a height
referenced to the ground rather than to the trunk.

Pure functions of one robot; vmap for many.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import rotations
from jaxslip.model import gait, kinematics
from jaxslip.robots.robot import Robot


class RobotState(NamedTuple):
    """True robot state used by the controller (one robot).

    Attributes:
      base_pos_w: (3,) trunk origin in W [m].
      base_quat_w: (4,) trunk orientation, quaternion (w, x, y, z), B -> W.
      base_vel_w: (3,) trunk origin velocity in W [m/s].
      base_angvel_b: (3,) trunk angular velocity in B [rad/s].
      q: (12,) joint angles [rad].
      qd: (12,) joint velocities [rad/s].
      bias_legs: (12,) joint-space gravity + Coriolis torques (qfrc_bias) [Nm].
      contact: (4,) bool, feet in contact at the last step (a real robot's
        contact estimate).
    """

    base_pos_w: jax.Array
    base_quat_w: jax.Array
    base_vel_w: jax.Array
    base_angvel_b: jax.Array
    q: jax.Array
    qd: jax.Array
    bias_legs: jax.Array
    contact: jax.Array


class ControllerParams(NamedTuple):
    """Controller gains (arrays; may be randomised per rollout)."""

    kp_joint: jax.Array  # joint PD stiffness in swing [Nm/rad]
    kd_joint: jax.Array  # joint PD damping in swing [Nm s/rad]
    kp_joint_stance: jax.Array  # joint PD stiffness of a loaded stance leg [Nm/rad]
    kd_joint_stance: jax.Array  # joint PD damping of a loaded stance leg [Nm s/rad]
    kp_height: jax.Array  # trunk height [N/m]
    kd_height: jax.Array  # trunk vertical velocity [N s/m]
    kd_vel_xy: jax.Array  # trunk horizontal velocity [N s/m]
    kp_attitude: jax.Array  # roll/pitch [Nm/rad]
    kd_angvel: jax.Array  # angular velocity [Nm s/rad]
    mu_assumed: jax.Array  # friction coefficient the force distribution assumes
    moment_scale_per_m: jax.Array  # weight of the moment rows in the force distribution [1/m]
    foothold_gain_s: jax.Array  # foothold shift per trunk velocity error (Raibert) [s]
    foothold_filter_s: jax.Array  # time constant of that velocity error's low-pass [s]
    mass_kg: jax.Array  # total robot mass [kg]
    com_b: jax.Array  # (3,) robot CoM in B at the nominal pose [m]


class ControllerState(NamedTuple):
    """Carried between control steps.

    Attributes:
      q_des: (12,) the last IK solution (warm start) [rad].
      qd_plan: (12,) the last planned joint velocities, for the swing legs'
        acceleration feed-forward (finite difference) [rad/s].
      foot_offset_h: (4, 2) horizontal offset of each foot target in H that
        keeps a lifting or descending swing foot fixed in W although the trunk
        does not move exactly as planned, plus the foothold feedback [m].
      vel_err_h: (2,) trunk velocity error (true - desired) in H, low-passed
        over ``ControllerParams.foothold_filter_s``, for the foothold feedback [m/s].
    """

    q_des: jax.Array
    qd_plan: jax.Array
    foot_offset_h: jax.Array
    vel_err_h: jax.Array


class Command(NamedTuple):
    """Controller output for one step."""

    tau: jax.Array  # (12,) joint torques, clipped to the motors' limits [Nm]
    q_des: jax.Array  # (12,) joint targets [rad]
    qd_des: jax.Array  # (12,) joint velocity targets [rad/s]
    foot_pos_des_b: jax.Array  # (4, 3) desired feet in B [m]
    foot_vel_des_b: jax.Array  # (4, 3) desired foot velocities in B [m/s]


IK_ITERATIONS = 2
# Bound on the planned joint acceleration used by the swing feed-forward [rad/s^2].
QDD_MAX = 400.0
# Time constants of the feet's target offset: an unloading stance foot's
# target moves onto the foot; the offset decays in stance and in mid-swing [s].
RELEASE_S = 0.02
OFFSET_DECAY_STANCE_S = 0.06
OFFSET_DECAY_SWING_S = 0.03
# Raibert-style foothold feedback (``control``): a swing foot lands k (v - v_des)
# further along, k = sqrt(h / g) for the nominal height h (the capture-point
# gain, as in IIT's Quadruped-PyMPC foothold reference; the robot's
# ``foothold_gain_s``), bounded by its ``foothold_max_m``; v - v_des is low-passed
# over ``foothold_filter_s``, about half a trot cycle, so that the trunk's sway
# within a step (which the diagonal support makes, and which averages out) does
# not move the footholds, only a lasting error.


def default_params(robot: Robot) -> ControllerParams:
    """The robot's controller gains (``robot.defaults``), as float32 arrays.

    Natural-frequency gains from the robot's mass, inertia and leg length
    (``jaxslip.robots.derive_defaults``), or its spec's overrides. HyQ's: joint
    PD Kp 300 / Kd 8 in swing; a loaded stance leg is compliant (Kp 30 / Kd 4)
    and the trunk controller's forces carry the robot, so that a foot on ice
    that cannot take its force slides away from its target, as on HyQ under
    RCF. ``experiments/stance_gains.py`` measured the choice: with stiff stance
    legs the signals of the thesis detector do not separate slipping from
    gripping feet at all (AUC of ΔV̄ 0.51). Moment weight 10 /m in the force
    distribution: the trot's |roll| 99th percentile 0.3 deg (3.1 deg with
    1 /m), at the price of more falls on very slippery ice (BENCHMARKS.md,
    "Walking quality").
    """
    d = robot.defaults
    com = robot.com_nominal_b
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return ControllerParams(
        kp_joint=f32(d.kp_joint),
        kd_joint=f32(d.kd_joint),
        kp_joint_stance=f32(d.kp_joint_stance),
        kd_joint_stance=f32(d.kd_joint_stance),
        kp_height=f32(d.kp_height),
        kd_height=f32(d.kd_height),
        kd_vel_xy=f32(d.kd_vel_xy),
        kp_attitude=f32(d.kp_attitude),
        kd_angvel=f32(d.kd_angvel),
        mu_assumed=f32(d.mu_assumed),
        moment_scale_per_m=f32(d.moment_scale_per_m),
        foothold_gain_s=f32(d.foothold_gain_s),
        foothold_filter_s=f32(d.foothold_filter_s),
        mass_kg=f32(robot.mass_kg),
        com_b=f32([com[0], com[1], d.com_z_b_m]),
    )


def init_state(q: jax.Array) -> ControllerState:
    """Controller state for a robot starting at joint angles q (12,)."""
    q = jnp.asarray(q, jnp.float32)
    return ControllerState(
        q_des=q, qd_plan=jnp.zeros_like(q), foot_offset_h=jnp.zeros((4, 2)), vel_err_h=jnp.zeros(2)
    )


def leg_inertia(
    robot: Robot, q: jax.Array, kin: kinematics.LegKinematics | None = None
) -> jax.Array:
    """Joint-space inertia of each leg with the trunk held fixed, (..., 4, 3, 3) [kg m^2].

    The legs' diagonal blocks of the whole-body mass matrix:
    sum over links of m Jv^T Jv + Jw^T I_B Jw (link COM Jacobians in B, from
    the joint axes: Jv[:, j] = a_j x (c_k - p_j) and Jw[:, j] = a_j for the
    joints j <= k that move link k), plus the joints' armature (the motors'
    reflected inertia, MuJoCo's ``dof_armature``) on the diagonal.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad].
      kin: ``kinematics.leg_kinematics(robot, q)`` if already computed.
    """
    kin = kinematics.leg_kinematics(robot, q) if kin is None else kin
    chain = robot.chain
    dtype = kin.foot_pos.dtype
    rots = kin.link_rot  # (..., leg, link, 3, 3)
    com_b = kin.link_pos + jnp.einsum("...lkij,lkj->...lki", rots, jnp.asarray(chain.com, dtype))
    # mask[k, j]: link k moves with the joints j <= k
    mask = jnp.asarray(np.tril(np.ones((3, 3))), dtype)
    axes = kin.axis_b[..., None, :, :]  # (..., leg, 1, joint, 3)
    # (..., leg, link, joint, 3)
    lever = com_b[..., :, :, None, :] - kin.link_pos[..., :, None, :, :]
    jv = jnp.cross(axes, lever) * mask[:, :, None]
    jw = axes * mask[:, :, None]
    inertia_b = rots @ jnp.asarray(chain.inertia, dtype) @ jnp.swapaxes(rots, -1, -2)
    mass = jnp.asarray(chain.mass, dtype)
    m_lin = jnp.einsum("lk,...lkia,...lkja->...lij", mass, jv, jv)
    m_rot = jnp.einsum("...lkia,...lkab,...lkjb->...lij", jw, inertia_b, jw)
    if robot.joint_armature.any():  # the motors' reflected rotor inertia
        m_rot = m_rot + jnp.asarray(np.apply_along_axis(np.diag, -1, robot.joint_armature
                                                        .reshape(4, 3)), dtype)  # fmt: skip
    return m_lin + m_rot


#: Rotation matrix of a unit quaternion (w, x, y, z); ``jaxslip.rotations.quat_to_mat``.
quat_to_mat = rotations.quat_to_mat


def _skew(v: jax.Array) -> jax.Array:
    """Cross-product matrices (..., 3, 3) of vectors v (..., 3), so that S(v) u = v x u."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = jnp.zeros_like(x)
    return jnp.stack(
        [jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1), jnp.stack([-y, x, zero], -1)],
        -2,
    )


def inverse_kinematics(
    robot: Robot, foot_pos_b: jax.Array, q_init: jax.Array, iterations: int = IK_ITERATIONS
) -> jax.Array:
    """Joint angles (12,) that put the feet at ``foot_pos_b`` (4, 3) in B.

    Damped Newton iterations on the exact leg kinematics, warm-started from
    ``q_init`` (the previous solution), clipped to the joint limits. Each
    iteration evaluates the legs' kinematics once (feet and Jacobians
    together, ``kinematics.leg_kinematics``).
    """
    lo, hi = (jnp.asarray(v, jnp.float32) for v in (robot.joint_lower, robot.joint_upper))

    def newton(q, _):
        kin = kinematics.leg_kinematics(robot, q)
        err = foot_pos_b - kin.foot_pos
        jac = kin.jac
        dq = kinematics.solve3(
            jac.transpose(0, 2, 1) @ jac + 1e-6 * jnp.eye(3),
            jnp.einsum("lji,lj->li", jac, err),
        )
        return jnp.clip(q + dq.reshape(12), lo, hi), None

    q, _ = jax.lax.scan(newton, q_init, None, length=iterations)
    return q


def distribute_wrench(
    wrench_w: jax.Array,
    lever_w: jax.Array,
    load: jax.Array,
    mu: jax.Array,
    moment_scale_per_m: jax.Array = 1.0,
) -> jax.Array:
    """Stance forces (4, 3) in W realising a trunk wrench, by weighted least squares.

    Minimises sum_i |f_i|^2 / load_i subject to S A f = S w (regularised),
    where A f = (sum f_i, sum r_i x f_i) and S = diag(1, 1, 1, k, k, k)
    weighs moments against forces, then clips each force into the friction
    cone |f_t| <= mu f_z, f_z >= 0. With three or four stance feet A has
    full rank and S changes nothing; with two (a trot's diagonal) no force
    makes a moment about the line between the feet, the wrench cannot be met,
    and the solution is the least-squares fit in the metric S: with k = 10 /m
    the moments (the trunk attitude) are met first and the horizontal force
    gives way, so the centre of mass accelerates sideways instead of the
    trunk rolling (the wrench priorities of a hierarchical or MPC force
    distribution, e.g. Focchi et al. 2017, "High-slope terrain locomotion for
    torque-controlled quadruped robots", Auton. Robots 41). The 6x6 normal
    equations are symmetric positive definite (the 1e-3 regularisation keeps
    them so without stance feet) and are solved by an unrolled Cholesky
    factorisation (``kinematics.solve_spd``).

    Args:
      wrench_w: (6,) desired force and moment about the CoM, in W [N, Nm].
      lever_w: (4, 3) foot positions relative to the CoM, in W [m].
      load: (4,) stance weights in [0, 1] (0: swing, no force).
      mu: () friction coefficient assumed.
      moment_scale_per_m: () k, the weight of the moment rows [1/m].
    """
    moment_rows = _skew(lever_w).transpose(1, 0, 2).reshape(3, 12)  # [skew(r_0) ... skew(r_3)]
    a = jnp.concatenate([jnp.tile(jnp.eye(3), (1, 4)), moment_scale_per_m * moment_rows], 0)
    target = jnp.concatenate([wrench_w[:3], moment_scale_per_m * wrench_w[3:]])
    w = jnp.repeat(load, 3)
    awat = (a * w[None, :]) @ a.T + 1e-3 * jnp.eye(6)
    f = (w[:, None] * a.T) @ kinematics.solve_spd(awat, target)
    f = f.reshape(4, 3)
    fz = jnp.maximum(f[:, 2], 0.0)
    ft = f[:, :2]
    ft_norm = jnp.linalg.norm(ft, axis=-1)
    scale = jnp.minimum(1.0, mu * fz / jnp.maximum(ft_norm, 1e-9))
    return jnp.concatenate([ft * scale[:, None], fz[:, None]], -1)


class _Step(NamedTuple):
    """One control step's inputs: ``control``'s arguments, ``kin`` computed."""

    robot: Robot
    params: ControllerParams
    state: ControllerState
    truth: RobotState
    ref: gait.GaitRef
    base_height_des_m: jax.Array
    kin: kinematics.LegKinematics
    gravity_w: jax.Array | None


class _Frames(NamedTuple):
    """The trunk's frames at one instant (``control``)."""

    rot: jax.Array  # (3, 3) B -> W
    rot_yaw: jax.Array  # (3, 3) H -> W, the yaw-only rotation of the horizontal frame H
    rot_hb: jax.Array  # (3, 3) B -> H
    omega_w: jax.Array  # (3,) trunk angular velocity in W [rad/s]


def _frames(truth: RobotState) -> _Frames:
    """The trunk's frames W, H and B of the true state (``_Frames``)."""
    rot = quat_to_mat(truth.base_quat_w)
    yaw = jnp.arctan2(rot[1, 0], rot[0, 0])
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    rot_yaw = jnp.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    # The planner works in the horizontal frame H (trunk origin, yaw-aligned,
    # z up), so swing heights and footholds are relative to level ground
    # whatever the trunk's roll and pitch; rotate into B with the attitude.
    rot_hb = rot_yaw.T @ rot  # B -> H
    omega_w = rot @ truth.base_angvel_b
    return _Frames(rot, rot_yaw, rot_hb, omega_w)


def _foot_offsets(step: _Step, frames: _Frames) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The feet's horizontal target offsets in H and the low-passed trunk velocity error.

    Returns:
      (offset (4, 2) [m], vel_err_h (2,) [m/s], perp (4, 2): the nominal
      footholds turned by 90 deg, the planner's trunk yaw lever at each foot [m]).
    """
    robot, params, state, truth, ref = step.robot, step.params, step.state, step.truth, step.ref
    dt = robot.timestep_s
    # A foot target p_h in H sits in W at trunk + R_yaw p_h. Where the planner
    # wants a swing foot fixed in W (swing_lock) it assumed the planned trunk
    # motion; integrate the difference to the true motion into an offset, so
    # the foot really stays put; elsewhere the offset decays.
    vel_act_h = frames.rot_yaw.T @ truth.base_vel_w
    # (the planner's trunk motion at a foot uses the nominal foothold)
    nominal_h = gait.nominal_footholds_b(robot, step.base_height_des_m)
    perp = jnp.stack([-nominal_h[:, 1], nominal_h[:, 0]], -1)
    d_offset = (ref.base_vel_des_b - vel_act_h[:2])[None, :] + (
        ref.yaw_rate_des - frames.omega_w[2]
    ) * perp
    # After touchdown the offset fades out over OFFSET_DECAY_STANCE_S; while a
    # foot is unloaded before lift-off its target moves onto the foot itself,
    # so that the joint PD does not drag a lightly loaded foot (lift-off
    # scuffs). In mid-swing (foot in the air) the offset moves to the
    # Raibert foothold shift k (v - v_des) (zero at the planned velocity).
    # While a swing foot descends onto the ground its target also moves onto
    # the foot: the PD then only damps the foot's speed over the ground
    # instead of pulling a lagging foot the last millimetres forward, which
    # made it touch down at 0.05 m/s (a false slip label).
    feet_h = step.kin.foot_pos @ frames.rot_hb.T
    release = (feet_h[:, :2] - ref.foot_pos_des_b[:, :2]) - state.foot_offset_h
    stance_offset = (
        state.foot_offset_h * (1.0 - dt / OFFSET_DECAY_STANCE_S)
        + (ref.unload * dt / RELEASE_S)[:, None] * release
    )
    descending = ref.swing_progress > gait.SWING_XY_END
    lock_offset = (
        state.foot_offset_h
        + dt * d_offset
        + jnp.where(descending, dt / RELEASE_S, 0.0)[:, None] * release
    )
    vel_err_h = state.vel_err_h + (dt / params.foothold_filter_s) * (
        vel_act_h[:2] - ref.base_vel_des_b - state.vel_err_h
    )
    # the shift grows with the swing's planned horizontal progress, so that
    # it is in place, and still, when the foot starts to descend
    progress = gait.swing_xy_progress(ref.swing_progress)
    limit = robot.defaults.foothold_max_m
    raibert = jnp.clip(params.foothold_gain_s * vel_err_h, -limit, limit)
    offset = jnp.where(
        ref.swing_lock[:, None] > 0.5,
        lock_offset,
        jnp.where(
            ref.stance[:, None],
            stance_offset,
            state.foot_offset_h
            + (progress[:, None] * raibert[None, :] - state.foot_offset_h)
            * (dt / OFFSET_DECAY_SWING_S),
        ),
    )
    return offset, vel_err_h, perp


def _foot_targets_b(step: _Step, frames: _Frames, offset: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The feet's desired positions and (planned) velocities in B, (4, 3) each [m, m/s]."""
    ref, base_height_des_m, gravity_w = step.ref, step.base_height_des_m, step.gravity_w
    # swing feet: height referenced to the ground (true trunk height), blended
    dz = ref.ground_weight * (base_height_des_m - step.truth.base_pos_w[2])
    foot_pos_des_h = ref.foot_pos_des_b + jnp.concatenate([offset, dz[:, None]], -1)
    if gravity_w is not None:
        # on a slope the CoM's projection along gravity lies h tan(s) downhill of
        # the trunk: every foot target moves there, so that the support polygon
        # (the crawl's triangles) stays under the weight
        down_h = frames.rot_yaw.T @ gravity_w
        lean_h = base_height_des_m * down_h[:2] / -down_h[2]
        foot_pos_des_h = foot_pos_des_h + jnp.concatenate([lean_h, jnp.zeros(1)])[None, :]
    foot_pos_des_b = foot_pos_des_h @ frames.rot_hb
    foot_vel_des_b = ref.foot_vel_des_b @ frames.rot_hb
    return foot_pos_des_b, foot_vel_des_b


def _swing_velocity_b(
    step: _Step,
    frames: _Frames,
    foot_pos_des_b: jax.Array,
    foot_vel_des_b: jax.Array,
    perp: jax.Array,
    swing: jax.Array,
) -> jax.Array:
    """(4, 3) desired foot velocities in B: a swing foot's relative to the ground [m/s].

    Swing legs track the planned foot velocity relative to the ground, i.e.
    with the trunk's true motion instead of the planned one: the planner's
    W-velocity of the foot is its velocity in H plus the planned trunk
    velocity at the foot; the B velocity that realises it subtracts the true
    trunk velocity (v + omega x p). Near lift-off and touchdown the planned
    W-velocity is zero, so the foot meets the ground without scuffing.
    Stance feet keep ``foot_vel_des_b`` (the planned velocities, (4, 3) in B);
    ``foot_pos_des_b``: (4, 3) the desired feet in B; ``perp``: ``_foot_offsets``';
    ``swing``: (4,) bool, the planned swing legs.
    """
    ref, truth = step.ref, step.truth
    trunk_plan_h = jnp.concatenate(
        [ref.base_vel_des_b[None, :] + ref.yaw_rate_des * perp, jnp.zeros((4, 1))], -1
    )
    foot_vel_ground_w = (ref.foot_vel_des_b + trunk_plan_h) @ frames.rot_yaw.T
    foot_vel_match_b = (foot_vel_ground_w - truth.base_vel_w[None, :]) @ frames.rot - jnp.cross(
        truth.base_angvel_b[None, :], foot_pos_des_b
    )
    return jnp.where(swing[:, None], foot_vel_match_b, foot_vel_des_b)


def _joint_pd_nm(step: _Step, q_des: jax.Array, qd_des: jax.Array) -> jax.Array:
    """(12,) joint PD torques [Nm], a stance leg's gains blended in with its planned load."""
    params, truth = step.params, step.truth
    # Stance legs blend to their own (lower) impedance with the planned load
    # share, as in RCF where the trunk controller's forces carry the robot.
    w_stance = jnp.repeat(step.ref.load, 3)
    kp = params.kp_joint + w_stance * (params.kp_joint_stance - params.kp_joint)
    kd = params.kd_joint + w_stance * (params.kd_joint_stance - params.kd_joint)
    return kp * (q_des - truth.q) + kd * (qd_des - truth.qd)


def _swing_inertia_nm(step: _Step, qd_plan: jax.Array, swing: jax.Array) -> jax.Array:
    """(12,) inertia feed-forward of the swing legs' planned joint acceleration [Nm].

    The acceleration is the finite difference of the planned joint velocities,
    bounded (``QDD_MAX``) so that a phase jump cannot kick the leg; zero for a
    leg planned in stance (``swing``: (4,) bool, the planned swing legs) or
    touching the ground.
    """
    robot, truth = step.robot, step.truth
    qdd_plan = jnp.clip((qd_plan - step.state.qd_plan) / robot.timestep_s, -QDD_MAX, QDD_MAX)
    inertia = leg_inertia(robot, truth.q, step.kin)
    tau_inertia = jnp.einsum("lij,lj->li", inertia, qdd_plan.reshape(4, 3))
    free = swing & ~truth.contact
    return jnp.where(free[:, None], tau_inertia, 0.0).reshape(12)


def _trunk_wrench_w(step: _Step, frames: _Frames) -> tuple[jax.Array, jax.Array]:
    """The desired trunk force and moment about the CoM in W, (3,) each [N, Nm]."""
    params, truth, ref, gravity_w = step.params, step.truth, step.ref, step.gravity_w
    rot_yaw, rot_hb = frames.rot_yaw, frames.rot_hb
    vel_des_w = rot_yaw @ jnp.concatenate([ref.base_vel_des_b, jnp.zeros(1)])
    att_err = 0.5 * jnp.array(
        [rot_hb[2, 1] - rot_hb[1, 2], rot_hb[0, 2] - rot_hb[2, 0], 0.0]
    )  # roll and pitch of B in H
    att_err_w = rot_yaw @ att_err
    gravity = step.robot.gravity_mps2
    force = jnp.array(
        [
            params.kd_vel_xy * (vel_des_w[0] - truth.base_vel_w[0]),
            params.kd_vel_xy * (vel_des_w[1] - truth.base_vel_w[1]),
            params.mass_kg * gravity
            + params.kp_height * (step.base_height_des_m - truth.base_pos_w[2])
            - params.kd_height * truth.base_vel_w[2],
        ]
    )
    if gravity_w is not None:  # a slope: cancel the whole weight, -m g_w, not m g e_z only
        force = force + params.mass_kg * (-gravity_w - jnp.array([0.0, 0.0, gravity]))
    omega_des_w = jnp.array([0.0, 0.0, ref.yaw_rate_des])
    moment = -params.kp_attitude * att_err_w - params.kd_angvel * (frames.omega_w - omega_des_w)
    return force, moment


def _stance_forces_nm(
    step: _Step, frames: _Frames, force: jax.Array, moment: jax.Array
) -> jax.Array:
    """(12,) joint torques -J^T F of the trunk wrench on the stance feet [Nm].

    ``force``, ``moment``: the wrench about the CoM in W (``_trunk_wrench_w``).
    """
    params, kin = step.params, step.kin
    lever_w = (kin.foot_pos - params.com_b[None, :]) @ frames.rot.T
    # support only from feet that are planned in stance and touch the ground: a
    # late foot pushed down before touchdown would hit the ground at speed
    load = step.ref.load * step.truth.contact
    f_w = distribute_wrench(
        jnp.concatenate([force, moment]),
        lever_w,
        load,
        params.mu_assumed,
        params.moment_scale_per_m,
    )
    f_b = f_w @ frames.rot  # rows: R^T f_i
    return -jnp.einsum("lji,lj->li", kin.jac, f_b).reshape(12)


def _motor_torque_nm(robot: Robot, truth: RobotState, tau: jax.Array) -> jax.Array:
    """(12,) ``tau`` plus the cancelled joint damping, clipped to the motors' limits [Nm]."""
    share = robot.defaults.joint_damping_ff
    if share and robot.joint_damping.any():  # cancel the joints' known viscous damping
        tau = tau + jnp.asarray(share * robot.joint_damping, tau.dtype) * truth.qd
    limit = jnp.asarray(robot.torque_limit_nm, tau.dtype)
    return jnp.clip(tau, -limit, limit)


def control(
    robot: Robot,
    params: ControllerParams,
    state: ControllerState,
    truth: RobotState,
    ref: gait.GaitRef,
    base_height_des_m: jax.Array,
    kin: kinematics.LegKinematics | None = None,
    gravity_w: jax.Array | None = None,
) -> tuple[ControllerState, Command]:
    """One control step: torques for the planner's reference.

    Args:
      robot: the robot (static).
      params: controller gains.
      state: carried controller state.
      truth: true robot state.
      ref: planner output at this instant.
      base_height_des_m: desired trunk height above the ground [m].
      kin: ``kinematics.leg_kinematics(robot, truth.q)`` if the caller has it
        (``simulate.step`` shares it with the labels); computed otherwise.
      gravity_w: (3,) gravity in W where it is not -g e_z (a slope,
        ``randomize.slope_gravity_w``): the trunk force then cancels -m g_w,
        and the foot targets move downhill under the CoM's projection.

    Returns:
      (new controller state, command).
    """
    kin = kinematics.leg_kinematics(robot, truth.q) if kin is None else kin
    step = _Step(robot, params, state, truth, ref, base_height_des_m, kin, gravity_w)
    frames = _frames(truth)
    offset, vel_err_h, perp = _foot_offsets(step, frames)
    foot_pos_des_b, foot_vel_des_b = _foot_targets_b(step, frames, offset)
    q_des = inverse_kinematics(robot, foot_pos_des_b, state.q_des)
    jac_des = kinematics.leg_jacobians(robot, q_des)
    qd_plan = kinematics.solve3(jac_des, foot_vel_des_b).reshape(12)
    swing = ~ref.stance  # (4,)
    foot_vel_des_b = _swing_velocity_b(step, frames, foot_pos_des_b, foot_vel_des_b, perp, swing)
    qd_des = kinematics.solve3(jac_des, foot_vel_des_b).reshape(12)
    tau_pd = _joint_pd_nm(step, q_des, qd_des)
    tau_inertia = _swing_inertia_nm(step, qd_plan, swing)
    tau_ff = _stance_forces_nm(step, frames, *_trunk_wrench_w(step, frames))
    tau = _motor_torque_nm(robot, truth, tau_pd + truth.bias_legs + tau_ff + tau_inertia)
    command = Command(
        tau=tau,
        q_des=q_des,
        qd_des=qd_des,
        foot_pos_des_b=foot_pos_des_b,
        foot_vel_des_b=foot_vel_des_b,
    )
    new_state = ControllerState(
        q_des=q_des, qd_plan=qd_plan, foot_offset_h=offset, vel_err_h=vel_err_h
    )
    return new_state, command
