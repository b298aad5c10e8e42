"""The suite's episodes: which terrain, level, command and seed, and what each one draws from them.

An episode: the robot starts at the map's centre facing +x and follows a fixed command (with a heading hold for
straight commands, as in training) for `episode_s` or until it falls or reaches the map's edge zone. Noise,
randomization and pushes are drawn as in training unless `nominal`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from envs import randomize
from envs import terrain as terrain_lib
from envs.config import EnvConfig
from envs.terrain import TERRAIN_NAMES

COMMANDS: dict[str, tuple[float, float, float]] = {
    "forward": (0.6, 0.0, 0.0),  # vx, vy [m/s], yaw rate [rad/s] (0 with heading hold)
    "lateral": (0.0, 0.4, 0.0),
    "turning": (0.5, 0.0, 0.5),
}
HEADING_HOLD = {"forward": True, "lateral": True, "turning": False}


@dataclass(frozen=True)
class Episode:
    """One evaluation episode. `heights` overrides the generated map (user terrain)."""

    terrain: int
    level: int
    seed: int
    command: str
    start: tuple[float, float] = (0.0, 0.0)
    heights: np.ndarray | None = field(default=None, compare=False, repr=False)
    terrain_name: str = ""

    @property
    def name(self) -> str:
        return self.terrain_name or TERRAIN_NAMES[self.terrain]


def suite(
    full: bool = False,
    levels: Sequence[int] = (0, 3, 5, 7, 9),
    seeds: int | None = None,
    commands: Sequence[str] | None = None,
    terrains: Sequence[str] = TERRAIN_NAMES,
) -> list[Episode]:
    """The fixed evaluation suite: terrain types x levels x seeds x commands."""
    seeds = seeds if seeds is not None else (5 if full else 2)
    commands = commands if commands is not None else (tuple(COMMANDS) if full else ("forward",))
    return [
        Episode(terrain=TERRAIN_NAMES.index(t), level=lv, seed=s, command=c)
        for t in terrains
        for lv in levels
        for c in commands
        for s in range(seeds)
    ]


def episode_map(cfg: EnvConfig, ep: Episode) -> np.ndarray:
    """The episode's height map: the same JAX generator as training, jitted once per terrain config."""
    import jax
    import jax.numpy as jnp

    if ep.heights is not None:
        return ep.heights
    key = jax.random.fold_in(jax.random.PRNGKey(10_000 + ep.seed), ep.terrain * 100 + ep.level)
    generate = jax.jit(terrain_lib.generate, static_argnums=0)
    return np.asarray(generate(cfg.terrain, key, jnp.int32(ep.terrain), jnp.int32(ep.level)))


def episode_dr(cfg: EnvConfig, ep: Episode, nominal: bool) -> randomize.DRParams:
    import jax

    if nominal:
        return randomize.to_numpy(randomize.nominal())
    sample = jax.jit(randomize.sample, static_argnums=0)
    return randomize.to_numpy(sample(cfg.randomization, jax.random.PRNGKey(20_000 + ep.seed)))


def nominal_config(cfg: EnvConfig) -> EnvConfig:
    """No observation noise and no pushes (the nominal parameters come from `_episode_dr`)."""
    return dataclasses.replace(
        cfg,
        noise=dataclasses.replace(cfg.noise, level=0.0),
        randomization=dataclasses.replace(cfg.randomization, push_force=0.0),
    )


def start_qpos(cfg: EnvConfig, episodes: Sequence[Episode], heights: np.ndarray, home: np.ndarray) -> np.ndarray:
    """Every episode's initial qpos [E, nq]: the home pose facing +x at its start, on the ground there."""
    qpos = np.tile(home, (len(episodes), 1))
    qpos[:, 0:2] = [ep.start for ep in episodes]
    qpos[:, 2] += terrain_lib.height_at(np, heights, qpos[:, 0], qpos[:, 1], cfg.terrain.half_extent, cfg.terrain.cell)
    return qpos
