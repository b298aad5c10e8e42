"""Env-steps/s of the MJX env vs number of envs, per terrain type, with the height scan and auto-reset included.

Every configuration steps `unroll` times under one jit (`lax.scan`) with uniform random actions, after a
warm-up; the median of `repeats` timed calls is reported. The terrain type is data, not a static argument, so
all types at one env count share one compilation. `--baseline` adds MuJoCo Playground's
Go1JoystickRoughTerrain (impl="jax") in the same process, on the same device.

Maps come from the env's map bank (terrain.bank_size per type and level); benchmarks/env_profile.py times
the fresh-map alternative and the physics alone.

Usage:
  python benchmarks/env_throughput.py --num-envs 1024 8192 16384 --baseline                 # GPU
  python benchmarks/env_throughput.py --num-envs 8192 --types --knee-contacts both --baseline  # GPU, contacts
  python benchmarks/env_throughput.py --num-envs 8192 --types --timestep 0.005 0.01 --baseline # GPU, substeps
  python benchmarks/env_throughput.py --num-envs 8192 --types --knee-condim 3 1 --baseline      # GPU, knee friction
  python benchmarks/env_throughput.py --num-envs 8192 --types --max-contact-points 0 8 --baseline  # GPU, contact cap
  python benchmarks/env_throughput.py --num-envs 16 64 --unroll 20                             # CPU
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import pathlib
import sys

import jax
import jax.numpy as jnp

sys.path[:0] = [
    str(pathlib.Path(__file__).parent),
    str(pathlib.Path(__file__).parents[1]),
]  # + the repo root (no install needed)
from _timing import env_steps_per_second  # noqa: E402

import envs  # noqa: E402
from envs.terrain import TERRAIN_NAMES  # noqa: E402


def time_env(env: envs.Go1Env, n: int, unroll: int, types: list[str], label: str) -> list[dict]:
    """Rows for the terrain mix and for each single type at `n` envs (one compilation for all)."""
    rows = []
    step = jax.vmap(env.step)
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    reset_to = jax.jit(jax.vmap(env.reset_to))
    mix = jax.jit(jax.vmap(env.reset))(keys)
    runs = [("mix", mix)] + [
        (name, reset_to(keys, jnp.full(n, TERRAIN_NAMES.index(name), jnp.int32), jnp.full(n, 5, jnp.int32)))
        for name in types
    ]
    compile_s = None
    for name, state in runs:
        sps, c = env_steps_per_second(step, state, n, env.action_size, unroll=unroll)
        compile_s = c if compile_s is None else compile_s
        row = {
            "system": label,
            "terrain": name,
            "num_envs": n,
            "env_steps_per_s": round(sps),
            "compile_s": round(compile_s, 1),
            "device": jax.devices()[0].device_kind,
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--unroll", type=int, default=100)
    parser.add_argument("--types", nargs="*", default=list(TERRAIN_NAMES), help="single types to time")
    parser.add_argument("--types-at", type=int, default=None, help="time single types only at this env count")
    parser.add_argument("--baseline", action="store_true", help="also time Playground Go1JoystickRoughTerrain")
    parser.add_argument(
        "--knee-contacts",
        choices=["default", "on", "off", "both"],
        default="default",
        help="physics.knee_contacts of the timed env(s); 'both' times feet+knees and feet-only envs",
    )
    parser.add_argument(
        "--timestep",
        type=float,
        nargs="+",
        default=None,
        help="physics.timestep(s) of the timed env(s) [s] (default: the config's; 0.01 = 2 substeps per control step)",
    )
    parser.add_argument(
        "--knee-condim",
        type=int,
        nargs="+",
        default=None,
        help="physics.knee_condim(s) of the timed feet+knees env(s) (default: the config's; 1 = frictionless knees)",
    )
    parser.add_argument(
        "--max-contact-points",
        type=int,
        nargs="+",
        default=None,
        help="physics.max_contact_points of the timed env(s) (default: the config's; 0 = no limit)",
    )
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write all rows as JSON here")
    args = parser.parse_args()

    base = envs.rough()
    knees = {"default": [base.physics.knee_contacts], "on": [True], "off": [False], "both": [True, False]}
    types_at = args.types_at or max(args.num_envs)
    rows = []
    condims = args.knee_condim or [base.physics.knee_condim]
    variants = [(k, c) for k in knees[args.knee_contacts] for c in (condims if k else [base.physics.knee_condim])]
    caps = args.max_contact_points or [base.physics.max_contact_points]
    timesteps = args.timestep or [base.physics.timestep]
    for (knee, condim), ts, cap in itertools.product(variants, timesteps, caps):
        physics = dataclasses.replace(
            base.physics, knee_contacts=knee, timestep=ts, knee_condim=condim, max_contact_points=cap
        )
        env = envs.Go1Env(dataclasses.replace(base, physics=physics))  # validates the config
        contacts = ("feet+knees" if condim == 3 else f"feet+knees (condim {condim})") if knee else "feet only"
        contacts += f", max {cap} contacts per condim" if cap else ""
        label = f"lbc-quadruped ({contacts}, {env.cfg.substeps} x {1e3 * ts:g} ms)"
        for n in args.num_envs:
            rows += time_env(env, n, args.unroll, args.types if n == types_at else [], label)
    if args.baseline:
        import playground_env_throughput

        rows += playground_env_throughput.measure([types_at], args.unroll)
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))
    print("\n| system | terrain | envs | env-steps/s | compile [s] |\n|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['system']} | {r.get('terrain', 'rough')} | {r['num_envs']} | {r['env_steps_per_s']:,} "
            f"| {r['compile_s']} |"
        )


if __name__ == "__main__":
    main()
