"""A batch of env states survives essential_state -> restore_state exactly: stepping on gives the same result."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import envs

pytestmark = pytest.mark.slow


def test_restored_state_steps_identically(env: envs.Go1Env, batched: dict, rollout: dict) -> None:
    state = rollout["states"][60]
    restored = jax.jit(env.restore_state)(env.essential_state(state))
    np.testing.assert_array_equal(np.asarray(env.terrain_heights(restored)), np.asarray(env.terrain_heights(state)))
    action = jax.random.uniform(jax.random.PRNGKey(7), (state.obs["proprio"].shape[0], env.action_size))
    a, b = batched["step"](state, action), batched["step"](restored, action)
    for x, y in zip(
        jax.tree.leaves((a.obs, a.reward, a.done, a.data.qpos)), jax.tree.leaves((b.obs, b.reward, b.done, b.data.qpos))
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
