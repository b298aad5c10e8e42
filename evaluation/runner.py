"""Episodes in C MuJoCo (the twin): fixed-size lockstep chunks, in this process or on worker processes.

A chunk is up to POLICY_BATCH (16) episodes with one policy instance and one policy call per control step, its
observation batch padded to POLICY_BATCH rows. XLA computes a row of a batched call the same way whatever the
other rows hold and wherever the row sits, but not for every batch size (a matmul of 1 or 64 rows can differ in
the last bit from one of 16 or 32, and a walking robot turns that into a different episode), so with the size
fixed an episode's result depends on the episode alone: not on the suite, its chunk, its group or the worker
count. A group is up to MAX_CHUNKS (8) chunks stepped in one twin, whose NumPy is batched over all its envs (the
physics and the twin's NumPy are per env: one env's numbers do not depend on the others'). Groups run in this
process or on a pool of worker processes kept for a whole `train.py eval` (threads scale to 1.1-1.3x on two
cores: the twin's many small numpy operations hold the GIL), each loading a policy once and keeping it for
every group it runs.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from envs.config import EnvConfig
from evaluation.episodes import Episode, command_at, episode_dr, episode_map, identity_seed, nominal_config, start_qpos
from evaluation.policy import PolicyFactory
from evaluation.tally import EpisodeResult, Tally

POLICY_BATCH = 16  # rows of every policy call
MAX_CHUNKS = 8  # policy chunks of one twin (128 episodes)


def pad_rows(x: np.ndarray, rows: int) -> np.ndarray:
    """`x` [n, ...] with its last row repeated up to `rows` rows."""
    return np.concatenate([x, np.repeat(x[-1:], rows - len(x), axis=0)]) if len(x) < rows else x


def run_group(
    cfg: EnvConfig, factory: PolicyFactory, episodes: Sequence[Episode], nominal: bool, latency_s: float = 0.0
) -> list[EpisodeResult]:
    """Episodes in lockstep in one twin, in chunks of POLICY_BATCH: each chunk has its own policy (built by
    `factory`) and one call per control step on its rows, padded, until its last episode ends."""
    from envs.twin import MujocoTwin

    cfg = nominal_config(cfg) if nominal else cfg
    n = len(episodes)
    twin = MujocoTwin(cfg, n, latency_s)
    heights = np.stack([episode_map(cfg, ep) for ep in episodes])
    tally = Tally(cfg, episodes, twin.mass)
    first_commands = [command_at(ep, 0) for ep in episodes]
    obs = twin.reset(
        heights,
        [episode_dr(cfg, ep, nominal) for ep in episodes],
        start_qpos(cfg, episodes, heights, twin.home_qpos),
        np.stack([c for c, _ in first_commands]),
        seeds=[identity_seed(ep, "noise") for ep in episodes],
        heading=np.array([h for _, h in first_commands]),
    )
    changes = _command_changes(cfg, episodes)
    chunks = [slice(i, min(i + POLICY_BATCH, n)) for i in range(0, n, POLICY_BATCH)]
    policies = [factory() for _ in chunks]
    first = np.ones(n, bool)
    actions = np.zeros((n, twin.last_action.shape[1]), np.float32)
    pushes = Pushes(cfg, [identity_seed(ep, "pushes") for ep in episodes], enabled=not nominal)
    for t in range(cfg.episode_steps):
        for rows, policy in zip(chunks, policies):
            if tally.alive[rows].any():  # (a chunk whose episodes all ended is not called again)
                padded = {k: pad_rows(v[rows], POLICY_BATCH) for k, v in obs.items()}
                out = policy(padded, pad_rows(first[rows], POLICY_BATCH))
                actions[rows] = np.asarray(out, np.float32)[: rows.stop - rows.start]
        first[:] = False
        pushes.apply(twin, t)
        asked = twin.command[:, 2].copy()  # (the step steers the command for the next one)
        # A segment starting at step t + 1 is in the observation this step returns, so the policy acts on it in
        # the first step scored against it (as training's env observes a resampled command at once).
        for i, command, heading in changes.get(t + 1, ()):
            twin.set_command(i, command, heading)
        obs, info = twin.step(actions, tally.alive)
        tally.add(info.qpos, info.qvel, info.torques, asked, info.fell, info.fell | info.edge)
        if not tally.alive.any():
            break
    return tally.results()


def _command_changes(cfg: EnvConfig, episodes: Sequence[Episode]) -> dict[int, list[tuple[int, np.ndarray, float]]]:
    """{control step: [(episode index, command, heading)]} for the segments after the first."""
    changes: dict[int, list[tuple[int, np.ndarray, float]]] = {}
    for i, ep in enumerate(episodes):
        for k in range(1, len(ep.segments)):
            step = round(ep.segments[k].start * cfg.episode_steps)
            changes.setdefault(step, []).append((i, *command_at(ep, k)))
    return changes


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
            elif t == self.end[i]:  # (the push ends; the force stays zero until the next one)
                twin.set_push(i, np.zeros(3))


def _run_group_job(job: tuple) -> list[EpisodeResult]:
    """A worker process's task: one group (each chunk's policy built by the factory, from the process's cache of
    loaded checkpoints)."""
    cfg, factory, group, nominal, latency_s = job
    return run_group(cfg, factory, group, nominal, latency_s)


@contextlib.contextmanager
def worker_pool(workers: int | None, warm_up: Callable[[], None] | None = None) -> Iterator[Any]:
    """`workers` processes (None or 0: one per core) kept for every run_episodes call inside the block: their
    start-up (imports, loading and compiling a policy) is paid once per run, not once per policy or group. One
    worker is no pool: the groups run in this process. `warm_up` (a module-level function) runs in each worker as
    it starts, e.g. the policies' imports, while this process goes on (loading the checkpoints)."""
    n = workers or os.cpu_count() or 1
    if n == 1:
        yield None
        return
    os.environ.setdefault("JAX_PLATFORMS", "cpu")  # inherited by the workers (a GPU would be shared by all)
    # spawn, not fork: a forked JAX runtime can deadlock.
    with mp.get_context("spawn").Pool(n, initializer=warm_up) as pool:
        yield pool


