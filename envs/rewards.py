"""Reward terms: a table of small pure functions of one step's quantities, and the scales that weigh them.

Each term returns an unscaled per-env scalar. The env multiplies by the scale and by ctrl_dt, logs every term as
`reward/<name>`, and skips terms whose scale is 0 (legged_gym's habit). An unknown name in the scales is a
config error (envs/config.py validate). The config of the terms lives here with them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import flax.struct
import jax
import jax.numpy as jnp


@dataclass(frozen=True)
class RewardConfig:
    """Reward scales by term name (envs/rewards.py); the per-step sum is multiplied by ctrl_dt."""

    scales: dict[str, float] = field(
        default_factory=lambda: {
            "tracking_lin_vel": 1.0,
            "tracking_ang_vel": 0.5,
            "lin_vel_z": -2.0,
            "ang_vel_xy": -0.05,
            "orientation": -0.2,
            "torques": -1e-4,
            "dof_acc": -2.5e-7,
            "action_rate": -0.01,
            "feet_air_time": 1.0,
            "collision": -1.0,
            "dof_pos_limits": -10.0,
            "stand_still": -0.5,
            "feet_swing_height": 0.0,
        }
    )
    """Scale of each term; a term with scale 0 is not computed. An unknown name is an error."""
    tracking_sigma: float = 0.15
    """Width of the exp(-err^2 / sigma) velocity-tracking kernels [(m/s)^2]. With legged_gym's 0.25 the first
    shipped teacher walked sideways down stairs at 0.31 of the commanded 0.4 m/s, a shortfall that cost it only
    3% of the tracking reward (5% at 0.15), and fell short of 80% of the distance in half those episodes; trained
    with 0.15 and the proportions of TerrainConfig (changed together), a teacher missed it in 1 of 20
    (benchmarks/RESULTS.md)."""
    air_time_target: float = 0.5
    """feet_air_time rewards swings longer than this [s] (legged_gym)."""
    swing_height_target: float = 0.1
    """feet_swing_height's target for the highest clearance a foot reaches in a swing [m] (MuJoCo Playground's Go1
    uses 0.1-0.12 as its max_foot_height)."""
    soft_joint_limit: float = 0.9
    """dof_pos_limits penalizes positions beyond this fraction of the joint range."""
    only_positive: bool = True
    """Clip the per-step total of the terms other than `termination` at 0, then add that one (legged_gym):
    early falls are not a way out of penalties, and a fall penalty still counts."""


@flax.struct.dataclass
class StepQuantities:
    """What the reward terms may read about one control step (base frame unless noted)."""

    command: jax.Array  # [3] vx, vy [m/s], yaw rate [rad/s]
    lin_vel: jax.Array  # [3] base linear velocity [m/s]
    ang_vel: jax.Array  # [3] base angular velocity [rad/s]
    gravity: jax.Array  # [3] gravity direction in the base frame
    joint_pos: jax.Array  # [12] true joint angles - default pose [rad]
    joint_vel: jax.Array  # [12] [rad/s]
    joint_acc: jax.Array  # [12] finite-difference acceleration over the control step [rad/s^2]
    torques: jax.Array  # [12] actuator torques [N*m]
    action: jax.Array  # [12] this step's action
    last_action: jax.Array  # [12] the previous step's action
    air_time_on_touchdown: jax.Array  # [4] swing duration of feet that touched down this step, else 0 [s]
    touchdown: jax.Array  # [4] 1 where a foot touched down this step
    swing_peak_on_touchdown: jax.Array  # [4] highest clearance over the terrain of feet that touched down, else 0 [m]
    shank_collisions: jax.Array  # number of knee/shank points below the terrain
    joint_limit_excess: jax.Array  # [12] rad beyond the soft joint limits (>= 0)
    fell: jax.Array  # 1 if the episode ended by a fall this step


Term = Callable[[StepQuantities, RewardConfig], jax.Array]


def tracking_lin_vel(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """exp(-|v_cmd_xy - v_xy|^2 / sigma)."""
    err = jnp.sum(jnp.square(q.command[:2] - q.lin_vel[:2]))
    return jnp.exp(-err / cfg.tracking_sigma)


def tracking_ang_vel(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """exp(-(w_cmd - w_z)^2 / sigma)."""
    return jnp.exp(-jnp.square(q.command[2] - q.ang_vel[2]) / cfg.tracking_sigma)


def lin_vel_z(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Vertical base velocity squared."""
    return jnp.square(q.lin_vel[2])


