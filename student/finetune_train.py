"""The fine-tuning loop: the one impure function around student/finetune.py's pure update.

`run(cfg)` loads the student and its teacher, scores the student as it came (update 0) and every eval_every
updates on DAgger's held-out task rollout, writes each scored iterate as a student checkpoint (`update_<n>/`,
loadable by `train.py eval` like any student) with the resume state beside it, and ends with best/ (picked by
DAgger's rule, student/report.py `best_iterate`), final/ and metrics.csv. It is NOT jittable.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time
from typing import Any

import jax

import envs
from common import checkpoint as io
from common import configio
from common.errors import CheckpointError
from common.metrics import floats, write_csv
from student import checkpoint, report
from student.config import FinetuneRun, finetune_smoke, rollout_env_config, validate_finetune
from student.dagger import FALLS, SCORE, check_teacher_matches_env, make_dagger
from student.finetune import TrainState, make_finetune
from teacher import load_teacher

RESUMABLE_CHANGES = ("resume", "run_dir", "max_minutes")


def iterate_dir(run_dir: pathlib.Path, n: int) -> pathlib.Path:
    return run_dir / f"update_{n:04d}"


def resolve(cfg: FinetuneRun) -> FinetuneRun:
    return validate_finetune(finetune_smoke(cfg) if cfg.smoke else cfg)


def teacher_path(cfg: FinetuneRun, recorded: str) -> str:
    """--teacher, else the path the student recorded; a clear error when neither is a directory."""
    path = cfg.teacher or recorded
    if not pathlib.Path(path).is_dir():
        raise SystemExit(f"finetune: teacher {path!r} is not a directory; pass --teacher (the student's teacher)")
    return path


def run(cfg: FinetuneRun) -> pathlib.Path:
    """Fine-tune; returns best/'s path. NOT a pure function."""
    cfg = resolve(cfg)
    try:
        student = checkpoint.load_student(cfg.student)
    except CheckpointError as e:
        raise SystemExit(f"finetune: --student: {e}") from None
    teacher = load_teacher(teacher_path(cfg, student.run.teacher))
    env = envs.Go1Env(rollout_env_config(teacher.run.env, student.run.dagger))
    check_teacher_matches_env(teacher, env.cfg, cfg.teacher or student.run.teacher)
    if student.teacher_run.network != teacher.run.network or student.layout != teacher.layout:
        raise SystemExit(f"finetune: {cfg.student} was not distilled from a teacher like this one; pass its --teacher")
    net, _ = checkpoint.template(student.run, student.teacher_run)
    fns = make_finetune(env, teacher, net, student.run.network.history_len, cfg)
    f = cfg.finetune
    # the held-out task rollout that scores DAgger's iterates, at this run's size
    scoring = dataclasses.replace(student.run.dagger, eval_envs=f.eval_envs, eval_steps=f.eval_steps)
    task = jax.jit(make_dagger(env, teacher, dataclasses.replace(student.run, dagger=scoring)).task_rollout)
    init, update = jax.jit(fns.init), jax.jit(fns.update, donate_argnums=(0, 1))

    run_dir = io.make_run_dir(cfg.run_dir)
    if not cfg.resume:
        io.require_new_run(run_dir, ("LATEST", "update_*"))
    key = jax.random.PRNGKey(cfg.seed)
    key, k_init, k_eval = jax.random.split(key, 3)
    t_start = time.perf_counter()
    ts, rs = init(student.params, k_init)
    rows: list[dict[str, Any]] = []
    if cfg.resume:
        ts, rs, key, rows = load_resume(cfg, run_dir, ts, rs, key, env)
    else:
        teacher_scores = floats(task(student.params, k_eval, True))
        io.atomic_write(run_dir / report.TEACHER_TASK, io.json_bytes(teacher_scores))
        rows = [save_iterate(cfg, run_dir, student, ts, rs, key, env, (task, k_eval), [], {}, 0.0)]
    teacher_scores = json.loads((run_dir / report.TEACHER_TASK).read_text())
    from tqdm import tqdm

    bar = tqdm(total=f.updates, initial=int(ts.updates), desc="finetune", unit="update")
    wall_offset = rows[-1]["wall_clock_s"] if rows else 0.0
    while int(ts.updates) < f.updates:
        key, k = jax.random.split(key)
        ts, rs, out = update(ts, rs, k)
        bar.update(1)
        n = int(ts.updates)
        if not float(out["finite"]):
            bar.close()
            raise SystemExit(f"NaN or inf at update {n}; the last good iterate is in {run_dir} (rerun with --resume)")
        if n % f.eval_every == 0 or n == f.updates:  # (a time limit stops here too: the same iterates either way)
            out_of_time = cfg.max_minutes > 0 and (time.perf_counter() - t_start) / 60 >= cfg.max_minutes
            metrics, wall = floats(out), wall_offset + time.perf_counter() - t_start
            rows.append(save_iterate(cfg, run_dir, student, ts, rs, key, env, (task, k_eval), rows, metrics, wall))
            bar.set_postfix(
                ret=f"{rows[-1][SCORE]:.4f}", falls=f"{rows[-1][FALLS]:.3f}", bc=f"{metrics['loss/bc']:.4f}"
            )
            if out_of_time and n < f.updates:
                bar.close()
                print(f"stopped after {cfg.max_minutes} min at update {n}; continue with --resume")
                return iterate_dir(run_dir, n)
    bar.close()
    best = report.best_iterate(rows, teacher_scores)
    for name, n in (("best", int(best["update"])), ("final", int(rows[-1]["update"]))):
        io.replace_dir(iterate_dir(run_dir, n), run_dir / name)
    summary = {
        "best_update": int(best["update"]),
        "best_score": {SCORE: best[SCORE], FALLS: best[FALLS]},
        "start_score": {SCORE: rows[0][SCORE], FALLS: rows[0][FALLS]},
        "env_steps": rows[-1]["env_steps"],
    }
    io.atomic_write(run_dir / "summary.json", io.json_bytes(summary))
    print(json.dumps(summary, indent=1))
    return run_dir / "best"


