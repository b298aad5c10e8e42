"""PPO numerics: generalized advantage estimation with correct time-out bootstrapping, and the clipped loss.

Why not brax's `compute_gae`: it zeroes the advantage of truncated transitions instead of bootstrapping them
from the value of the terminal observation; here a time-out bootstraps from V(terminal obs) and a fall cuts the
return (the distinction Playground #305 and purejaxrl #20 are about).
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    dones: jax.Array,
    truncations: jax.Array,
    terminal_values: jax.Array,
    discount: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Advantages and value targets, time-major [T, B].

    Args:
      rewards: r_t.
      values: V(s_t).
      next_values: V(s_{t+1}) where s_{t+1} is the observation returned by step t (after an auto-reset, the
        first observation of the next episode, which must not be bootstrapped from).
      dones: 1 where the episode ended at step t (fall or time-out).
      truncations: 1 where it ended by a time-out (or map edge): bootstrap from the terminal observation.
      terminal_values: V(terminal obs of step t); only read where truncations = 1.

    delta_t = r_t + gamma * [(1 - done_t) V(s_{t+1}) + trunc_t V(s_T)] - V(s_t)
    A_t     = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}
    """
    bootstrap = (1.0 - dones) * next_values + truncations * terminal_values
    deltas = rewards + discount * bootstrap - values

    def backward(carry: jax.Array, x: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        delta, done = x
        adv = delta + discount * gae_lambda * (1.0 - done) * carry
        return adv, adv

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(deltas[0]), (deltas, dones), reverse=True)
    return advantages, advantages + values


@flax.struct.dataclass
class Batch:
    """One minibatch of flattened transitions."""

    obs: jax.Array  # [N, obs] normalized privileged obs
    action: jax.Array  # [N, A]
    log_prob: jax.Array  # [N] under the behaviour policy
    old_mean: jax.Array  # [N, A]
    old_log_std: jax.Array  # [N, A]
    value: jax.Array  # [N] V(s) at collection
    advantage: jax.Array  # [N]
    target: jax.Array  # [N] value target


def ppo_loss(
    new_log_prob: jax.Array,
    new_value: jax.Array,
    entropy: jax.Array,
    batch: Batch,
    clip_epsilon: float,
    value_clip: bool,
    value_coef: float,
    entropy_coef: float,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Clipped surrogate + value loss - entropy bonus, with per-minibatch advantage normalization."""
    adv = (batch.advantage - batch.advantage.mean()) / (batch.advantage.std() + 1e-8)
    ratio = jnp.exp(new_log_prob - batch.log_prob)
    surrogate = jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_epsilon, 1.0 + clip_epsilon) * adv)
    policy_loss = -surrogate.mean()
    v_err = jnp.square(new_value - batch.target)
    if value_clip:
        clipped = batch.value + jnp.clip(new_value - batch.value, -clip_epsilon, clip_epsilon)
        v_err = jnp.maximum(v_err, jnp.square(clipped - batch.target))
    value_loss = v_err.mean()
    entropy_mean = entropy.mean()
    loss = policy_loss + value_coef * value_loss - entropy_coef * entropy_mean
    metrics = {
        "loss/policy": policy_loss,
        "loss/value": value_loss,
        "loss/entropy": entropy_mean,
        "loss/clip_fraction": jnp.mean(jnp.abs(ratio - 1.0) > clip_epsilon),
    }
    return loss, metrics
