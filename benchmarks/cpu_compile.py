"""XLA:CPU compile and run time of the MJX env under different XLA flags (why common/xla_cpu.py exists).

Each setting runs in its own process (XLA reads XLA_FLAGS once): it builds the env, then for a jitted batched
step and a jitted scan of `--steps` steps it times tracing+lowering, XLA compilation and the compiled program's
run time per step. The last column is the largest difference of qpos after the scan from the first setting's
(same keys, same zero actions), to show that the flag changes speed, not results beyond float rounding.

Usage: JAX_PLATFORMS=cpu python benchmarks/cpu_compile.py [--config smoke|rough] [--num-envs 4] [--steps 20]
       [--flags "" "--xla_cpu_use_fusion_emitters=false" ...] [--bank-sizes 1 16 (instead of --flags)]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from common.xla_cpu import FLAG

DEFAULT_FLAGS = ("", FLAG)


def measure(config: str, num_envs: int, steps: int, bank_size: int | None = None) -> dict:
    """Times of one process (its XLA_FLAGS as set by the parent); bank_size replaces the config's."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    import envs

    cfg = envs.smoke() if config == "smoke" else envs.rough()
    if bank_size is not None:
        cfg = dataclasses.replace(cfg, terrain=dataclasses.replace(cfg.terrain, bank_size=bank_size))
    env = envs.Go1Env(cfg)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
    zeros = jnp.zeros((num_envs, env.action_size))

    def step(s: envs.State) -> envs.State:
        return jax.vmap(env.step)(s, zeros)

    def scan(s: envs.State) -> envs.State:
        return jax.lax.scan(lambda c, _: (step(c), None), s, None, length=steps)[0]

    out: dict = {}
    for name, fn, n in (("step", step, 1), ("scan", scan, steps)):
        t0 = time.perf_counter()
        lowered = jax.jit(fn).trace(state).lower()
        t1 = time.perf_counter()
        compiled = lowered.compile()
        t2 = time.perf_counter()
        jax.block_until_ready(compiled(state))  # warm-up
        reps = max(1, 40 // n)
        t3 = time.perf_counter()
        for _ in range(reps):
            result = compiled(state)
        jax.block_until_ready(result)
        out[name] = {
            "lower_s": t1 - t0,
            "compile_s": t2 - t1,
            "ms_per_step": (time.perf_counter() - t3) / reps / n * 1e3,
        }
    out["qpos"] = np.asarray(result.data.qpos).tolist()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", choices=("smoke", "rough"), default="smoke")
    parser.add_argument("--num-envs", type=int, default=4)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--flags", nargs="+", default=list(DEFAULT_FLAGS), help="XLA_FLAGS of each setting")
    parser.add_argument(
        "--bank-sizes",
        type=int,
        nargs="+",
        default=None,
        help="terrain.bank_size of each setting instead of the flags (maps per type and level; the bank is a "
        "constant of every program: 1120 x 161^2 float32 = 116 MB for the rough config's 16)",
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        bank = args.bank_sizes[0] if args.bank_sizes else None
        print(json.dumps(measure(args.config, args.num_envs, args.steps, bank)))
        return
    import jax

    print(f"jax {jax.__version__}, {os.cpu_count()} CPUs, config {args.config}, {args.num_envs} envs")
    column = "bank_size" if args.bank_sizes else "XLA_FLAGS"
    print(f"| {column} | program | trace+lower [s] | compile [s] | run [ms/step] | max qpos diff |")
    print("|---|---|---|---|---|---|")
    first = None
    # With --bank-sizes every setting uses the last --flags value (default: the classic emitters, as CI runs); its
    # qpos column then compares different maps, so it shows that the runs differ, nothing more.
    if args.bank_sizes:
        settings = [(args.flags[-1], b, str(b)) for b in args.bank_sizes]
    else:
        settings = [(f, None, f"`{f or '(none)'}`") for f in args.flags]
    for flags, bank, label in settings:
        env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
        env.pop("JAX_COMPILATION_CACHE_DIR", None)  # a cache hit would time nothing
        argv = [sys.executable, __file__, "--worker", "--config", args.config]
        argv += ["--num-envs", str(args.num_envs), "--steps", str(args.steps)]
        argv += ["--bank-sizes", str(bank)] if bank is not None else []
        proc = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(f"| {label} | failed: {proc.stderr.strip().splitlines()[-1]} | | | | |")
            continue
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        qpos = np.asarray(res.pop("qpos"))
        first = qpos if first is None else first
        diff = float(np.max(np.abs(qpos - first)))
        for name, r in res.items():
            print(
                f"| {label} | {name} | {r['lower_s']:.1f} | {r['compile_s']:.1f} | "
                f"{r['ms_per_step']:.2f} | {diff:.1e} |"
            )


if __name__ == "__main__":
    main()
