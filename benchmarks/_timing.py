"""Shared timing helper for the throughput benchmarks: a jitted `lax.scan` of env steps, timed after warm-up."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


def env_steps_per_second(
    step: Callable[[Any, jax.Array], Any],
    state: Any,
    num_envs: int,
    action_size: int,
    unroll: int = 100,
    repeats: int = 3,
    key: jax.Array | None = None,
) -> tuple[float, float]:
    """Time `unroll` batched env steps under one jit with uniform random actions in [-1, 1].

    Returns (env-steps/s as the median over `repeats` timed calls, compile seconds). The first call compiles
    and is discarded; a second warm-up call absorbs any weak-type recompile.
    """
    key = jax.random.PRNGKey(0) if key is None else key

    @jax.jit
    def run(state: Any, key: jax.Array) -> tuple[Any, jax.Array]:
        def body(s: Any, k: jax.Array) -> tuple[Any, jax.Array]:
            a = jax.random.uniform(k, (num_envs, action_size), minval=-1.0, maxval=1.0)
            s = step(s, a)
            return s, jnp.mean(s.reward)

        state, rewards = jax.lax.scan(body, state, jax.random.split(key, unroll))
        return state, rewards

    t0 = time.perf_counter()
    state, r = run(state, key)
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t0
    state, r = run(state, jax.random.fold_in(key, 1))
    jax.block_until_ready(r)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        state, r = run(state, jax.random.fold_in(key, i + 2))
        jax.block_until_ready(r)
        times.append(time.perf_counter() - t0)
    times.sort()
    return num_envs * unroll / times[len(times) // 2], compile_s
