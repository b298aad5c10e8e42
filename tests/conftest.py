"""Shared fixtures. MJX compiles slowly on CPU, so the env, its jitted functions and a short rollout are built
once per session and shared by every test that needs them."""

from __future__ import annotations

import os
import pathlib

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# JAX's persistent compilation cache, shared with the CLI subprocesses the tests start (they inherit the
# environment): the same smoke teacher compiled in a fixture then costs ~8 s instead of ~40 s in a subprocess.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
# XLA:CPU's classic emitters compile MJX programs in a third to a half less time (envs/xla_cpu.py); subprocesses
# inherit the flag.
from envs import xla_cpu  # noqa: E402

xla_cpu.use_classic_cpu_emitters()

import dataclasses  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import pytest  # noqa: E402

import envs  # noqa: E402

NUM_ENVS = 4


def smoke_config() -> envs.EnvConfig:
    """Small maps and short episodes; pushes every 0.5-1 s so a 2 s episode sees one."""
    cfg = envs.smoke()
    return dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, push_interval_s=(0.5, 1.0)))


@pytest.fixture(scope="session")
def env() -> envs.Go1Env:
    return envs.Go1Env(smoke_config())


@pytest.fixture(scope="session")
def batched(env: envs.Go1Env) -> dict:
    """jit(vmap(...)) of reset, reset_to and step for NUM_ENVS envs, compiled once."""
    return {
        "reset": jax.jit(jax.vmap(env.reset)),
        "reset_to": jax.jit(jax.vmap(env.reset_to)),
        "step": jax.jit(jax.vmap(env.step)),
    }


@pytest.fixture(scope="session")
def keys() -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(0), NUM_ENVS)


@pytest.fixture(scope="session")
def rollout(env: envs.Go1Env, batched: dict, keys: jax.Array) -> dict:
    """150 steps (longer than one 2 s episode) of random actions from a reset, every state kept on the host."""
    state = batched["reset"](keys)
    states = [state]
    key = jax.random.PRNGKey(1)
    for i in range(150):
        action = jax.random.uniform(jax.random.fold_in(key, i), (NUM_ENVS, env.action_size), minval=-1, maxval=1)
        state = batched["step"](state, action)
        states.append(jax.device_get(state))
    return {"states": states, "first": states[0]}


def all_types(level: int) -> tuple[jax.Array, jax.Array]:
    """Terrain type and level arrays that put the NUM_ENVS envs on different types."""
    return jnp.arange(NUM_ENVS, dtype=jnp.int32) * 2 % len(envs.TERRAIN_NAMES), jnp.full(NUM_ENVS, level, jnp.int32)
