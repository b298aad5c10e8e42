"""CPU evaluation: policies rolled out in C MuJoCo (the twin) over a suite of terrains, commands and seeds.

Every learning claim of the project is measured here. An episode: the robot starts at the map's centre facing +x
and follows a fixed command (with a heading hold for straight commands, as in training) for `episode_s` or until
it falls or reaches the map's edge zone. Noise, randomization and pushes are drawn as in training (numpy RNG
seeded per episode) unless `nominal`.

Per episode: fell; progress = the integral of the base's planar velocity along the commanded direction [m];
commanded distance = |v_cmd| x the episode's duration; success = no fall and progress >= 80% of the commanded
distance; RMS planar-velocity and yaw-rate tracking errors; mean |torque|; mechanical cost of transport
sum(|tau . qdot|) dt / (m g progress).

Policies are given as picklable zero-argument factories (`PolicyFactory`) so worker processes can build their
own copy; a policy maps a batch of observations to actions and is told which episodes just started (stateful
students reset their history there).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from envs import randomize, robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig
from envs.observations import base_quantities
from envs.terrain import TERRAIN_NAMES

COMMANDS: dict[str, tuple[float, float, float]] = {
    "forward": (0.6, 0.0, 0.0),  # vx, vy [m/s], yaw rate [rad/s] (0 with heading hold)
    "lateral": (0.0, 0.4, 0.0),
    "turning": (0.5, 0.0, 0.5),
}
HEADING_HOLD = {"forward": True, "lateral": True, "turning": False}
SUCCESS_FRACTION = 0.8
GRAVITY = 9.81


class Policy(Protocol):
    """obs: {"proprio": [E, p], "privileged": [E, q]}; first: [E] bool (episode just started) -> actions [E, 12]."""

    def __call__(self, obs: dict[str, np.ndarray], first: np.ndarray) -> np.ndarray: ...


PolicyFactory = Callable[[], Policy]


class ZeroPolicy:
    """Holds the standing pose (action 0): a scripted baseline with known outcomes."""

    def __call__(self, obs: dict[str, np.ndarray], first: np.ndarray) -> np.ndarray:
        return np.zeros((obs["proprio"].shape[0], robot.NUM_JOINTS), np.float32)


def zero_policy() -> Policy:
    return ZeroPolicy()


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


@dataclass
class EpisodeResult:
    """Outcome of one episode (see the module docstring for definitions)."""

    terrain: str
    level: int
    seed: int
    command: str
    fell: bool
    progress: float
    commanded: float
    success: bool
    duration_s: float
    lin_vel_error: float
    yaw_rate_error: float
    mean_abs_torque: float
    cost_of_transport: float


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


def _episode_map(cfg: EnvConfig, ep: Episode) -> np.ndarray:
    """The episode's height map: the same JAX generator as training, jitted once per terrain config."""
    import jax
    import jax.numpy as jnp

    if ep.heights is not None:
        return ep.heights
    key = jax.random.fold_in(jax.random.PRNGKey(10_000 + ep.seed), ep.terrain * 100 + ep.level)
    generate = jax.jit(terrain_lib.generate, static_argnums=0)
    return np.asarray(generate(cfg.terrain, key, jnp.int32(ep.terrain), jnp.int32(ep.level)))


def _episode_dr(cfg: EnvConfig, ep: Episode, nominal: bool) -> randomize.DRParams:
    import jax

    if nominal:
        return randomize.to_numpy(randomize.nominal())
    sample = jax.jit(randomize.sample, static_argnums=0)
    return randomize.to_numpy(sample(cfg.randomization, jax.random.PRNGKey(20_000 + ep.seed)))


class _Runner:
    """Episodes in lockstep in one process: one batched twin, one batched policy call per control step."""

    def __init__(self, cfg: EnvConfig, policy: Policy, nominal: bool) -> None:
        self.cfg = nominal_config(cfg) if nominal else cfg
        self.policy = policy
        self.nominal = nominal

    def run(self, episodes: Sequence[Episode]) -> list[EpisodeResult]:
        from envs.twin import MujocoTwin

        cfg, n = self.cfg, len(episodes)
        twin = MujocoTwin(cfg, n)
        heights = np.stack([_episode_map(cfg, ep) for ep in episodes])
        hold = np.array([HEADING_HOLD[ep.command] for ep in episodes])
        tally = Tally(cfg, episodes, twin.mass)
        obs = twin.reset(
            heights,
            [_episode_dr(cfg, ep, self.nominal) for ep in episodes],
            start_qpos(cfg, episodes, heights, twin.home_qpos),
            tally.cmd,
            seeds=[ep.seed for ep in episodes],
            heading=np.where(hold, 0.0, np.nan),
        )
        first = np.ones(n, bool)
        pushes = _Pushes(cfg, [30_000 + ep.seed for ep in episodes], enabled=not self.nominal)
        for t in range(cfg.episode_steps):
            actions = np.asarray(self.policy(obs, first), np.float32)
            first[:] = False
            pushes.apply(twin, t)
            obs, info = twin.step(actions, tally.alive)
            tally.add(twin.qpos, twin.qvel, info.torques, twin.command[:, 2], info.fell, info.fell | info.edge)
            if not tally.alive.any():
                break
        return tally.results()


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


