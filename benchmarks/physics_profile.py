"""Where the physics of an env step goes: MJX's pipeline stage by stage, and solver settings, at one env count.

The env profile (env_profile.py) shows the physics is most of an env step on the GPU; this prices its parts.
Every row runs on the default env's own states (the terrain mix, after `--warmup` control steps of random
actions, so feet and knees touch the ground as they do in training) with each env's own model (map and DR).

Rows (each a jitted loop of `unroll` control steps = `substeps` x the timed function, median of 3 calls,
reported in microseconds per env per control step):
  through <stage>      MJX's `step` cut after <stage> (kinematics, com_pos, crb, factor_m, collision,
                       make_constraint, ..., solve, sensors, euler). A cut pipeline would be dead code or loop-
                       invariant, so every floating output of the cut is summed into the next state's qpos and
                       qvel (a constant extra cost in every cut row); the step from one row to the next prices
                       the stage. The last row is the full `mjx.step`.
  step, as configured  the full `mjx.step` of the env's model
  step, <variant>      the same with one option changed: sensors on (the env turns them off: it reads
                       no sensor, see envs.Go1Env), 1 Newton iteration, 1 or 2 line-search iterations, the CG
                       solver at 2/4 iterations.

Usage: python benchmarks/physics_profile.py --num-envs 8192 --unroll 20          # GPU
       python benchmarks/physics_profile.py --num-envs 8192 --cuts               # GPU, the option variants only
       python benchmarks/physics_profile.py --cuts --variants "as configured" "1 line-search iteration"
       JAX_PLATFORMS=cpu python benchmarks/physics_profile.py --num-envs 64 --unroll 5
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
from mujoco import mjx
from mujoco.mjx._src import collision_driver, constraint, forward, passive, sensor, smooth, solver

sys.path[:0] = [str(pathlib.Path(__file__).parents[1])]  # the repo root (no install needed)
import envs  # noqa: E402

# MJX's `step` for this model (forward.forward + forward.euler, mujoco-mjx 3.17), stage by stage; stages this
# model does not use (camlight, tendons) are left out.
STAGES = (
    ("kinematics", smooth.kinematics),
    ("com_pos", smooth.com_pos),
    ("crb", smooth.crb),
    ("factor_m", smooth.factor_m),
    ("collision", collision_driver.collision),
    ("make_constraint", constraint.make_constraint),
    ("transmission", smooth.transmission),
    ("sensor_pos", sensor.sensor_pos),
    ("com_vel", smooth.com_vel),
    ("passive", passive.passive),
    ("rne", smooth.rne),
    ("sensor_vel", sensor.sensor_vel),
    ("fwd_actuation", forward.fwd_actuation),
    ("fwd_acceleration", forward.fwd_acceleration),
    ("solve", solver.solve),
    ("sensor_acc", sensor.sensor_acc),
    ("euler", forward.euler),
)


# Solver variants: label (the row is "step, <label>") -> the option changes, from the env's own options.
VARIANTS = {
    "as configured": lambda opt: {},
    "sensors on": lambda opt: {"disableflags": opt.disableflags & ~mjx.DisableBit.SENSOR},
    "1 Newton iteration": lambda opt: {"iterations": 1},
    "2 line-search iterations": lambda opt: {"ls_iterations": 2},
    "1 line-search iteration": lambda opt: {"ls_iterations": 1},
    "CG, 2 iterations": lambda opt: {"solver": mjx.SolverType.CG, "iterations": 2},
    "CG, 4 iterations": lambda opt: {"solver": mjx.SolverType.CG, "iterations": 4},
}


def cut_step(k: int):
    """`mjx.step` through stage k (1-based), its outputs folded into the next state; k = len(STAGES): the step."""

    def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
        y = d
        for _, fn in STAGES[:k]:
            y = fn(m, y)
        if k == len(STAGES):
            return y
        total = sum(jnp.sum(x.astype(jnp.float32)) for x in jax.tree.leaves(y) if jnp.issubdtype(x.dtype, jnp.floating))
        return d.replace(qpos=d.qpos + 1e-12 * total, qvel=d.qvel + 1e-12 * total)

    return step


def us_per_env_step(step, data, models, substeps: int, unroll: int, n: int, repeats: int = 3) -> tuple[float, float]:
    """Median microseconds per env per control step of `substeps` x step(m, d), and the compile seconds."""

    def one(d, m):
        return jax.lax.fori_loop(0, substeps, lambda _, x: step(m, x), d)

    batched = jax.vmap(one)

    @jax.jit
    def run(d, ms):
        return jax.lax.fori_loop(0, unroll, lambda _, x: batched(x, ms), d)

    t0 = time.perf_counter()
    jax.block_until_ready(run(data, models))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(data, models))
        times.append(time.perf_counter() - t0)
    times.sort()
    return 1e6 * times[len(times) // 2] / (n * unroll), compile_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=8192)
    parser.add_argument("--unroll", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=25, help="control steps of random actions before timing")
    parser.add_argument(
        "--cuts",
        nargs="*",
        default=[name for name, _ in STAGES],
        help="stages to cut after (default: every one; none: only the option variants)",
    )
    parser.add_argument(
        "--variants",
        nargs="*",
        default=None,
        help="solver variants to time, by label after 'step, ' (default: all; e.g. 'as configured' "
        "'1 line-search iteration')",
    )
    parser.add_argument("--out", type=pathlib.Path, default=None)
    args = parser.parse_args()
    names = [name for name, _ in STAGES]
    unknown = set(args.cuts) - set(names)
    if unknown:
        parser.error(f"unknown stage(s) {sorted(unknown)}; choose from {names}")
    unknown = set(args.variants or ()) - set(VARIANTS)
    if unknown:
        parser.error(f"unknown variant(s) {sorted(unknown)}; choose from {list(VARIANTS)}")
    n, device = args.num_envs, jax.devices()[0].device_kind
    env = envs.Go1Env(envs.rough())
    substeps = env.cfg.substeps
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
    step = jax.jit(jax.vmap(env.step))
    for i in range(args.warmup):
        state = step(state, jax.random.uniform(jax.random.PRNGKey(i), (n, env.action_size), minval=-1, maxval=1))
    models = jax.jit(jax.vmap(env._model))(state.info)
    data = state.data
    rows = []

    def record(label: str, us: float, compile_s: float) -> None:
        row = {"row": label, "num_envs": n, "us_per_env_step": round(us, 4), "compile_s": round(compile_s, 1)}
        row.update(env_steps_per_s=round(1e6 / us), substeps=substeps, device=device)
        print(json.dumps(row), flush=True)
        rows.append(row)
        if args.out:  # after every row: a run cut short by a time limit keeps what it measured
            args.out.write_text(json.dumps(rows, indent=1))

    timed = lambda fn: us_per_env_step(fn, data, models, substeps, args.unroll, n)  # noqa: E731
    for label in VARIANTS if args.variants is None else [v for v in VARIANTS if v in args.variants]:
        change = VARIANTS[label](env.mjx_model.opt)
        record(f"step, {label}", *timed(lambda m, d, c=change: mjx.step(m.replace(opt=m.opt.replace(**c)), d)))
    for k, name in enumerate(names, start=1):
        if name in args.cuts:
            record(f"through {name}", *timed(cut_step(k)))
    print("\n| row | us per env step | env-steps/s | compile [s] |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['row']} | {r['us_per_env_step']:.3f} | {r['env_steps_per_s']:,} | {r['compile_s']} |")


if __name__ == "__main__":
    main()
