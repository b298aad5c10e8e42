"""lbc-quadruped command line.

    python train.py                 the demo (CPU, minutes): distil a student from the shipped teacher, evaluate all
    python train.py teacher ...     PPO teacher on privileged observations (--smoke: 1-2 CPU minutes)
    python train.py student --teacher PATH ...   DAgger student (--dagger.mode bc: behaviour cloning)
    python train.py finetune --student PATH ...  PPO on the student's own observations, kept near the teacher
    python train.py eval --policy PATH [PATH ...]   CPU evaluation suite over terrain types (C MuJoCo)
    python train.py bench ...       env-steps/s of the MJX env (benchmarks/env_throughput.py)
    python train.py export --policy PATH --out FILE.onnx|FILE.npz   a policy for a robot computer, with its contract
    python train.py view --policy PATH [--terrain TYPE --level N | --terrain-file F]   watch it walk, steer it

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
    """The pipeline on a CPU in minutes: distil a student from the shipped teacher, compare everything shipped."""

    checkpoints: str = "checkpoints"
    """Directory of the shipped checkpoints (teacher/, student/, bc/)."""
    out_dir: str = "runs/demo"
    """Where the fresh student and the evaluation reports go."""
    iterations: int = 3
    """DAgger iterations of the fresh student."""
    num_envs: int = 16
    """Envs of the CPU DAgger run."""
    levels: tuple[int, ...] = (0, 5, 9)
    """Terrain levels of the comparison suite."""


@dataclass(frozen=True)
class Bench:
    """Env-steps/s vs number of envs (on this machine's default JAX device)."""

    num_envs: tuple[int, ...] = (16, 64)
    """Env counts to time."""
    unroll: int = 20
    """Steps per timed jitted scan."""
    baseline: bool = False
    """Also time MuJoCo Playground's Go1JoystickRoughTerrain (needs the `playground` package)."""


@dataclass(frozen=True)
class Export:
    """A teacher, student or BC checkpoint as ONNX (or .npz weights for NumPy), its deploy contract inside and in
    FILE.contract.json beside it; `train.py eval --policy FILE` scores the file through onnxruntime (or NumPy)."""

    policy: str
    """Checkpoint directory to export."""
    out: str
    """Output file: .onnx (onnxruntime, any ONNX runtime) or .npz (weights for evaluation/exported.py's NumPy
    forward pass)."""


def demo(cfg: Demo) -> None:
    """Run the demo (pipeline/demo.py); without a shipped teacher it tours the environment instead."""
    from pipeline.demo import run

    run(pathlib.Path(cfg.checkpoints), cfg.out_dir, cfg.iterations, cfg.num_envs, cfg.levels)


def bench(cfg: Bench) -> None:
    """Time the MJX env (see benchmarks/env_throughput.py for every option)."""
    argv = ["env_throughput.py", "--num-envs", *map(str, cfg.num_envs), "--unroll", str(cfg.unroll)]
    if cfg.baseline:
        argv.append("--baseline")
    sys.argv = argv
    runpy.run_path(str(ROOT / "benchmarks" / "env_throughput.py"), run_name="__main__")


def view(cfg: object) -> None:
    """Watch one policy in MuJoCo's viewer (evaluation/viewer.py) on the episode its flags name."""
    from evaluation.run import EvalRun, episodes_for
    from evaluation.terrain_file import TerrainFileError
    from evaluation.viewer import view as open_viewer
    from pipeline.policies import policy_factories

    env_cfg, factories = policy_factories((cfg.policy,))
    if not 0 <= cfg.level < env_cfg.terrain.num_levels:
        raise SystemExit(f"view: --level {cfg.level} outside 0..{env_cfg.terrain.num_levels - 1}")
    where = {"terrain_file": cfg.terrain_file, "terrain_cell": cfg.terrain_cell, "terrain_height": cfg.terrain_height}
    run = EvalRun(terrains=(cfg.terrain,), levels=(cfg.level,), seeds=cfg.seed + 1, commands=("forward",), **where)
    try:
        env_cfg, episodes = episodes_for(run, env_cfg)
    except (TerrainFileError, ValueError) as e:
        raise SystemExit(f"view: {e}") from None
    status = open_viewer(env_cfg, next(iter(factories.values())), episodes[-1], cfg)
    if status:
        raise SystemExit(status)


def subcommands() -> dict[str, type]:
    """The subcommands and their config classes (tyro builds the CLI from them)."""
    from evaluation.run import EvalRun
    from evaluation.viewer import ViewRun
    from student.config import FinetuneRun, StudentRun
    from teacher.config import TeacherRun

    return {
        "demo": Demo,
        "teacher": TeacherRun,
        "student": StudentRun,
        "finetune": FinetuneRun,
        "eval": EvalRun,
        "bench": Bench,
        "export": Export,
        "view": ViewRun,
    }


def parse(argv: list[str]) -> object:
    """The config that `python train.py ARGV` runs (no arguments: the demo)."""
    return Demo() if not argv else tyro.extras.subcommand_cli_from_dict(subcommands(), args=argv)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    from common import xla_cpu

    cfg = parse(argv)
    if compiles_mjx(cfg):
        xla_cpu.use_classic_cpu_emitters()  # shorter CPU compiles of MJX programs; GPU code unchanged
    from common.errors import CheckpointError, ConfigError

    try:
        dispatch(cfg)
    except ConfigError as e:  # a value the user set: name it, no traceback from deep inside
        raise SystemExit(f"config error: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"checkpoint error: {e}") from None


def compiles_mjx(cfg: object) -> bool:
    """Whether the subcommand compiles MJX programs (all but a plain `eval`). XLA:CPU's classic emitters compile
    those in a third to a half less time (common/xla_cpu.py) but run the evaluation's policy networks 1.3-2.5x
    slower (benchmarks/RESULTS.md), so `eval` without --also-mjx keeps XLA's default."""
    from evaluation.run import EvalRun
    from evaluation.viewer import ViewRun

    if isinstance(cfg, Export | ViewRun):
        return False
    return not isinstance(cfg, EvalRun) or cfg.also_mjx


def dispatch(cfg: object) -> None:
    """Run the subcommand a parsed config belongs to."""
    from evaluation.run import EvalRun
    from evaluation.viewer import ViewRun
    from student.config import FinetuneRun, StudentRun
    from teacher.config import TeacherRun

    if isinstance(cfg, Demo):
        demo(cfg)
    elif isinstance(cfg, TeacherRun):
        from teacher.train import run

        run(cfg)
    elif isinstance(cfg, StudentRun):
        from student.train import run

        run(cfg)
    elif isinstance(cfg, FinetuneRun):
        from student.finetune_train import run

        run(cfg)
    elif isinstance(cfg, EvalRun):
        from evaluation import report
        from evaluation.run import evaluate, planned_workers, use_compile_cache
        from evaluation.runner import worker_pool
        from evaluation.terrain_file import TerrainFileError
        from pipeline.policies import policy_factories, warm_up

        use_compile_cache(cfg.compile_cache)  # (before the workers start: they inherit it)
        workers = planned_workers(cfg)
        with worker_pool(workers, warm_up) as pool:  # the workers import while the checkpoints load here
            env_cfg, factories = policy_factories(cfg.policy)
            try:
                _, paths, totals = evaluate(cfg, env_cfg, factories, pool=pool, workers=workers)
            except (TerrainFileError, ValueError) as e:
                raise SystemExit(f"eval: {e}") from None
        print("\n".join(f"wrote {k}: {v}" for k, v in paths.items() if v) + "\n")
        report.print_summary(totals)
    elif isinstance(cfg, ViewRun):
        view(cfg)
    elif isinstance(cfg, Export):
        from pipeline.export import export

        out = export(cfg.policy, cfg.out)
        print(f"wrote {out} and {out.name}.contract.json (evaluate it: python train.py eval --policy {out})")
    else:
        bench(cfg)


if __name__ == "__main__":
    main()
