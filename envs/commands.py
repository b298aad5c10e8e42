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


# What tracking a command means: the CPU suite's success rule (evaluation/tally.py), also the DAgger task rollout's
# per-class check (student/segments.py), so the rule that picks a student's best iterate judges as the suite does.
SUCCESS_FRACTION = 0.8  # of the commanded distance
YAW_TOLERANCE = 0.2  # relative, on the commanded turn
HEADING_TOLERANCE = 0.3  # [rad] mean |heading error| (17 deg)
DRIFT_TOLERANCE = 0.5  # [m] while standing


def missed_parts(progress, commanded, turned, asked, heading_error, drift):
    """Whether each part of a command was missed: (distance, turn, heading, drift), as np / jnp arrays or floats.
    progress: distance along the commanded planar direction [m]; commanded: what the command asked for [m]; turned /
    asked: yaw turned and asked for where no heading is held [rad]; heading_error: mean |heading error| where one
    is held [rad] (NaN: none held, never a miss); drift: planar distance moved while told to stand [m]."""
    return (
        progress < SUCCESS_FRACTION * commanded,
        abs(turned - asked) > YAW_TOLERANCE * abs(asked),
        heading_error > HEADING_TOLERANCE,
        drift > DRIFT_TOLERANCE,
    )


def step_sums(xp, lin_vel, yaw_rate, yaw, world_vel, value, hold, heading, alive, dt) -> dict:
    """One control step's share of the sums an episode is scored by (missed_parts' inputs), per env [B], as np or
    jnp: lin_vel [B, 2+] base-frame planar velocity, yaw_rate / yaw [B] the base's, world_vel [B, 2] world-frame
    planar velocity, value [B, 3] the command (steered: its yaw rate is the one asked for), hold [B] whether it
    holds `heading` [B or scalar], alive [B] 1.0 where the step counts, dt the control step [s]."""
    speed = xp.linalg.norm(value[..., :2], axis=-1)
    direction = value[..., :2] / xp.maximum(speed, 1e-9)[..., None]
    held = alive * hold
    return {
        "progress": alive * xp.sum(lin_vel[..., :2] * direction, axis=-1) * dt,
        "commanded": alive * speed * dt,
        "heading_err": held * xp.abs(xp.arctan2(xp.sin(yaw - heading), xp.cos(yaw - heading))),
        "held_steps": held,
        "yaw_turned": (alive - held) * yaw_rate * dt,
        "yaw_commanded": (alive - held) * value[..., 2] * dt,
        "displacement": (alive * (speed == 0))[..., None] * world_vel * dt,  # while told to stand
    }


# The CPU suite's single-command episodes (evaluation/episodes.py COMMANDS; "change" joins forward and lateral):
# vx, vy [m/s], yaw rate [rad/s], and whether the start's heading is held (the yaw rate steered to it, as
# training's heading mode). DAgger's held-out task rollout drives each of its envs with one of them.
SUITE_COMMANDS: dict[str, tuple[tuple[float, float, float], bool]] = {
    "forward": ((0.6, 0.0, 0.0), True),
    "lateral": ((0.0, 0.4, 0.0), True),
    "turning": ((0.5, 0.0, 0.5), False),
    "stand": ((0.0, 0.0, 0.0), True),
    "backward": ((-0.4, 0.0, 0.0), True),
    "fast": ((1.0, 0.0, 0.0), True),
}


def suite_command(cfg: CommandConfig, index: jax.Array, yaw: jax.Array) -> Command:
    """SUITE_COMMANDS' entry at position `index` for a robot facing `yaw` (the heading it holds), steered."""
    table = list(SUITE_COMMANDS.values())
    value = jnp.asarray([v for v, _ in table], jnp.float32)[index]
    hold = jnp.asarray([h for _, h in table])[index]
    return steer(cfg, Command(value=value, heading=yaw, heading_mode=hold), yaw)
