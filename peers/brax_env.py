"""The env and the teacher as brax's training code takes them: `wrap_for_brax_training` is the `wrap_env_fn` of
`brax.training.agents.ppo.train` (and the already-wrapped env `agents.bc.train` asks for), `teacher_inference_fn` the
teacher of `agents.bc.train`.

The env ends and resets its own episodes (time limit, falls, map edge, curriculum, per-env maps), so the wrapper only
batches it: brax's EpisodeWrapper and AutoResetWrapper would count and reset a second time. brax's bookkeeping entry
`info["steps"]` mirrors the env's `info["step"]`; a value brax writes there (bc's `scramble_time`) is the env's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from brax.envs.wrappers.training import VmapWrapper

import envs
from common.errors import ConfigError
from teacher.checkpoint import Teacher


def brax_shim() -> None:
    """brax 0.14.2's trainers call `jax.device_put_replicated`, which jax 0.10 removed from its public API (the
    implementation stays in `jax._src.api`): put it back before calling them. The one shim of the project."""
    if not hasattr(jax, "device_put_replicated"):
        from jax._src import api

        jax.device_put_replicated = api.device_put_replicated


class BraxTrainingEnv(VmapWrapper):
    """A batch of envs as brax's trainers step them: reset from keys [n, 2], step actions [n, 12]. Adds the
    info entries brax's EpisodeWrapper would (`steps`, `episode_done`, `episode_metrics`: the totals of the
    episodes that ended at this step, which is where brax's logger reads them)."""

    BRAX_KEYS = ("steps", "episode_done", "episode_metrics")

    def reset(self, rng: jax.Array) -> envs.State:
        return self._mirror(jax.vmap(self.env.reset)(rng))

    def step(self, state: envs.State, action: jax.Array) -> envs.State:
        info = {k: v for k, v in state.info.items() if k not in self.BRAX_KEYS}
        info["step"] = state.info["steps"].astype(jnp.int32)
        return self._mirror(jax.vmap(self.env.step)(state.replace(info=info), action))

    def _mirror(self, state: envs.State) -> envs.State:
        m, dt = state.metrics, self.env.cfg.ctrl_dt
        episode = {
            "sum_reward": m["episode/return"],
            "length": m["episode/length_s"] / dt,
            "distance": m["episode/distance"],
            "fell": m["episode/fell"] * state.done,
            "level": m["episode/level"],
        }
        brax = {"steps": state.info["step"], "episode_done": state.done, "episode_metrics": episode}  # steps: int32
        return state.replace(info={**state.info, **brax})


def wrap_for_brax_training(
    env: envs.Go1Env,
    episode_length: int | None = None,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
    **_: Any,
) -> BraxTrainingEnv:
    """brax's `wrap_env_fn` signature: pass `episode_length=env.cfg.episode_steps`; the env randomizes itself."""
    if action_repeat != 1:
        raise ConfigError(f"action_repeat: the env steps at its own ctrl_dt; pass 1, got {action_repeat}")
    if randomization_fn is not None:
        raise ConfigError("randomization_fn: the env randomizes each episode itself (env.randomization); pass None")
    if episode_length is not None and episode_length != env.cfg.episode_steps:
        raise ConfigError(
            f"episode_length: the env's episodes are {env.cfg.episode_steps} steps (env.episode_s / env.ctrl_dt); "
            f"pass that or change env.episode_s, got {episode_length}"
        )
    return BraxTrainingEnv(env)


def teacher_inference_fn(teacher: Teacher) -> Callable[[dict[str, jax.Array], Any], tuple[jax.Array, dict]]:
    """The project's teacher as bc's `teacher_inference_fn`: its deterministic action from obs["privileged"], which
    is also the `loc` bc's loss matches (the teacher's actions are not tanh-squashed)."""

    def infer(obs: dict[str, jax.Array], key: Any = None) -> tuple[jax.Array, dict]:
        action, _ = teacher.policy_params(teacher.params, obs["privileged"])
        return action, {"loc": action, "scale": jnp.ones_like(action)}

    return infer
