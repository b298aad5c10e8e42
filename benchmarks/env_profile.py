"""Where an env step's time goes: the full env and its physics alone, at one env count, in one process.

Rows, at the config's physics or `--timestep` (each a jitted `lax.scan` of `unroll` steps with uniform random
actions, median of 3 timed calls):
  env, map bank              the default env (terrain.bank_size > 0: resets draw maps from a bank)
  env, fresh map per reset   terrain.bank_size = 0: every reset generates its map (under vmap: every env, every
                             step, because auto-reset is a select)
  env, feet only             the default env with physics.knee_contacts = False (a different robot: only the
                             feet touch the terrain)
  env, condim-1 knees        the default env with physics.knee_condim = 1 (frictionless knee contacts: 1
                             constraint row each instead of 4)
  env, no contact cap        the default env with physics.max_contact_points = 0 (every sphere keeps MJX's
                             4 contact slots: 32, not the default's 8 deepest per contact dimension)
  env without X              the default env with one non-physics part removed, to price it (not a usable env):
                             `height scan` (zeros), `terrain checks` (trunk/hip/shank depths: zeros), `resampling
                             reset` (every reset returns one cached episode start, as brax's AutoResetWrapper does)
  physics, per-env models    only the substeps of `mjx.step`, each env with its own map and DR parameters
                             (the terrain mix, then flat ground)
  physics, one shared model  flat ground, one unbatched model (no DR)
  physics, feet only         the shared model with the knee bumpers' terrain contact turned off
  physics, condim-1 knees    the shared model with frictionless knee contacts
  physics, no contact cap    the shared model without the contact cap
The differences price the parts: the env minus physics is observation, reward, geometric checks and reset;
per-env minus shared is the cost of batching the model; knees off is the price of the 4 extra sphere-terrain pairs,
condim-1 knees what of it is their constraint rows, no cap what the inactive duplicate contacts cost.
The shared-model rows use flat ground so that every env's start height matches the one map.

Usage: python benchmarks/env_profile.py --num-envs 8192 --unroll 50     # GPU
       JAX_PLATFORMS=cpu python benchmarks/env_profile.py --num-envs 64 --unroll 10
       python benchmarks/env_profile.py --num-envs 8192 --unroll 50 --timestep 0.01 --quick   # GPU, the parts only
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
from collections.abc import Callable

import jax
import jax.numpy as jnp
from mujoco import mjx

sys.path[:0] = [
    str(pathlib.Path(__file__).parent),
    str(pathlib.Path(__file__).parents[1]),
]  # + the repo root (no install needed)
from _timing import env_steps_per_second  # noqa: E402

import envs  # noqa: E402


@dataclasses.dataclass
class PhysicsState:
    """Just enough of a State for `env_steps_per_second` (it averages `reward`)."""

    data: mjx.Data
    reward: jax.Array


jax.tree_util.register_dataclass(PhysicsState, data_fields=["data", "reward"], meta_fields=[])


def physics_step(env: envs.Go1Env):
    """One control step of physics only, `step(state, action, model)`: PD targets, `substeps` x mjx.step."""
    pose = jnp.asarray(env.default_pose)

    def step(s: PhysicsState, action: jax.Array, m: mjx.Model) -> PhysicsState:
        d = s.data.replace(ctrl=pose + env.cfg.action_scale * action)
        d = jax.lax.fori_loop(0, env.cfg.substeps, lambda _, x: mjx.step(m, x), d)
        return PhysicsState(d, d.qpos[2])

    return step


def without_parts(env: envs.Go1Env) -> dict[str, Callable]:
    """Batched steps of `env` with one non-physics part replaced by a constant while the step is traced (the
    patches are undone when tracing ends, so each compiled program keeps its own)."""
    from envs import go1_env, observations, robot

    def traced_with(patches: dict[tuple[object, str], Callable]) -> Callable:
        batched = jax.vmap(env.step)

        def step(state, action):
            saved = {(obj, name): getattr(obj, name) for obj, name in patches}
            try:
                for (obj, name), fn in patches.items():
                    setattr(obj, name, fn)
                return batched(state, action)
            finally:
                for (obj, name), fn in saved.items():
                    setattr(obj, name, fn)

        return step

    n_scan = env.cfg.height_scan_x[2] * env.cfg.height_scan_y[2]
    cached = jax.jit(env._new_episode)(jax.random.PRNGKey(1), jnp.int32(0), jnp.int32(0))
    return {
        "height scan": traced_with({(observations, "height_scan"): lambda xp, cfg, h, pos, yaw: jnp.zeros(n_scan)}),
        "terrain checks": traced_with(
            {
                (go1_env.geometry, "shank_depth"): lambda xp, cfg, h, p, m: jnp.full(12, -1.0),
                (go1_env.geometry, "body_depth"): lambda xp, cfg, h, q: jnp.full(len(robot.BODY_POINTS), -1.0),
            }
        ),
        "resampling reset": traced_with({(env, "_new_episode"): lambda key, terrain_type, level: cached}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--unroll", type=int, default=50)
    parser.add_argument("--timestep", type=float, default=None, help="physics.timestep [s] (default: the config's)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="only the default env, its 'env without X' rows and its physics (per-env models, mix)",
    )
    parser.add_argument("--out", type=pathlib.Path, default=None)
    args = parser.parse_args()
    n, device = args.num_envs, jax.devices()[0].device_kind
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    rows = []

    def record(label: str, sps: float, compile_s: float, **extra: object) -> None:
        row = {"part": label, "num_envs": n, "env_steps_per_s": round(sps), "compile_s": round(compile_s, 1)}
        row.update(extra, device=device)
        print(json.dumps(row), flush=True)
        rows.append(row)

    cfg = envs.rough()
    if args.timestep:
        cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, timestep=args.timestep))
    fresh_cfg = dataclasses.replace(cfg, terrain=dataclasses.replace(cfg.terrain, bank_size=0))
    feet_cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, knee_contacts=False))
    condim1_cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, knee_condim=1))
    uncapped_cfg = dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, max_contact_points=0))
    variants = (
        ("env, map bank", cfg),
        ("env, fresh map per reset", fresh_cfg),
        ("env, feet only", feet_cfg),
        ("env, condim-1 knees", condim1_cfg),
        ("env, no contact cap", uncapped_cfg),
    )
    built = {}
    for label, c in variants[:1] if args.quick else variants:
        env = built[label] = envs.Go1Env(c)
        state = jax.jit(jax.vmap(env.reset))(keys)
        record(label, *env_steps_per_second(jax.vmap(env.step), state, n, env.action_size, unroll=args.unroll))
    env = built["env, map bank"]
    mix = jax.jit(jax.vmap(env.reset))(keys)
    for part, step in without_parts(env).items():
        record(f"env without {part}", *env_steps_per_second(step, mix, n, env.action_size, unroll=args.unroll))

    step = physics_step(env)
    batched = jax.vmap(step)

    def per_env(c: _Carry, a: jax.Array) -> _Carry:
        return _Carry(batched(c.state, a, c.models), c.models)

    def per_env_row(label: str, state: envs.State) -> None:
        models = jax.jit(jax.vmap(env._model))(state.info)
        carry = _Carry(PhysicsState(state.data, jnp.zeros(n)), models)
        record(label, *env_steps_per_second(per_env, carry, n, env.action_size, unroll=args.unroll))

    per_env_row("physics, per-env models (mix)", mix)
    if args.quick:
        return report(rows, device, args.out)
    flat = jax.jit(jax.vmap(env.reset_to))(keys, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    per_env_row("physics, per-env models (flat)", flat)
    ps = PhysicsState(flat.data, jnp.zeros(n))
    flat_map = env._elevation(jax.tree.map(lambda x: x[0], flat.info))
    shared = env.mjx_model.replace(hfield_data=flat_map)
    on = lambda m: jax.vmap(lambda s, a: step(s, a, m))  # noqa: E731  (one unbatched model for every env)
    record(
        "physics, one shared model",
        *env_steps_per_second(on(shared), ps, n, env.action_size, unroll=args.unroll),
        ncon=int(env._data0._impl.contact.dist.shape[0]),
        nefc=int(env._data0._impl.efc_J.shape[0]),
    )
    for label, variant in (
        ("physics, feet only", "env, feet only"),
        ("physics, condim-1 knees", "env, condim-1 knees"),
        ("physics, no contact cap", "env, no contact cap"),
    ):
        model = built[variant].mjx_model.replace(hfield_data=flat_map)
        d0 = mjx.make_data(model, impl="jax")
        data = jax.vmap(lambda q, d0=d0: d0.replace(qpos=q))(flat.data.qpos)
        record(
            label,
            *env_steps_per_second(on(model), PhysicsState(data, jnp.zeros(n)), n, env.action_size, args.unroll),
            ncon=int(d0._impl.contact.dist.shape[0]),
            nefc=int(d0._impl.efc_J.shape[0]),
        )
    report(rows, device, args.out)


def report(rows: list[dict], device: str, out: pathlib.Path | None) -> None:
    if out:
        out.write_text(json.dumps(rows, indent=1))
    print(f"\ndevice: {device}\n| part | envs | env-steps/s |\n|---|---|---|")
    for r in rows:
        print(f"| {r['part']} | {r['num_envs']} | {r['env_steps_per_s']:,} |")


@dataclasses.dataclass
class _Carry:
    """Physics state with the per-env models carried beside it (so they are batched like the data)."""

    state: PhysicsState
    models: mjx.Model

    @property
    def reward(self) -> jax.Array:
        return self.state.reward


jax.tree_util.register_dataclass(_Carry, data_fields=["state", "models"], meta_fields=[])


if __name__ == "__main__":
    main()
