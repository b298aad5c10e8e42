"""rsl_rl's VecEnv over the MJX env, so rsl_rl's own runners (OnPolicyRunner, DistillationRunner) train on it.

Observation groups (a TensorDict over the envs): "policy" the proprioception a blind student sees, "privileged" the
teacher's input (proprio slices first, then the privileged ones) and "critic" the same privileged observation for a
value function. Arrays cross between JAX and torch by DLPack (no host copy on the GPU); the state is never donated, so
a TensorDict rsl_rl still holds stays valid. Each env resets itself when its episode ends (the MJX env's auto-reset,
with its curriculum and per-env maps, as in the project's own training); `get_observations` never resets anything.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

import envs
from common import configio
from envs.config import EnvConfig

LOGGED = ("episode/return", "episode/length_s", "episode/distance", "episode/fell", "episode/level")


def to_torch(x: jax.Array) -> torch.Tensor:
    """A JAX array as a torch tensor on the same device, sharing its memory (DLPack)."""
    return torch.from_dlpack(x)


def to_jax(x: torch.Tensor) -> jax.Array:
    """A torch tensor as a JAX array on the same device, sharing its memory where the layout allows (DLPack)."""
    return jnp.from_dlpack(x.detach().contiguous())


class RslVecEnv(VecEnv):
    """`num_envs` MJX envs of config `cfg` stepping in lockstep, as rsl_rl's VecEnv."""

    def __init__(self, cfg: EnvConfig, num_envs: int, seed: int = 0) -> None:
        self.env = envs.Go1Env(cfg)
        self.num_envs = num_envs
        self.num_actions = self.env.action_size
        self.max_episode_length = cfg.episode_steps
        self.cfg = configio.to_dict(cfg)
        self._step = jax.jit(self._step_fn)
        self._set_steps = jax.jit(lambda state, steps: state.replace(info={**state.info, "step": steps}))
        self.state = jax.jit(jax.vmap(self.env.reset))(jax.random.split(jax.random.PRNGKey(seed), num_envs))
        self.device = str(to_torch(self.state.reward).device)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps of each env's current episode [num_envs] (a copy: assign to change them)."""
        return to_torch(self.state.info["step"]).clone()

    @episode_length_buf.setter
    def episode_length_buf(self, steps: torch.Tensor) -> None:
        # rsl_rl's `learn(init_at_random_ep_len=True)` spreads the episodes' ends this way.
        self.state = self._set_steps(self.state, to_jax(steps.to(torch.int32)))

    def get_observations(self) -> TensorDict:
        return self._groups(self.state.obs)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        self.state, logged = self._step(self.state, to_jax(actions.to(torch.float32)))
        info = self.state.info
        extras = {
            "time_outs": to_torch(info["truncation"]) > 0.5,
            "final_obs": self._groups(info["terminal_obs"]),
            "log": {f"/{k}": to_torch(v) for k, v in logged.items()},
        }
        return self._groups(self.state.obs), to_torch(self.state.reward), to_torch(self.state.done), extras

    def terrain(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Each env's terrain type and curriculum level [num_envs] (what a resumed run must restart on)."""
        return to_torch(self.state.info["terrain_type"]).clone(), to_torch(self.state.info["terrain_level"]).clone()

    def restart_on(self, terrain_type: torch.Tensor, level: torch.Tensor, seed: int) -> None:
        """Start every env afresh on the given terrain types and curriculum levels: a resumed run keeps its
        curriculum instead of starting again at level 0..max_init_level (tensors on any device: they are moved to
        the env's, as a checkpoint's terrain loads on the CPU)."""
        keys = jax.random.split(jax.random.PRNGKey(seed), self.num_envs)
        types, levels = (to_jax(x.to(device=self.device, dtype=torch.int32)) for x in (terrain_type, level))
        self.state = jax.jit(jax.vmap(self.env.reset_to))(keys, types, levels)

    def _step_fn(self, state: envs.State, actions: jax.Array) -> tuple[envs.State, dict[str, jax.Array]]:
        state = jax.vmap(self.env.step)(state, actions)
        ended = jnp.maximum(jnp.sum(state.done), 1.0)
        # Means over the episodes that ended this step (NaN-free: 0 when none did); `episode/fell` is per step.
        logged = {k: jnp.sum(state.metrics[k] * state.done) / ended for k in LOGGED}
        logged["terrain_level"] = jnp.mean(state.info["terrain_level"].astype(jnp.float32))
        return state, logged

    def _groups(self, obs: dict[str, jax.Array]) -> TensorDict:
        privileged = to_torch(obs["privileged"])
        return TensorDict(
            {"policy": to_torch(obs["proprio"]), "privileged": privileged, "critic": privileged},
            batch_size=[self.num_envs],
            device=privileged.device,
        )
