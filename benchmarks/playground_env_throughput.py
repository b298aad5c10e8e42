"""Baseline: MuJoCo Playground's Go1JoystickRoughTerrain (impl="jax") env-steps/s, wrapped as brax PPO trains it.

Usage: python benchmarks/playground_env_throughput.py --num-envs 1024 8192
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax

sys.path[:0] = [
    str(pathlib.Path(__file__).parent),
    str(pathlib.Path(__file__).parents[1]),
]  # + the repo root (no install needed)
from _playground import go1_joystick  # noqa: E402
from _timing import env_steps_per_second  # noqa: E402


def measure(num_envs: list[int], unroll: int, task: str = "rough_terrain") -> list[dict]:
    """Rows of env-steps/s for Playground's env wrapped for brax training (DR, episode, auto-reset)."""
    from mujoco_playground._src.locomotion.go1 import randomize
    from mujoco_playground._src.wrapper import wrap_for_brax_training

    env = go1_joystick(task)
    rows = []
    for n in num_envs:
        keys = jax.random.split(jax.random.PRNGKey(0), n)
        wrapped = wrap_for_brax_training(
            env,
            episode_length=1000,
            action_repeat=1,
            randomization_fn=lambda m, k=keys: randomize.domain_randomize(m, k),
        )
        state = jax.jit(wrapped.reset)(keys)
        sps, compile_s = env_steps_per_second(wrapped.step, state, n, env.action_size, unroll=unroll)
        row = {
            "system": f"playground Go1Joystick {task} (impl=jax)",
            "num_envs": n,
            "env_steps_per_s": round(sps),
            "compile_s": round(compile_s, 1),
            "device": str(jax.devices()[0].device_kind),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1024, 8192])
    parser.add_argument("--unroll", type=int, default=100)
    parser.add_argument("--task", default="rough_terrain")
    args = parser.parse_args()
    measure(args.num_envs, args.unroll, args.task)


if __name__ == "__main__":
    main()
