"""The environment tour behind `python train.py` while no trained policy exists: real simulation, on the CPU.

1. MJX: a few envs, one per terrain type, step with zero actions (the servos hold the standing pose); the
   table shows each env's terrain, level, whether it fell and its trunk height above the terrain.
2. CPU twin: on every terrain type, the robot is dropped at a spot off the start platform and stands for a few
   seconds in C MuJoCo; the table shows how it settled and that the feet carry its weight.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from rich.console import Console
from rich.table import Table
from tqdm import tqdm

import envs
from envs import randomize, settling, terrain
from envs.twin import MujocoTwin

GRAVITY = 9.81


def tour(
    cfg: envs.EnvConfig | None = None, level: int = 5, mjx_envs: int = 4, mjx_steps: int = 50, stand_s: float = 2.0
) -> None:
    """Run both parts in `cfg`'s env (default: the rough-terrain training env) and print their tables."""
    console = Console()
    cfg = envs.rough() if cfg is None else cfg
    _mjx_part(console, cfg, level, mjx_envs, mjx_steps)
    _twin_part(console, cfg, stand_s)


def _mjx_part(console: Console, cfg: envs.EnvConfig, level: int, n: int, steps: int) -> None:
    console.print(f"[bold]MJX on {jax.devices()[0].platform.upper()}[/]: {n} envs, {steps} control steps")
    env = envs.Go1Env(cfg)
    types = jnp.arange(n, dtype=jnp.int32) % len(envs.TERRAIN_NAMES)
    reset_to = jax.jit(jax.vmap(env.reset_to))
    step = jax.jit(jax.vmap(env.step))
    state = reset_to(jax.random.split(jax.random.PRNGKey(0), n), types, jnp.full(n, level, jnp.int32))
    action = jnp.zeros((n, env.action_size))
    fell = np.zeros(n, bool)
    t_start = None
    for i in tqdm(range(steps), desc="compiling, then stepping", unit="step"):
        state = step(state, action)
        fell |= np.asarray(state.metrics["episode/fell"]) > 0
        if i == 0:
            jax.block_until_ready(state.obs)
            t_start = time.perf_counter()
    jax.block_until_ready(state.obs)
    rate = n * (steps - 1) / (time.perf_counter() - t_start) if steps > 1 else float("nan")
    table = Table("env", "terrain", "level", "fell", "trunk above terrain [m]")
    scan = np.asarray(state.obs["privileged"])[:, _scan_centre(cfg)] + cfg.nominal_height
    for b in range(n):
        table.add_row(
            str(b), envs.TERRAIN_NAMES[int(types[b])], str(level), "yes" if fell[b] else "no", f"{scan[b]:.3f}"
        )
    console.print(table)
    console.print(f"{rate:,.0f} env-steps/s after compilation (GPU numbers: benchmarks/RESULTS.md)\n")


def _scan_centre(cfg: envs.EnvConfig) -> int:
    """Index in obs['privileged'] of the height-scan point under the base."""
    from envs.observations import scan_points, slice_of

    centre = int(np.argmin(np.linalg.norm(scan_points(cfg), axis=1)))
    return slice_of(cfg, "privileged", "height_scan").start + centre


def _twin_part(console: Console, cfg: envs.EnvConfig, stand_s: float) -> None:
    console.print(f"[bold]CPU twin (C MuJoCo)[/]: stand for {stand_s:g} s on every terrain type")
    cases = settling.CASES
    twin = MujocoTwin(cfg, len(cases))
    weight = twin.mass * GRAVITY
    heights = np.stack([settling.heights_for(cfg, case) for case in cases])
    qpos = np.stack(
        [settling.initial_qpos(twin.models[i], cfg, heights[i], c, settling.DROP_HEIGHT) for i, c in enumerate(cases)]
    )
    twin.reset(heights, [randomize.nominal()] * len(cases), qpos, np.zeros((len(cases), 3)))
    fell = np.zeros(len(cases), bool)
    info = None
    for _ in tqdm(range(int(round(stand_s / cfg.ctrl_dt))), desc="standing", unit="step"):
        _, info = twin.step(np.zeros((len(cases), 12)))
        fell |= info.fell
    q = twin.qpos
    ground = terrain.height_at(np, heights, q[:, 0], q[:, 1], cfg.terrain.half_extent, cfg.terrain.cell)
    table = Table("terrain", "level", "parameter", "upright", "trunk above terrain [m]", "foot forces / weight")
    for i, case in enumerate(cases):
        table.add_row(
            terrain.TERRAIN_NAMES[case.terrain],
            str(case.level),
            f"{terrain.level_parameter(case.terrain, case.level):.3f}",
            "no" if fell[i] else "yes",
            f"{q[i, 2] - ground[i]:.3f}",
            f"{info.foot_force[i].sum() / weight:.2f}",
        )
    console.print(table)
