"""Env configuration: frozen dataclasses with a docstring (and unit) on every field.

Variants are functions returning instances (`rough()`, `flat()`, `smoke()`), never subclasses.
`validate(cfg)` checks every user-settable value once, before anything is compiled, and names the fix.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from common.errors import check, check_range
from envs.rewards import REWARD_TERMS, RewardConfig
from envs.robot import PhysicsConfig
from envs.terrain import TERRAIN_NAMES, TerrainConfig


@dataclass(frozen=True)
class CommandConfig:
    """Velocity commands, sampled per episode and resampled during it (legged_gym's ranges, Go1-sized)."""

    lin_vel_x: tuple[float, float] = (-0.5, 1.0)
    """Forward velocity command range [m/s], base frame."""
    lin_vel_y: tuple[float, float] = (-0.5, 0.5)
    """Lateral velocity command range [m/s], base frame."""
    yaw_rate: tuple[float, float] = (-1.0, 1.0)
    """Yaw-rate command range [rad/s] (also the clip of heading-mode yaw rates)."""
    heading_prob: float = 0.8
    """Probability that a command (each draw) uses a heading target (yaw rate = 0.5 * heading error, clipped) instead of
    a constant yaw rate; headings keep paths straight, so the robot crosses its terrain (legged_gym default)."""
    lateral_prob: float = 0.0
    """Probability that a sampled command is a pure sidestep (vx = 0; vy, yaw rate and heading as drawn): more
    lateral walking than the uniform ranges give (where |vy| > |vx| a third of the time); 0: none."""
    zero_below: float = 0.1
    """Planar commands with a norm below this are set to zero (stand still) [m/s]."""
    resample_s: float = 10.0
    """Commands are resampled every this many seconds [s]."""


@dataclass(frozen=True)
class NoiseConfig:
    """Uniform sensor noise U(-s, s) * level on the proprioceptive observation (legged_gym's scales)."""

    level: float = 1.0
    """Global multiplier; 0 turns noise off."""
    gravity: float = 0.05
    """Projected gravity noise [unit vector]."""
    gyro: float = 0.2
    """Base angular velocity noise [rad/s]."""
    joint_pos: float = 0.01
    """Joint position noise [rad]."""
    joint_vel: float = 1.5
    """Joint velocity noise [rad/s]."""


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-episode domain randomization; every sampled value is also in the privileged observation."""

    enabled: bool = True
    """False gives every episode the nominal robot and friction 1.0."""
    friction: tuple[float, float] = (0.4, 1.2)
    """Foot-terrain friction coefficient ~ U(lo, hi)."""
    added_mass: tuple[float, float] = (-1.0, 2.0)
    """Mass added to the trunk ~ U(lo, hi) [kg] (nominal robot 12.74 kg)."""
    com_offset: float = 0.03
    """Trunk centre-of-mass shift, each axis ~ U(-c, c) [m]."""
    motor_strength: tuple[float, float] = (0.9, 1.1)
    """Scale on the servo gains and torque limits ~ U(lo, hi)."""
    kp_scale: tuple[float, float] = (0.9, 1.1)
    """Scale on the PD stiffness ~ U(lo, hi)."""
    kd_scale: tuple[float, float] = (0.8, 1.2)
    """Scale on the PD damping ~ U(lo, hi)."""
    joint_offset: float = 0.03
    """Encoder calibration error per joint ~ U(-j, j) [rad]: measured = true + offset, and the servo tracks
    the target in measured coordinates."""
    push_interval_s: tuple[float, float] = (5.0, 10.0)
    """Time between random pushes on the trunk ~ U(lo, hi) [s]."""
    push_duration_s: float = 0.2
    """Duration of each push [s]."""
    push_force: float = 40.0
    """Horizontal push force magnitude ~ U(0, f) [N], random direction (40 N for 0.2 s changes the trunk's
    velocity by about 0.6 m/s)."""
    latency_s: tuple[float, float] = (0.0, 0.0)
    """Action and observation delay per episode, uniform over the whole physics steps in [lo, hi] [s] (at most
    one control step): an action reaches the servos this long after its control step starts, and the
    observation shows the state this long before the step ends (as the CPU twin's latency); (0, 0) is no delay.
    In the privileged observation only with observe_latency."""
    observe_latency: bool = False
    """Add the episode's delay [s] to the privileged observation (its last slice, "latency"), so a teacher can
    act for the delay it has instead of for all of latency_s at once; the student must infer it from its
    history. The CPU suite fills it with its own --latency-ms."""


CurriculumRule = Literal["distance", "command"]


@dataclass(frozen=True)
class CurriculumConfig:
    """Per-env terrain level updates at the end of each episode (legged_gym's rule)."""

    enabled: bool = True
    """False keeps every env at its initial level."""
    promote_distance: float = 3.0
    """Move up a level after walking this far from the start [m] (reaching the map's edge zone)."""
    demote_fraction: float = 0.5
    """Move down after covering less than this fraction of the commanded distance (capped at
    promote_distance)."""
    rule: CurriculumRule = "distance"
    """`distance`: legged_gym's rule above, whatever the command, so an env told to turn in place or to walk slowly
    sideways never moves up and the hard levels hold mostly forward walkers. `command`: every command class climbs
    by doing what it was told, judged as the CPU suite judges it: up when the episode ends without a fall, its
    commanded turn tracked and promote_fraction of its commanded distance (capped at promote_distance) covered
    along the command (a walking turn's path, not its distance from the start: it circles), down on a fall or
    under demote_fraction of that distance (envs/curriculum.py)."""
    promote_fraction: float = 0.8
    """The `command` rule's share of the commanded distance that moves an env up."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines the env; saved with every checkpoint."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    ctrl_dt: float = 0.02
    """Control period [s] (50 Hz); physics substeps = ctrl_dt / physics.timestep."""
    episode_s: float = 20.0
    """Time limit [s]; reaching it is a truncation (bootstrapped), not a failure."""
    action_scale: float = 0.25
    """Joint target = default pose + action_scale * action [rad per unit action]."""
    action_clip: float = 4.0
    """Actions are clipped to [-clip, clip] before scaling."""
    edge_margin: float = 0.6
    """The episode is truncated (as progress, not a fall) when the base comes this close to the map's edge [m]."""
    fall_tilt_cos: float = 0.3
    """Fall when the trunk's up axis has a world-z component below this (about 73 degrees of tilt)."""
    shank_fall_depth: float = 0.03
    """Fall when a knee or shank point is this far below the terrain [m]: only the feet and (with
    physics.knee_contacts) the knees collide physically."""
    height_scan_x: tuple[float, float, int] = (-0.8, 0.8, 17)
    """Height-scan grid along the base's heading: start, stop [m], count (legged_gym: 17 points)."""
    height_scan_y: tuple[float, float, int] = (-0.5, 0.5, 11)
    """Height-scan grid across the heading: start, stop [m], count (legged_gym: 11 points)."""
    nominal_height: float = 0.30
    """Scan values are base height above terrain minus this [m], clipped to [-1, 1]."""

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.ctrl_dt / self.physics.timestep))

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_s / self.ctrl_dt))


