"""PPO for the privileged teacher: pure, jit-compiled updates driven by one thin impure loop.

`make_train(env, run)` returns pure `init(key) -> (TrainState, env State)` and
`update(TrainState, env State, key) -> (TrainState, env State, metrics)`; one update is

    COLLECT      lax.scan of unroll_length vectorised env steps (policy sampled on normalized obs)
    ADVANTAGES   GAE, bootstrapping time-outs from V(terminal obs) (teacher/losses.py)
    NORMALIZER   running statistics updated with the rollout's raw observations
    UPDATE       lax.scan over epochs of lax.scan over minibatches, adaptive learning rate by KL

`run(cfg)` is the only function with side effects (logging, progress bar, checkpoints, timing); it is NOT
jittable.
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
import time
from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics

import envs
from envs import configio, curriculum
from teacher import checkpoint, losses, networks
from teacher.config import TeacherRun, smoke, validate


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


def adapt_learning_rate(lr: jax.Array, kl: jax.Array, desired_kl: float) -> jax.Array:
    """rsl_rl's rule: /1.5 when KL > 2 desired, x1.5 when KL < desired / 2, kept in [1e-5, 1e-2]."""
    lr = jnp.where(kl > 2.0 * desired_kl, lr / 1.5, jnp.where(kl < 0.5 * desired_kl, lr * 1.5, lr))
    return jnp.clip(lr, 1e-5, 1e-2)


def summarize_rollout(metrics: dict[str, jax.Array], dones: jax.Array, rewards: jax.Array) -> dict[str, jax.Array]:
    """Per-step metrics averaged over [T, B]; episode metrics averaged over the episodes that ended."""
    n_done = jnp.sum(dones)
    out = {"env/reward_per_step": jnp.mean(rewards), "env/episodes": n_done}
    for k, v in metrics.items():
        if k.startswith("episode/"):
            out[k] = jnp.sum(v * dones) / jnp.maximum(n_done, 1.0)
        else:
            out[k] = jnp.mean(v)
    return out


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
        env_state = reset(jax.random.split(k_env, p.num_envs))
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
        normalizer = running_statistics.update(ts.params.normalizer, flat(traj.obs), std_min_value=1e-3)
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
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(weights)]))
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


# ---------------------------------------------------------------------------------------------------------
# The impure loop


class MetricsLog:
    """CSV (one row per logged update, columns fixed by the first row) and TensorBoard, side by side."""

    def __init__(self, run_dir: pathlib.Path, resume: bool, last_update: int = 0, last_steps: int = 0) -> None:
        from tensorboardX import SummaryWriter

        self.csv_path = run_dir / "metrics.csv"
        self.columns: list[str] | None = None
        if resume and self.csv_path.is_file():
            # Rows logged after the checkpoint the run resumes from are logged again by the resumed run: drop them.
            with open(self.csv_path, newline="") as f:
                rows = list(csv.reader(f))
            self.columns = rows[0] if rows else None
            if self.columns and "update" in self.columns:
                kept = self._rows_up_to(rows, self.columns.index("update"), last_update)
                if len(kept) < len(rows) - 1:
                    tmp = self.csv_path.with_name(f".{self.csv_path.name}.tmp")
                    with open(tmp, "w", newline="") as f:
                        csv.writer(f).writerows([self.columns, *kept])
                    tmp.replace(self.csv_path)
        elif self.csv_path.exists():
            self.csv_path.unlink()
        # TensorBoard hides a resumed run's earlier events past its checkpoint the same way (steps are env steps)
        self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=last_steps + 1 if resume else None)

    @staticmethod
    def _rows_up_to(rows: list[list[str]], u: int, last_update: int) -> list[list[str]]:
        """The data rows of updates <= last_update, the last row of each update (an earlier stopped run's
        repeats are dropped); rows cut short by a kill mid-append are skipped."""
        by_update: dict[float, list[str]] = {}
        for r in rows[1:]:
            try:
                update = float(r[u])
            except (IndexError, ValueError):
                continue
            if update <= last_update and len(r) == len(rows[0]):
                by_update[update] = r
        return sorted(by_update.values(), key=lambda r: float(r[u]))

    def write(self, row: dict[str, float]) -> None:
        if self.columns is None:
            self.columns = list(row)
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(c, "") for c in self.columns])
        step = int(row["env_steps"])
        for k, v in row.items():
            if k != "env_steps":
                self.tb.add_scalar(k, v, step)
        self.tb.flush()


# Fields a resumed run may change: how long it runs, where it lives and how often it logs; nothing that
# changes what an update computes.
RESUMABLE_CHANGES = ("resume", "max_minutes", "total_steps", "run_dir", "log_every", "checkpoint_every")


def resolve(run: TeacherRun) -> TeacherRun:
    """Apply the --smoke preset and validate."""
    return validate(smoke(run) if run.smoke else run)


def _resume_template(ts: TrainState, env_state: envs.State, env: envs.Go1Env) -> dict[str, Any]:
    return {"train_state": ts, "env_state": env.essential_state(env_state), "key": jax.random.PRNGKey(0)}


