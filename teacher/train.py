"""The teacher's training loop: the one impure function around the pure PPO update of teacher/ppo.py.

`run(cfg)` logs (CSV + TensorBoard), shows progress, times, writes checkpoints and resumes; it is NOT jittable.
"""

from __future__ import annotations

import json
import math
import pathlib
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

import envs
from common import checkpoint as io
from common import configio, sharding
from common.errors import CheckpointError
from common.metrics import MetricsLog
from envs import curriculum, observations
from teacher import checkpoint, networks, transfer
from teacher.config import TeacherRun, smoke, validate
from teacher.ppo import TrainState, make_train

# Fields a resumed run may change: how long it runs, where it lives and how often it logs; nothing that
# changes what an update computes.
# The device count and hosts change only how the same update is laid out.
RESUMABLE_CHANGES = (
    "resume", "max_minutes", "total_steps", "run_dir", "log_every", "checkpoint_every", "devices", "distributed"
)  # fmt: skip


def resolve(run: TeacherRun) -> TeacherRun:
    """Apply the --smoke preset and validate."""
    return validate(smoke(run) if run.smoke else run)


def initial_params(cfg: TeacherRun) -> networks.TeacherParams:
    """The params of the checkpoint `cfg.init_from`, checked against this run's network and layout; a checkpoint
    whose height scan has more points than this run's is cut to them, one without a slice this run adds (the
    delay) gains it (teacher/transfer.py)."""
    src = pathlib.Path(cfg.init_from)
    try:
        saved, layout = checkpoint.read_config(src)
        if saved.network != cfg.network:
            raise CheckpointError(
                f"{src} has network {', '.join(configio.differences(saved.network, cfg.network))} unlike this run's "
                "(pass the same --network flags it was trained with)"
            )
        if layout == observations.layout_record(cfg.env):
            return jax.device_put(checkpoint.read_params(src, cfg))
        try:
            columns = transfer.subset_columns(saved.env, cfg.env)
        except CheckpointError as e:
            raise CheckpointError(f"{src} {e}") from None
        params = checkpoint.read_params(src, saved)
        proprio = observations.sizes(cfg.env)["proprio"]
        new_stats = transfer.added_column_stats(cfg.env, columns)
        return jax.device_put(transfer.select_columns(params, columns, proprio, new_stats))
    except CheckpointError as e:
        raise SystemExit(f"teacher: --init-from: {e}") from None


def fine_tuning_start(ts: TrainState, params: networks.TeacherParams, cfg: TeacherRun) -> TrainState:
    """A fresh train state with an --init-from checkpoint's `params`, at the learning rate TeacherRun.init_from_lr
    names (under ppo.adaptive_lr; else ppo.learning_rate's)."""
    gentle = cfg.init_from_lr > 0 and cfg.ppo.adaptive_lr
    return ts.replace(params=params, learning_rate=jnp.float32(cfg.init_from_lr) if gentle else ts.learning_rate)


def _resume_template(ts: TrainState, env_state: envs.State, env: envs.Go1Env) -> dict[str, Any]:
    return {"train_state": ts, "env_state": env.essential_state(env_state), "key": jax.random.PRNGKey(0)}


def jitted(init: Callable, update: Callable, num_envs: int, devices: int) -> tuple[Callable, Callable, Callable]:
    """`init` and `update` jitted with the env batch split over `devices` devices (1: unsharded, as always), and
    `place(train_state, env_state)`, which lays a restored or edited pair out as they expect it."""
    if devices == 1:
        return jax.jit(init), jax.jit(update, donate_argnums=(0, 1)), lambda ts, es: (ts, es)
    mesh = sharding.make_mesh(devices)
    key = jax.random.PRNGKey(0)
    ts, es = jax.eval_shape(init, key)
    metrics = jax.eval_shape(update, ts, es, key)[2]
    ts_s, es_s, key_s = (
        sharding.replicated(mesh, ts),
        sharding.by_env(mesh, es, num_envs),
        sharding.replicated(mesh, key),
    )
    init_jit = jax.jit(init, in_shardings=(key_s,), out_shardings=(ts_s, es_s))
    out = (ts_s, es_s, sharding.replicated(mesh, metrics))
    update_jit = jax.jit(update, in_shardings=(ts_s, es_s, key_s), out_shardings=out, donate_argnums=(0, 1))
    return init_jit, update_jit, lambda t, e: (jax.device_put(t, ts_s), jax.device_put(e, es_s))


