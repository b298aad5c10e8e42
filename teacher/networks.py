"""Teacher networks (flax): privileged encoder -> latent z, policy on [clean proprio, z], critic on everything.

Observations are normalized with running statistics before they enter any network; the statistics live in
`TeacherParams.normalizer` and are saved with every checkpoint. PPO updates them with brax's acme
`running_statistics` (teacher/ppo.py); their state here is `ObsStats`, a pytree of the same fields, so loading a
teacher and running it (the CPU evaluation, the student's labels) never imports brax, which imports mujoco.mjx.

`obs["privileged"]` starts with the clean proprioceptive slices (envs/observations.py layout); the encoder
sees the rest (base velocity, height scan, contacts, friction, push, randomization parameters).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import flax.linen as nn
import flax.struct
import jax
import jax.numpy as jnp

from teacher.config import NetworkConfig


class MLP(nn.Module):
    """ELU MLP (legged_gym's activation) with a linear output layer scaled by `out_scale` at init."""

    hidden: Sequence[int]
    out: int
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden:
            x = nn.elu(nn.Dense(h)(x))
        init = nn.initializers.variance_scaling(self.out_scale**2, "fan_in", "truncated_normal")
        return nn.Dense(self.out, kernel_init=init)(x)


class ActorCritic(nn.Module):
    """The teacher: `__call__` gives (action mean, log std, value, latent) from a normalized privileged obs."""

    cfg: NetworkConfig
    proprio_size: int
    action_size: int

    def setup(self) -> None:
        c = self.cfg
        self.encoder = MLP(c.encoder_hidden, c.latent_size)
        # A small output layer starts the policy near the standing pose (cleanrl's 0.01 actor-head init).
        self.policy = MLP(c.policy_hidden, self.action_size, out_scale=0.01)
        self.critic = MLP(c.critic_hidden, 1)
        self.log_std = self.param("log_std", lambda _: jnp.full(self.action_size, math.log(c.init_std), jnp.float32))

    def latent(self, obs: jax.Array) -> jax.Array:
        """z [..., latent_size] from the privileged part of a normalized obs."""
        return self.encoder(obs[..., self.proprio_size :])

    def act(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Action mean and log std."""
        z = self.latent(obs)
        mean = self.policy(jnp.concatenate([obs[..., : self.proprio_size], z], axis=-1))
        log_std = jnp.maximum(self.log_std, jnp.log(self.cfg.min_std))
        return mean, jnp.broadcast_to(log_std, mean.shape)

    def value(self, obs: jax.Array) -> jax.Array:
        """V(obs) [...]."""
        return self.critic(obs)[..., 0]

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        mean, log_std = self.act(obs)
        return mean, log_std, self.value(obs), self.latent(obs)


@flax.struct.dataclass
class Count:
    """A sample count as two uint32 halves (brax's `UInt64`: counts past 2**32 without jax_enable_x64)."""

    hi: jax.Array
    lo: jax.Array


@flax.struct.dataclass
class ObsStats:
    """Running mean and std of the privileged observation: brax's `RunningStatisticsState` field for field, in
    its order (its static `mode` aside: Welford's, brax's default), so checkpoints written with brax's state
    restore into it unchanged and teacher/ppo.py converts between the two for brax's update."""

    mean: jax.Array
    std: jax.Array
    count: Count
    summed_variance: jax.Array
    std_eps: jax.Array


@flax.struct.dataclass
class TeacherParams:
    """Everything a trained teacher needs at inference: network weights and observation statistics."""

    network: dict
    normalizer: ObsStats


def make_network(cfg: NetworkConfig, proprio_size: int, action_size: int) -> ActorCritic:
    """The flax module for a given layout."""
    return ActorCritic(cfg=cfg, proprio_size=proprio_size, action_size=action_size)


def init_params(net: ActorCritic, key: jax.Array, obs_size: int) -> TeacherParams:
    """Fresh weights and empty (count 0) normalizer statistics."""
    weights = net.init(key, jnp.zeros((1, obs_size)))
    return TeacherParams(network=weights, normalizer=init_obs_stats(obs_size))


def init_obs_stats(obs_size: int) -> ObsStats:
    """brax's `running_statistics.init_state` for a float32 vector of `obs_size` (mean 0, std 1, count 0).

    std_eps is a float32 array where brax leaves a Python float, which jit makes a weakly typed leaf; a resumed
    run reads it back strongly typed, so its update's signature differed and missed JAX's persistent compilation
    cache (33 s of compiling on a 2-core CPU). Strong from the start."""
    return ObsStats(
        mean=jnp.zeros((obs_size,), jnp.float32),
        std=jnp.ones((obs_size,), jnp.float32),
        count=Count(hi=jnp.uint32(0), lo=jnp.uint32(0)),
        summed_variance=jnp.zeros((obs_size,), jnp.float32),
        std_eps=jnp.zeros((), jnp.float32),
    )


def normalize(params: TeacherParams, obs: jax.Array) -> jax.Array:
    """Standardize with the running statistics, clipped to +-5 std (brax's default clip is off; rsl_rl clips):
    `running_statistics.normalize`'s arithmetic, so the same program as when brax computed it."""
    stats = params.normalizer
    return jnp.clip((obs - stats.mean) / stats.std, -5.0, 5.0)


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, x: jax.Array) -> jax.Array:
    """log N(x; mean, exp(log_std)) summed over the last axis."""
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * jnp.log(2.0 * jnp.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of a diagonal Gaussian, summed over the last axis."""
    return jnp.sum(log_std + 0.5 * jnp.log(2.0 * jnp.pi * jnp.e), axis=-1)


def gaussian_kl(mean0: jax.Array, log_std0: jax.Array, mean1: jax.Array, log_std1: jax.Array) -> jax.Array:
    """KL(N0 || N1) summed over the last axis (rsl_rl's adaptive-lr statistic)."""
    var0, var1 = jnp.exp(2 * log_std0), jnp.exp(2 * log_std1)
    return jnp.sum(log_std1 - log_std0 + (var0 + jnp.square(mean0 - mean1)) / (2.0 * var1) - 0.5, axis=-1)
