"""Episodes in C MuJoCo (the twin): lockstep batches in one process, batches over worker processes."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from envs.config import EnvConfig
from evaluation.episodes import HEADING_HOLD, Episode, episode_dr, episode_map, nominal_config, start_qpos
from evaluation.policy import Policy, PolicyFactory
from evaluation.tally import EpisodeResult, Tally


class Runner:
    """Episodes in lockstep in one process: one batched twin, one batched policy call per control step."""

    def __init__(self, cfg: EnvConfig, policy: Policy, nominal: bool) -> None:
        self.cfg = nominal_config(cfg) if nominal else cfg
        self.policy = policy
        self.nominal = nominal

    def run(self, episodes: Sequence[Episode]) -> list[EpisodeResult]:
        from envs.twin import MujocoTwin

        cfg, n = self.cfg, len(episodes)
        twin = MujocoTwin(cfg, n)
        heights = np.stack([episode_map(cfg, ep) for ep in episodes])
        hold = np.array([HEADING_HOLD[ep.command] for ep in episodes])
        tally = Tally(cfg, episodes, twin.mass)
        obs = twin.reset(
            heights,
            [episode_dr(cfg, ep, self.nominal) for ep in episodes],
            start_qpos(cfg, episodes, heights, twin.home_qpos),
            tally.cmd,
            seeds=[ep.seed for ep in episodes],
            heading=np.where(hold, 0.0, np.nan),
        )
        first = np.ones(n, bool)
        pushes = Pushes(cfg, [30_000 + ep.seed for ep in episodes], enabled=not self.nominal)
        for t in range(cfg.episode_steps):
            actions = np.asarray(self.policy(obs, first), np.float32)
            first[:] = False
            pushes.apply(twin, t)
            obs, info = twin.step(actions, tally.alive)
            tally.add(twin.qpos, twin.qvel, info.torques, twin.command[:, 2], info.fell, info.fell | info.edge)
            if not tally.alive.any():
                break
        return tally.results()


class Pushes:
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
    return Runner(cfg, factory(), nominal).run(episodes)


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