def resume_point(run_dir: pathlib.Path, cfg: TeacherRun) -> pathlib.Path:
    """The checkpoint a --resume run goes on from: the newest, whose saved config must equal `cfg` but for
    RESUMABLE_CHANGES (else a one-line error naming the fields)."""
    ckpt = io.latest(run_dir)
    if ckpt is None:
        raise SystemExit(f"--resume: no checkpoint in {run_dir} (its LATEST file names the newest)")
    saved_run, _ = checkpoint.read_config(ckpt)
    differ = configio.differences(saved_run, cfg, ignore=RESUMABLE_CHANGES)
    if differ:
        raise SystemExit(
            f"--resume: {', '.join(differ)} differ from the config saved in {ckpt}; resume with the "
            "same values (only the run length, time limit, directory, logging and device count may change)"
        )
    return ckpt


def run(cfg: TeacherRun) -> pathlib.Path:
    """Train a teacher; returns the final checkpoint's path. NOT a pure function."""
    cfg = resolve(cfg)
    run_dir = io.make_run_dir(cfg.run_dir)
    if not cfg.resume:
        io.require_new_run(run_dir, ("LATEST", "checkpoint_*"))
    ckpt = resume_point(run_dir, cfg) if cfg.resume else None  # (before anything compiles)
    sharding.initialize(cfg.distributed)
    devices, writer = sharding.device_count(cfg.devices, cfg.num_envs), sharding.is_writer()
    env = envs.Go1Env(cfg.env)
    init, update = make_train(env, cfg)
    init_jit, update_jit, place = jitted(init, update, cfg.num_envs, devices)

    key = jax.random.PRNGKey(cfg.seed)
    key, k_init = jax.random.split(key)
    t_start = time.perf_counter()
    ts, env_state = init_jit(k_init)
    if cfg.init_from and not cfg.resume:
        ts, env_state = place(fine_tuning_start(ts, initial_params(cfg), cfg), env_state)
    start_updates, wall_offset = 0, 0.0
    if ckpt is not None:  # (--resume)
        saved = checkpoint.read_resume(ckpt, _resume_template(ts, env_state, env))
        ts, key = saved["train_state"], saved["key"]
        ts, env_state = place(ts, jax.jit(env.restore_state)(saved["env_state"]))  # on this run's devices
        start_updates = int(ts.updates)
        wall_offset = float(json.loads((ckpt / "metrics.json").read_text()).get("wall_clock_s", 0.0))
        for stale in io.set_aside_after(run_dir, "checkpoint_", start_updates):
            print(f"moved {stale.name} to {stale.parent}: it is newer than LATEST ({ckpt.name}), which resumes")
        print(f"resumed from {ckpt} at update {start_updates} ({start_updates * cfg.batch_size:,} env steps)")

    start_steps = start_updates * cfg.batch_size
    log = MetricsLog(run_dir, cfg.resume, last_update=start_updates, last_steps=start_steps) if writer else None
    from tqdm import tqdm

    bar = tqdm(total=cfg.num_updates, initial=start_updates, desc="teacher", unit="update")
    last_log_time, last_log_steps = time.perf_counter(), start_steps
    summary: dict[str, float] = {}
    ckpt_path = io.latest(run_dir)
    first_update_s = None
    for i in range(start_updates, cfg.num_updates):
        key, k_update = jax.random.split(key)
        ts, env_state, metrics = update_jit(ts, env_state, k_update)
        if first_update_s is None:
            jax.block_until_ready(metrics)
            first_update_s = time.perf_counter() - t_start
        done_updates = i + 1
        if not float(sharding.host(metrics["finite"])):  # one scalar per update: cheap next to a rollout
            bar.close()
            raise SystemExit(
                f"NaN or inf in the loss or parameters at update {done_updates}; stopped without saving it. "
                f"The last good checkpoint is {ckpt_path} (rerun with --resume to continue from it)"
            )
        is_last = done_updates == cfg.num_updates
        out_of_time = cfg.max_minutes > 0 and (time.perf_counter() - t_start) / 60 >= cfg.max_minutes
        save = done_updates % cfg.checkpoint_every == 0 or is_last or out_of_time
        if done_updates % cfg.log_every == 0 or save:  # a checkpoint's metrics.json is its own update's row
            metrics = sharding.host(metrics)
            now, steps = time.perf_counter(), done_updates * cfg.batch_size
            sps = (steps - last_log_steps) / max(now - last_log_time, 1e-9)
            last_log_time, last_log_steps = now, steps
            terrain = sharding.host((env_state.info["terrain_type"], env_state.info["terrain_level"]))
            levels = curriculum.summary(*terrain, cfg.env.terrain.num_levels)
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
            if log is not None:
                log.write(summary)
            bar.set_postfix(
                sps=f"{sps:,.0f}",
                reward=f"{summary['episode/return']:.2f}",
                level=f"{levels['curriculum/mean_level']:.2f}",
            )
        bar.update(1)
        if save:
            try:
                state = sharding.host((ts, env_state)) if jax.process_count() > 1 else (ts, env_state)
                if writer:
                    ckpt_path = save_checkpoint(run_dir, cfg, *state, env, key, summary, first_update_s)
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
    io.point_latest(run_dir, name)
    return path