def run(cfg: TeacherRun) -> pathlib.Path:
    """Train a teacher; returns the final checkpoint's path. NOT a pure function."""
    cfg = resolve(cfg)
    run_dir = pathlib.Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if not cfg.resume:
        checkpoint.require_new_run(run_dir, ("LATEST", "checkpoint_*"))
    env = envs.Go1Env(cfg.env)
    init, update = make_train(env, cfg)
    init_jit = jax.jit(init)
    update_jit = jax.jit(update, donate_argnums=(0, 1))

    key = jax.random.PRNGKey(cfg.seed)
    key, k_init = jax.random.split(key)
    t_start = time.perf_counter()
    ts, env_state = init_jit(k_init)
    start_updates, wall_offset = 0, 0.0
    if cfg.resume:
        ckpt = checkpoint.latest(run_dir)
        if ckpt is None:
            raise SystemExit(f"--resume: no checkpoint in {run_dir} (its LATEST file names the newest)")
        saved_run, _ = checkpoint.read_config(ckpt)
        differ = configio.differences(saved_run, cfg, ignore=RESUMABLE_CHANGES)
        if differ:
            raise SystemExit(
                f"--resume: {', '.join(differ)} differ from the config saved in {ckpt}; resume with the "
                "same values (only the run length, time limit, directory and logging may change)"
            )
        saved = checkpoint.read_resume(ckpt, _resume_template(ts, env_state, env))
        ts, key = saved["train_state"], saved["key"]
        env_state = jax.jit(env.restore_state)(saved["env_state"])
        start_updates = int(ts.updates)
        wall_offset = float(json.loads((ckpt / "metrics.json").read_text()).get("wall_clock_s", 0.0))
        for stale in checkpoint.set_aside_after(run_dir, "checkpoint_", start_updates):
            print(f"moved {stale.name} to {stale.parent}: it is newer than LATEST ({ckpt.name}), which resumes")
        print(f"resumed from {ckpt} at update {start_updates} ({start_updates * cfg.batch_size:,} env steps)")

    start_steps = start_updates * cfg.batch_size
    log = MetricsLog(run_dir, cfg.resume, last_update=start_updates, last_steps=start_steps)
    from tqdm import tqdm

    bar = tqdm(total=cfg.num_updates, initial=start_updates, desc="teacher", unit="update")
    last_log_time, last_log_steps = time.perf_counter(), start_steps
    summary: dict[str, float] = {}
    ckpt_path = checkpoint.latest(run_dir)
    first_update_s = None
    for i in range(start_updates, cfg.num_updates):
        key, k_update = jax.random.split(key)
        ts, env_state, metrics = update_jit(ts, env_state, k_update)
        if first_update_s is None:
            jax.block_until_ready(metrics)
            first_update_s = time.perf_counter() - t_start
        done_updates = i + 1
        if not float(metrics["finite"]):  # one scalar per update: cheap next to a rollout
            bar.close()
            raise SystemExit(
                f"NaN or inf in the loss or parameters at update {done_updates}; stopped without saving it. "
                f"The last good checkpoint is {ckpt_path} (rerun with --resume to continue from it)"
            )
        is_last = done_updates == cfg.num_updates
        out_of_time = cfg.max_minutes > 0 and (time.perf_counter() - t_start) / 60 >= cfg.max_minutes
        save = done_updates % cfg.checkpoint_every == 0 or is_last or out_of_time
        if done_updates % cfg.log_every == 0 or save:  # a checkpoint's metrics.json is its own update's row
            metrics = jax.device_get(metrics)
            now, steps = time.perf_counter(), done_updates * cfg.batch_size
            sps = (steps - last_log_steps) / max(now - last_log_time, 1e-9)
            last_log_time, last_log_steps = now, steps
            levels = curriculum.summary(
                env_state.info["terrain_type"], env_state.info["terrain_level"], cfg.env.terrain.num_levels
            )
            summary = {
                "env_steps": steps,
                "update": done_updates,
                "wall_clock_s": wall_offset + now - t_start,
                "env_steps_per_s": sps,
                **{k: float(v) for k, v in metrics.items()},
                **levels,
            }
            if not all(math.isfinite(v) for v in summary.values()):
                bad = sorted(k for k, v in summary.items() if not math.isfinite(v))
                raise SystemExit(
                    f"non-finite training metrics at update {done_updates} ({', '.join(bad[:5])}); the last good "
                    f"checkpoint is {ckpt_path}"
                )
            log.write(summary)
            bar.set_postfix(
                sps=f"{sps:,.0f}",
                reward=f"{summary['episode/return']:.2f}",
                level=f"{levels['curriculum/mean_level']:.2f}",
            )
        bar.update(1)
        if save:
            try:
                ckpt_path = save_checkpoint(run_dir, cfg, ts, env_state, env, key, summary, first_update_s)
            except OSError as e:
                bar.close()
                raise SystemExit(
                    f"could not write a checkpoint in {run_dir} ({e.strerror or e}); the previous checkpoint "
                    f"{ckpt_path} is intact. Free space or fix permissions, then rerun with --resume"
                ) from None
        if out_of_time:
            print(f"\nstopped after {cfg.max_minutes} min at update {done_updates}; continue with --resume")
            break
    bar.close()
    print(
        json.dumps(
            {k: summary[k] for k in summary if k.startswith(("episode/", "curriculum/mean", "env_steps"))}, indent=1
        )
    )
    return ckpt_path


def save_checkpoint(
    run_dir: pathlib.Path,
    cfg: TeacherRun,
    ts: TrainState,
    env_state: envs.State,
    env: envs.Go1Env,
    key: jax.Array,
    summary: dict[str, float],
    first_update_s: float | None,
) -> pathlib.Path:
    """Write checkpoint_<update>/ and point LATEST at it (both atomically)."""
    name = f"checkpoint_{int(ts.updates):06d}"
    metrics = {**summary, "compile_and_first_update_s": first_update_s}
    resume = {"train_state": ts, "env_state": env.essential_state(env_state), "key": key}
    path = run_dir / name
    if not path.exists():
        checkpoint.save(path, cfg, ts.params, metrics, resume=resume)
    checkpoint.atomic_write(run_dir / "LATEST", name.encode())
    return path
