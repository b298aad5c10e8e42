"""PPO for the privileged teacher: the pure, jit-compilable pieces (the loop that drives them: teacher/train.py).

`make_train(env, run)` returns pure `init(key) -> (TrainState, env State)` and
`update(TrainState, env State, key) -> (TrainState, env State, metrics)`; one update is

    COLLECT      lax.scan of unroll_length vectorised env steps (policy sampled on normalized obs)
    ADVANTAGES   GAE, bootstrapping time-outs from V(terminal obs) (teacher/losses.py)
    NORMALIZER   running statistics updated with the rollout's raw observations
    UPDATE       lax.scan over epochs of lax.scan over minibatches, adaptive learning rate by KL

"""

from __future__ import annotations

from collections.abc import Callable

import flax.struct
import jax
import jax.numpy as jnp
import optax
from brax.training import types as brax_types
from brax.training.acme import running_statistics

import envs
from common.metrics import summarize_rollout
from common.trees import all_finite
from teacher import losses, networks
from teacher.config import TeacherRun


@flax.struct.dataclass
class TrainState:
    """Everything that changes during training (besides the env state)."""

    params: networks.TeacherParams
    opt_state: optax.OptState
    learning_rate: jax.Array
    env_steps: jax.Array  # int32, wraps past 2**31: the loop counts updates * batch_size (kept: resume files hold it)
    updates: jax.Array  # int32: updates done


@flax.struct.dataclass
class Transition:
    """One vectorised env step as collected [B, ...] (stacked to [T, B, ...] by the scan): raw observations,
    so the update can normalize them with statistics that include this rollout."""

    obs: jax.Array  # raw privileged obs the action was taken in
    terminal_obs: jax.Array  # raw privileged obs at the end of an episode that ended at this step
    action: jax.Array
    reward: jax.Array
    done: jax.Array
    truncation: jax.Array


def make_optimizer(run: TeacherRun) -> optax.GradientTransformation:
    """Adam with global-norm clipping; the learning rate is a hyperparameter we set every minibatch."""
    p = run.ppo
    return optax.inject_hyperparams(
        lambda learning_rate: optax.chain(optax.clip_by_global_norm(p.max_grad_norm), optax.adam(learning_rate))
    )(learning_rate=p.learning_rate)


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, desired_kl: float, lowest: float = 1e-5) -> jax.Array:
    """rsl_rl's rule: /1.5 when KL > 2 desired, x1.5 when KL < desired / 2, kept in [lowest, 1e-2]."""
    lr = jnp.where(kl > 2.0 * desired_kl, lr / 1.5, jnp.where(kl < 0.5 * desired_kl, lr * 1.5, lr))
    return jnp.clip(lr, lowest, 1e-2)


def update_obs_stats(stats: networks.ObsStats, batch: jax.Array, std_min_value: float) -> networks.ObsStats:
    """brax's running-statistics update (Welford's, batch dims first) of the teacher's normalizer, converted to
    brax's state and back: networks.ObsStats keeps brax out of loading and running a teacher."""
    state = running_statistics.RunningStatisticsState(
        mean=stats.mean,
        std=stats.std,
        count=brax_types.UInt64(hi=stats.count.hi, lo=stats.count.lo),
        summed_variance=stats.summed_variance,
        std_eps=stats.std_eps,
    )
    new = running_statistics.update(state, batch, std_min_value=std_min_value)
    return networks.ObsStats(
        mean=new.mean,
        std=new.std,
        count=networks.Count(hi=new.count.hi, lo=new.count.lo),
        summed_variance=new.summed_variance,
        std_eps=new.std_eps,
    )


