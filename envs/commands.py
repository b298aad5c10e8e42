"""Velocity commands: sampled per episode, resampled every `resample_s`, optionally steered to a heading."""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from envs.config import CommandConfig


@flax.struct.dataclass
class Command:
    """What the robot is asked to do; `value` is what it observes."""

    value: jax.Array  # [3] vx [m/s], vy [m/s], yaw rate [rad/s]
    heading: jax.Array  # target yaw [rad] (used when heading_mode)
    heading_mode: jax.Array  # bool: yaw rate follows the heading error


def sample(cfg: CommandConfig, key: jax.Array) -> Command:
    """Uniform vx, vy, yaw rate in the configured ranges (vx = 0 with probability lateral_prob); small planar commands
    become 'stand still'."""
    k = jax.random.split(key, 5)
    vx = jax.random.uniform(k[0], (), minval=cfg.lin_vel_x[0], maxval=cfg.lin_vel_x[1])
    if cfg.lateral_prob > 0:  # (a key of its own, so the other draws are those of lateral_prob 0)
        vx = jnp.where(jax.random.bernoulli(jax.random.fold_in(key, 1), cfg.lateral_prob), 0.0, vx)
    vy = jax.random.uniform(k[1], (), minval=cfg.lin_vel_y[0], maxval=cfg.lin_vel_y[1])
    wz = jax.random.uniform(k[2], (), minval=cfg.yaw_rate[0], maxval=cfg.yaw_rate[1])
    planar = jnp.stack([vx, vy])
    planar = jnp.where(jnp.linalg.norm(planar) < cfg.zero_below, 0.0, planar)
    return Command(
        value=jnp.concatenate([planar, wz[None]]),
        heading=jax.random.uniform(k[3], (), minval=-jnp.pi, maxval=jnp.pi),
        heading_mode=jax.random.bernoulli(k[4], cfg.heading_prob),
    )


def yaw_rate_to_heading(xp, cfg: CommandConfig, heading, yaw):
    """0.5 * (heading - yaw), wrapped and clipped to the yaw-rate range (legged_gym); `xp` is jnp or np, so the
    MJX env and the C MuJoCo twin steer with the same formula."""
    err = xp.arctan2(xp.sin(heading - yaw), xp.cos(heading - yaw))
    return xp.clip(0.5 * err, cfg.yaw_rate[0], cfg.yaw_rate[1])


def steer(cfg: CommandConfig, cmd: Command, yaw: jax.Array) -> Command:
    """In heading mode, set the yaw-rate command to the one that turns the robot to its heading."""
    wz = yaw_rate_to_heading(jnp, cfg, cmd.heading, yaw)
    return cmd.replace(value=cmd.value.at[2].set(jnp.where(cmd.heading_mode, wz, cmd.value[2])))


# What a command asks for, as the CPU suite's command classes name it (evaluation/episodes.py COMMANDS): the
# classes of the training distribution's commands, for scores per class.
COMMAND_CLASSES = ("forward", "backward", "lateral", "turning", "stand")


def command_class(cmd: Command) -> jax.Array:
    """Index into COMMAND_CLASSES of (batched) commands: stand (no planar command, and a held heading or a yaw
    rate under 0.2 rad/s), turning (a constant yaw rate of at least 0.3 rad/s, no heading), else by the planar
    command's larger component: lateral, or forward / backward by the sign of vx."""
    vx, vy, wz = cmd.value[..., 0], cmd.value[..., 1], cmd.value[..., 2]
    stand = (jnp.hypot(vx, vy) == 0) & (cmd.heading_mode | (jnp.abs(wz) < 0.2))
    turning = ~cmd.heading_mode & (jnp.abs(wz) >= 0.3)
    lateral = jnp.abs(vy) > jnp.abs(vx)
    return jnp.select([stand, turning, lateral, vx < 0], [4, 3, 2, 1], 0).astype(jnp.int32)