class Tally:
    """Per-episode sums over the control steps each episode is alive; the same for C MuJoCo and MJX rollouts."""

    def __init__(self, cfg: EnvConfig, episodes: Sequence[Episode], mass: float) -> None:
        n = len(episodes)
        self.cfg, self.episodes, self.mass = cfg, list(episodes), mass
        self.cmd = np.array([COMMANDS[ep.command] for ep in episodes], np.float32)
        self.direction = self.cmd[:, :2] / np.maximum(np.linalg.norm(self.cmd[:, :2], axis=1, keepdims=True), 1e-9)
        self.alive, self.fell = np.ones(n, bool), np.zeros(n, bool)
        self.acc = {k: np.zeros(n) for k in ("progress", "lin_err2", "yaw_err2", "torque", "work", "steps")}

    def add(
        self,
        qpos: np.ndarray,
        qvel: np.ndarray,
        torques: np.ndarray,
        yaw_rate_cmd: np.ndarray,
        fell: np.ndarray,
        ended: np.ndarray,
    ) -> None:
        """One control step's state [E, ...]; episodes that fell or `ended` stop counting after this step."""
        base = base_quantities(np, qpos, qvel)
        a, acc, dt = self.alive.astype(np.float64), self.acc, self.cfg.ctrl_dt
        acc["progress"] += a * np.sum(base["lin_vel"][:, :2] * self.direction, axis=1) * dt
        acc["lin_err2"] += a * np.sum(np.square(base["lin_vel"][:, :2] - self.cmd[:, :2]), axis=1)
        acc["yaw_err2"] += a * np.square(base["ang_vel"][:, 2] - yaw_rate_cmd)
        acc["torque"] += a * np.mean(np.abs(torques), axis=1)
        acc["work"] += a * np.sum(np.abs(torques * qvel[:, 6:]), axis=1) * dt
        acc["steps"] += a
        self.fell |= self.alive & fell
        self.alive &= ~(fell | ended)

    def results(self) -> list[EpisodeResult]:
        return [self._result(i, ep) for i, ep in enumerate(self.episodes)]

    def _result(self, i: int, ep: Episode) -> EpisodeResult:
        acc = {k: float(v[i]) for k, v in self.acc.items()}
        steps = max(acc["steps"], 1.0)
        duration = acc["steps"] * self.cfg.ctrl_dt
        commanded = float(np.linalg.norm(COMMANDS[ep.command][:2])) * duration
        progress, fell = acc["progress"], bool(self.fell[i])
        return EpisodeResult(
            terrain=ep.name,
            level=ep.level,
            seed=ep.seed,
            command=ep.command,
            fell=fell,
            progress=progress,
            commanded=commanded,
            success=bool(not fell and progress >= SUCCESS_FRACTION * commanded),
            duration_s=duration,
            lin_vel_error=float(np.sqrt(acc["lin_err2"] / steps)),
            yaw_rate_error=float(np.sqrt(acc["yaw_err2"] / steps)),
            mean_abs_torque=acc["torque"] / steps,
            cost_of_transport=acc["work"] / (self.mass * GRAVITY * progress) if progress > 0.05 else float("nan"),
        )


class _Pushes:
    """Training's push schedule (envs/go1_env.py _push) per episode, drawn from each episode's numpy RNG."""

    def __init__(self, cfg: EnvConfig, seeds: Sequence[int], enabled: bool) -> None:
        self.r = cfg.randomization
        self.dt = cfg.ctrl_dt
        self.enabled = enabled and self.r.push_force > 0
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.next = np.array([self._interval(g) for g in self.rngs])
        self.end = np.zeros(len(seeds), int)

    def _interval(self, rng: np.random.Generator) -> int:
        lo, hi = self.r.push_interval_s
        return int(rng.uniform(lo, hi) / self.dt)

    def apply(self, twin: Any, t: int) -> None:
        if not self.enabled:
            return
        for i, rng in enumerate(self.rngs):
            if t >= self.next[i]:
                angle, magnitude = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, self.r.push_force)
                twin.set_push(i, np.array([math.cos(angle), math.sin(angle), 0.0]) * magnitude)
                self.end[i] = t + math.ceil(self.r.push_duration_s / self.dt)
                self.next[i] = t + self._interval(rng)
            elif t >= self.end[i]:
                twin.set_push(i, np.zeros(3))


