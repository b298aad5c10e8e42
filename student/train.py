"""The DAgger loop: the one impure function around the pure pieces of student/dagger.py.

`run(cfg)` starts compiling every program at once (each call waits for its own), then per iteration collects,
scores, aggregates, fits and evaluates (the steps of student/dagger.py's docstring), writes the iterate and the
resume state, and at the end hands the rows to student/report.py. It is NOT jittable.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from jax.sharding import Mesh

import envs
from common import checkpoint as io
from common import sharding, trees
from common.errors import CheckpointError
from common.metrics import floats, write_csv
from student import buffer as buffer_lib
from student import checkpoint, networks, report, resume
from student.config import StudentRun, beta, rollout_env_config, smoke, validate
from student.dagger import (
    FALLS,
    LOSS_FRAMES,
    SCORE,
    DaggerFns,
    FitState,
    RolloutState,
    check_teacher_matches_env,
    make_dagger,
    segment_buffer,
)
from teacher import Teacher, load_teacher
from teacher.config import TeacherRun


@dataclass(frozen=True)
class Programs:
    """The loop's jitted functions, and the empty buffers they start from."""

    init: Callable
    collect: Callable
    fit: Callable
    add: Callable
    loss_on: Callable  # (params, buffer, key, frames: static) -> imitation loss on a sample of the buffer
    task: Callable  # (list of params, key) -> task metrics of each, one vmapped rollout
    split: Callable
    regret_set: Callable
    finite: Callable
    new_buffers: Callable[[], tuple[buffer_lib.Buffer, buffer_lib.Buffer]]  # (D, held-out), empty
    on_frames: int  # frames behind the on-policy loss
    place: Callable  # (fit state, rollout state, D, held-out) -> the same, laid out on the devices (a resumed run)


