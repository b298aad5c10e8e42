"""`train.py eval`: every named policy over the same episodes of the suite, the reports, the sim-to-sim gap."""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass
from typing import Any

from envs.config import EnvConfig
from envs.terrain import TERRAIN_NAMES, TerrainName
from envs.twin import latency_steps
from evaluation import report, terrain_file
from evaluation.episodes import CommandName, Episode, Split, selection, suite
from evaluation.policy import PolicyFactory
from evaluation.runner import run_policies, worker_count, worker_pool
from evaluation.stats import aggregate, overall


@dataclass(frozen=True)
class EvalRun:
    """`train.py eval`: roll policies out in C MuJoCo over the terrain suite (or a user's height map)."""

    policy: tuple[str, ...] = ()
    """Checkpoint directories (teacher, student or BC; the kind is read from the checkpoint), or `zero` for
    the standing baseline. Several are compared on the same episodes."""
    split: Split = "dev"
    """Which seeds: `dev` for tuning, ablations and picking a run; `test` only for the numbers you report."""
    full: bool = False
    """The full suite: 5 seeds x every command class (forward, lateral, turning, stand, backward, fast, change);
    default: 2 seeds, forward."""
    commands: tuple[CommandName, ...] = ()
    """Command classes to run instead of the suite's (evaluation/episodes.py COMMANDS)."""
    levels: tuple[int, ...] = (0, 3, 5, 7, 9)
    """Difficulty levels of the suite."""
    seeds: int = 0
    """Seeds per (terrain, level, command); 0 = the suite's default."""
    terrains: tuple[TerrainName, ...] = TERRAIN_NAMES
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
    """Processes stepping the episodes (0: one per core, fewer for a small suite; 1: this process only)."""
    latency_ms: tuple[float, ...] = (0.0,)
    """Evaluate each policy with each of these action and observation delays [ms] (whole physics steps, at most
    one control step; e.g. 0 10 20): how close it is to the delays a real robot has."""
    also_mjx: bool = False
    """Also roll the same episodes out in MJX on CPU (the training simulator) and report the sim-to-sim gap."""
    compile_cache: str = "~/.cache/lbc-quadruped/jax"
    """Keep the compiled policy, map and randomization programs here for later runs, shared by the workers (JAX's
    persistent cache; the same programs, so the same results); '' compiles afresh in every process."""