def rough() -> EnvConfig:
    """The default: all terrain types, curriculum, randomization, noise and pushes."""
    return EnvConfig()


def flat() -> EnvConfig:
    """Flat ground only, no curriculum (a quick sanity task)."""
    terrain = dataclasses.replace(TerrainConfig(), proportions=(1.0, 0, 0, 0, 0, 0, 0), max_init_level=0)
    return dataclasses.replace(
        EnvConfig(), terrain=terrain, curriculum=dataclasses.replace(CurriculumConfig(), enabled=False)
    )


def _shrink(cfg, **tiny):
    """`cfg` with each field named in `tiny` set to its tiny value where it still has its class default."""
    default = type(cfg)()
    return dataclasses.replace(cfg, **{k: v for k, v in tiny.items() if getattr(cfg, k) == getattr(default, k)})


def smoke(base: EnvConfig | None = None) -> EnvConfig:
    """Shrink `base` (default: the rough config) to CPU-test scale: a 3 m x 3 m map at 0.1 m cells, 2 s episodes.

    Only the sizes change, and only those still at their default, so `--smoke` keeps every other choice a user
    made on the command line (terrain mix, physics, rewards) and a size they set explicitly.
    """
    base = EnvConfig() if base is None else base
    terrain = _shrink(base.terrain, size=3.0, cell=0.1, platform=0.8)
    curriculum = _shrink(base.curriculum, promote_distance=0.8)
    return _shrink(dataclasses.replace(base, terrain=terrain, curriculum=curriculum), episode_s=2.0, edge_margin=0.4)


def check_proportions(proportions: tuple[float, ...], field_name: str) -> None:
    """Raise ConfigError unless `proportions` holds one non-negative share per terrain type, not all zero."""
    check(
        len(proportions) == len(TERRAIN_NAMES) and min(proportions) >= 0 and sum(proportions) > 0,
        field_name,
        f"need {len(TERRAIN_NAMES)} non-negative shares for {TERRAIN_NAMES}, got {proportions}",
    )


