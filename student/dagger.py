"""DAgger distillation of the privileged teacher into a proprioceptive student.

    pi_1 <- student init;  D <- {}
    for i = 1..N:
        roll out, per env and step, the teacher's action with probability beta_i, else the student's   COLLECT
        label every visited state with the teacher's action and latent (from obs["privileged"])       (same scan)
            (and with network.aux_targets: slices of obs["privileged"] or the env's state targets)
        l_i(pi_i) on D_i before fitting (the on-policy loss)                                           SCORE
        D <- D U D_i (device-resident frames; reservoir beyond capacity)                               AGGREGATE
        pi_{i+1} <- fit on all of D: ||a_s - a_t||^2 + lambda ||z_hat - z||^2 (+ eta ||theta - theta_i||^2)  FIT
            (frames drawn uniformly, or with dagger.priority by how far pi_j's action was from the label in D_j)
            (+ mu ||y_hat - y||^2 on the auxiliary targets)
        score pi_{i+1} on held-out frames and on a held-out task rollout (student alone)                EVALUATE
    best of pi_1..pi_{N+1} by the task rollout (score_batch iterates per vmapped rollout; the teacher's own
    rollout of the same start sets the bar for each command class, judged as the CPU suite does) -> best/;
    pi_{N+1} -> final/; the loss matrix L[i, j] of iterate j on D_i -> the empirical regret curve
    (student/no_regret.py).

`make_dagger(env, teacher, run)` returns the pure, jittable pieces (collect, fit, dataset loss, task rollout);
student/train.py's `run(cfg)` is the one impure loop around them, student/resume.py saves and restores its
state, student/report.py picks the best iterate and writes the summary.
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
from envs import observations
from student import buffer as buffer_lib
from student import networks, segments
from student.config import DaggerConfig, StudentRun
from teacher import Teacher

LOSS_FRAMES = 16384  # frames (drawn with replacement) behind each on-policy and held-out loss
SCORE = "task/reward_per_step"  # metrics of the held-out task rollout that pick the best iterate ...
FALLS = "task/falls_per_minute"  # ... (falls per env-minute of the rollout; student/report.py best_iterate)


@flax.struct.dataclass
class RolloutState:
    """The envs and each env's proprio history (carried across iterations)."""

    env: envs.State
    history: jax.Array  # [B, H, P] raw proprio, oldest first; the last frame is the current observation
    episode_step: jax.Array  # [B] steps since the current episode began


@flax.struct.dataclass
class FitState:
    params: networks.StudentParams
    opt_state: optax.OptState


@dataclass(frozen=True)
class DaggerFns:
    """The pure pieces of one DAgger run (config closed over)."""

    init: Callable
    collect: Callable
    fit: Callable
    dataset_loss: Callable
    task_rollout: Callable
    split: Callable
    n_train: int  # envs whose frames are trained on; the rest are held out
    label_size: int  # width of a frame's latent label: the teacher's latent, then the auxiliary targets
    fit_bfloat16: bool  # whether fit's SGD steps compute in bfloat16 (dagger.fit_dtype, `auto` resolved)


def check_teacher_matches_env(teacher: Teacher, env_cfg: envs.EnvConfig, path: str) -> None:
    """The teacher's saved observation layout must be the env's: a mismatch is a clear error, not a bad loss."""
    expected = observations.layout_record(env_cfg)
    if teacher.layout != expected:
        raise SystemExit(
            f"student: teacher {path} was trained on privileged layout {teacher.layout['privileged']} but the env "
            f"produces {expected['privileged']}; distil in the teacher's own env config"
        )


def learning_rate(d: DaggerConfig, sgd_steps: int) -> float | optax.Schedule:
    """dagger.learning_rate, or its cosine decay to final_lr_fraction of it over every iteration's fit (the count
    lives in the optimizer's state, so it carries across fits and resumes)."""
    if d.final_lr_fraction >= 1.0:
        return d.learning_rate
    return optax.cosine_decay_schedule(d.learning_rate, d.iterations * sgd_steps, alpha=d.final_lr_fraction)


def module_labels(weights: dict) -> dict:
    """The student's weights with every leaf replaced by its module's name ("encoder" or "head")."""
    return {"params": {name: jax.tree.map(lambda _, n=name: n, sub) for name, sub in weights["params"].items()}}