def _worker(args: tuple[EnvConfig, PolicyFactory, bool, list[Episode]]) -> list[EpisodeResult]:
    cfg, factory, nominal, episodes = args
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    return _Runner(cfg, factory(), nominal).run(episodes)


def run_episodes(
    cfg: EnvConfig,
    factory: PolicyFactory,
    episodes: Sequence[Episode],
    nominal: bool = False,
    workers: int | None = None,
    batch: int = 16,
) -> list[EpisodeResult]:
    """Roll out every episode; `workers` processes (default: the machine's cores), `batch` episodes in lockstep."""
    workers = workers or os.cpu_count() or 1
    chunks = [list(episodes[i : i + batch]) for i in range(0, len(episodes), batch)]
    jobs = [(cfg, factory, nominal, c) for c in chunks]
    if workers == 1 or len(chunks) == 1:
        return [r for job in jobs for r in _worker(job)]
    # spawn, not fork: a forked JAX runtime can deadlock.
    with mp.get_context("spawn").Pool(min(workers, len(chunks))) as pool:
        return [r for part in pool.map(_worker, jobs) for r in part]


# ---------------------------------------------------------------------------------------------------------
# Statistics and reports


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (well-behaved at 0 and n, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_interval(values: Sequence[float], z: float = 1.96) -> tuple[float, float, float]:
    """Mean and its normal-approximation 95% interval (NaNs ignored)."""
    v = np.asarray([x for x in values if math.isfinite(x)], np.float64)
    if v.size == 0:
        return (float("nan"),) * 3
    m = float(v.mean())
    half = z * float(v.std(ddof=1)) / math.sqrt(v.size) if v.size > 1 else float("nan")
    return m, m - half, m + half


def aggregate(policy: str, results: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    """One row per (terrain, level): success rate with its interval, mean progress with its interval, etc."""
    groups: dict[tuple[str, int], list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault((r.terrain, r.level), []).append(r)
    rows = []
    for (terrain, level), rs in sorted(groups.items(), key=lambda kv: (_terrain_order(kv[0][0]), kv[0][1])):
        wins = sum(r.success for r in rs)
        lo, hi = wilson_interval(wins, len(rs))
        prog, prog_lo, prog_hi = mean_interval([r.progress for r in rs])
        rows.append(
            {
                "policy": policy,
                "terrain": terrain,
                "level": level,
                "episodes": len(rs),
                "success_rate": wins / len(rs),
                "success_lo": lo,
                "success_hi": hi,
                "progress_m": prog,
                "progress_lo": prog_lo,
                "progress_hi": prog_hi,
                "falls": sum(r.fell for r in rs),
                "lin_vel_error": float(np.mean([r.lin_vel_error for r in rs])),
                "yaw_rate_error": float(np.mean([r.yaw_rate_error for r in rs])),
                "mean_abs_torque": float(np.mean([r.mean_abs_torque for r in rs])),
                "cost_of_transport": mean_interval([r.cost_of_transport for r in rs])[0],
            }
        )
    return rows


def _terrain_order(name: str) -> int:
    return TERRAIN_NAMES.index(name) if name in TERRAIN_NAMES else len(TERRAIN_NAMES)


def write_report(
    rows: list[dict[str, Any]],
    results: dict[str, list[EpisodeResult]],
    out_dir: str,
    gap: list[dict[str, Any]] | None = None,
) -> dict[str, str]:
    """suite.json (rows + every episode [+ the sim-to-sim gap]), suite.csv (rows), success.png and, with a
    gap, sim2sim.csv; returns their paths."""
    import json
    import pathlib

    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": str(out / "suite.json"), "csv": str(out / "suite.csv"), "png": str(out / "success.png")}
    episodes = {p: [dataclasses.asdict(r) for r in rs] for p, rs in results.items()}
    report: dict[str, Any] = {"rows": rows, "episodes": episodes}
    if gap:
        report["sim2sim"] = gap
        paths["sim2sim"] = str(out / "sim2sim.csv")
        _write_csv(paths["sim2sim"], gap)
    with open(paths["json"], "w") as f:
        json.dump(report, f, indent=1, default=float)
    _write_csv(paths["csv"], rows)
    plot_success(rows, paths["png"])
    return paths


def _write_csv(path: str, rows: list[dict[str, Any]]) -> None:
    import csv

    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot_success(rows: list[dict[str, Any]], path: str) -> None:
    """Success rate vs difficulty, one panel per terrain type, one line per policy (with 95% intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    terrains = sorted({r["terrain"] for r in rows}, key=_terrain_order)
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    cols = min(4, len(terrains))
    nrows = math.ceil(len(terrains) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), squeeze=False, sharey=True)
    for ax, terrain in zip(axes.flat, terrains):
        for policy in policies:
            sel = sorted(
                (r for r in rows if r["terrain"] == terrain and r["policy"] == policy), key=lambda r: r["level"]
            )
            x = [r["level"] for r in sel]
            y = [r["success_rate"] for r in sel]
            err = [
                [r["success_rate"] - r["success_lo"] for r in sel],
                [r["success_hi"] - r["success_rate"] for r in sel],
            ]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=policy)
        ax.set_title(terrain)
        ax.set_xlabel("level")
        ax.set_ylim(-0.05, 1.05)
    for ax in axes.flat[len(terrains) :]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success rate")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def print_table(rows: list[dict[str, Any]]) -> None:
    """The rows as a rich table in the terminal."""
    from rich.console import Console
    from rich.table import Table

    table = Table(
        "policy",
        "terrain",
        "level",
        "n",
        "success [95% CI]",
        "progress [m]",
        "falls",
        "v err [m/s]",
        "CoT",
        title="CPU evaluation (C MuJoCo)",
    )
    for r in rows:
        table.add_row(
            r["policy"],
            r["terrain"],
            str(r["level"]),
            str(r["episodes"]),
            f"{r['success_rate']:.2f} [{r['success_lo']:.2f}, {r['success_hi']:.2f}]",
            f"{r['progress_m']:.2f}",
            str(r["falls"]),
            f"{r['lin_vel_error']:.2f}",
            f"{r['cost_of_transport']:.2f}" if math.isfinite(r["cost_of_transport"]) else "-",
        )
    Console(width=max(Console().width, 130)).print(table)


# ---------------------------------------------------------------------------------------------------------
# The `train.py eval` run


@dataclass(frozen=True)
class EvalRun:
    """`train.py eval`: roll policies out in C MuJoCo over the terrain suite (or a user's height map)."""

    policy: tuple[str, ...] = ()
    """Checkpoint directories (teacher, student or BC; the kind is read from the checkpoint), or `zero` for
    the standing baseline. Several are compared on the same episodes."""
    full: bool = False
    """The full suite: 5 seeds x forward, lateral and turning commands (default: 2 seeds, forward)."""
    levels: tuple[int, ...] = (0, 3, 5, 7, 9)
    """Difficulty levels of the suite."""
    seeds: int = 0
    """Seeds per (terrain, level, command); 0 = the suite's default."""
    terrains: tuple[str, ...] = TERRAIN_NAMES
    """Terrain types of the suite."""
    nominal: bool = False
    """No noise, no randomization, no pushes (default: as in training)."""
    terrain_file: str = ""
    """Evaluate on this height map instead (.npy of heights in metres, or a grey .png)."""
    terrain_height: float = 1.0
    """Height of a .png's full-scale grey level [m]."""
    terrain_cell: float = 0.1
    """Metres per cell of --terrain-file."""
    start: tuple[float, float] | None = None
    """Start position (x, y) [m] on --terrain-file (default: the map's centre)."""
    video: str = ""
    """Render the first episode of the first policy to this .mp4 (needs an OpenGL backend)."""
    out_dir: str = "runs/eval"
    """Where suite.json, suite.csv and success.png go."""
    workers: int = 0
    """Processes (0 = one per core)."""
    also_mjx: bool = False
    """Also roll the same episodes out in MJX on CPU (the training simulator) and report the sim-to-sim gap."""


def episodes_for(run: EvalRun, cfg: EnvConfig) -> tuple[EnvConfig, list[Episode]]:
    """The episodes of a run and the env config they need (a user map changes the terrain grid)."""
    from envs import terrain_file

    seeds = run.seeds or None
    if not run.terrain_file:
        unknown = sorted(set(run.terrains) - set(TERRAIN_NAMES))
        if unknown:
            raise ValueError(f"--terrains: unknown {unknown}; choose from {list(TERRAIN_NAMES)}")
        bad = [lv for lv in run.levels if not 0 <= lv < cfg.terrain.num_levels]
        if bad:
            raise ValueError(f"--levels: {bad} outside 0..{cfg.terrain.num_levels - 1}")
        return cfg, suite(run.full, run.levels, seeds, None, run.terrains)
    heights = terrain_file.pad_square(terrain_file.load(run.terrain_file, run.terrain_cell, run.terrain_height))
    user_cfg = terrain_file.config_for(cfg, heights, run.terrain_cell)
    start = run.start or (0.0, 0.0)
    half = user_cfg.terrain.half_extent - user_cfg.edge_margin
    if max(abs(start[0]), abs(start[1])) >= half:
        raise ValueError(f"--start {start} is outside the walkable map (|x|, |y| < {half:.2f} m)")
    name = f"file:{pathlib_name(run.terrain_file)}"
    commands = tuple(COMMANDS) if run.full else ("forward",)
    eps = [
        Episode(terrain=-1, level=0, seed=s, command=c, start=start, heights=heights, terrain_name=name)
        for c in commands
        for s in range(seeds or (5 if run.full else 2))
    ]
    return user_cfg, eps


def pathlib_name(path: str) -> str:
    import pathlib

    return pathlib.Path(path).name


def evaluate(
    run: EvalRun, cfg: EnvConfig, factories: dict[str, PolicyFactory]
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """Evaluate every named policy on the same episodes; print the table, write the reports."""
    cfg, episodes = episodes_for(run, cfg)
    results = {
        name: run_episodes(cfg, factory, episodes, nominal=run.nominal, workers=run.workers or None)
        for name, factory in factories.items()
    }
    rows = [row for name, rs in results.items() for row in aggregate(name, rs)]
    print_table(rows)
    gap: list[dict[str, Any]] = []
    if run.also_mjx:
        from envs import sim2sim

        mjx_suite = sim2sim.MjxSuite(cfg, episodes, run.nominal)
        mjx_results = {name: mjx_suite.run(factory()) for name, factory in factories.items()}
        mjx_rows = [row for name, rs in mjx_results.items() for row in aggregate(name, rs)]
        gap = sim2sim.gap_rows(rows, mjx_rows)
        sim2sim.print_gap(gap)
        results.update({f"{name} [mjx]": rs for name, rs in mjx_results.items()})
        rows = rows + [{**row, "policy": f"{row['policy']} [mjx]"} for row in mjx_rows]
    paths = write_report(rows, results, run.out_dir, gap)
    if run.video:
        name, factory = next(iter(factories.items()))
        paths["video"] = render_video(cfg, factory, episodes[0], run.video, nominal=run.nominal) or ""
    return rows, paths


def render_video(cfg: EnvConfig, factory: PolicyFactory, ep: Episode, path: str, nominal: bool) -> str | None:
    """Render one episode with mujoco.Renderer (EGL/OSMesa); None, with a one-line message, if no GL exists."""
    import mujoco

    from envs.twin import MujocoTwin

    twin = MujocoTwin(cfg, 1)
    heights = _episode_map(cfg, ep)[None]
    qpos = twin.home_qpos[None].copy()
    qpos[0, 0:2] = ep.start
    qpos[0, 2] += terrain_lib.height_at(
        np, heights[0], ep.start[0], ep.start[1], cfg.terrain.half_extent, cfg.terrain.cell
    )
    hold = np.array([0.0 if HEADING_HOLD[ep.command] else np.nan])
    obs = twin.reset(heights, [_episode_dr(cfg, ep, nominal)], qpos, np.array([COMMANDS[ep.command]]), heading=hold)
    try:  # created after reset: the renderer uploads the height field it finds in the model
        renderer = mujoco.Renderer(twin.models[0], height=360, width=640)
    except Exception as e:  # no OpenGL context: GLFW, EGL and OSMesa fail in different ways
        print(f"no video: MuJoCo could not create an OpenGL context ({type(e).__name__}); try MUJOCO_GL=egl or osmesa")
        return None
    import mediapy

    policy = factory()
    frames, first = [], np.ones(1, bool)
    for t in range(cfg.episode_steps):
        obs, info = twin.step(np.asarray(policy(obs, first)))
        first[:] = False
        if t % 2 == 0:
            renderer.update_scene(twin.datas[0], camera="track")
            frames.append(renderer.render())
        if info.fell[0] or info.edge[0]:
            break
    mediapy.write_video(path, frames, fps=int(round(1 / (2 * cfg.ctrl_dt))))
    return path
