"""`python train.py` with no arguments: the pipeline in minutes on a CPU, from the shipped checkpoints.

1. Distil a fresh student from the shipped teacher with a short DAgger run (few envs, a few iterations).
2. Evaluate the shipped teacher, the shipped DAgger student, the shipped BC student and the fresh student in
   C MuJoCo on a small suite, print the comparison and say where the reports are.
Whatever is not shipped yet is skipped and named; with no teacher at all it falls back to the env tour.
"""

from __future__ import annotations

import pathlib
import shutil

from evaluation import report
from evaluation.run import EvalRun, evaluate

DEMO_MARK = ".lbc-demo"  # marks a directory the demo made, so the next demo may replace it

GPU_COMMANDS = """Full-scale versions (GPU):
  python train.py teacher --run-dir runs/teacher                                  # PPO teacher, 4096 envs
  python train.py student --teacher checkpoints/teacher --run-dir runs/student    # DAgger, 4096 envs
  python train.py student --teacher checkpoints/teacher --dagger.mode bc --run-dir runs/bc
  python train.py eval --policy checkpoints/teacher checkpoints/student checkpoints/bc --full"""


def run(
    checkpoints: pathlib.Path,
    out_dir: str = "runs/demo",
    iterations: int = 3,
    num_envs: int = 16,
    levels: tuple[int, ...] = (0, 5, 9),
) -> None:
    """The demo; `out_dir` receives the fresh student and the evaluation reports."""
    teacher = checkpoints / "teacher"
    if not (teacher / "config.json").is_file():
        from envs.tour import tour

        print(f"No shipped teacher at {teacher}: running the environment tour instead.\n")
        tour()
        print("\n" + GPU_COMMANDS)
        return
    from student.config import DaggerConfig, StudentRun
    from student.train import run as distil

    out = pathlib.Path(out_dir)
    print(f"1/2 DAgger on the CPU from {teacher}: {iterations} iterations x {num_envs} envs x 100 steps")
    dagger = DaggerConfig(
        rollout_length=100,
        iterations=iterations,
        buffer_frames=200_000,
        minibatch_size=512,
        eval_envs=num_envs,
        eval_steps=200,
        score_batch=1,  # a CPU steps a batch of iterates no faster than one at a time
        regret_segments=2,
        holdout_fraction=0.125,
    )
    fresh = out / "student"
    if fresh.exists():  # every demo distils a fresh student; remove an earlier demo's, never anything else
        if not (fresh / DEMO_MARK).is_file():
            raise SystemExit(
                f"{fresh} exists and is not an earlier demo's student; pass another --out-dir (or delete it)"
            )
        shutil.rmtree(fresh)
    fresh.mkdir(parents=True)
    (fresh / DEMO_MARK).write_text("written by the demo (train.py with no arguments); the next demo replaces it\n")
    summary = distil(StudentRun(teacher=str(teacher), num_envs=num_envs, dagger=dagger, run_dir=str(fresh)))
    print(f"fresh student: best iterate {summary['best_iterate']} after {int(summary['env_steps']):,} env steps")
    policies = {"teacher": teacher}
    for name in ("student", "bc"):
        if (checkpoints / name / "config.json").is_file():
            policies[f"shipped {name}"] = checkpoints / name
        else:
            print(f"(no shipped {name} checkpoint at {checkpoints / name}: skipped)")
    policies["fresh student"] = fresh / "best"
    print(f"\n2/2 CPU evaluation in C MuJoCo: {', '.join(policies)}")
    from pipeline.policies import policy_factories

    env_cfg, factories = policy_factories(tuple(str(p) for p in policies.values()))
    named = dict(zip(policies, factories.values()))
    run_cfg = EvalRun(levels=levels, seeds=1, out_dir=str(out / "eval"))
    _, paths, totals = evaluate(run_cfg, env_cfg, named, table=False)
    print(f"per terrain and level: {paths['csv']}, {paths['png']}\n\n{GPU_COMMANDS}\n")
    print(f"CPU evaluation in C MuJoCo, {totals[0]['episodes']} episodes per policy:")
    report.print_summary(totals)
