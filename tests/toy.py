"""A tiny pure-JAX env with the Go1 env's interface, for learning tests that must pass in seconds on a CPU.

The agent must output the action `target`, which only the privileged observation shows (the proprio part is
noise), so a policy can only solve it through the privileged encoder; brax's `envs/fast.py` plays this role
for brax. Episodes last `episode_steps` and end by truncation, keeping the terminal observation.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

import envs
from envs.go1_env import State


class ToyEnv:
    """Match a hidden target action; reward = 1 - mean squared error, per step."""

    def __init__(self, proprio_size: int = 6, action_size: int = 3, episode_steps: int = 16) -> None:
        self.proprio_size = proprio_size
        self._action_size = action_size
        self.episode_steps = episode_steps
        self.obs_sizes = {"proprio": proprio_size, "privileged": proprio_size + action_size}
        self.cfg = envs.smoke()  # (DAgger's task rollout reads its control period)

    @property
    def action_size(self) -> int:
        return self._action_size

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        return {k: (n,) for k, n in self.obs_sizes.items()}

    def _obs(self, key: jax.Array, target: jax.Array) -> dict[str, jax.Array]:
        proprio = jax.random.normal(key, (self.proprio_size,))
        return {"proprio": proprio, "privileged": jnp.concatenate([proprio, target])}

    def reset(self, key: jax.Array) -> State:
        k_target, k_obs, k_next = jax.random.split(key, 3)
        target = jax.random.uniform(k_target, (self._action_size,), minval=-1.0, maxval=1.0)
        obs = self._obs(k_obs, target)
        info: dict[str, Any] = {
            "key": k_next,
            "target": target,
            "step": jnp.int32(0),
            "truncation": jnp.float32(0.0),
            "terminal_obs": obs,
        }
        zero = jnp.float32(0.0)
        return State(
            data=jnp.zeros(()),
            obs=obs,
            reward=zero,
            done=zero,
            metrics={"episode/return": zero, "episode/fell": zero},
            info=info,
        )

    def step(self, state: State, action: jax.Array) -> State:
        info = state.info
        key, k_obs, k_reset = jax.random.split(info["key"], 3)
        reward = 1.0 - jnp.mean(jnp.square(action - info["target"]))
        steps = info["step"] + 1
        done = steps >= self.episode_steps
        obs = self._obs(k_obs, info["target"])
        fresh = self.reset(k_reset)
        select = lambda a, b: jnp.where(done, a, b)  # noqa: E731
        next_info = {
            "key": key,
            "target": select(fresh.info["target"], info["target"]),
            "step": select(jnp.int32(0), steps),
            "truncation": done.astype(jnp.float32),
            "terminal_obs": obs,
        }
        next_obs = jax.tree.map(select, fresh.obs, obs)
        return State(
            data=state.data,
            obs=next_obs,
            reward=reward,
            done=done.astype(jnp.float32),
            metrics={"episode/return": reward, "episode/fell": jnp.float32(0.0)},
            info=next_info,
        )