def fit_in_bfloat16(fit_dtype: str, backend: str) -> bool:
    """Whether the fit computes in bfloat16: dagger.fit_dtype, `auto` resolved by the JAX backend."""
    return fit_dtype == "bfloat16" or (fit_dtype == "auto" and backend != "cpu")


def make_dagger(
    env: envs.Go1Env, teacher: Teacher, run: StudentRun, layout: Callable[[Any, int], Any] = lambda tree, n: tree
) -> DaggerFns:
    """`layout(tree, n)` lays out arrays whose leading axis has n rows inside the programs (common/sharding.py
    `constrain` over several devices: a fit's minibatch and the task rollout's envs split over them)."""
    d, n = run.dagger, run.network
    h, proprio = n.history_len, env.obs_sizes["proprio"]
    net = networks.make_network(n, teacher.run.network, env.action_size, env.cfg)
    apply = networks.make_apply(net)
    half = fit_in_bfloat16(d.fit_dtype, jax.default_backend())
    fit_apply = networks.make_apply(net, jnp.bfloat16) if half else apply  # (the SGD steps only)
    n_hold = int(math.ceil(d.holdout_fraction * run.num_envs))
    n_train = run.num_envs - n_hold
    frames_per_iteration = n_train * d.rollout_length
    sgd_steps = max(1, int(math.ceil(d.num_epochs * frames_per_iteration / d.minibatch_size)))
    optimizer = optax.chain(optax.clip_by_global_norm(d.max_grad_norm), optax.adam(learning_rate(d, sgd_steps)))
    if n.freeze_head:  # the head keeps the teacher's weights; only the encoder learns (RMA's second phase)
        optimizer = optax.multi_transform({"encoder": optimizer, "head": optax.set_to_zero()}, module_labels)
    reset, step = jax.vmap(env.reset), jax.vmap(env.step)
    teacher_infer = teacher.policy_params
    latent_size, aux = teacher.run.network.latent_size, n.aux_targets

    def target(name: str, state: envs.State) -> jax.Array:
        if name in observations.STATE_TARGETS:
            return env.state_target(name, state)
        return state.obs["privileged"][..., observations.slice_of(env.cfg, "privileged", name)]

    def latent_label(z: jax.Array, state: envs.State) -> jax.Array:
        """The teacher's latent, then the auxiliary targets of the state (privileged slices or state targets)."""
        return jnp.concatenate([z, *(target(name, state) for name in aux)], axis=-1) if aux else z

    def fresh_rollout(key: jax.Array, num_envs: int) -> RolloutState:
        state = reset(jax.random.split(key, num_envs))
        history = jnp.repeat(state.obs["proprio"][:, None], h, axis=1)
        return RolloutState(env=state, history=history, episode_step=jnp.zeros(num_envs, jnp.int32))

    def init(key: jax.Array) -> tuple[FitState, RolloutState]:
        k_net, k_env = jax.random.split(key)
        params = networks.init_params(net, k_net, proprio, teacher.params, n.head_from_teacher)
        return FitState(params=params, opt_state=optimizer.init(params.network)), fresh_rollout(k_env, run.num_envs)

    def collect(
        params: networks.StudentParams, rs: RolloutState, key: jax.Array, beta_i: jax.Array
    ) -> tuple[RolloutState, buffer_lib.Segments, dict[str, jax.Array]]:
        """T steps of the beta-mixture; every visited state labelled by the teacher."""

        def body(carry: RolloutState, k: jax.Array):
            k_mix, k_noise = jax.random.split(k)
            a_teacher, z_teacher = teacher_infer(teacher.params, carry.env.obs["privileged"])
            a_own, _ = apply(params, carry.history)
            a_student = a_own + d.student_noise * jax.random.normal(k_noise, a_own.shape)
            use_teacher = jax.random.bernoulli(k_mix, beta_i, (a_student.shape[0],))
            action = jnp.where(use_teacher[:, None], a_teacher, a_student)
            next_env = step(carry.env, action)
            done = next_env.done > 0
            frame = next_env.obs["proprio"]
            nxt = RolloutState(
                env=next_env,
                history=networks.push_frame(carry.history, frame, done),
                episode_step=jnp.where(done, 0, carry.episode_step + 1),
            )
            out = {
                "action": a_teacher,
                "latent": latent_label(z_teacher, carry.env),
                "priority": jnp.sum(jnp.square(a_own - a_teacher), axis=-1),  # the iterate's error here
                "episode_step": carry.episode_step,
                "frame": frame,
                "teacher_acted": use_teacher.astype(jnp.float32),
                "reward": next_env.reward,
                "done": next_env.done,
                "metrics": next_env.metrics,
            }
            return nxt, out

        prefix = rs.history
        rs, out = jax.lax.scan(body, rs, jax.random.split(key, d.rollout_length))
        segments = buffer_lib.from_rollout(
            prefix, out["frame"], out["episode_step"], out["action"], out["latent"], out["priority"]
        )
        metrics = {
            **summarize_rollout(out["metrics"], out["done"], out["reward"]),
            "rollout/teacher_action_fraction": jnp.mean(out["teacher_acted"]),
        }
        return rs, segments, metrics

    def split(segments: buffer_lib.Segments) -> tuple[buffer_lib.Segments, buffer_lib.Segments]:
        """Train envs [0, n_train) and held-out envs [n_train, B) (fixed: the same envs every iteration)."""
        return jax.tree.map(lambda x: x[:n_train], segments), jax.tree.map(lambda x: x[n_train:], segments)

    def imitation_loss(
        weights: dict, params: networks.StudentParams, windows: jax.Array, a: jax.Array, z: jax.Array, forward=apply
    ):
        action, z_hat = forward(params.replace(network=weights), windows)
        sq = lambda x, y: jnp.mean(jnp.sum(jnp.square(x - y), axis=-1))  # noqa: E731
        loss_a, loss_z = sq(action, a), sq(z_hat[..., :latent_size], z[..., :latent_size])
        loss_aux = sq(z_hat[..., latent_size:], z[..., latent_size:]) if aux else jnp.float32(0.0)
        loss = loss_a + d.latent_coef * loss_z + (d.aux_coef * loss_aux if aux else 0.0)
        return loss, (loss_a, loss_z, loss_aux)

    def dataset_loss(params: networks.StudentParams, data: buffer_lib.Buffer, key: jax.Array, num: int) -> jax.Array:
        """Imitation loss of `params` on `num` frames sampled uniformly from `data`."""
        w, a, z = buffer_lib.sample(data, key, num, h)
        return imitation_loss(params.network, params, w, a, z)[0]

    def fit(fs: FitState, data: buffer_lib.Buffer, key: jax.Array) -> tuple[FitState, dict[str, jax.Array]]:
        """sgd_steps Adam steps on minibatches drawn from all of D (uniformly, or by the collecting iterates'
        disagreement under dagger.priority), warm-started from pi_i."""
        anchor = fs.params.network
        weights_d = buffer_lib.priority_weights(data, d.priority) if d.priority > 0 else None

        def loss_fn(weights: dict, w: jax.Array, a: jax.Array, z: jax.Array):
            loss, aux = imitation_loss(weights, fs.params, w, a, z, fit_apply)
            if d.proximal_coef > 0:
                sq = sum(jnp.sum(jnp.square(x - y)) for x, y in zip(jax.tree.leaves(weights), jax.tree.leaves(anchor)))
                loss = loss + d.proximal_coef * sq
            return loss, aux

        def sgd(carry: tuple, k: jax.Array):
            weights, opt_state = carry
            w, a, z = layout(buffer_lib.sample(data, k, d.minibatch_size, h, weights_d), d.minibatch_size)
            (loss, (loss_a, loss_z, loss_aux)), grads = jax.value_and_grad(loss_fn, has_aux=True)(weights, w, a, z)
            updates, opt_state = optimizer.update(grads, opt_state, weights)
            return (optax.apply_updates(weights, updates), opt_state), (loss, loss_a, loss_z, loss_aux)

        (weights, opt_state), (loss, loss_a, loss_z, loss_aux) = jax.lax.scan(
            sgd, (fs.params.network, fs.opt_state), jax.random.split(key, sgd_steps)
        )
        last = max(1, sgd_steps // 4)  # the last quarter of the steps: the loss the iterate ends with
        metrics = {
            "loss/train": jnp.mean(loss[-last:]),
            "loss/train_action": jnp.mean(loss_a[-last:]),
            "loss/train_latent": jnp.mean(loss_z[-last:]),
            **({"loss/train_aux": jnp.mean(loss_aux[-last:])} if aux else {}),
        }
        if weights_d is not None:  # how much of D the weights use (1: uniform)
            metrics["fit/priority_effective_share"] = buffer_lib.effective_share(weights_d, data.size)
        return FitState(params=fs.params.replace(network=weights), opt_state=opt_state), metrics

    def scoring_start(key: jax.Array, num_envs: int) -> tuple[RolloutState, jax.Array]:
        """Fresh envs driven by the CPU suite's commands, one class per env (student/segments.py), their first
        observation and history showing them; and each env's class [B]."""
        state = reset(jax.random.split(key, num_envs))
        index = segments.classes(num_envs)
        cmd = segments.commands_for(env.cfg.commands, index, observations.yaw_of(jnp, state.data.qpos[:, 3:7]))
        obs = {k: v.at[:, observations.slice_of(env.cfg, k, "command")].set(cmd.value) for k, v in state.obs.items()}
        state = state.replace(obs=obs, info={**state.info, "command": cmd})
        history = jnp.repeat(obs["proprio"][:, None], h, axis=1)
        return RolloutState(env=state, history=history, episode_step=jnp.zeros(num_envs, jnp.int32)), index

    def task_rollout(params: networks.StudentParams, key: jax.Array, teacher_acts: jax.Array) -> dict[str, jax.Array]:
        """The student alone (deterministic) from fixed initial states, each env given one of the CPU suite's
        commands: the task metrics that pick the best, and per command class the share of envs whose first
        episode passed as a suite episode does (student/segments.py). With `teacher_acts` (a bool) the teacher
        drives instead: the same starts and commands, its own scores."""
        rs, index = scoring_start(key, d.eval_envs)
        rs = layout(rs, d.eval_envs)
        dt, resample = env.cfg.ctrl_dt, int(round(env.cfg.commands.resample_s / env.cfg.ctrl_dt))

        def body(carry: tuple[RolloutState, segments.Sums, jax.Array, jax.Array], t: jax.Array):
            rs, sums, counting, success = carry
            action, _ = apply(params, rs.history)
            action = jnp.where(teacher_acts, teacher_infer(teacher.params, rs.env.obs["privileged"])[0], action)
            nxt = step(rs.env, action)
            done = nxt.done > 0
            # the base after the step (before it where the env was reset: the state it ended in is gone)
            qpos = jnp.where(done[:, None], rs.env.data.qpos, nxt.data.qpos)
            qvel = jnp.where(done[:, None], rs.env.data.qvel, nxt.data.qvel)
            sums = segments.add(sums, counting, qpos, qvel, rs.env.info["command"], dt)
            # an env's first episode ends at a reset, at its command's resample or with the rollout; later ones
            # (commands drawn as in training) are not judged
            ended = counting & (done | (nxt.info["step"] % resample == 0) | (t == d.eval_steps - 1))
            success = jnp.where(ended, segments.passed(sums, done & (nxt.metrics["episode/fell"] > 0)), success)
            rs = RolloutState(nxt, networks.push_frame(rs.history, nxt.obs["proprio"], done), rs.episode_step)
            return (rs, sums, counting & ~ended, success), (nxt.reward, nxt.done, nxt.metrics)

        false = jnp.zeros(d.eval_envs, bool)
        carry = (rs, segments.zeros(d.eval_envs), ~false, false)
        (_, _, _, success), (reward, done, metrics) = jax.lax.scan(body, carry, jnp.arange(d.eval_steps))
        summary = summarize_rollout(metrics, done, reward)
        out = {f"task/{k.split('/')[-1]}": v for k, v in summary.items() if not k.startswith("reward/")}
        minutes = d.eval_envs * d.eval_steps * env.cfg.ctrl_dt / 60.0
        out[FALLS] = jnp.sum(metrics["episode/fell"] * done) / minutes
        return {**out, **segments.class_success(success, index)}

    return DaggerFns(
        init=init,
        collect=collect,
        fit=fit,
        dataset_loss=dataset_loss,
        task_rollout=task_rollout,
        split=split,
        n_train=n_train,
        label_size=latent_size + sum(networks.aux_size(name, env.cfg) for name in aux),
        fit_bfloat16=half,
    )


def segment_buffer(segments: buffer_lib.Segments) -> buffer_lib.Buffer:
    """A full buffer holding exactly these segments (to score a loss on one iteration's data)."""
    s = segments.frames.shape[0]
    return buffer_lib.Buffer(data=segments, size=jnp.int32(s), seen=jnp.int32(s))
