"""The held-out task rollout's episodes, judged as the CPU suite judges its own: each env of the rollout runs one of
the suite's single-command classes (envs/commands.py SUITE_COMMANDS: forward 0.6 m/s, a sidestep at 0.4 m/s,
turning, standing, backward, fast, each with the suite's heading rule), and its first episode scores as a suite
episode does (envs/commands.py missed_parts): no fall, >= 80% of the commanded distance, the turn within 20%, the
held heading within 0.3 rad mean error, under 0.5 m of drift standing. Per class, the share of envs that passed.

Why the suite's commands and not the training distribution's: the rollout once drew its commands as training
does, and its classes' success did not see what the suite sees. The last iterate of the shipped recipe's seed 1
sidesteps at 0.65 on the suite against its best iterate's 0.83 (benchmarks/RESULTS.md), yet on such a rollout both
tracked 0.73-0.74 of their "lateral" commands (|vy| > |vx|, mostly diagonal walks, headings drawn anywhere).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs import commands
from envs.config import CommandConfig
from envs.observations import base_quantities

CLASSES = tuple(commands.SUITE_COMMANDS)
CLASS_SUCCESS = "task/success_{}"  # per class: the share of the rollout's envs of that class whose episode passed ...
CLASS_ENVS = "task/envs_{}"  # ... and how many envs ran it
SUM_KEYS = ("progress", "commanded", "heading_err", "held_steps", "yaw_turned", "yaw_commanded", "displacement")


Sums = dict[str, jax.Array]  # each env's running sums [B] (displacement [B, 2]): envs/commands.py step_sums' keys


def zeros(num_envs: int) -> Sums:
    z = jnp.zeros(num_envs)
    return {k: jnp.zeros((num_envs, 2)) if k == "displacement" else z for k in SUM_KEYS}


def classes(num_envs: int) -> jax.Array:
    """Each env's class, an index into CLASSES [B]: the classes in turn, so each gets a sixth of the envs."""
    return jnp.arange(num_envs) % len(CLASSES)


def commands_for(cfg: CommandConfig, index: jax.Array, yaw: jax.Array) -> commands.Command:
    """The commands [B] of envs of classes `index` [B] whose robots face `yaw` [B] (the heading they hold)."""
    return jax.vmap(lambda k, y: commands.suite_command(cfg, k, y))(index, yaw)


def add(sums: Sums, counting: jax.Array, qpos: jax.Array, qvel: jax.Array, cmd: commands.Command, dt: float) -> Sums:
    """One control step of the envs [B] still `counting` under `cmd` (steered: value[..., 2] is the yaw rate asked
    for), their base moving as qpos / qvel say: the suite's own sums (envs/commands.py step_sums)."""
    base = base_quantities(jnp, qpos, qvel)
    a = counting.astype(jnp.float32)
    step = commands.step_sums(
        jnp, base["lin_vel"], base["ang_vel"][..., 2], base["yaw"], qvel[..., 0:2], cmd.value, cmd.heading_mode,
        cmd.heading, a, dt,
    )  # fmt: skip
    return {k: sums[k] + step[k] for k in SUM_KEYS}


def passed(sums: Sums, fell: jax.Array) -> jax.Array:
    """Whether each env's episode [B] tracked its whole command and did not fall (`fell` [B])."""
    held = sums["held_steps"]
    heading_error = jnp.where(held > 0, sums["heading_err"] / jnp.maximum(held, 1.0), jnp.nan)
    missed = commands.missed_parts(
        sums["progress"],
        sums["commanded"],
        sums["yaw_turned"],
        sums["yaw_commanded"],
        heading_error,
        jnp.linalg.norm(sums["displacement"], axis=-1),
    )
    return ~(missed[0] | missed[1] | missed[2] | missed[3] | fell)


def class_success(success: jax.Array, index: jax.Array) -> dict[str, jax.Array]:
    """CLASS_SUCCESS and CLASS_ENVS of every class from each env's result and class [B]."""
    out = {}
    for k, name in enumerate(CLASSES):
        mask = (index == k).astype(jnp.float32)
        n = jnp.sum(mask)
        out[CLASS_SUCCESS.format(name)] = jnp.sum(mask * success) / jnp.maximum(n, 1.0)
        out[CLASS_ENVS.format(name)] = n
    return out
