"""The end of a DAgger run: the best iterate, the loss matrix and its regret curve, summary.json and dagger.png."""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from common import checkpoint as io
from common import sharding
from student import buffer as buffer_lib
from student import checkpoint, no_regret
from student.config import StudentRun
from student.dagger import FALLS, SCORE
from student.segments import CLASS_ENVS, CLASS_SUCCESS, CLASSES
from teacher.config import TeacherRun

REWARD_TOLERANCE = 0.02  # see best_iterate
CLASS_FRACTION = 0.75  # of the teacher's success that an iterate must keep in a command class (best_iterate)
MIN_CLASS_ENVS = 20  # command classes that fewer of the rollout's envs ran are not judged
TEACHER_TASK = "teacher_task.json"  # the teacher's task metrics on the same held-out rollout, in the run directory


def failed_classes(row: dict[str, Any], teacher: dict[str, float]) -> list[str]:
    """The command classes (the CPU suite's, student/segments.py) in which a smaller share of an iterate's episodes
    on the held-out task rollout passed, judged as the suite judges an episode, than CLASS_FRACTION of the
    teacher's share on the same starts and commands."""
    judged = [n for n in CLASSES if teacher.get(CLASS_ENVS.format(n), 0.0) >= MIN_CLASS_ENVS]
    keys = {n: CLASS_SUCCESS.format(n) for n in judged}
    return [n for n, k in keys.items() if k in row and k in teacher and row[k] < CLASS_FRACTION * teacher[k]]


def best_iterate(rows: list[dict[str, Any]], teacher: dict[str, float] | None = None) -> dict[str, Any]:
    """The row of the iterate with the fewest falls per minute on the held-out task rollout among those whose
    reward per step is within REWARD_TOLERANCE (relative) of the best one's; ties go to the higher reward. With
    the teacher's task metrics, only the iterates that fail the fewest command classes (failed_classes) compete.

    Why falls first: the evaluation suite's success is "did not fall and covered >= 80% of the commanded
    distance", and most failed episodes are falls. After the first few iterations every iterate's reward per
    step lies within ~2% of the others' (0.0245-0.0250 in H100 runs, on training's commands), so picking
    its maximum picks noise; the falls separate them. The reward gate keeps a student that stands still (no
    falls, no tracking reward) from winning. Why classes: the reward and the falls average over the command
    mix, and an iterate that gives up one class (a student that cannot step sideways) can still lead both; the
    fewest, not none: a student may trail its teacher by a quarter in a class (turning) at every iterate, and
    an iterate that has lost a class (sidesteps at 0.60 against its sibling's 0.88 and the teacher's 0.88 in
    benchmarks/RESULTS.md) also trails in others."""
    failures = [len(failed_classes(r, teacher or {})) for r in rows]
    rows = [r for r, n in zip(rows, failures, strict=True) if n == min(failures)]
    top = max(r[SCORE] for r in rows)
    gate = top - REWARD_TOLERANCE * abs(top)
    eligible = [r for r in rows if r[SCORE] >= gate]
    return min(eligible, key=lambda r: (r.get(FALLS, math.inf), -r[SCORE]))


def loss_matrix(
    params: list[Any], regret_sets: list[buffer_lib.Buffer], loss_on: Callable, key: jax.Array, n_frames: int
) -> np.ndarray:
    """L[i, j]: iterate j (1..N+1) on D_i's held-out sample (i = 1..N)."""
    return np.array([[float(sharding.host(loss_on(p, s, key, n_frames))) for p in params] for s in regret_sets])


def finish(
    run_dir: pathlib.Path,
    cfg: StudentRun,
    teacher_run: TeacherRun,
    rows: list[dict[str, Any]],
    regret_sets: list[buffer_lib.Buffer],
    loss_on: Callable,
    write: bool = True,
) -> dict[str, Any]:
    """best/ and final/ (copies of their iterates), the loss matrix and its regret curve, summary.json, the plot
    (`write` False: a multi-host run's other processes take part in the loss matrix and write nothing; run_dir
    must then be on a filesystem every host sees)."""
    teacher_file = run_dir / TEACHER_TASK
    teacher = json.loads(teacher_file.read_text()) if teacher_file.is_file() else {}
    best = best_iterate(rows, teacher)  # row k scores iterate k + 1 (row 0: the initial student)
    failed = failed_classes(best, teacher)
    if failed:
        print(
            f"note: no iterate tracks every command class within {CLASS_FRACTION:.0%} of the teacher's success; "
            f"the best one falls short in {', '.join(failed)}"
        )
    for name, j in (("best", int(best["iterate"])), ("final", int(rows[-1]["iterate"]))):
        if write:
            io.replace_dir(checkpoint.iterate_dir(run_dir, j), run_dir / name)
    params = checkpoint.load_iterates(run_dir, cfg, teacher_run, range(1, len(rows) + 1))
    n_frames = min(8192, cfg.dagger.regret_segments * cfg.dagger.rollout_length)
    matrix = loss_matrix(params, regret_sets, loss_on, jax.random.PRNGKey(cfg.seed + 1), n_frames)
    regret = no_regret.dagger_regret(matrix) if matrix.size else {}
    summary = {
        "mode": cfg.dagger.mode,
        "best_iterate": int(best["iterate"]),
        "best_score": {SCORE: best[SCORE], FALLS: best.get(FALLS)},
        "best_failed_classes": failed,
        "success_by_class": {
            name: {
                "best": best.get(CLASS_SUCCESS.format(name)),
                "teacher": teacher.get(CLASS_SUCCESS.format(name)),
                "envs": teacher.get(CLASS_ENVS.format(name)),
            }
            for name in CLASSES
        },
        "env_steps": rows[-1].get("env_steps", 0),
        "wall_clock_s": rows[-1].get("wall_clock_s", 0.0),
        "teacher_env_steps": teacher_steps(cfg.teacher),
        "loss_matrix": matrix.tolist(),
        **{k: v.tolist() for k, v in regret.items()},
    }
    if write:
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
        plot(run_dir, rows, regret)
    print(json.dumps({k: summary[k] for k in ("mode", "best_iterate", "best_score", "env_steps")}, indent=1))
    return summary


def teacher_steps(path: str) -> float | None:
    """The env steps the teacher was trained with (its metrics.json), if recorded."""
    metrics = pathlib.Path(path) / "metrics.json"
    if metrics.is_file():
        return json.loads(metrics.read_text()).get("env_steps")
    return None


def plot(run_dir: pathlib.Path, rows: list[dict[str, Any]], regret: dict) -> None:
    """dagger.png: the losses, the task score (and falls) of every iterate, the empirical regret."""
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