def use_compile_cache(path: str) -> None:
    """JAX's persistent compilation cache at `path` for this process and the workers it starts (they inherit the
    environment), unless JAX_COMPILATION_CACHE_DIR already names one; '' leaves it off."""
    if not path or "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return
    import jax

    path = str(pathlib.Path(path).expanduser())
    os.environ.update(JAX_COMPILATION_CACHE_DIR=path, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def episodes_for(run: EvalRun, cfg: EnvConfig) -> tuple[EnvConfig, list[Episode]]:
    """The episodes of a run and the env config they need (a user map changes the terrain grid)."""
    seeds = run.seeds or None
    if not run.terrain_file:
        unknown = sorted(set(run.terrains) - set(TERRAIN_NAMES))  # (the CLI checks them; Python callers here)
        if unknown:
            raise ValueError(f"--terrains: unknown {unknown}; choose from {list(TERRAIN_NAMES)}")
        bad = [lv for lv in run.levels if not 0 <= lv < cfg.terrain.num_levels]
        if bad:
            raise ValueError(f"--levels: {bad} outside 0..{cfg.terrain.num_levels - 1}")
        return cfg, suite(run.full, run.levels, seeds, run.commands or None, run.terrains, run.split)
    heights = terrain_file.pad_square(terrain_file.load(run.terrain_file, run.terrain_cell, run.terrain_height))
    user_cfg = terrain_file.config_for(cfg, heights, run.terrain_cell)
    start = run.start or (0.0, 0.0)
    half = user_cfg.terrain.half_extent - user_cfg.edge_margin
    if max(abs(start[0]), abs(start[1])) >= half:
        raise ValueError(f"--start {start} is outside the walkable map (|x|, |y| < {half:.2f} m)")
    name = f"file:{pathlib.Path(run.terrain_file).name}"
    n_seeds, commands = selection(run.full, seeds, run.commands or None)
    eps = [
        Episode(-1, 0, s, c, split=run.split, start=start, heights=heights, terrain_name=name)
        for c in commands
        for s in range(n_seeds)
    ]
    return user_cfg, eps


def label(name: str, latency_ms: float, latencies: tuple[float, ...]) -> str:
    """A policy's name in the reports: with its latency when the run has several."""
    return f"{name} @{latency_ms:g}ms" if len(latencies) > 1 else name


def planned_workers(run: EvalRun) -> int:
    """The worker count of `run` from its flags alone (worker_count of its policies and episodes), so that its pool
    can start before any checkpoint is read."""
    seeds, commands = run.seeds or None, run.commands or None
    if run.terrain_file:  # (episodes_for's episodes on a user's map: each command class x seed)
        n_seeds, classes = selection(run.full, seeds, commands)
        episodes = n_seeds * len(classes)
    else:
        episodes = len(suite(run.full, run.levels, seeds, commands, run.terrains, run.split))
    return worker_count(run.workers, len(set(run.policy)) * len(run.latency_ms), episodes)


def evaluate(
    run: EvalRun,
    cfg: EnvConfig,
    factories: dict[str, PolicyFactory],
    table: bool = True,
    *,
    pool: Any = None,
    workers: int = 0,
) -> tuple[list[dict[str, Any]], dict[str, str], list[dict[str, Any]]]:
    """Evaluate every named policy on the same episodes and write the reports; print the table of rows unless
    `table` is False. Returns the rows (policy x terrain x level), the report paths and one total per policy
    (for report.print_summary). With `workers` the episodes run on `pool`, a worker_pool of that many processes
    the caller started (None for one: this process); else on a pool of this run's own."""
    use_compile_cache(run.compile_cache)
    cfg, episodes = episodes_for(run, cfg)
    for ms in run.latency_ms:  # before any episode runs (a bad value is a one-line error)
        latency_steps(cfg, ms / 1e3)
    if run.also_mjx and run.latency_ms != (0.0,):
        raise ValueError("--also-mjx compares the simulators without latency: leave --latency-ms at 0")
    policies = {
        label(name, ms, run.latency_ms): (factory, ms / 1e3)
        for name, factory in factories.items()
        for ms in run.latency_ms
    }
    if workers:
        results = run_policies(cfg, policies, episodes, run.nominal, pool, workers=workers)
    else:
        workers = worker_count(run.workers, len(policies), len(episodes))
        with worker_pool(workers) as own:
            results = run_policies(cfg, policies, episodes, run.nominal, own, workers=workers)
    rows = [row for name, rs in results.items() for row in aggregate(name, rs)]
    if table:
        report.print_table(rows)
    gap: list[dict[str, Any]] = []
    if run.also_mjx:
        from evaluation import sim2sim  # (imports the MJX env: only when asked)

        mjx_suite = sim2sim.MjxSuite(cfg, episodes, run.nominal)
        mjx_results = {name: mjx_suite.run(factory()) for name, factory in factories.items()}
        mjx_rows = [row for name, rs in mjx_results.items() for row in aggregate(name, rs)]
        gap = sim2sim.gap_rows(rows, mjx_rows)
        sim2sim.print_gap(gap)
        results.update({f"{name} [mjx]": rs for name, rs in mjx_results.items()})
        rows = rows + [{**row, "policy": f"{row['policy']} [mjx]"} for row in mjx_rows]
    totals = [overall(name, rs) for name, rs in results.items()]
    paths = report.write_report(rows, results, run.out_dir, gap, totals)
    if run.video:
        factory = next(iter(factories.values()))
        from evaluation import video

        paths["video"] = video.render_video(cfg, factory, episodes[0], run.video, nominal=run.nominal) or ""
    return rows, paths, totals