def worker_count(requested: int, policies: int, episodes: int) -> int:
    """`requested` (--workers), else one per core but no more than the run's policy chunks."""
    return requested or max(1, min(os.cpu_count() or 1, policies * -(-episodes // POLICY_BATCH)))


def run_episodes(
    cfg: EnvConfig,
    factory: PolicyFactory,
    episodes: Sequence[Episode],
    nominal: bool = False,
    pool: Any = None,
    latency_s: float = 0.0,
    chunks_per_group: int | None = None,
) -> list[EpisodeResult]:
    """Roll out every episode under one policy (see run_policies); results in the order of `episodes`."""
    return run_policies(cfg, {"": (factory, latency_s)}, episodes, nominal, pool, chunks_per_group)[""]


def chunks_for(chunks: int, workers: int) -> int:
    """Policy chunks per group: as many as keep two groups per worker, at most MAX_CHUNKS. A twin's batched
    NumPy costs much the same for 16 envs as for 128 (the shipped student, one process: three groups of 16
    episodes 8.4-9.6 s, one of 48 7.4-8.5 s; two of 64 14.8-17.0 s, one of 128 13.9-14.0 s), but too few groups
    leave a worker idle at the end."""
    return max(1, min(MAX_CHUNKS, chunks // (2 * max(workers, 1))))


def run_policies(
    cfg: EnvConfig,
    policies: dict[str, tuple[PolicyFactory, float]],
    episodes: Sequence[Episode],
    nominal: bool = False,
    pool: Any = None,
    chunks_per_group: int | None = None,
    workers: int = 1,
) -> dict[str, list[EpisodeResult]]:
    """Every episode under every named (policy factory, latency [s]), in groups of `chunks_per_group` policy
    chunks (default: `chunks_for` the suite and the number of `workers`), in this process or on `pool`
    (worker_pool: all policies' groups in one queue, so no worker waits for another policy to end); each policy's
    results in the order of `episodes`.

    A chunk's policy is called until its longest episode ends, so episodes of one command class (of similar length:
    `stand` and `turning` never reach the map's edge) are chunked together, the longest first so that the workers
    finish together. Chunking and grouping change no result (see the module docstring)."""
    tasks, jobs = plan(cfg, policies, episodes, nominal, chunks_per_group, workers)
    use_pool = pool is not None and len(jobs) > 1
    parts = pool.map(_run_group_job, jobs, chunksize=1) if use_pool else map(_run_group_job, jobs)
    results: dict[str, list[EpisodeResult | None]] = {name: [None] * len(episodes) for name in policies}
    for (name, group), part in zip(tasks, parts):
        for i, r in zip(group, part):
            results[name][i] = r
    return results  # type: ignore[return-value]


def plan(
    cfg: EnvConfig,
    policies: dict[str, tuple[PolicyFactory, float]],
    episodes: Sequence[Episode],
    nominal: bool,
    chunks_per_group: int | None,
    workers: int,
) -> tuple[list[tuple[str, list[int]]], list[tuple]]:
    """run_policies' groups: (policy name, indices into `episodes`) per task, and each task's job for
    _run_group_job, the longest groups of every policy first."""
    order = sorted(range(len(episodes)), key=lambda i: (-_expected_length(episodes[i]), i))
    chunks = -(-len(order) // POLICY_BATCH)
    size = POLICY_BATCH * (chunks_per_group or chunks_for(chunks * len(policies), workers))
    groups = [order[i : i + size] for i in range(0, len(order), size)]
    tasks = [(name, group) for group in groups for name in policies]
    jobs = [(cfg, policies[name][0], [episodes[i] for i in group], nominal, policies[name][1]) for name, group in tasks]
    return tasks, jobs


def _expected_length(ep: Episode) -> float:
    """A guess at how long the episode lasts, for grouping only: standing and turning never reach the map's edge
    zone, the others do the sooner the faster they go (1 / their fastest speed)."""
    speed = max(float(np.hypot(*seg.command[:2])) for seg in ep.segments)
    turning = any(not seg.hold_heading for seg in ep.segments)
    return math.inf if speed == 0 or turning else 1.0 / speed
