"""DAgger distillation of the privileged teacher into a proprioceptive student.

    pi_1 <- student init;  D <- {}
    for i = 1..N:
        roll out, per env and step, the teacher's action with probability beta_i, else the student's   COLLECT
        label every visited state with the teacher's action and latent (from obs["privileged"])       (same scan)
        l_i(pi_i) on D_i before fitting (the on-policy loss)                                           SCORE
        D <- D U D_i (device-resident frames; reservoir beyond capacity)                               AGGREGATE
        pi_{i+1} <- fit on all of D: ||a_s - a_t||^2 + lambda ||z_hat - z||^2 (+ eta ||theta - theta_i||^2)  FIT
        score pi_{i+1} on held-out frames and on a held-out task rollout (student alone)                EVALUATE
    best of pi_1..pi_{N+1} by the task rollout (score_batch iterates per vmapped rollout) -> best/; pi_{N+1} ->
    final/; the loss matrix L[i, j] of iterate j on D_i -> the empirical regret curve (student/no_regret.py).

`make_dagger(env, teacher, run)` returns the pure, jittable pieces (collect, fit, dataset loss, task rollout);
`run(cfg)` is the only impure function (logging, checkpoints, the iteration loop).
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import flax.serialization
import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax

import envs
from envs import configio, observations
from student import buffer as buffer_lib
from student import checkpoint, networks, no_regret
from student.config import StudentRun, beta, rollout_env_config, smoke, validate
from teacher import checkpoint as teacher_ckpt
from teacher.train import summarize_rollout

LOSS_FRAMES = 16384  # frames (drawn with replacement) behind each on-policy and held-out loss
SCORE = "task/reward_per_step"  # metrics of the held-out task rollout that pick the best iterate ...
FALLS = "task/falls_per_minute"  # ... (falls per env-minute of the rollout)
REWARD_TOLERANCE = 0.02  # ... see best_iterate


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


def check_teacher_matches_env(teacher: teacher_ckpt.Teacher, env_cfg: envs.EnvConfig, path: str) -> None:
    """The teacher's saved observation layout must be the env's: a mismatch is a clear error, not a bad loss."""
    expected = {k: list(v) for k, v in observations.layout(env_cfg).items()}
    if teacher.layout != expected:
        raise SystemExit(
            f"student: teacher {path} was trained on privileged layout {teacher.layout['privileged']} but the env "
            f"produces {expected['privileged']}; distil in the teacher's own env config"
        )


def module_labels(weights: dict) -> dict:
    """The student's weights with every leaf replaced by its module's name ("encoder" or "head")."""
    return {"params": {name: jax.tree.map(lambda _, n=name: n, sub) for name, sub in weights["params"].items()}}


def make_dagger(env: envs.Go1Env, teacher: teacher_ckpt.Teacher, run: StudentRun) -> DaggerFns:
    d, n = run.dagger, run.network
    h, proprio = n.history_len, env.obs_sizes["proprio"]
    net = networks.make_network(n, teacher.run.network, env.action_size)
    apply = networks.make_apply(net)
    optimizer = optax.chain(optax.clip_by_global_norm(d.max_grad_norm), optax.adam(d.learning_rate))
    if n.freeze_head:  # the head keeps the teacher's weights; only the encoder learns (RMA's second phase)
        optimizer = optax.multi_transform({"encoder": optimizer, "head": optax.set_to_zero()}, module_labels)
    reset, step = jax.vmap(env.reset), jax.vmap(env.step)
    n_hold = int(math.ceil(d.holdout_fraction * d.num_envs))
    n_train = d.num_envs - n_hold
    frames_per_iteration = n_train * d.rollout_length
    sgd_steps = max(1, int(math.ceil(d.num_epochs * frames_per_iteration / d.minibatch_size)))
    teacher_infer = teacher.policy_params

    def fresh_rollout(key: jax.Array, num_envs: int) -> RolloutState:
        state = reset(jax.random.split(key, num_envs))
        history = jnp.repeat(state.obs["proprio"][:, None], h, axis=1)
        return RolloutState(env=state, history=history, episode_step=jnp.zeros(num_envs, jnp.int32))

    def init(key: jax.Array) -> tuple[FitState, RolloutState]:
        k_net, k_env = jax.random.split(key)
        params = networks.init_params(net, k_net, proprio, teacher.params, n.head_from_teacher)
        return FitState(params=params, opt_state=optimizer.init(params.network)), fresh_rollout(k_env, d.num_envs)

    def collect(
        params: networks.StudentParams, rs: RolloutState, key: jax.Array, beta_i: jax.Array
    ) -> tuple[RolloutState, buffer_lib.Segments, dict[str, jax.Array]]:
        """T steps of the beta-mixture; every visited state labelled by the teacher."""

        def body(carry: RolloutState, k: jax.Array):
            k_mix, k_noise = jax.random.split(k)
            a_teacher, z_teacher = teacher_infer(teacher.params, carry.env.obs["privileged"])
            a_student, _ = apply(params, carry.history)
            a_student = a_student + d.student_noise * jax.random.normal(k_noise, a_student.shape)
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
                "latent": z_teacher,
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
        swap = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731  [T, B, ...] -> [B, T, ...]
        segments = buffer_lib.Segments(
            frames=jnp.concatenate([prefix, swap(out["frame"][:-1])], axis=1),
            episode_step=swap(out["episode_step"]),
            action=swap(out["action"]),
            latent=swap(out["latent"]),
        )
        metrics = {
            **summarize_rollout(out["metrics"], out["done"], out["reward"]),
            "rollout/teacher_action_fraction": jnp.mean(out["teacher_acted"]),
        }
        return rs, segments, metrics

    def split(segments: buffer_lib.Segments) -> tuple[buffer_lib.Segments, buffer_lib.Segments]:
        """Train envs [0, n_train) and held-out envs [n_train, B) (fixed: the same envs every iteration)."""
        return jax.tree.map(lambda x: x[:n_train], segments), jax.tree.map(lambda x: x[n_train:], segments)

    def imitation_loss(weights: dict, params: networks.StudentParams, windows: jax.Array, a: jax.Array, z: jax.Array):
        action, z_hat = apply(params.replace(network=weights), windows)
        loss_a = jnp.mean(jnp.sum(jnp.square(action - a), axis=-1))
        loss_z = jnp.mean(jnp.sum(jnp.square(z_hat - z), axis=-1))
        return loss_a + d.latent_coef * loss_z, (loss_a, loss_z)

    def dataset_loss(params: networks.StudentParams, data: buffer_lib.Buffer, key: jax.Array, num: int) -> jax.Array:
        """Imitation loss of `params` on `num` frames sampled uniformly from `data`."""
        w, a, z = buffer_lib.sample(data, key, num, h)
        return imitation_loss(params.network, params, w, a, z)[0]

    def fit(fs: FitState, data: buffer_lib.Buffer, key: jax.Array) -> tuple[FitState, dict[str, jax.Array]]:
        """sgd_steps Adam steps on minibatches drawn uniformly from all of D, warm-started from pi_i."""
        anchor = fs.params.network

        def loss_fn(weights: dict, w: jax.Array, a: jax.Array, z: jax.Array):
            loss, aux = imitation_loss(weights, fs.params, w, a, z)
            if d.proximal_coef > 0:
                sq = sum(jnp.sum(jnp.square(x - y)) for x, y in zip(jax.tree.leaves(weights), jax.tree.leaves(anchor)))
                loss = loss + d.proximal_coef * sq
            return loss, aux

        def sgd(carry: tuple, k: jax.Array):
            weights, opt_state = carry
            w, a, z = buffer_lib.sample(data, k, d.minibatch_size, h)
            (loss, (loss_a, loss_z)), grads = jax.value_and_grad(loss_fn, has_aux=True)(weights, w, a, z)
            updates, opt_state = optimizer.update(grads, opt_state, weights)
            return (optax.apply_updates(weights, updates), opt_state), (loss, loss_a, loss_z)

        (weights, opt_state), (loss, loss_a, loss_z) = jax.lax.scan(
            sgd, (fs.params.network, fs.opt_state), jax.random.split(key, sgd_steps)
        )
        last = max(1, sgd_steps // 4)  # the last quarter of the steps: the loss the iterate ends with
        metrics = {
            "loss/train": jnp.mean(loss[-last:]),
            "loss/train_action": jnp.mean(loss_a[-last:]),
            "loss/train_latent": jnp.mean(loss_z[-last:]),
        }
        return FitState(params=fs.params.replace(network=weights), opt_state=opt_state), metrics

    def task_rollout(params: networks.StudentParams, key: jax.Array) -> dict[str, jax.Array]:
        """The student alone (deterministic) from fixed initial states: the task metrics that pick the best."""
        rs = fresh_rollout(key, d.eval_envs)

        def body(carry: RolloutState, _: None):
            action, _ = apply(params, carry.history)
            nxt = step(carry.env, action)
            done = nxt.done > 0
            frame = nxt.obs["proprio"]
            carry = RolloutState(nxt, networks.push_frame(carry.history, frame, done), carry.episode_step)
            return carry, (nxt.reward, nxt.done, nxt.metrics)

        _, (reward, done, metrics) = jax.lax.scan(body, rs, None, d.eval_steps)
        summary = summarize_rollout(metrics, done, reward)
        out = {f"task/{k.split('/')[-1]}": v for k, v in summary.items() if not k.startswith("reward/")}
        minutes = d.eval_envs * d.eval_steps * env.cfg.ctrl_dt / 60.0
        out[FALLS] = jnp.sum(metrics["episode/fell"] * done) / minutes
        return out

    return DaggerFns(
        init=init,
        collect=collect,
        fit=fit,
        dataset_loss=dataset_loss,
        task_rollout=task_rollout,
        split=split,
        n_train=n_train,
    )


def segment_buffer(segments: buffer_lib.Segments) -> buffer_lib.Buffer:
    """A full buffer holding exactly these segments (to score a loss on one iteration's data)."""
    s = segments.frames.shape[0]
    return buffer_lib.Buffer(data=segments, size=jnp.int32(s), seen=jnp.int32(s))


# ---------------------------------------------------------------------------------------------------------
# The impure loop


def _compile_loop(fns, new_buffers, k_init, jit: dict[str, Callable], on_frames: int, score_batch: int) -> float:
    """Compile every jitted function of the loop before it starts, all at once, one thread each; returns the
    seconds it took. The two rollouts (collect and the task rollout) each compile their own env step, which
    dominates start-up; XLA's compiler runs without the GIL, so threads overlap those parts (the 2-core CPU smoke
    run starts 11.5 s sooner; on an H100 start-up stays ~60 s: see benchmarks/RESULTS.md). Lowering with the
    arguments' shapes (jax.eval_shape, nothing runs) fills each function's jit cache: the loop's first calls
    then run at once. (The small ones are jitted too: run eagerly, each of their ops would compile on its own.)"""
    t = time.perf_counter()
    key, beta_i = jax.eval_shape(lambda: k_init), jax.ShapeDtypeStruct((), jnp.float32)
    fs, rs = jax.eval_shape(fns.init, k_init)
    segments = jax.eval_shape(fns.collect, fs.params, rs, key, beta_i)[1]
    train, hold = jax.eval_shape(fns.split, segments)
    data, holdout = jax.eval_shape(new_buffers)
    jobs = [
        (jit["init"], (k_init,)),
        (jit["collect"], (fs.params, rs, key, beta_i)),
        (jit["fit"], (fs, data, key)),
        (jit["task"], ([fs.params] * score_batch, key)),
        (jit["add"], (data, train, key)),
        (jit["add"], (holdout, hold, key)),
        (jit["loss_on"], (fs.params, jax.eval_shape(segment_buffer, train), key, on_frames)),
        (jit["loss_on"], (fs.params, holdout, key, LOSS_FRAMES)),
        (jit["split"], (segments,)),
        (jit["regret_set"], (hold,)),
        (jit["finite"], (fs.params,)),
    ]
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        for done in [pool.submit(lambda f=f, a=a: f.lower(*a).compile()) for f, a in jobs]:
            done.result()
    return time.perf_counter() - t


def stack(params: list[networks.StudentParams]) -> networks.StudentParams:
    """Parameters of several iterates stacked on a leading axis (for the vmapped task rollout)."""
    return jax.tree.map(lambda *x: jnp.stack(x), *params)


def resolve(run: StudentRun) -> tuple[StudentRun, teacher_ckpt.Teacher]:
    """Apply --smoke, load the teacher (clear errors), validate against its env."""
    run = smoke(run) if run.smoke else run
    try:
        teacher = teacher_ckpt.load_teacher(run.teacher)
    except teacher_ckpt.CheckpointError as e:
        raise SystemExit(f"student: --teacher: {e}") from None
    return validate(run, teacher.run.env.episode_steps), teacher


def run(cfg: StudentRun) -> dict[str, Any]:
    """Distil a student; returns the run summary. NOT a pure function."""
    t0 = time.perf_counter()  # wall-clock of the whole distillation: compiling, rollouts, fits, evaluations
    cfg, teacher = resolve(cfg)
    d = cfg.dagger
    env_cfg = teacher.run.env
    check_teacher_matches_env(teacher, env_cfg, cfg.teacher)
    run_dir = pathlib.Path(cfg.run_dir)
    if not cfg.resume:
        teacher_ckpt.require_new_run(run_dir, ("resume.json", "iterate_*"))
    env = envs.Go1Env(rollout_env_config(env_cfg, d))
    fns = make_dagger(env, teacher, cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    h, proprio, z_size = cfg.network.history_len, env.obs_sizes["proprio"], teacher.run.network.latent_size
    n_train = fns.n_train
    capacity = max(1, d.buffer_frames // d.rollout_length)

    def new_buffers() -> tuple[buffer_lib.Buffer, buffer_lib.Buffer]:
        """The empty aggregation buffer D and the held-out one (a quarter of D's capacity)."""
        new = lambda c: buffer_lib.empty(c, h, d.rollout_length, proprio, env.action_size, z_size)  # noqa: E731
        return new(capacity), new(max(1, capacity // 4))

    init = jax.jit(fns.init)
    collect = jax.jit(fns.collect)
    fit = jax.jit(fns.fit)
    add = jax.jit(lambda b, s, k: buffer_lib.add(b, s, k, d.reservoir))
    loss_on = jax.jit(fns.dataset_loss, static_argnums=3)

    # Every iterate is scored, score_batch of them in one rollout: their envs step side by side (a GPU runs
    # 8 x 512 envs in far less than 8 times the time of 512; the rollout is 64% of an iteration unbatched).
    def task_rollout(params: list[networks.StudentParams], k: jax.Array) -> dict[str, jax.Array]:
        return jax.vmap(fns.task_rollout, in_axes=(0, None))(stack(params), k)

    task = jax.jit(task_rollout)
    split = jax.jit(fns.split)
    regret_set = jax.jit(lambda hold: segment_buffer(jax.tree.map(lambda x: x[: d.regret_segments], hold)))
    finite_params = jax.jit(lambda p: jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(p)])))
    on_frames = min(LOSS_FRAMES, n_train * d.rollout_length)

    key = jax.random.PRNGKey(cfg.seed)
    key, k_init = jax.random.split(key)
    jitted = dict(init=init, collect=collect, fit=fit, add=add, loss_on=loss_on, task=task, split=split)
    jitted.update(regret_set=regret_set, finite=finite_params)
    compile_s = _compile_loop(fns, new_buffers, k_init, jitted, on_frames, d.score_batch)
    fs, rs = init(k_init)
    data, holdout = new_buffers()
    eval_key = jax.random.PRNGKey(cfg.seed + 7919)  # the same held-out task rollout for every iterate
    rows: list[dict[str, Any]] = []
    regret_sets: list[buffer_lib.Buffer] = []
    pending: list[tuple[int, networks.StudentParams]] = []  # (row index, params) of iterates not yet scored
    start = 1
    if cfg.resume:
        start, fs, rs, data, holdout, key, rows, regret_sets = _resume(cfg, run_dir, env, fs, rs, data, holdout)
        for stale in teacher_ckpt.set_aside_after(run_dir, "iterate_", start):
            print(f"moved {stale.name} to {stale.parent}: it is newer than the resume point (iterate {start})")
        unscored = [r for r in range(len(rows)) if SCORE not in rows[r]]
        pending = list(zip(unscored, _load_iterates(run_dir, cfg, teacher, [rows[r]["iterate"] for r in unscored])))

    def score_pending() -> None:
        """The held-out task rollout of every pending iterate, score_batch at a time (the last batch padded
        with copies of its last iterate)."""
        while pending:
            batch, pending[:] = pending[: d.score_batch], pending[d.score_batch :]
            params = [p for _, p in batch]
            params += params[-1:] * (d.score_batch - len(params))
            metrics = jax.device_get(task(params, eval_key))
            for b, (r, _) in enumerate(batch):
                rows[r].update(_floats({k: v[b] for k, v in metrics.items()}))
                j = int(rows[r]["iterate"])
                if _iterate_dir(run_dir, j).is_dir():  # (else it is this iteration's, saved with its score after)
                    _save_iterate(run_dir, j, cfg, teacher, None, rows[r])

    if start == 1:
        rows.append({"iteration": 0, "iterate": 1, "time/compile_s": compile_s})
        _save_iterate(run_dir, 1, cfg, teacher, fs.params, rows[-1])
        pending.append((0, fs.params))
    clock_offset = rows[-1].get("wall_clock_s", 0.0)  # a resumed run's clock goes on from where it stopped

    from tqdm import tqdm

    bar = tqdm(range(start, d.iterations + 1), desc=f"{d.mode} iteration", unit="it")
    for i in bar:
        key, k_roll, k_add, k_hold, k_fit, k_loss = jax.random.split(key, 6)
        b = beta(d, i)
        # COLLECT with pi_i (beta_i mixture), every state labelled by the teacher
        t_collect = time.perf_counter()
        rs, segments, roll = jax.block_until_ready(collect(fs.params, rs, k_roll, jnp.float32(b)))
        t_fit = time.perf_counter()
        train_segs, hold_segs = split(segments)
        # SCORE pi_i on D_i before fitting: l_i(pi_i)
        on_policy = loss_on(fs.params, segment_buffer(train_segs), k_loss, on_frames)
        # AGGREGATE
        data = add(data, train_segs, k_add)
        holdout = add(holdout, hold_segs, k_hold)
        regret_sets.append(regret_set(hold_segs))
        # FIT pi_{i+1} on all of D
        fs, fit_metrics = jax.block_until_ready(fit(fs, data, k_fit))
        # EVALUATE pi_{i+1}
        t_eval = time.perf_counter()
        held = loss_on(fs.params, holdout, k_loss, LOSS_FRAMES)
        pending.append((len(rows), fs.params))
        scored = len(pending) >= d.score_batch or i == d.iterations
        rows.append({"iterate": i + 1})  # this iterate's row, for scoring to fill in
        if scored:
            score_pending()
        t_end = time.perf_counter()
        row = {
            "iteration": i,
            "iterate": i + 1,
            "beta": b,
            "env_steps": i * d.num_envs * d.rollout_length,
            "wall_clock_s": clock_offset + t_end - t0,
            "time/collect_s": t_fit - t_collect,
            "time/fit_s": t_eval - t_fit,
            "time/eval_s": t_end - t_eval,
            "loss/on_policy": on_policy,
            "loss/heldout": held,
            "buffer/segments": data.size,
            "buffer/seen": data.seen,
            **fit_metrics,
            **roll,
        }
        row = {**_floats(jax.device_get(row)), **rows[-1]}
        finite = all(math.isfinite(v) for k, v in row.items() if k.startswith("loss")) and bool(
            finite_params(fs.params)
        )
        if not finite:
            raise SystemExit(
                f"NaN or inf in the loss or parameters at iteration {i}; stopped without saving iterate {i + 1}. "
                f"The last good iterate is {_iterate_dir(run_dir, i)} (rerun with --resume to continue from it)"
            )
        rows[-1] = row
        try:
            _save_iterate(run_dir, i + 1, cfg, teacher, fs.params, row)
            _save_resume(run_dir, i, cfg, fs, rs, data, holdout, key, rows, regret_sets, env)
        except OSError as e:
            raise SystemExit(
                f"could not write iterate {i + 1} in {run_dir} ({e.strerror or e}); iterate {i} and its resume "
                f"state are intact. Free space or fix permissions, then rerun with --resume"
            ) from None
        _write_csv(run_dir / "metrics.csv", rows)
        last_scored = next((r for r in reversed(rows) if SCORE in r), {})
        bar.set_postfix(
            loss=f"{row['loss/train']:.4f}",
            held=f"{row['loss/heldout']:.4f}",
            ret=f"{last_scored.get(SCORE, float('nan')):.4f}",
            falls=f"{last_scored.get(FALLS, float('nan')):.3f}",
        )
    bar.close()
    if pending:  # a resumed run with no iteration left to run
        score_pending()
        _write_csv(run_dir / "metrics.csv", rows)
    return _finish(run_dir, cfg, teacher, env, fns, rows, regret_sets, loss_on)


def _floats(tree: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in tree.items()}


def _iterate_dir(run_dir: pathlib.Path, j: int) -> pathlib.Path:
    return run_dir / f"iterate_{j:03d}"


def _save_iterate(run_dir, j, cfg, teacher, params, metrics) -> None:
    """Write iterate j (params None: only rewrite its metrics.json, once its score is in)."""
    path = _iterate_dir(run_dir, j)
    if params is None:
        teacher_ckpt.atomic_write(path / "metrics.json", json.dumps(metrics, indent=1, default=float).encode())
    elif not path.exists():
        checkpoint.save(path, cfg, teacher.run, params, metrics)


def _load_iterates(run_dir, cfg, teacher, iterates) -> list[networks.StudentParams]:
    """The saved params of these iterates (one template for all of them)."""
    _, tmpl = checkpoint.template(cfg, teacher.run)
    return [teacher_ckpt.restore_checked(tmpl, _iterate_dir(run_dir, int(j))) for j in iterates]


def _write_csv(path: pathlib.Path, rows: list[dict[str, Any]]) -> None:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def _resume_payload(fs, rs, data, holdout, key, env, include_buffer: bool) -> dict[str, Any]:
    payload = {
        "fit": fs,
        "rollout": {"env": env.essential_state(rs.env), "history": rs.history, "episode_step": rs.episode_step},
        "key": key,
    }
    if include_buffer:
        payload["buffer"], payload["holdout"] = data, holdout
    return payload


def _save_resume(run_dir, i, cfg, fs, rs, data, holdout, key, rows, regret_sets, env) -> None:
    """resume_<i>.msgpack + resume.json (the pointer), atomically; the buffer only if small enough."""
    size_mb = (buffer_lib.nbytes(data) + buffer_lib.nbytes(holdout)) / 2**20
    include = size_mb <= cfg.save_buffer_mb
    payload = _resume_payload(fs, rs, data, holdout, key, env, include)
    payload["regret"] = regret_sets
    name = f"resume_{i:03d}.msgpack"
    teacher_ckpt.atomic_write(run_dir / name, flax.serialization.to_bytes(jax.device_get(payload)))
    meta = {
        "iteration": i,
        "file": name,
        "buffer_saved": include,
        "buffer_mb": size_mb,
        "buffer_segments": int(data.size),
        "buffer_seen": int(data.seen),
        "rows": rows,
        "config": configio.to_dict(cfg),
    }
    teacher_ckpt.atomic_write(run_dir / "resume.json", json.dumps(meta, indent=1, default=float).encode())
    for old in run_dir.glob("resume_*.msgpack"):
        if old.name != name:
            old.unlink()


def _resume(cfg, run_dir, env, fs, rs, data, holdout):
    meta_path = run_dir / "resume.json"
    if not meta_path.is_file():
        raise SystemExit(f"--resume: no resume.json in {run_dir}; start without --resume")
    meta = json.loads(meta_path.read_text())
    saved_cfg = configio.from_dict(StudentRun, meta["config"], "resume.json config")
    # A run may be extended (except under the linear beta schedule, whose slope N sets) and score differently.
    linear = cfg.dagger.mode == "dagger" and cfg.dagger.beta_schedule == "linear"
    extendable = ("dagger.score_batch",) + (() if linear else ("dagger.iterations",))
    ignore = ("resume", "run_dir", "save_buffer_mb")
    differ = [k for k in configio.differences(saved_cfg, cfg, ignore=ignore) if k not in extendable]
    if differ:
        may = ", ".join("--" + k.replace("_", "-") for k in extendable)
        raise SystemExit(
            f"--resume: {', '.join(differ)} differ from the config saved in {run_dir}; resume with the "
            f"same values (only {may}, the directory and save_buffer_mb may change"
            + (": the linear beta schedule fixes --dagger.iterations)" if linear else ")")
        )
    n_iter = meta["iteration"]
    template = _resume_payload(fs, rs, data, holdout, jax.random.PRNGKey(0), env, meta["buffer_saved"])
    saved = flax.serialization.msgpack_restore((run_dir / meta["file"]).read_bytes())
    # The regret sets are a list of buffers of one shape each; rebuild them from their state dicts.
    regret = [
        buffer_lib.Buffer(
            data=buffer_lib.Segments(**r["data"]), size=jnp.asarray(r["size"]), seen=jnp.asarray(r["seen"])
        )
        for _, r in sorted(saved.pop("regret").items(), key=lambda kv: int(kv[0]))
    ]
    payload = flax.serialization.from_state_dict(template, saved)
    fs = payload["fit"]
    r = payload["rollout"]
    rs = RolloutState(env=jax.jit(env.restore_state)(r["env"]), history=r["history"], episode_step=r["episode_step"])
    if meta["buffer_saved"]:
        data, holdout = payload["buffer"], payload["holdout"]
    else:
        print(f"--resume: the buffer ({meta['buffer_mb']:.0f} MB) was not saved; aggregation restarts from here")
    print(f"resumed from {run_dir} after iteration {n_iter}")
    return n_iter + 1, fs, rs, data, holdout, payload["key"], meta["rows"], regret


def best_iterate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The row of the iterate with the fewest falls per minute on the held-out task rollout among those whose
    reward per step is within REWARD_TOLERANCE (relative) of the best one's; ties go to the higher reward.

    Why falls first: the evaluation suite's success is "did not fall and covered >= 80% of the commanded
    distance", and most failed episodes are falls. After the first few iterations every iterate's reward per
    step lies within ~2% of the others' (0.0245-0.0250 in the H100 runs of benchmarks/RESULTS.md), so picking
    its maximum picks noise; the falls separate them. The reward gate keeps a student that stands still (no
    falls, no tracking reward) from winning."""
    top = max(r[SCORE] for r in rows)
    gate = top - REWARD_TOLERANCE * abs(top)
    eligible = [r for r in rows if r[SCORE] >= gate]
    return min(eligible, key=lambda r: (r.get(FALLS, math.inf), -r[SCORE]))


def _finish(run_dir, cfg, teacher, env, fns, rows, regret_sets, loss_on) -> dict[str, Any]:
    """Best iterate, final iterate, the loss matrix and its regret curve, the summary."""
    best = best_iterate(rows)  # row k scores iterate k + 1 (row 0: the initial student)
    for name, j in (("best", int(best["iterate"])), ("final", int(rows[-1]["iterate"]))):
        dest = run_dir / name
        tmp = run_dir / f".{name}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(_iterate_dir(run_dir, j), tmp)
        shutil.rmtree(dest, ignore_errors=True)
        tmp.replace(dest)
    # L[i, j]: iterate j (1..N+1) on D_i's held-out sample (i = 1..N)
    params = _load_iterates(run_dir, cfg, teacher, range(1, len(rows) + 1))
    key = jax.random.PRNGKey(cfg.seed + 1)
    n_frames = min(8192, cfg.dagger.regret_segments * cfg.dagger.rollout_length)
    matrix = np.array([[float(loss_on(p, s, key, n_frames)) for p in params] for s in regret_sets])
    regret = no_regret.dagger_regret(matrix) if matrix.size else {}
    summary = {
        "mode": cfg.dagger.mode,
        "best_iterate": int(best["iterate"]),
        "best_score": {SCORE: best[SCORE], FALLS: best.get(FALLS)},
        "env_steps": rows[-1].get("env_steps", 0),
        "wall_clock_s": rows[-1].get("wall_clock_s", 0.0),
        "teacher_env_steps": _teacher_steps(cfg.teacher),
        "loss_matrix": matrix.tolist(),
        **{k: v.tolist() for k, v in regret.items()},
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    _plot(run_dir, rows, matrix, regret)
    print(json.dumps({k: summary[k] for k in ("mode", "best_iterate", "best_score", "env_steps")}, indent=1))
    return summary


def _teacher_steps(path: str) -> float | None:
    metrics = pathlib.Path(path) / "metrics.json"
    if metrics.is_file():
        return json.loads(metrics.read_text()).get("env_steps")
    return None


def _plot(run_dir: pathlib.Path, rows: list[dict[str, Any]], matrix: np.ndarray, regret: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    it = [r["iteration"] for r in rows[1:]]
    for k in ("loss/on_policy", "loss/train", "loss/heldout"):
        axes[0].plot(it, [r[k] for r in rows[1:]], marker="o", label=k.split("/")[1])
    axes[0].set(xlabel="iteration", ylabel="imitation loss", yscale="log", title="losses")
    axes[0].legend()
    axes[1].plot([r["iterate"] for r in rows], [r.get(SCORE, np.nan) for r in rows], marker="o")
    axes[1].set(xlabel="iterate", ylabel="reward per step", title="held-out task rollout (line: falls)")
    falls = axes[1].twinx()
    falls.plot([r["iterate"] for r in rows], [r.get(FALLS, np.nan) for r in rows], color="tab:red")
    falls.set_ylabel("falls per env-minute")
    if regret:
        t = np.arange(1, len(regret["average_regret"]) + 1)
        axes[2].plot(t, regret["average_regret"], marker="o", label="average regret")
        axes[2].plot(t, regret["cumulative_regret"], marker=".", label="cumulative regret")
        axes[2].legend()
    axes[2].set(xlabel="round", title="empirical regret (L[i, j] = iterate j on D_i)")
    fig.tight_layout()
    fig.savefig(run_dir / "dagger.png", dpi=110)
    plt.close(fig)
