"""DAgger rollout + relabel env-steps/s vs raw env stepping, same env count, same process.

Raw: `lax.scan` of vectorised env steps with random actions (benchmarks/_timing.py). DAgger: the jitted
`collect` of student/dagger.py (student TCN on the history, teacher on the privileged obs, the beta-mixture,
history updates, segment assembly) with beta = 0.5. Target: DAgger >= 80% of raw.

Usage: python benchmarks/dagger_throughput.py --teacher checkpoints/teacher [--num-envs 4096]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp

sys.path[:0] = [
    str(pathlib.Path(__file__).parent),
    str(pathlib.Path(__file__).parents[1]),
]  # + the repo root (no install needed)
from _timing import env_steps_per_second  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--teacher", required=True)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=100)
    args = parser.parse_args()

    import envs
    from student.config import DaggerConfig, StudentRun, validate
    from student.dagger import make_dagger
    from teacher.checkpoint import load_teacher

    teacher = load_teacher(args.teacher)
    env = envs.Go1Env(teacher.run.env)
    n = args.num_envs
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    raw, _ = env_steps_per_second(jax.vmap(env.step), state, n, env.action_size, unroll=args.steps)

    run = validate(
        dataclasses.replace(
            StudentRun(teacher=args.teacher, num_envs=n), dagger=DaggerConfig(rollout_length=args.steps)
        )
    )
    fns = make_dagger(env, teacher, run)
    fs, rs = jax.jit(fns.init)(jax.random.PRNGKey(0))
    collect = jax.jit(fns.collect)
    for i in range(2):
        rs, segs, m = collect(fs.params, rs, jax.random.PRNGKey(i), jnp.float32(0.5))
    jax.block_until_ready(segs)
    times = []
    for i in range(3):
        t0 = time.perf_counter()
        rs, segs, m = collect(fs.params, rs, jax.random.PRNGKey(10 + i), jnp.float32(0.5))
        jax.block_until_ready(segs)
        times.append(time.perf_counter() - t0)
    dagger_sps = n * args.steps / sorted(times)[1]
    row = {
        "num_envs": n,
        "raw_env_steps_per_s": round(raw),
        "dagger_rollout_relabel_steps_per_s": round(dagger_sps),
        "ratio": round(dagger_sps / raw, 3),
        "device": jax.devices()[0].device_kind,
    }
    print(json.dumps(row))


if __name__ == "__main__":
    main()
