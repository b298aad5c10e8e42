"""Data-parallel scaling: env-steps/s of the teacher's PPO update and of a DAgger iteration (collect + aggregate +
fit) on 1, 2, 4 and 8 devices where they exist, at a fixed env count per device (weak scaling: the global batch
grows with the devices), all in one process, the code path of `train.py teacher|student --devices N`.

Goals: >= 1.9x env-steps/s on 2 GPUs and >= 3.6x on 4 at the default env count per GPU (4096). The wall-clock
to a competent teacher is measured by training with `train.py teacher --devices N --max-minutes M` and
evaluating the checkpoints (`train.py eval`), not here.

Usage: python benchmarks/scaling.py [--teacher checkpoints/teacher] [--envs-per-device 4096] [--devices 1 2 4 8]
       python benchmarks/scaling.py --tiny        (CPU check: the smoke env, 16 envs per device)
Keep NVLink multicast off on multi-GPU hosts: NCCL_NVLS_ENABLE=0 (set here unless already set).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import time

os.environ.setdefault("NCCL_NVLS_ENABLE", "0")
sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402


def _rate(step, state, steps_per_call: int, calls: int) -> tuple[float, tuple]:
    """(env steps/s over `calls` timed calls after one warm-up, the last state)."""
    state = jax.block_until_ready(step(*state))
    t = time.perf_counter()
    for _ in range(calls):
        state = step(*state)
    jax.block_until_ready(state)
    return steps_per_call * calls / (time.perf_counter() - t), state


def teacher_rate(cfg, devices: int, num_envs: int, updates: int) -> float:
    import envs
    from teacher.config import TeacherRun, validate
    from teacher.ppo import make_train
    from teacher.train import jitted

    run = validate(dataclasses.replace(TeacherRun(env=cfg, num_envs=num_envs), devices=devices))
    init, update = make_train(envs.Go1Env(cfg), run)
    init_jit, update_jit, _ = jitted(init, update, num_envs, devices)
    ts, es = init_jit(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    step = lambda ts, es, key: (*update_jit(ts, es, key)[:2], key)  # noqa: E731
    return _rate(step, (ts, es, key), run.batch_size, updates)[0]


def dagger_rate(teacher_path: str, cfg, devices: int, num_envs: int, iterations: int, tiny: bool) -> float:
    import envs
    from common import sharding
    from student.config import StudentRun, smoke, validate
    from student.dagger import make_dagger
    from student.train import make_programs
    from teacher.checkpoint import load_teacher

    teacher = load_teacher(teacher_path)
    run = StudentRun(teacher=teacher_path, num_envs=num_envs, devices=devices)
    run = validate(dataclasses.replace(smoke(run), num_envs=num_envs) if tiny else run, teacher.run.env)
    env = envs.Go1Env(teacher.run.env if cfg is None else cfg)
    mesh = sharding.make_mesh(devices) if devices > 1 else None
    fns = make_dagger(env, teacher, run, lambda tree, n: sharding.constrain(mesh, tree, n))
    progs = make_programs(fns, run, env, mesh)
    fs, rs = progs.init(jax.random.PRNGKey(0))
    data, _ = progs.new_buffers()

    def iteration(fs, rs, data):
        key = jax.random.PRNGKey(2)
        rs, segments, _ = progs.collect(fs.params, rs, key, jnp.float32(0.5))
        train, _ = progs.split(segments)
        data = progs.add(data, train, key)
        return progs.fit(fs, data, key)[0], rs, data

    return _rate(iteration, (fs, rs, data), num_envs * run.dagger.rollout_length, iterations)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--teacher", default="checkpoints/teacher")
    parser.add_argument("--envs-per-device", type=int, default=4096)
    parser.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--updates", type=int, default=5, help="timed PPO updates per device count")
    parser.add_argument("--iterations", type=int, default=2, help="timed DAgger iterations per device count")
    parser.add_argument("--tiny", action="store_true", help="the smoke env and 16 envs per device (CPU)")
    parser.add_argument("--out", default="")
    args = parser.parse_args()

    import envs
    from teacher.checkpoint import load_teacher

    per_device = 16 if args.tiny else args.envs_per_device
    teacher_cfg = load_teacher(args.teacher).run.env
    cfg = envs.smoke(teacher_cfg) if args.tiny else teacher_cfg
    counts = [n for n in args.devices if n <= jax.device_count()]
    rows = []
    for n in counts:
        num_envs = per_device * n
        row = {"devices": n, "num_envs": num_envs}
        row["ppo_env_steps_per_s"] = teacher_rate(cfg, n, num_envs, args.updates)
        row["dagger_env_steps_per_s"] = dagger_rate(args.teacher, cfg, n, num_envs, args.iterations, args.tiny)
        rows.append(row)
        print(json.dumps(row), flush=True)
    base = rows[0]
    print(f"\n{jax.devices()[0].device_kind}, {per_device} envs per device")
    print("| devices | envs | PPO env-steps/s | x | DAgger env-steps/s | x |\n|---|---|---|---|---|---|")
    for r in rows:
        ppo, dag = r["ppo_env_steps_per_s"], r["dagger_env_steps_per_s"]
        print(
            f"| {r['devices']} | {r['num_envs']} | {ppo:,.0f} | {ppo / base['ppo_env_steps_per_s']:.2f} "
            f"| {dag:,.0f} | {dag / base['dagger_env_steps_per_s']:.2f} |"
        )
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps({"device": jax.devices()[0].device_kind, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
