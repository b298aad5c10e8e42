"""CPU evaluation speed: simulated seconds per second of core time, policy included.

Runs the evaluation suite's episodes (C MuJoCo twin, batched observations, one batched policy call per step)
with (a) the standing policy and (b) a teacher-sized network with random weights (the default
NetworkConfig), in one process, then (b) again over all cores. Target: >= 50x real time per core.

Usage: python benchmarks/eval_throughput.py [--episodes 14] [--workers 2]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import pathlib
import tempfile
import time

import envs
from evaluation import episodes as episodes_lib
from evaluation import policy as policy_lib
from evaluation import runner


def teacher_sized(path: str) -> policy_lib.Policy:
    from teacher.checkpoint import TeacherEvalPolicy

    return TeacherEvalPolicy(path)


def make_teacher(tmp: str) -> str:
    from teacher import checkpoint
    from teacher.config import TeacherRun

    run = TeacherRun()
    _, params = checkpoint.template(run)
    return str(checkpoint.save(pathlib.Path(tmp) / "teacher", run, params, {}))


def measure(label: str, factory: policy_lib.PolicyFactory, episodes: list, workers: int, batch: int) -> dict:
    cfg = envs.rough()
    runner.run_episodes(cfg, factory, episodes[:1], workers=1, batch=1)  # warm-up: compile the policy and generator
    t0, c0 = time.perf_counter(), os.times()
    results = runner.run_episodes(cfg, factory, episodes, workers=workers, batch=batch)
    wall = time.perf_counter() - t0
    c1 = os.times()
    core = (
        (c1.user - c0.user)
        + (c1.system - c0.system)
        + (c1.children_user - c0.children_user)
        + (c1.children_system - c0.children_system)
    )
    sim = sum(r.duration_s for r in results)
    row = {
        "policy": label,
        "workers": workers,
        "episodes": len(episodes),
        "simulated_s": round(sim, 1),
        "wall_s": round(wall, 2),
        "core_s": round(core, 2),
        "x_real_time_per_core": round(sim / max(core, 1e-9), 1),
        "x_real_time_wall": round(sim / wall, 1),
    }
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=14)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    episodes = episodes_lib.suite(levels=(0, 5), seeds=1)[: args.episodes]
    with tempfile.TemporaryDirectory() as tmp:
        teacher = functools.partial(teacher_sized, make_teacher(tmp))
        rows = [
            measure("standing (zero)", policy_lib.zero_policy, episodes, 1, len(episodes)),
            measure("teacher-sized MLP", teacher, episodes, 1, len(episodes)),
            measure("teacher-sized MLP", teacher, episodes, args.workers, -(-len(episodes) // args.workers)),
        ]
    print("\n| policy | processes | episodes | simulated [s] | wall [s] | core [s] | x real time per core |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['policy']} | {r['workers']} | {r['episodes']} | {r['simulated_s']} | {r['wall_s']} | {r['core_s']} "
            f"| {r['x_real_time_per_core']} |"
        )


if __name__ == "__main__":
    main()