def ang_vel_xy(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Roll and pitch rates squared."""
    return jnp.sum(jnp.square(q.ang_vel[:2]))


def orientation(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Tilt: squared horizontal part of the gravity direction in the base frame."""
    return jnp.sum(jnp.square(q.gravity[:2]))


def torques(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Sum of squared joint torques."""
    return jnp.sum(jnp.square(q.torques))


def dof_acc(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Sum of squared joint accelerations."""
    return jnp.sum(jnp.square(q.joint_acc))


def action_rate(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Sum of squared action changes."""
    return jnp.sum(jnp.square(q.action - q.last_action))


def feet_air_time(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Sum over touchdowns of (swing time - target); rewards long steps, only when asked to move."""
    moving = jnp.linalg.norm(q.command[:2]) > 0.1
    return jnp.sum((q.air_time_on_touchdown - cfg.air_time_target) * q.touchdown) * moving


def feet_swing_height(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Sum over touchdowns of (swing peak / target - 1)^2, only when asked to move (Playground's Go1 feet_height,
    used with a negative scale): a gait that always lifts its feet to the target clears a step it cannot see."""
    moving = jnp.linalg.norm(q.command[:2]) > 0.1
    err = q.swing_peak_on_touchdown / cfg.swing_height_target - 1.0
    return jnp.sum(jnp.square(err) * q.touchdown) * moving


def collision(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Number of knee/shank points touching the terrain."""
    return q.shank_collisions


def dof_pos_limits(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Radians beyond the soft joint limits, summed."""
    return jnp.sum(q.joint_limit_excess)


def stand_still(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """Distance from the default pose when the planar command is zero."""
    still = jnp.linalg.norm(q.command[:2]) < 0.1
    return jnp.sum(jnp.abs(q.joint_pos)) * still


def termination(q: StepQuantities, cfg: RewardConfig) -> jax.Array:
    """1 on the step the robot falls (not on time-outs)."""
    return q.fell


REWARD_TERMS: dict[str, Term] = {
    "tracking_lin_vel": tracking_lin_vel,
    "tracking_ang_vel": tracking_ang_vel,
    "lin_vel_z": lin_vel_z,
    "ang_vel_xy": ang_vel_xy,
    "orientation": orientation,
    "torques": torques,
    "dof_acc": dof_acc,
    "action_rate": action_rate,
    "feet_air_time": feet_air_time,
    "feet_swing_height": feet_swing_height,
    "collision": collision,
    "dof_pos_limits": dof_pos_limits,
    "stand_still": stand_still,
    "termination": termination,
}


def active_terms(cfg: RewardConfig) -> dict[str, tuple[Term, float]]:
    """The terms with a non-zero scale."""
    return {name: (REWARD_TERMS[name], s) for name, s in cfg.scales.items() if s != 0.0}


def compute(q: StepQuantities, cfg: RewardConfig, dt: float) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Total reward and each scaled term (`reward/<name>`), all multiplied by dt. With only_positive the total
    of the other terms is clipped at 0 before the termination term is added (legged_gym's order), so a fall
    penalty is never clipped away."""
    terms = {f"reward/{name}": fn(q, cfg) * scale * dt for name, (fn, scale) in active_terms(cfg).items()}
    zero = jnp.float32(0.0)
    total = sum((v for k, v in terms.items() if k != "reward/termination"), zero)
    if cfg.only_positive:
        total = jnp.maximum(total, 0.0)
    return total + terms.get("reward/termination", zero), terms
