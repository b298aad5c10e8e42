"""lbc-quadruped command line.

    python train.py                 the demo (CPU, minutes): what exists of teacher -> student -> evaluation
    python train.py teacher ...     PPO teacher on privileged observations (--smoke: one CPU minute)
    python train.py student --teacher PATH ...   DAgger student (--dagger.mode bc: behaviour cloning)
    python train.py eval --policy PATH [PATH ...]   CPU evaluation suite over terrain types (C MuJoCo)
    python train.py bench ...       env-steps/s of the MJX env (benchmarks/env_throughput.py)

Every subcommand takes `--help`. Configs are frozen dataclasses parsed by tyro; unknown flags are errors.
"""

from __future__ import annotations

import os
import pathlib
import runpy
import sys
from dataclasses import dataclass

import tyro

ROOT = pathlib.Path(__file__).resolve().parent


@dataclass(frozen=True)
class Demo:
    """Tour the environment on the CPU: an MJX rollout and a CPU-twin stand on every terrain type."""

    level: int = 5
    """Terrain level for the tour (0..9)."""
    mjx_envs: int = 4
    """Number of MJX envs stepped on the CPU."""
    mjx_steps: int = 50
    """Control steps of the MJX rollout (1 s)."""
    stand_s: float = 2.0
    """Seconds the robot stands in the CPU twin on each terrain type."""


@dataclass(frozen=True)
class Bench:
    """Env-steps/s vs number of envs (on this machine's default JAX device)."""

    num_envs: tuple[int, ...] = (16, 64)
    """Env counts to time."""
    unroll: int = 20
    """Steps per timed jitted scan."""
    baseline: bool = False
    """Also time MuJoCo Playground's Go1JoystickRoughTerrain (needs the `playground` package)."""


def demo(cfg: Demo) -> None:
    """Run the environment tour and say which parts of the pipeline are still missing."""
    from envs.demo import tour

    tour(level=cfg.level, mjx_envs=cfg.mjx_envs, mjx_steps=cfg.mjx_steps, stand_s=cfg.stand_s)
    print(
        "\nNot built yet: the teacher (issue 3), the DAgger student (issue 4) and the evaluation suite "
        "(issue 5).\nOnce they exist, `python train.py` distils a student from the shipped teacher and "
        "compares them on the CPU."
    )


def bench(cfg: Bench) -> None:
    """Time the MJX env (see benchmarks/env_throughput.py for every option)."""
    argv = ["env_throughput.py", "--num-envs", *map(str, cfg.num_envs), "--unroll", str(cfg.unroll)]
    if cfg.baseline:
        argv.append("--baseline")
    sys.argv = argv
    runpy.run_path(str(ROOT / "benchmarks" / "env_throughput.py"), run_name="__main__")


def policy_factories(paths: tuple[str, ...]) -> tuple[object, dict]:
    """(env config, {name: picklable policy factory}) for `train.py eval`; the kind (teacher, student, bc) is
    read from each checkpoint, and every observation layout must match the evaluation env's."""
    import functools
    import json

    import envs
    from envs import evaluation, observations
    from student import checkpoint as student_ckpt
    from teacher import checkpoint as teacher_ckpt

    if not paths:
        raise SystemExit("eval: give at least one --policy (a checkpoint directory, or `zero` for standing still)")
    env_cfg, factories = None, {}
    for path in paths:
        if path == "zero":
            factories["zero"] = evaluation.zero_policy
            continue
        config = pathlib.Path(path) / "config.json"
        try:
            kind = json.loads(config.read_text()).get("kind") if config.is_file() else "teacher"
            if kind in student_ckpt.KINDS:
                _, teacher_run, _, layout = student_ckpt.read_config(pathlib.Path(path))
                run_env, policy_cls = teacher_run.env, student_ckpt.StudentEvalPolicy
            else:
                run, layout = teacher_ckpt.read_config(pathlib.Path(path))
                run_env, policy_cls = run.env, teacher_ckpt.TeacherEvalPolicy
        except (teacher_ckpt.CheckpointError, json.JSONDecodeError) as e:
            raise SystemExit(f"eval: {e}") from None
        env_cfg = env_cfg or run_env
        expected = {k: list(v) for k, v in observations.layout(env_cfg).items()}
        if layout != expected:
            raise SystemExit(
                f"eval: {path} was trained on observation layout {layout['privileged']}, but the evaluation env "
                f"has {expected['privileged']}; evaluate policies of one env config together"
            )
        name = pathlib.Path(path).name or path
        factories[name if name not in factories else path] = functools.partial(policy_cls, path)
    return env_cfg or envs.rough(), factories


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    from envs.evaluation import EvalRun
    from student.config import StudentRun
    from teacher.config import TeacherRun

    subcommands = {"demo": Demo, "teacher": TeacherRun, "student": StudentRun, "eval": EvalRun, "bench": Bench}
    cfg = Demo() if not argv else tyro.extras.subcommand_cli_from_dict(subcommands, args=argv)
    if isinstance(cfg, Demo):
        demo(cfg)
    elif isinstance(cfg, TeacherRun):
        from teacher.train import run

        run(cfg)
    elif isinstance(cfg, StudentRun):
        from student.dagger import run

        run(cfg)
    elif isinstance(cfg, EvalRun):
        from envs import evaluation
        from envs.terrain_file import TerrainFileError

        env_cfg, factories = policy_factories(cfg.policy)
        try:
            _, paths = evaluation.evaluate(cfg, env_cfg, factories)
        except (TerrainFileError, ValueError) as e:
            raise SystemExit(f"eval: {e}") from None
        print("\n".join(f"wrote {k}: {v}" for k, v in paths.items() if v))
    else:
        bench(cfg)


if __name__ == "__main__":
    main()