def make_train(env: envs.Go1Env, run: TeacherRun) -> tuple[Callable, Callable]:
    """Pure init and update functions for `run` on `env` (config closed over: compile-time constants)."""
    p = run.ppo
    sizes = env.obs_sizes
    net = networks.make_network(run.network, sizes["proprio"], env.action_size)
    optimizer = make_optimizer(run)
    reset = jax.vmap(env.reset)
    step = jax.vmap(env.step)
    minibatch = run.batch_size // p.num_minibatches

    def init(key: jax.Array) -> tuple[TrainState, envs.State]:
        k_net, k_env = jax.random.split(key)
        params = networks.init_params(net, k_net, sizes["privileged"])
        env_state = reset(jax.random.split(k_env, run.num_envs))
        ts = TrainState(
            params=params,
            opt_state=optimizer.init(params.network),
            learning_rate=jnp.float32(p.learning_rate),
            env_steps=jnp.int32(0),
            updates=jnp.int32(0),
        )
        return ts, env_state

    def policy_step(params: networks.TeacherParams, env_state: envs.State, key: jax.Array):
        raw = env_state.obs["privileged"]
        mean, log_std = net.apply(params.network, networks.normalize(params, raw), method=networks.ActorCritic.act)
        action = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        next_state = step(env_state, action)
        transition = Transition(
            obs=raw,
            terminal_obs=next_state.info["terminal_obs"]["privileged"],
            action=action,
            reward=next_state.reward * p.reward_scale,
            done=next_state.done,
            truncation=next_state.info["truncation"],
        )
        return next_state, transition

    def loss_fn(weights: dict, batch: losses.Batch) -> tuple[jax.Array, dict[str, jax.Array]]:
        mean, log_std, value, _ = net.apply(weights, batch.obs)
        log_prob = networks.gaussian_log_prob(mean, log_std, batch.action)
        entropy = networks.gaussian_entropy(log_std)
        loss, metrics = losses.ppo_loss(
            log_prob, value, entropy, batch, p.clip_epsilon, p.value_clip, p.value_coef, p.entropy_coef
        )
        kl = jnp.mean(networks.gaussian_kl(batch.old_mean, batch.old_log_std, mean, log_std))
        return loss, {**metrics, "loss/kl": kl}

    def sgd_step(carry: tuple, batch: losses.Batch) -> tuple[tuple, dict[str, jax.Array]]:
        weights, opt_state, lr = carry
        (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(weights, batch)
        if p.adaptive_lr:
            lr = adapt_learning_rate(lr, metrics["loss/kl"], p.desired_kl)
        opt_state.hyperparams["learning_rate"] = lr
        updates, opt_state = optimizer.update(grads, opt_state, weights)
        weights = optax.apply_updates(weights, updates)
        grad_norm = jnp.sqrt(sum(jnp.sum(jnp.square(g)) for g in jax.tree.leaves(grads)))
        return (weights, opt_state, lr), {**metrics, "optim/grad_norm": grad_norm}

    def update(ts: TrainState, env_state: envs.State, key: jax.Array):
        k_roll, k_perm = jax.random.split(key)

        # COLLECT TRAJECTORIES
        def body(state: envs.State, k: jax.Array):
            next_state, tr = policy_step(ts.params, state, k)
            return next_state, (tr, next_state.metrics)

        env_state, (traj, env_metrics) = jax.lax.scan(body, env_state, jax.random.split(k_roll, p.unroll_length))

        # UPDATE NORMALIZER with this rollout, then evaluate the pre-update networks under it: the "old"
        # policy of the ratio and the values of GAE then see exactly the inputs the update trains on.
        flat = lambda x: x.reshape((run.batch_size, *x.shape[2:]))  # noqa: E731
        normalizer = update_obs_stats(ts.params.normalizer, flat(traj.obs), std_min_value=1e-3)
        params = ts.params.replace(normalizer=normalizer)
        obs = networks.normalize(params, traj.obs)
        mean, log_std, value, _ = net.apply(params.network, obs)
        value_of = lambda raw: net.apply(  # noqa: E731
            params.network, networks.normalize(params, raw), method=networks.ActorCritic.value
        )
        last_value = value_of(env_state.obs["privileged"])

        # CALCULATE ADVANTAGES
        next_values = jnp.concatenate([value[1:], last_value[None]], axis=0)
        advantages, targets = losses.compute_gae(
            traj.reward,
            value,
            next_values,
            traj.done,
            traj.truncation,
            value_of(traj.terminal_obs),
            p.discount,
            p.gae_lambda,
        )

        # UPDATE NETWORK: epochs x minibatches over the flattened batch
        data = losses.Batch(
            obs=flat(obs),
            action=flat(traj.action),
            log_prob=flat(networks.gaussian_log_prob(mean, log_std, traj.action)),
            old_mean=flat(mean),
            old_log_std=flat(log_std),
            value=flat(value),
            advantage=flat(advantages),
            target=flat(targets),
        )

        def epoch(carry: tuple, k: jax.Array):
            perm = jax.random.permutation(k, run.batch_size)
            shuffled = jax.tree.map(lambda x: x[perm].reshape((p.num_minibatches, minibatch, *x.shape[1:])), data)
            return jax.lax.scan(sgd_step, carry, shuffled)

        carry = (ts.params.network, ts.opt_state, ts.learning_rate)
        (weights, opt_state, lr), sgd_metrics = jax.lax.scan(epoch, carry, jax.random.split(k_perm, p.num_epochs))

        ts = TrainState(
            params=networks.TeacherParams(network=weights, normalizer=normalizer),
            opt_state=opt_state,
            learning_rate=lr,
            env_steps=ts.env_steps + run.batch_size,
            updates=ts.updates + 1,
        )
        finite = all_finite(weights)
        metrics = {
            "finite": (finite & jnp.all(jnp.isfinite(sgd_metrics["loss/policy"]))).astype(jnp.float32),
            **summarize_rollout(env_metrics, traj.done, traj.reward),
            **jax.tree.map(jnp.mean, sgd_metrics),
            "optim/learning_rate": lr,
            "policy/std": jnp.mean(jnp.exp(log_std)),
            "value/mean": jnp.mean(value),
        }
        return ts, env_state, metrics

    return init, update
