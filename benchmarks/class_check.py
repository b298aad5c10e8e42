"""What the best-iterate rule's per-class check says of finished students: the held-out task rollout that scores
DAgger's iterates (student/dagger.py task_rollout, MJX), driven by the teacher and by each student from the same
starts and the CPU suite's commands, its share of episodes passed per command class (student/segments.py, judged
as the suite judges an episode), and the classes student/report.py `failed_classes` flags. Compare its columns with
the suite's per-command success (`train.py eval --full`) to see whether the rule sees what the suite sees.

Usage: python benchmarks/class_check.py --teacher T --students S1 [S2 ...] [--envs 512] [--steps 500] [--seed 0]
(each student's own DAgger config sets the rollout's env; default size: the training run's, dagger.eval_envs and
dagger.eval_steps. On the 2-core CPU a policy's 256 x 500 steps take a few minutes with compiling.)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]  # the repo root (no install needed)


def scores(teacher_dir: str, student_dir: str, envs_n: int, steps: int, seed: int, cache: dict) -> tuple[dict, dict]:
    """The task rollout's metrics with the teacher driving, then with the student driving (the teacher's once per
    rollout env config, kept in `cache`)."""
    import jax

    import envs
    from common.metrics import floats
    from student import checkpoint
    from student.config import rollout_env_config
    from student.dagger import check_teacher_matches_env, make_dagger
    from teacher import load_teacher

    student = checkpoint.load_student(student_dir)
    teacher = load_teacher(teacher_dir)
    env = envs.Go1Env(rollout_env_config(teacher.run.env, student.run.dagger))
    check_teacher_matches_env(teacher, env.cfg, teacher_dir)
    scoring = dataclasses.replace(student.run.dagger, eval_envs=envs_n, eval_steps=steps)
    task = jax.jit(make_dagger(env, teacher, dataclasses.replace(student.run, dagger=scoring)).task_rollout)
    key = jax.random.PRNGKey(seed)
    config = repr(env.cfg)  # (an EnvConfig holds dicts: not hashable)
    if config not in cache:
        cache[config] = floats(task(student.params, key, True))
    return cache[config], floats(task(student.params, key, False))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", required=True)
    p.add_argument("--students", nargs="+", required=True)
    p.add_argument("--envs", type=int, default=512)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="", help="write the rows as JSON here")
    args = p.parse_args()

    from student.report import failed_classes
    from student.segments import CLASS_ENVS, CLASS_SUCCESS, CLASSES

    rows, cache = {}, {}
    for path in args.students:
        teacher, student = scores(args.teacher, path, args.envs, args.steps, args.seed, cache)
        rows[path] = {"teacher": teacher, "student": student, "failed": failed_classes(student, teacher)}
        cells = [
            f"{n} {student[CLASS_SUCCESS.format(n)]:.2f}/{teacher[CLASS_SUCCESS.format(n)]:.2f}"
            f" ({teacher[CLASS_ENVS.format(n)]:.0f})"
            for n in CLASSES
        ]
        print(f"{path}: student/teacher (envs) " + "  ".join(cells) + f"  failed: {rows[path]['failed']}")
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
