"""PPO fine-tuning of a distilled student (DAgger -> RL): the pure, jit-compilable pieces.

The actor is the student (proprio history -> action mean) with a learned state-independent std; the critic is
the teacher's value function on the privileged observation, warm-started from the teacher's weights and its
frozen normalizer (an asymmetric actor-critic: the critic may see what the actor cannot). One update is

    COLLECT      lax.scan of unroll_length env steps, the student's action sampled; the teacher labels each state
    ADVANTAGES   GAE with time-outs bootstrapped from V(terminal obs) (teacher/losses.py)
    UPDATE       epochs x minibatches of PPO's clipped loss + bc_coef ||mu - a_teacher||^2, adaptive learning rate;
                 during the first critic_warmup updates only the critic learns

The history windows are rebuilt per minibatch from the rollout's frames (student/buffer.py `windows`), never
stored: a 1 s window per step would be 50x the frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax

import envs
from common.metrics import summarize_rollout
from common.trees import all_finite
from student import buffer as buffer_lib
from student import networks
from student.config import FinetuneRun
from student.dagger import RolloutState
from teacher import Teacher, losses
from teacher import networks as teacher_networks
from teacher.ppo import adapt_learning_rate


@flax.struct.dataclass
class ActorCriticParams:
    actor: networks.StudentParams  # the student's weights and frozen proprio statistics
    log_std: jax.Array  # [A]
    critic: dict  # the teacher's network weights: only its value path is used (and moves)


@flax.struct.dataclass
class TrainState:
    params: ActorCriticParams
    opt_state: tuple[optax.OptState, optax.OptState]  # (actor and its std, critic): Adam states of their own
    learning_rate: jax.Array
    updates: jax.Array  # int32


@flax.struct.dataclass
class Minibatch:
    """Flattened transitions: PPO's (its obs the critic's input, normalized by the teacher's statistics), the
    teacher's action labels, and the (env, step) indices the actor's input windows are rebuilt from."""

    ppo: losses.Batch
    teacher_action: jax.Array  # [N, A]
    env: jax.Array  # [N] int32
    step: jax.Array  # [N] int32


@dataclass(frozen=True)
class FinetuneFns:
    init: Callable  # (student params, key) -> (TrainState, RolloutState)
    update: Callable  # (TrainState, RolloutState, key) -> (TrainState, RolloutState, metrics)
    collect: Callable  # (params, RolloutState, key) -> (RolloutState, per-step outputs [T, B, ...], Segments)
    actor_mean: Callable  # (student params, Segments, env [N], step [N]) -> the actor's mean on the rebuilt windows


def make_finetune(
    env: envs.Go1Env, teacher: Teacher, student_net: networks.Student, history_len: int, run: FinetuneRun
) -> FinetuneFns:
    f, p = run.finetune, teacher.run.ppo
    apply = networks.make_apply(student_net)
    critic_net = teacher_networks.make_network(teacher.run.network, env.obs_sizes["proprio"], env.action_size)
    reset, step = jax.vmap(env.reset), jax.vmap(env.step)
    batch_size = run.num_envs * f.unroll_length
    minibatch = batch_size // f.num_minibatches
    log_min_std = math.log(f.min_std)
    optimizer = optax.inject_hyperparams(
        lambda learning_rate: optax.chain(optax.clip_by_global_norm(f.max_grad_norm), optax.adam(learning_rate))
    )(learning_rate=f.learning_rate)

    def value(critic: dict, obs: jax.Array) -> jax.Array:
        return critic_net.apply(critic, obs, method=teacher_networks.ActorCritic.value)

    def critic_input(raw: jax.Array) -> jax.Array:
        return teacher_networks.normalize(teacher.params, raw)

    def clamp(log_std: jax.Array, like: jax.Array) -> jax.Array:
        return jnp.broadcast_to(jnp.maximum(log_std, log_min_std), like.shape)

    def init(actor: networks.StudentParams, key: jax.Array) -> tuple[TrainState, RolloutState]:
        params = ActorCriticParams(
            actor=actor,
            log_std=jnp.full(env.action_size, math.log(f.init_std), jnp.float32),
            critic=teacher.params.network,
        )
        weights = (params.actor.network, params.log_std, params.critic)
        state = reset(jax.random.split(key, run.num_envs))
        rs = RolloutState(
            env=state,
            history=jnp.repeat(state.obs["proprio"][:, None], history_len, axis=1),
            episode_step=jnp.zeros(run.num_envs, jnp.int32),
        )
        opt_state = (optimizer.init(weights[:2]), optimizer.init(weights[2]))
        ts = TrainState(params, opt_state, jnp.float32(f.learning_rate), jnp.int32(0))
        return ts, rs

    def collect(params: ActorCriticParams, rs: RolloutState, key: jax.Array):
        def body(carry: RolloutState, k: jax.Array):
            mean, _ = apply(params.actor, carry.history)
            log_std = clamp(params.log_std, mean)
            action = mean + jnp.exp(log_std) * jax.random.normal(k, mean.shape)
            raw = carry.env.obs["privileged"]
            a_teacher, _ = teacher.policy_params(teacher.params, raw)
            nxt = step(carry.env, action)
            done = nxt.done > 0
            out = {
                "frame": nxt.obs["proprio"],
                "episode_step": carry.episode_step,
                "critic_obs": critic_input(raw),
                "terminal_obs": critic_input(nxt.info["terminal_obs"]["privileged"]),
                "action": action,
                "mean": mean,
                "log_std": log_std,
                "teacher_action": a_teacher,
                "reward": nxt.reward * p.reward_scale,
                "done": nxt.done,
                "truncation": nxt.info["truncation"],
                "metrics": nxt.metrics,
            }
            carry = RolloutState(
                env=nxt,
                history=networks.push_frame(carry.history, nxt.obs["proprio"], done),
                episode_step=jnp.where(done, 0, carry.episode_step + 1),
            )
            return carry, out

        prefix = rs.history
        rs, out = jax.lax.scan(body, rs, jax.random.split(key, f.unroll_length))
        no_latent = jnp.zeros((f.unroll_length, run.num_envs, 0))  # (the update needs the windows only)
        no_priority = jnp.zeros((f.unroll_length, run.num_envs))
        segments = buffer_lib.from_rollout(
            prefix, out["frame"], out["episode_step"], out["teacher_action"], no_latent, no_priority
        )
        return rs, out, segments

    def update(ts: TrainState, rs: RolloutState, key: jax.Array):
        k_roll, k_perm = jax.random.split(key)
        params = ts.params
        rs, out, segments = collect(params, rs, k_roll)

        last_value = value(params.critic, critic_input(rs.env.obs["privileged"]))
        values = value(params.critic, out["critic_obs"])
        next_values = jnp.concatenate([values[1:], last_value[None]], axis=0)
        advantages, targets = losses.compute_gae(
            out["reward"],
            values,
            next_values,
            out["done"],
            out["truncation"],
            value(params.critic, out["terminal_obs"]),
            p.discount,
            p.gae_lambda,
        )
        t_idx, e_idx = jnp.meshgrid(jnp.arange(f.unroll_length), jnp.arange(run.num_envs), indexing="ij")
        flat = lambda x: x.reshape((batch_size, *x.shape[2:]))  # noqa: E731  [T, B, ...] -> [T*B, ...]
        ppo = losses.Batch(
            obs=flat(out["critic_obs"]),
            action=flat(out["action"]),
            log_prob=flat(teacher_networks.gaussian_log_prob(out["mean"], out["log_std"], out["action"])),
            old_mean=flat(out["mean"]),
            old_log_std=flat(out["log_std"]),
            value=flat(values),
            advantage=flat(advantages),
            target=flat(targets),
        )
        data = Minibatch(ppo=ppo, teacher_action=flat(out["teacher_action"]), env=flat(e_idx), step=flat(t_idx))
        actor_on = (ts.updates >= f.critic_warmup).astype(jnp.float32)
        stats = params.actor

        def loss_of(weights: tuple, mb: Minibatch):
            actor_weights, log_std, critic = weights
            return _loss(stats.replace(network=actor_weights), log_std, critic, segments, mb, actor_on)

        def adam(grads: Any, state: optax.OptState, weights: Any, lr: jax.Array) -> tuple[Any, optax.OptState]:
            state.hyperparams["learning_rate"] = lr
            updates, state = optimizer.update(grads, state, weights)
            return optax.apply_updates(weights, updates), state

        def sgd_step(carry: tuple, mb: Minibatch):
            weights, (actor_state, critic_state), lr = carry
            (_, metrics), grads = jax.value_and_grad(loss_of, has_aux=True)(weights, mb)
            adapted = adapt_learning_rate(lr, metrics["loss/kl"], f.desired_kl, f.min_learning_rate)
            lr = jnp.where(actor_on > 0, adapted, lr)
            critic, critic_state = adam(grads[2], critic_state, weights[2], lr)
            # The actor's Adam state stands still through the critic's warm-up (its step count too: a count run
            # up on zero gradients would make the first real steps up to 2x too large, by bias correction).
            moved = adam(grads[:2], actor_state, weights[:2], lr)
            actor, actor_state = jax.tree.map(lambda new, old: jnp.where(actor_on > 0, new, old), moved,
                                              (weights[:2], actor_state))  # fmt: skip
            return ((*actor, critic), (actor_state, critic_state), lr), metrics

        def epoch(carry: tuple, k: jax.Array):
            perm = jax.random.permutation(k, batch_size)
            shuffled = jax.tree.map(lambda x: x[perm].reshape((f.num_minibatches, minibatch, *x.shape[1:])), data)
            return jax.lax.scan(sgd_step, carry, shuffled)

        weights = (params.actor.network, params.log_std, params.critic)
        carry = (weights, ts.opt_state, ts.learning_rate)
        (weights, opt_state, lr), sgd_metrics = jax.lax.scan(epoch, carry, jax.random.split(k_perm, f.num_epochs))
        actor_weights, log_std, critic = weights
        new = ActorCriticParams(actor=params.actor.replace(network=actor_weights), log_std=log_std, critic=critic)
        metrics = {
            "finite": (all_finite(weights) & jnp.all(jnp.isfinite(sgd_metrics["loss/policy"]))).astype(jnp.float32),
            **summarize_rollout(out["metrics"], out["done"], out["reward"]),
            **jax.tree.map(jnp.mean, sgd_metrics),
            "optim/learning_rate": lr,
            "policy/std": jnp.mean(jnp.exp(jnp.maximum(log_std, log_min_std))),
            "value/mean": jnp.mean(values),
            "optim/actor_on": actor_on,
        }
        return TrainState(new, opt_state, lr, ts.updates + 1), rs, metrics

    def _loss(actor: networks.StudentParams, log_std, critic, segments, mb: Minibatch, actor_on: jax.Array):
        mean = actor_mean(actor, segments, mb.env, mb.step)
        log_std = clamp(log_std, mean)
        old = mb.ppo
        new_value = value(critic, old.obs)
        log_prob = teacher_networks.gaussian_log_prob(mean, log_std, old.action)
        entropy = teacher_networks.gaussian_entropy(log_std)
        ppo, metrics = losses.ppo_loss(
            log_prob, new_value, entropy, old, f.clip_epsilon, p.value_clip, f.value_coef, f.entropy_coef
        )
        bc = jnp.mean(jnp.sum(jnp.square(mean - mb.teacher_action), axis=-1))
        value_part = f.value_coef * metrics["loss/value"]
        # warm-up (actor_on = 0): the value loss alone, so the actor's and the std's gradients are zero
        loss = value_part + actor_on * (ppo - value_part + f.bc_coef * bc)
        kl = jnp.mean(teacher_networks.gaussian_kl(old.old_mean, old.old_log_std, mean, log_std))
        return loss, {**metrics, "loss/bc": bc, "loss/kl": kl}

    def actor_mean(actor: networks.StudentParams, segments: buffer_lib.Segments, env_idx: jax.Array, t: jax.Array):
        return apply(actor, buffer_lib.windows(segments, env_idx, t, history_len))[0]

    return FinetuneFns(init=init, update=update, collect=collect, actor_mean=actor_mean)