def make_programs(fns: DaggerFns, cfg: StudentRun, env: envs.Go1Env, mesh: Mesh | None = None) -> Programs:
    """The loop's programs; on a `mesh` of devices (the one `fns` lays out its minibatches on), the rollouts'
    envs and the buffers' segments are split over them (common/sharding.py) and the parameters replicated, the
    same functions computing the same global batch."""
    d, h, proprio = cfg.dagger, cfg.network.history_len, env.obs_sizes["proprio"]
    capacity = max(1, d.buffer_frames // d.rollout_length)
    by_env = lambda tree: sharding.constrain(mesh, tree, cfg.num_envs)  # noqa: E731
    by_segment = lambda tree: sharding.constrain(mesh, tree, None)  # noqa: E731  (a buffer's capacity)
    shared = lambda tree: sharding.constrain(mesh, tree, 0)  # noqa: E731  (replicated)

    def new_buffers() -> tuple[buffer_lib.Buffer, buffer_lib.Buffer]:
        """The empty aggregation buffer D and the held-out one (a quarter of D's capacity)."""
        new = lambda c: buffer_lib.empty(c, h, d.rollout_length, proprio, env.action_size, fns.label_size)  # noqa: E731
        return sharding.place(mesh, (new(capacity), new(max(1, capacity // 4))), None)

    def init(key: jax.Array) -> tuple[FitState, RolloutState]:
        fs, rs = fns.init(key)
        return shared(fs), by_env(rs)

    def collect(*args: Any) -> tuple[RolloutState, buffer_lib.Segments, dict[str, jax.Array]]:
        rs, segments, metrics = fns.collect(*args)
        return by_env(rs), by_env(segments), shared(metrics)

    def fit(*args: Any) -> tuple[FitState, dict[str, jax.Array]]:
        return shared(fns.fit(*args))

    # Every iterate is scored, score_batch of them in one rollout: their envs step side by side (a GPU runs
    # 8 x 512 envs in far less than 8 times the time of 512; the rollout is 64% of an iteration unbatched).
    def task_rollout(
        params: list[networks.StudentParams], k: jax.Array, teacher_acts: jax.Array
    ) -> dict[str, jax.Array]:
        return jax.vmap(fns.task_rollout, in_axes=(0, None, 0))(trees.stack(params), k, teacher_acts)

    return Programs(
        init=jax.jit(init),
        collect=jax.jit(collect),
        fit=jax.jit(fit),
        add=jax.jit(lambda b, s, k: by_segment(buffer_lib.add(b, s, k, d.reservoir))),
        loss_on=jax.jit(fns.dataset_loss, static_argnums=3),
        task=jax.jit(task_rollout),
        split=jax.jit(fns.split),
        regret_set=jax.jit(lambda hold: segment_buffer(jax.tree.map(lambda x: x[: d.regret_segments], hold))),
        finite=jax.jit(trees.all_finite),
        new_buffers=new_buffers,
        on_frames=min(LOSS_FRAMES, fns.n_train * d.rollout_length),
        place=lambda fs, rs, data, hold: (
            sharding.place(mesh, fs, 0),
            sharding.place(mesh, rs, cfg.num_envs),
            *sharding.place(mesh, (data, hold), None),
        ),
    )


def compile_programs(
    fns: DaggerFns, progs: Programs, k_init: jax.Array, score_batch: int
) -> tuple[Programs, Callable[[], dict[str, float]]]:
    """Start compiling every jitted function of the loop at once, one thread each, and return the programs, each
    of which waits for its own compile at its calls, with `compiled()`: the seconds of each program compiled so
    far (`time/compile/<name>_s`, overlapping: the longest is what to shorten) and, once all are, the seconds
    until the last was done (`time/compile_s`). The loop starts as soon as its first programs are ready; the
    task rollout, which compiles longest and is first needed at the first scoring, goes on compiling beside the
    first iterations. The two rollouts (collect and the task rollout) each compile their own env step, which
    dominates start-up; XLA's compiler runs without the GIL, so threads overlap those parts. Lowering with the
    arguments' shapes (jax.eval_shape, nothing runs) fills each function's jit cache: a program's first call
    after its compile runs at once. (The small ones are jitted too: run eagerly, each of their ops would compile
    on its own.)"""
    t = time.perf_counter()
    key, beta_i = jax.eval_shape(lambda: k_init), jax.ShapeDtypeStruct((), jnp.float32)
    fs, rs = jax.eval_shape(fns.init, k_init)
    segments = jax.eval_shape(fns.collect, fs.params, rs, key, beta_i)[1]
    train, hold = jax.eval_shape(fns.split, segments)
    data, holdout = jax.eval_shape(progs.new_buffers)
    jobs = {  # job name: (program field, its arguments' shapes)
        "init": ("init", (k_init,)),
        "collect": ("collect", (fs.params, rs, key, beta_i)),
        "fit": ("fit", (fs, data, key)),
        "task": ("task", ([fs.params] * score_batch, key, jax.ShapeDtypeStruct((score_batch,), jnp.bool_))),
        "add": ("add", (data, train, key)),
        "add_heldout": ("add", (holdout, hold, key)),
        "loss_on_policy": ("loss_on", (fs.params, jax.eval_shape(segment_buffer, train), key, progs.on_frames)),
        "loss_heldout": ("loss_on", (fs.params, holdout, key, LOSS_FRAMES)),
        "split": ("split", (segments,)),
        "regret_set": ("regret_set", (hold,)),
        "finite": ("finite", (fs.params,)),
    }
    times: dict[str, float] = {}
    ends: list[float] = []

    def compile_one(name: str, f: Callable, args: tuple) -> None:
        start = time.perf_counter()
        f.lower(*args).compile()
        end = time.perf_counter()
        times[f"time/compile/{name}_s"] = end - start
        ends.append(end)  # (after its time: compiled() reads both)

    pool = ThreadPoolExecutor(max_workers=len(jobs))
    futures = {name: pool.submit(compile_one, name, getattr(progs, field), a) for name, (field, a) in jobs.items()}
    pool.shutdown(wait=False)  # (its threads end as their compiles do)

    def after_compile(field: str) -> Callable:
        f, own = getattr(progs, field), [futures[n] for n, (fld, _) in jobs.items() if fld == field]

        def call(*args: Any) -> Any:
            for future in own:
                future.result()  # (a compile's error is raised here, at the program's call)
            return f(*args)

        return call

    def compiled() -> dict[str, float]:
        if len(ends) == len(jobs):
            return {"time/compile_s": max(ends) - t, **times}
        return dict(times)

    fields = {field for field, _ in jobs.values()}
    return dataclasses.replace(progs, **{field: after_compile(field) for field in fields}), compiled


TEACHER = -1  # the row index of the teacher's own task rollout among the pending ones (see score_pending)


def score_pending(
    progs: Programs,
    pending: list[tuple[int, networks.StudentParams]],
    eval_key: jax.Array,
    score_batch: int,
) -> list[tuple[int, dict[str, float]]]:
    """The held-out task rollout of every pending (row index, params), score_batch at a time (the last batch
    padded with copies of its last entry): (row index, its task metrics) for each. Row index TEACHER has the
    teacher drive (its params are any student's, unused), for the bar of each command class."""
    scored = []
    for start in range(0, len(pending), score_batch):
        batch = pending[start : start + score_batch]
        batch += batch[-1:] * (score_batch - len(batch))
        teacher_acts = jnp.array([r == TEACHER for r, _ in batch])
        metrics = sharding.host(progs.task([p for _, p in batch], eval_key, teacher_acts))
        scored += [(r, floats({k: v[b] for k, v in metrics.items()})) for b, (r, _) in enumerate(batch)]
    return list(dict(scored).items())  # (the padding's duplicates dropped)


def record_scores(
    rows: list[dict[str, Any]],
    scored: list[tuple[int, dict[str, float]]],
    run_dir: pathlib.Path,
    cfg: StudentRun,
    teacher_run: TeacherRun,
) -> None:
    """Put each iterate's task metrics in its row, and in its saved metrics.json once it is on disk; the
    teacher's in report.TEACHER_TASK."""
    for r, metrics in scored:
        if r == TEACHER:
            if sharding.is_writer():
                io.atomic_write(run_dir / report.TEACHER_TASK, io.json_bytes(metrics))
            continue
        rows[r].update(metrics)
        j = int(rows[r]["iterate"])
        if sharding.is_writer() and checkpoint.iterate_dir(run_dir, j).is_dir():  # (else saved after, with it)
            checkpoint.save_iterate(run_dir, j, cfg, teacher_run, None, rows[r])


def resolve(run: StudentRun) -> tuple[StudentRun, Teacher]:
    """Apply --smoke, load the teacher (clear errors), validate against its env."""
    run = smoke(run) if run.smoke else run
    try:
        teacher = load_teacher(run.teacher)
    except CheckpointError as e:
        raise SystemExit(f"student: --teacher: {e}") from None
    return validate(run, teacher.run.env), teacher


def run(cfg: StudentRun) -> dict[str, Any]:
    """Distil a student; returns the run summary. NOT a pure function."""
    t0 = time.perf_counter()  # wall-clock of the whole distillation: compiling, rollouts, fits, evaluations
    cfg, teacher = resolve(cfg)
    d = cfg.dagger
    check_teacher_matches_env(teacher, teacher.run.env, cfg.teacher)
    if not cfg.resume:
        io.require_new_run(pathlib.Path(cfg.run_dir), ("resume.json", "iterate_*"))
    run_dir = io.make_run_dir(cfg.run_dir)
    meta = resume.read_meta(cfg, run_dir) if cfg.resume else None  # (before anything compiles)
    sharding.initialize(cfg.distributed)
    devices, writer = sharding.device_count(cfg.devices, cfg.num_envs), sharding.is_writer()
    env = envs.Go1Env(rollout_env_config(teacher.run.env, d))
    mesh = sharding.make_mesh(devices) if devices > 1 else None
    fns = make_dagger(env, teacher, cfg, lambda tree, n: sharding.constrain(mesh, tree, n))
    if meta is not None and (note := resume.fit_dtype_note(meta, fns.fit_bfloat16, jax.default_backend())):
        print(note)
    progs = make_programs(fns, cfg, env, mesh)

    key = jax.random.PRNGKey(cfg.seed)
    key, k_init = jax.random.split(key)
    progs, compiled = compile_programs(fns, progs, k_init, d.score_batch)
    fs, rs = progs.init(k_init)
    data, holdout = progs.new_buffers()
    eval_key = jax.random.PRNGKey(cfg.seed + 7919)  # the same held-out task rollout for every iterate
    rows: list[dict[str, Any]] = []
    regret_sets: list[buffer_lib.Buffer] = []
    pending: list[tuple[int, networks.StudentParams]] = []  # (row index, params) of iterates not yet scored
    start = 1
    if meta is not None:  # (--resume)
        fresh = resume.Resumed(0, fs, rs, data, holdout, key, rows, regret_sets)
        state = resume.load(run_dir, meta, env, fresh)
        start = state.iteration + 1
        fs, rs, data, holdout = progs.place(
            state.fit, state.rollout, state.data, state.holdout
        )  # on this run's devices
        key, rows, regret_sets = state.key, state.rows, state.regret_sets
        for stale in io.set_aside_after(run_dir, "iterate_", start):
            print(f"moved {stale.name} to {stale.parent}: it is newer than the resume point (iterate {start})")
        unscored = [r for r in range(len(rows)) if SCORE not in rows[r]]
        iterates = [rows[r]["iterate"] for r in unscored]
        pending = list(zip(unscored, checkpoint.load_iterates(run_dir, cfg, teacher.run, iterates)))
    if not (run_dir / report.TEACHER_TASK).is_file():  # the teacher's task rollout, scored with the first iterates
        pending.insert(0, (TEACHER, fs.params))

    if start == 1:
        rows.append({"iteration": 0, "iterate": 1, "fit/bfloat16": float(fns.fit_bfloat16), **compiled()})
        if writer:
            checkpoint.save_iterate(run_dir, 1, cfg, teacher.run, fs.params, rows[-1])
        pending.append((0, fs.params))
    clock_offset = rows[-1].get("wall_clock_s", 0.0)  # a resumed run's clock goes on from where it stopped

    from tqdm import tqdm

    bar = tqdm(range(start, d.iterations + 1), desc=f"{d.mode} iteration", unit="it")
    for i in bar:
        key, k_roll, k_add, k_hold, k_fit, k_loss = jax.random.split(key, 6)
        b = beta(d, i)
        # COLLECT with pi_i (beta_i mixture), every state labelled by the teacher
        t_collect = time.perf_counter()
        rs, segments, roll = jax.block_until_ready(progs.collect(fs.params, rs, k_roll, jnp.float32(b)))
        t_fit = time.perf_counter()
        train_segs, hold_segs = progs.split(segments)
        # SCORE pi_i on D_i before fitting: l_i(pi_i)
        on_policy = progs.loss_on(fs.params, segment_buffer(train_segs), k_loss, progs.on_frames)
        # AGGREGATE
        data = progs.add(data, train_segs, k_add)
        holdout = progs.add(holdout, hold_segs, k_hold)
        regret_sets.append(progs.regret_set(hold_segs))
        # FIT pi_{i+1} on all of D
        fs, fit_metrics = jax.block_until_ready(progs.fit(fs, data, k_fit))
        # EVALUATE pi_{i+1}: the held-out loss now, the task rollout every score_batch iterates
        t_eval = time.perf_counter()
        held = progs.loss_on(fs.params, holdout, k_loss, LOSS_FRAMES)
        pending.append((len(rows), fs.params))
        rows.append({"iterate": i + 1})  # this iterate's row, for scoring to fill in
        if len(pending) >= d.score_batch or i == d.iterations:
            record_scores(rows, score_pending(progs, pending, eval_key, d.score_batch), run_dir, cfg, teacher.run)
            pending = []
        t_end = time.perf_counter()
        row = {
            "iteration": i,
            "iterate": i + 1,
            "beta": b,
            "env_steps": i * cfg.num_envs * d.rollout_length,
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
        row = {**floats(sharding.host(row)), **rows[-1]}
        finite = all(math.isfinite(v) for k, v in row.items() if k.startswith("loss")) and bool(progs.finite(fs.params))
        if not finite:
            raise SystemExit(
                f"NaN or inf in the loss or parameters at iteration {i}; stopped without saving iterate {i + 1}. "
                f"The last good iterate is {checkpoint.iterate_dir(run_dir, i)} (rerun with --resume to continue "
                "from it)"
            )
        rows[-1] = row
        if start == 1:  # (the compile seconds so far; all by the last iteration, whose scoring needs the last)
            rows[0].update(compiled())
        try:
            state = (fs, rs, data, holdout, key, regret_sets)
            state = sharding.host(state) if jax.process_count() > 1 else state  # (all processes gather)
            if writer:
                checkpoint.save_iterate(run_dir, i + 1, cfg, teacher.run, state[0].params, row)
                resume.save(run_dir, i, cfg, resume.Resumed(i, *state[:5], rows, state[5]), env)
        except OSError as e:
            raise SystemExit(
                f"could not write iterate {i + 1} in {run_dir} ({e.strerror or e}); iterate {i} and its resume "
                f"state are intact. Free space or fix permissions, then rerun with --resume"
            ) from None
        if writer:
            write_csv(run_dir / "metrics.csv", rows)
        last_scored = next((r for r in reversed(rows) if SCORE in r), {})
        bar.set_postfix(
            loss=f"{row['loss/train']:.4f}",
            held=f"{row['loss/heldout']:.4f}",
            ret=f"{last_scored.get(SCORE, float('nan')):.4f}",
            falls=f"{last_scored.get(FALLS, float('nan')):.3f}",
        )
    bar.close()
    if pending:  # a resumed run with no iteration left to run
        record_scores(rows, score_pending(progs, pending, eval_key, d.score_batch), run_dir, cfg, teacher.run)
        if writer:
            write_csv(run_dir / "metrics.csv", rows)
    return report.finish(run_dir, cfg, teacher.run, rows, regret_sets, progs.loss_on, write=writer)
