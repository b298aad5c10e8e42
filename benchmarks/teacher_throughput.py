"""End-to-end PPO env-steps/s (rollout + update): our teacher at its default config, and in the same process
MuJoCo Playground's brax PPO on Go1JoystickRoughTerrain (impl="jax") at Playground's published config.

Ours: `teacher.train.make_train` at TeacherRun() defaults (4096 envs x 24 steps, 5 epochs x 4 minibatches,
height scan and per-env maps included), timed over `--updates` updates after two warm-up updates.
Playground: `brax.training.agents.ppo.train` with locomotion_params' Go1 settings (8192 envs, batch 256 x 32
minibatches x unroll 20, 4 updates per batch, networks 512-256-128), `run_evals=False`. Its throughput is
measured from the env-step counter and `training/walltime` between the last two progress reports (after
compilation). brax's own `training/sps` is kept beside it but overcounts: brax 0.14.2 multiplies each epoch's
steps by `num_resets_per_eval` (10 here) although the epoch ran only its own steps (ppo/train.py,
`training_epoch_with_timing`).
brax 0.14.2 calls `jax.device_put_replicated`, removed in jax 0.10: restored from `jax._src.api` here, in the
benchmark only.

Usage: python benchmarks/teacher_throughput.py [--updates 20] [--baseline-steps 40000000]
       [--physics 0.005,3 0.01,1 0.01,1,8] [--epochs 5 0]
"""

from __future__ import annotations

import argparse
import functools
import json
import pathlib
import sys
import time

import jax

sys.path[:0] = [
    str(pathlib.Path(__file__).parent),
    str(pathlib.Path(__file__).parents[1]),
]  # + the repo root (no install needed)


def ours(
    updates: int, num_envs: int, physics: tuple[float, int, int | None] | None = None, epochs: int | None = None
) -> dict:
    """Our PPO at the default TeacherRun, with `num_envs` envs (0: the default) and `physics` = (timestep,
    knee_condim, max_contact_points or None for the config's) (None: the default PhysicsConfig), and `epochs`
    passes of SGD per batch (None: the config's; 0: none, so the update is the rollout, GAE and the normalizer:
    the difference of the two rates prices the SGD)."""
    import dataclasses

    import envs
    from teacher.config import TeacherRun, validate
    from teacher.ppo import make_train

    run = TeacherRun()
    if num_envs:
        run = dataclasses.replace(run, num_envs=num_envs)
    if physics:
        ts, condim, mcp = physics
        mcp = run.env.physics.max_contact_points if mcp is None else mcp
        p = dataclasses.replace(run.env.physics, timestep=ts, knee_condim=condim, max_contact_points=mcp)
        run = dataclasses.replace(run, env=dataclasses.replace(run.env, physics=p))
    run = validate(run)
    if epochs is not None:  # after validate, which (rightly, for training) asks for at least one epoch
        run = dataclasses.replace(run, ppo=dataclasses.replace(run.ppo, num_epochs=epochs))
    env = envs.Go1Env(run.env)
    init, update = make_train(env, run)
    t0 = time.perf_counter()
    ts, es = jax.jit(init)(jax.random.PRNGKey(0))
    update = jax.jit(update, donate_argnums=(0, 1))
    for i in range(2):  # compile + weak-type settle
        ts, es, m = update(ts, es, jax.random.PRNGKey(i))
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(updates):
        ts, es, m = update(ts, es, jax.random.PRNGKey(100 + i))
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    return {
        "system": "lbc-quadruped teacher PPO",
        "num_envs": run.num_envs,
        "timestep": run.env.physics.timestep,
        "knee_condim": run.env.physics.knee_condim,
        "max_contact_points": run.env.physics.max_contact_points,
        "num_epochs": run.ppo.num_epochs,
        "env_steps_per_s": round(updates * run.batch_size / dt),
        "compile_and_2_updates_s": round(compile_s, 1),
    }


