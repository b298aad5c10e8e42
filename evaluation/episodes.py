"""The suite's episodes: which terrain, level, command and seed, and what each one draws from them.

An episode: the robot starts at the map's centre facing +x and follows its command class (one or more segments,
each a velocity command with or without a held heading, as in training) for `episode_s` or until it falls or
reaches the map's edge zone. Noise, randomization and pushes are drawn as in training unless `nominal`.

Every random draw of an episode (its map, robot, pushes, observation noise) comes from its full identity
(split, terrain, level, command, seed) through `identity_seed`, never from the seed alone: no two episodes of a
suite share a robot or a push sequence, and an episode is the same whatever suite, batch or worker runs it. The
`dev` split is for tuning, ablations and picking iterates; the `test` split only for the numbers reported.
"""

from __future__ import annotations

import dataclasses
import functools
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from envs import randomize
from envs import terrain as terrain_lib
from envs.commands import SUITE_COMMANDS
from envs.config import EnvConfig
from envs.terrain import TERRAIN_NAMES

Split = Literal["dev", "test"]
SPLITS: tuple[str, ...] = ("dev", "test")
STREAMS = ("map", "robot", "pushes", "noise", "mjx")  # the independent random streams of an episode


@dataclass(frozen=True)
class Segment:
    """A stretch of an episode with one command."""

    start: float  # when it begins, as a fraction of the episode (the first segment's is 0)
    command: tuple[float, float, float]  # vx, vy [m/s], yaw rate [rad/s] (steered instead while holding a heading)
    hold_heading: bool  # steer the yaw rate to keep the start's heading (world yaw 0), as training's heading mode


# `change` turns to a sidestep 3 s into its 20 s: a robot walking the forward command is then mid-map (1.8 m of the
# 3.4 m to the edge zone) and sidesteps the rest of its run. (At half time every walking robot had already reached
# the edge zone, which ends an episode, so the class was a second `forward`.)
CHANGE_AT = 0.15
COMMANDS: dict[str, tuple[Segment, ...]] = {
    **{name: (Segment(0.0, value, hold),) for name, (value, hold) in SUITE_COMMANDS.items()},
    # forward, then sideways
    "change": (Segment(0.0, *SUITE_COMMANDS["forward"]), Segment(CHANGE_AT, *SUITE_COMMANDS["lateral"])),
}
CommandName = Literal["forward", "lateral", "turning", "stand", "backward", "fast", "change"]
DEFAULT_COMMANDS = ("forward",)
FULL_COMMANDS = tuple(COMMANDS)
HEADING = 0.0  # [rad] the held heading: the start's


@dataclass(frozen=True)
class Episode:
    """One evaluation episode. `heights` overrides the generated map (user terrain)."""

    terrain: int
    level: int
    seed: int
    command: str
    split: str = "dev"
    start: tuple[float, float] = (0.0, 0.0)
    heights: np.ndarray | None = field(default=None, compare=False, repr=False)
    terrain_name: str = ""

    @property
    def name(self) -> str:
        return self.terrain_name or TERRAIN_NAMES[self.terrain]

    @property
    def segments(self) -> tuple[Segment, ...]:
        return COMMANDS[self.command]


def identity_seed(ep: Episode, stream: str) -> int:
    """A 32-bit seed for one random stream of an episode, from its whole identity (stable across runs and
    machines: strings enter as CRC-32, numbers as themselves, mixed by numpy's SeedSequence)."""
    ident = [SPLITS.index(ep.split), zlib.crc32(ep.name.encode()), ep.level, zlib.crc32(ep.command.encode()), ep.seed]
    return int(np.random.SeedSequence([*ident, STREAMS.index(stream)]).generate_state(1)[0])


def selection(full: bool, seeds: int | None, commands: Sequence[str] | None) -> tuple[int, Sequence[str]]:
    """Seeds and command classes of a suite: those given, else the full or the default suite's."""
    seeds = seeds if seeds is not None else (5 if full else 2)
    return seeds, commands if commands is not None else (FULL_COMMANDS if full else DEFAULT_COMMANDS)


def suite(
    full: bool = False,
    levels: Sequence[int] = (0, 3, 5, 7, 9),
    seeds: int | None = None,
    commands: Sequence[str] | None = None,
    terrains: Sequence[str] = TERRAIN_NAMES,
    split: str = "dev",
) -> list[Episode]:
    """The fixed evaluation suite: terrain types x levels x command classes x seeds, of one split."""
    seeds, commands = selection(full, seeds, commands)
    return [
        Episode(terrain=TERRAIN_NAMES.index(t), level=lv, seed=s, command=c, split=split)
        for t in terrains
        for lv in levels
        for c in commands
        for s in range(seeds)
    ]


@functools.cache
def _jitted(name: str):  # noqa: ANN202  (one compiled generator and sampler per process, not one per episode)
    import jax

    fn = {"generate": terrain_lib.generate, "sample": randomize.sample}[name]
    return jax.jit(fn, static_argnums=0)


def episode_map(cfg: EnvConfig, ep: Episode) -> np.ndarray:
    """The episode's height map: the same JAX generator as training (generated once per process: every policy
    of a run walks the same maps)."""
    if ep.heights is not None:
        return ep.heights
    return _generated_map(cfg.terrain, identity_seed(ep, "map"), ep.terrain, ep.level)


@functools.lru_cache(maxsize=2048)  # 2048 maps of 161 x 161 float32: 200 MB at most
def _generated_map(terrain: terrain_lib.TerrainConfig, seed: int, kind: int, level: int) -> np.ndarray:
    import jax
    import jax.numpy as jnp

    heights = np.asarray(_jitted("generate")(terrain, jax.random.PRNGKey(seed), jnp.int32(kind), jnp.int32(level)))
    heights.flags.writeable = False  # shared by every caller
    return heights


def episode_dr(cfg: EnvConfig, ep: Episode, nominal: bool) -> randomize.DRParams:
    """The episode's robot: friction, mass, CoM, motor strength, gains, encoder offsets (nominal: none)."""
    import jax

    if nominal:
        return randomize.to_numpy(randomize.nominal())
    return randomize.to_numpy(_jitted("sample")(cfg.randomization, jax.random.PRNGKey(identity_seed(ep, "robot"))))


def nominal_config(cfg: EnvConfig) -> EnvConfig:
    """No observation noise and no pushes (the nominal parameters come from `episode_dr`)."""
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


def segment_at(ep: Episode, step: int, episode_steps: int) -> int:
    """Index of the segment the episode is in at control step `step`."""
    starts = [round(seg.start * episode_steps) for seg in ep.segments]
    return max(k for k, s in enumerate(starts) if s <= step)


def command_at(ep: Episode, k: int) -> tuple[np.ndarray, float]:
    """Segment k's command [3] and held heading (NaN: none) as the twin takes them."""
    seg = ep.segments[k]
    return np.asarray(seg.command, np.float32), HEADING if seg.hold_heading else float("nan")
