"""Terrain curriculum: each env's level moves up after it walks far and down after it falls short.

The rule is legged_gym's (`_update_terrain_curriculum`), measured on our maps:
  up   if the distance walked from the start >= promote_distance,
  down if distance < demote_fraction * min(mean commanded speed * episode length, promote_distance),
  and an env promoted past the top level restarts at a random level, so the top stays populated without
  emptying the rest. The level lives in the env state (`info["terrain_level"]`) and is reported as metrics.
With `rule="command"` the episode is judged against its own command instead, as the CPU suite judges it, so
lateral and turning commands climb too (a turn in place or a slow sidestep never walks promote_distance, and a
walking turn circles: at 0.5 m/s and 0.5 rad/s it never ends more than 2 m from its start):
  up   if it did not fall, tracked its turn where it held no heading (`turn_missed`) and its progress along
       the command (the suite's: base-frame velocity along the commanded direction, integrated) >=
       promote_fraction * commanded distance (capped at promote_distance),
  down if it fell, or progress < demote_fraction * that commanded distance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs import commands
from envs.config import CurriculumConfig
from envs.terrain import TERRAIN_NAMES


def next_level(
    cfg: CurriculumConfig,
    key: jax.Array,
    level: jax.Array,
    num_levels: int,
    distance: jax.Array,
    mean_cmd_speed: jax.Array,
    episode_s: float,
    fell: jax.Array,
    progress: jax.Array | None = None,
    turned: jax.Array | float = 0.0,
    asked: jax.Array | float = 0.0,
) -> jax.Array:
    """The level for the next episode of one env (int32 scalar). `distance`: from the start [m]; `fell`: the
    episode ended in a fall; for the `command` rule, its `progress` along the command [m] (default: `distance`)
    and the yaw it `turned` and was `asked` to turn where it held no heading [rad]."""
    if not cfg.enabled:
        return level
    commanded = jnp.minimum(mean_cmd_speed * episode_s, cfg.promote_distance)
    required = cfg.demote_fraction * commanded
    if cfg.rule == "command":
        progress = distance if progress is None else progress
        up = ~fell & ~turn_missed(turned, asked) & (progress >= cfg.promote_fraction * commanded)
        down = fell | (progress < required)
    else:
        up = distance >= cfg.promote_distance
        down = (distance < required) & ~up
    new = level + up.astype(jnp.int32) - down.astype(jnp.int32)
    restart = jax.random.randint(key, (), 0, num_levels)
    new = jnp.where(new >= num_levels, restart, new)
    return jnp.clip(new, 0, num_levels - 1).astype(jnp.int32)


def turn_missed(turned: jax.Array | float, asked: jax.Array | float) -> jax.Array:
    """Whether an episode missed its commanded turn: the suite's tolerance on it (commands.YAW_TOLERANCE of the
    turn asked) plus the one on a held heading (commands.HEADING_TOLERANCE), so that the small turns training
    draws (yaw rates near 0 rad/s; the suite asks 0.5) are judged as a held heading would be."""
    slack = commands.YAW_TOLERANCE * jnp.abs(asked) + commands.HEADING_TOLERANCE
    return jnp.abs(jnp.asarray(turned) - asked) > slack


def summary(terrain_type: jax.Array, level: jax.Array, num_levels: int) -> dict[str, float]:
    """Mean level, and the share of envs at the top level, per terrain type over a batch (host-side, for logs)."""
    t, lv = np.asarray(terrain_type), np.asarray(level, np.float64)
    out = {"curriculum/mean_level": float(lv.mean())}
    for i, name in enumerate(TERRAIN_NAMES):
        sel = t == i
        if sel.any():
            out[f"curriculum/{name}"] = float(lv[sel].mean())
            out[f"curriculum/{name}_at_top"] = float((lv[sel] == num_levels - 1).mean())
    return out