def validate(cfg: EnvConfig) -> EnvConfig:
    """Raise ConfigError naming the first invalid field; return cfg unchanged otherwise."""
    p, t = cfg.physics, cfg.terrain
    check(p.timestep > 0, "physics.timestep", f"must be > 0 (e.g. 0.004), got {p.timestep}")
    check(p.iterations >= 1, "physics.iterations", f"must be >= 1 (e.g. 4), got {p.iterations}")
    check(p.ls_iterations >= 1, "physics.ls_iterations", f"must be >= 1 (e.g. 6), got {p.ls_iterations}")
    check(p.knee_condim in (1, 3), "physics.knee_condim", f"must be 1 or 3, got {p.knee_condim}")
    check(
        p.max_contact_points >= 0,
        "physics.max_contact_points",
        f"must be >= 0 (0: no limit; e.g. 8), got {p.max_contact_points}",
    )
    check(cfg.ctrl_dt > 0, "ctrl_dt", f"must be > 0 (e.g. 0.02), got {cfg.ctrl_dt}")
    ratio = cfg.ctrl_dt / p.timestep
    check(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
        "ctrl_dt",
        f"must be a whole multiple of physics.timestep={p.timestep} (e.g. {5 * p.timestep:g}), got {cfg.ctrl_dt}",
    )
    check(cfg.episode_s >= cfg.ctrl_dt, "episode_s", f"must be >= ctrl_dt (e.g. 20.0), got {cfg.episode_s}")
    check(cfg.action_scale > 0, "action_scale", f"must be > 0 (e.g. 0.25), got {cfg.action_scale}")
    check(cfg.action_clip > 0, "action_clip", f"must be > 0 (e.g. 4.0), got {cfg.action_clip}")
    check(t.cell > 0, "terrain.cell", f"must be > 0 (e.g. 0.05), got {t.cell}")
    check(t.size >= 2.0, "terrain.size", f"must be >= 2 m so the robot fits (e.g. 8.0), got {t.size}")
    check(
        abs(t.size / t.cell - round(t.size / t.cell)) < 1e-6,
        "terrain.cell",
        f"must divide terrain.size={t.size} (e.g. 0.05), got {t.cell}",
    )
    check(0 < t.platform < t.size, "terrain.platform", f"must be in (0, size) (e.g. 1.0), got {t.platform}")
    check(t.num_levels >= 2, "terrain.num_levels", f"must be >= 2 (e.g. 10), got {t.num_levels}")
    check(t.bank_size >= 0, "terrain.bank_size", f"must be >= 0 (0 = a fresh map per reset), got {t.bank_size}")
    check(
        0 <= t.max_init_level < t.num_levels,
        "terrain.max_init_level",
        f"must be in [0, num_levels) (e.g. 4), got {t.max_init_level}",
    )
    check_proportions(t.proportions, "terrain.proportions")
    check(
        cfg.edge_margin < 0.5 * t.size - 0.5 * t.platform,
        "edge_margin",
        f"must leave room to walk: < {0.5 * t.size - 0.5 * t.platform:g} m on this map, got {cfg.edge_margin}",
    )
    c = cfg.commands
    for name in ("lin_vel_x", "lin_vel_y", "yaw_rate"):
        check_range(getattr(c, name), f"commands.{name}")
    check(0.0 <= c.heading_prob <= 1.0, "commands.heading_prob", f"must be in [0, 1], got {c.heading_prob}")
    check(0.0 <= c.lateral_prob <= 1.0, "commands.lateral_prob", f"must be in [0, 1], got {c.lateral_prob}")
    check(c.resample_s > 0, "commands.resample_s", f"must be > 0 (e.g. 10.0), got {c.resample_s}")
    r = cfg.randomization
    for name in ("friction", "added_mass", "motor_strength", "kp_scale", "kd_scale", "push_interval_s"):
        check_range(getattr(r, name), f"randomization.{name}")
    check(r.friction[0] > 0, "randomization.friction", f"must be > 0 (e.g. (0.4, 1.2)), got {r.friction}")
    check(r.push_interval_s[0] > 0, "randomization.push_interval_s", f"must be > 0, got {r.push_interval_s}")
    check_range(r.latency_s, "randomization.latency_s")
    lo, hi = (x / p.timestep for x in r.latency_s)
    check(
        min(lo, hi) >= 0 and max(abs(lo - round(lo)), abs(hi - round(hi))) < 1e-6 and hi <= round(ratio) + 1e-6,
        "randomization.latency_s",
        f"must be whole multiples of physics.timestep={p.timestep} in [0, ctrl_dt={cfg.ctrl_dt}] (e.g. (0.0, "
        f"{2 * p.timestep:g})), got {r.latency_s}",
    )
    unknown = sorted(set(cfg.rewards.scales) - set(REWARD_TERMS))
    check(
        not unknown,
        "rewards.scales",
        f"unknown term(s) {unknown}; known terms: {sorted(REWARD_TERMS)}",
    )
    check(cfg.rewards.tracking_sigma > 0, "rewards.tracking_sigma", "must be > 0 (e.g. 0.25)")
    check(cfg.noise.level >= 0, "noise.level", f"must be >= 0 (e.g. 1.0), got {cfg.noise.level}")
    check(
        cfg.curriculum.promote_distance < 0.5 * t.size,
        "curriculum.promote_distance",
        f"must be reachable on the map: < {0.5 * t.size:g} m, got {cfg.curriculum.promote_distance}",
    )
    c = cfg.curriculum
    check(c.rule in ("distance", "command"), "curriculum.rule", f"must be distance or command, got {c.rule!r}")
    check(0 < c.promote_fraction <= 1, "curriculum.promote_fraction", f"must be in (0, 1], got {c.promote_fraction}")
    return cfg
