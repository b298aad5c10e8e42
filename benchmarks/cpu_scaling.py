"""How far this machine lets two evaluation workers scale: the work of one eval worker, timed alone and then in
two processes at once.

`train.py eval` runs groups of episodes on worker processes that share nothing, so two workers can go at most
as fast as the machine runs two such processes side by side. This script measures that ceiling directly, for
the two halves of a worker's time and for a control that is neither:

- `twin`:   one group of 16 episodes of the default suite (stairs up, level 5, forward) stepped in C MuJoCo
            under the standing policy (evaluation.runner.run_group: the physics and the twin's NumPy, no policy
            arithmetic);
- `policy`: the 16-row call of a checkpoint's evaluation policy (default checkpoints/student), repeated;
- `python`: a pure-Python loop (integer arithmetic), the control: what the cores give a process that touches
            little memory.

Each workload runs in `--procs` processes started together (spawned; each warms up, then all start the timed
part at a barrier); the speed-up of k processes is k x (time alone) / (mean time of the k). 2.0x is perfect.

`--groups` then times the default suite's groups for the top-level trio as `train.py eval` plans them for 1 and 2
workers (evaluation.runner.run_policies), each group timed in the process that runs it: how much group work each
worker count makes, which the workloads above do not show (a group is stepped until its longest episode ends).

Usage: python benchmarks/cpu_scaling.py [--workloads twin policy python] [--procs 1 2] [--repeats 3] [--groups]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]  # the repo root (no install needed)


def _twin_job():
    """The timed callable of the `twin` workload (its setup runs before the barrier)."""
    from evaluation.episodes import suite
    from evaluation.policy import zero_policy
    from evaluation.runner import POLICY_BATCH, run_group
    from pipeline.policies import _load

    cfg = _load(str(ROOT / "checkpoints" / "teacher"))[0]
    episodes = (suite(False, (5,), None, None, ("stairs_up",), "dev") * POLICY_BATCH)[:POLICY_BATCH]
    return lambda: run_group(cfg, zero_policy, episodes, nominal=False)


def _policy_job(checkpoint: str, calls: int = 1500):
    import numpy as np

    from envs import observations
    from evaluation.runner import POLICY_BATCH
    from pipeline.policies import _load

    cfg, layout, policy_cls = _load(checkpoint)
    policy = policy_cls(checkpoint)
    rng = np.random.default_rng(0)
    sizes = observations.sizes(cfg)
    obs = {g: rng.normal(size=(POLICY_BATCH, sizes[g])).astype(np.float32) for g in layout}
    first = np.zeros(POLICY_BATCH, bool)
    policy(obs, first | True)  # compiles

    def run() -> None:
        for _ in range(calls):
            np.asarray(policy(obs, first))

    return run


def _python_job(n: int = 20_000_000):
    def run() -> int:
        s = 0
        for i in range(n):
            s += i * i % 7
        return s

    return run


def _worker(workload: str, checkpoint: str, barrier, repeats: int, queue) -> None:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")  # (XLA's default emitters, as train.py's eval workers)
    job = {"twin": _twin_job, "policy": lambda: _policy_job(checkpoint), "python": _python_job}[workload]()
    job()  # warm-up: compiling, first-touch allocations
    times = []
    for _ in range(repeats):
        barrier.wait()  # the k processes start each timed run together
        t0 = time.perf_counter()
        job()
        times.append(time.perf_counter() - t0)
    queue.put(times)


def _timed_group(job: tuple) -> tuple[int, float]:
    """A worker's task: one group of run_policies, with its wall time in the process that ran it."""
    from evaluation.runner import _run_group_job

    t0 = time.perf_counter()
    _run_group_job(job)
    return len(job[2]), time.perf_counter() - t0


def group_work(workers: int) -> list[tuple[int, float]]:
    """(episodes, seconds) of every group of the default test suite for the top-level trio, planned and run as
    `train.py eval --workers W` does (the pool's start-up and the reports left out)."""
    from evaluation import runner
    from evaluation.episodes import suite
    from pipeline.policies import policy_factories, warm_up

    with runner.worker_pool(workers, warm_up) as pool:
        cfg, factories = policy_factories(tuple(str(ROOT / "checkpoints" / p) for p in ("teacher", "student", "bc")))
        policies = {name: (f, 0.0) for name, f in factories.items()}
        _, jobs = runner.plan(cfg, policies, suite(split="test"), False, None, workers)  # the default suite
        return pool.map(_timed_group, jobs, chunksize=1) if pool else [_timed_group(j) for j in jobs]


def measure(workload: str, procs: int, checkpoint: str, repeats: int) -> list[float]:
    """Per process, the median of its `repeats` timed runs, with `procs` processes running at once."""
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(procs), ctx.Queue()
    ps = [ctx.Process(target=_worker, args=(workload, checkpoint, barrier, repeats, queue)) for _ in range(procs)]
    for p in ps:
        p.start()
    results = [queue.get() for _ in ps]
    for p in ps:
        p.join()
    return [statistics.median(t) for t in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workloads", nargs="+", default=["twin", "policy", "python"],
                        choices=["twin", "policy", "python"])  # fmt: skip
    parser.add_argument("--procs", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--checkpoint", default=str(ROOT / "checkpoints" / "student"), help="for `policy`")
    parser.add_argument("--groups", action="store_true", help="also time the default suite's groups (see above)")
    args = parser.parse_args()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")  # (inherited by the processes this starts)
    print(f"{os.cpu_count()} cores\n| workload | processes | s per run (each process) | speed-up |\n|---|---|---|---|")
    for workload in args.workloads:
        alone = None
        for k in args.procs:
            times = measure(workload, k, args.checkpoint, args.repeats)
            mean = statistics.fmean(times)
            alone = mean if k == 1 else alone
            speedup = f"{k * alone / mean:.2f}x" if alone else "-"
            print(f"| {workload} | {k} | {', '.join(f'{t:.2f}' for t in times)} | {speedup} |", flush=True)
    if args.groups:
        print("\n| workers | groups: episodes (s) | group work [s] |\n|---|---|---|")
        for workers in (1, 2):
            parts = group_work(workers)
            listed = ", ".join(f"{n} ({t:.1f})" for n, t in parts)
            print(f"| {workers} | {listed} | {sum(t for _, t in parts):.1f} |", flush=True)


if __name__ == "__main__":
    main()