def playground(num_timesteps: int, num_envs: int) -> dict:
    """Playground's config at 8192 envs; smaller counts (CPU checks) shrink the batch to match."""
    from jax._src import api as _jax_api

    jax.device_put_replicated = _jax_api.device_put_replicated  # brax 0.14.2 on jax >= 0.10 (benchmark only)
    from _playground import go1_joystick
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from mujoco_playground._src.locomotion.go1 import randomize
    from mujoco_playground._src.wrapper import wrap_for_brax_training

    env = go1_joystick("rough_terrain")
    reports: list[tuple[int, float, float]] = []  # (env steps, training walltime [s], brax's training/sps)
    t0 = time.perf_counter()
    ppo.train(
        environment=env,
        num_timesteps=num_timesteps,
        num_evals=3,
        run_evals=False,
        episode_length=1000,
        normalize_observations=True,
        unroll_length=20,
        num_minibatches=32,
        num_updates_per_batch=4,
        discounting=0.97,
        learning_rate=3e-4,
        entropy_cost=1e-2,
        num_envs=num_envs,
        batch_size=num_envs // 32,  # 256 at 8192 envs: 32 minibatches of it cover every env once
        max_grad_norm=1.0,
        num_resets_per_eval=10,
        reward_scaling=1.0,
        action_repeat=1,
        wrap_env_fn=wrap_for_brax_training,
        randomization_fn=randomize.domain_randomize,
        network_factory=functools.partial(
            ppo_networks.make_ppo_networks,
            policy_hidden_layer_sizes=(512, 256, 128),
            value_hidden_layer_sizes=(512, 256, 128),
            policy_obs_key="state",
            value_obs_key="privileged_state",
        ),
        progress_fn=lambda step, m: reports.append(
            (int(step), float(m.get("training/walltime", 0.0)), float(m.get("training/sps", 0.0)))
        ),
    )
    (s0, w0, _), (s1, w1, brax_sps) = reports[-2], reports[-1]
    return {
        "system": "playground Go1JoystickRoughTerrain brax PPO (impl=jax)",
        "num_epochs": 4,  # num_updates_per_batch above
        "num_envs": num_envs,
        "env_steps_per_s": round((s1 - s0) / (w1 - w0)),
        "brax_reported_sps": round(brax_sps),
        "total_s": round(time.perf_counter() - t0, 1),
    }


def _physics(spec: str) -> tuple[float, int, int | None]:
    """Parse "0.01,1" or "0.01,1,8" into (timestep, knee_condim, max_contact_points or None)."""
    parts = spec.split(",")
    if len(parts) not in (2, 3):
        raise ValueError(spec)
    return float(parts[0]), int(parts[1]), int(parts[2]) if len(parts) == 3 else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--num-envs", type=int, default=0, help="ours; 0 = the default config's")
    parser.add_argument("--baseline-steps", type=int, default=40_000_000, help="0 skips the baseline")
    parser.add_argument("--baseline-envs", type=int, default=8192)
    parser.add_argument(
        "--physics",
        nargs="+",
        default=[""],
        help='ours at each "TIMESTEP,KNEE_CONDIM[,MAX_CONTACT_POINTS]" physics (e.g. 0.005,3 0.01,1,8; default: '
        "the config's; without MAX_CONTACT_POINTS the config's, 0 = no limit)",
    )
    parser.add_argument(
        "--epochs",
        type=int,
        nargs="+",
        default=[None],
        help="ours at each number of SGD epochs per batch (default: the config's; 0: rollout + GAE only)",
    )
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write all rows as JSON here")
    args = parser.parse_args()
    if any(e is not None and e < 0 for e in args.epochs):
        parser.error(f"--epochs must be >= 0, got {args.epochs}")
    try:  # parse every variant before the first one spends minutes compiling and training
        variants = [_physics(v) if v else None for v in args.physics]
    except ValueError:  # _physics raises it for a wrong field count too
        raise SystemExit(
            "--physics: expected TIMESTEP,KNEE_CONDIM[,MAX_CONTACT_POINTS] such as 0.01,1 or 0.01,1,8, "
            f"got {args.physics}"
        ) from None
    rows = []
    for physics in variants:
        for epochs in args.epochs:
            rows.append(ours(args.updates, args.num_envs, physics, epochs))
            print(json.dumps(rows[-1]), flush=True)
    if args.baseline_steps:
        rows.append(playground(args.baseline_steps, args.baseline_envs))
        print(json.dumps(rows[-1]), flush=True)
        for r in rows[:-1]:
            r["ratio_ours_over_playground"] = round(r["env_steps_per_s"] / rows[-1]["env_steps_per_s"], 2)
    device = jax.devices()[0].device_kind
    print(f"\ndevice: {device}\n| system | physics | envs | epochs | env-steps/s | ratio |\n|---|---|---|---|---|---|")
    for r in rows:
        physics = "Playground's"
        if "timestep" in r:
            cap = f", max {r['max_contact_points']} contacts per condim" if r["max_contact_points"] else ""
            physics = f"{1e3 * r['timestep']:g} ms, knee condim {r['knee_condim']}{cap}"
        ratio = r.get("ratio_ours_over_playground", "")
        cells = (r["system"], physics, r["num_envs"], r["num_epochs"], f"{r['env_steps_per_s']:,}", ratio)
        print("| " + " | ".join(map(str, cells)) + " |")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