def save_iterate(
    cfg: FinetuneRun,
    run_dir: pathlib.Path,
    student: checkpoint.Student,
    ts: TrainState,
    rs: Any,
    key: jax.Array,
    env: envs.Go1Env,
    scorer: tuple[Any, jax.Array],
    rows: list[dict[str, Any]],
    metrics: dict[str, float],
    wall: float,
) -> dict[str, Any]:
    """Score the actor on the held-out task rollout (`scorer`: the jitted rollout and its key), write update_<n>/
    (a student checkpoint with the resume state beside it), the rows so far with this one (metrics.csv,
    rows.json), and point LATEST at it; returns the iterate's row."""
    n = int(ts.updates)
    task, k_eval = scorer
    scores = floats(task(ts.params.actor, k_eval, False))
    row = {"update": n, "env_steps": n * cfg.num_envs * cfg.finetune.unroll_length, "wall_clock_s": wall,
           **scores, **metrics}  # fmt: skip
    path = iterate_dir(run_dir, n)
    iterate_metrics = {**row, "finetune": configio.to_dict(cfg), "from": str(cfg.student)}
    if not (path / "resume.msgpack").is_file():  # (written whole or not at all: see checkpoint.save)
        resume = {"train_state": ts, "env": env.essential_state(rs.env), "history": rs.history,
                  "episode_step": rs.episode_step, "key": key}  # fmt: skip
        extra = {"resume.msgpack": io.to_msgpack(resume), "finetune.json": io.json_bytes(configio.to_dict(cfg))}
        checkpoint.save(path, student.run, student.teacher_run, ts.params.actor, iterate_metrics, extra)
    write_csv(run_dir / "metrics.csv", [*rows, row])
    io.atomic_write(run_dir / "rows.json", io.json_bytes([*rows, row]))
    io.point_latest(run_dir, path.name)
    return row


def _read_rows(run_dir: pathlib.Path) -> list[dict[str, Any]]:
    path = run_dir / "rows.json"
    return json.loads(path.read_text()) if path.is_file() else []


def load_resume(cfg: FinetuneRun, run_dir: pathlib.Path, ts: TrainState, rs: Any, key: jax.Array, env: envs.Go1Env):
    """The state saved with run_dir's latest iterate, after checking its config against this one."""
    path = io.latest(run_dir)
    if path is None:
        raise SystemExit(f"--resume: no iterate in {run_dir} (its LATEST file names the newest)")
    try:
        saved = configio.from_dict(FinetuneRun, json.loads((path / "finetune.json").read_text()))
    except (OSError, ValueError) as e:
        raise SystemExit(
            f"--resume: {path}/finetune.json is missing or unreadable ({e}); resume from another iterate (write its "
            f"name into {run_dir}/LATEST) or start a new --run-dir"
        ) from None
    differ = configio.differences(saved, cfg, ignore=RESUMABLE_CHANGES)
    if differ:
        raise SystemExit(f"--resume: {', '.join(differ)} differ from {path}'s config; resume with the same values")
    template = {"train_state": ts, "env": env.essential_state(rs.env), "history": rs.history,
                "episode_step": rs.episode_step, "key": key}  # fmt: skip
    try:
        state = io.read_msgpack(path / "resume.msgpack", template, "resume from an earlier iterate via LATEST")
    except CheckpointError as e:
        raise SystemExit(f"--resume: {e}") from None
    rs = rs.replace(env=jax.jit(env.restore_state)(state["env"]), history=state["history"],
                    episode_step=state["episode_step"])  # fmt: skip
    n = int(state["train_state"].updates)
    rows = [r for r in _read_rows(run_dir) if r["update"] <= n]
    for stale in io.set_aside_after(run_dir, "update_", n):
        print(f"moved {stale.name} to {stale.parent}: it is newer than LATEST ({path.name}), which resumes")
    print(f"resumed from {path} at update {n}")
    return state["train_state"], rs, state["key"], rows
