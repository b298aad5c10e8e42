"""Helpers of the test suite: the CLI as a user runs it (in a subprocess or in-process), the smoke env config,
the DAgger configuration the tests share, a counter of compiled JAX programs, observations recorded in the C twin.
Fixtures live in conftest.py."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import subprocess
import sys
from typing import Any

import jax
import jax.monitoring
import jax.numpy as jnp
import numpy as np

import envs
from student.config import StudentRun

NUM_ENVS = 4
TRAIN_PY = pathlib.Path(__file__).parents[1] / "train.py"

# Every JAX program this process lowers to XLA (a jit's first call per signature, or `.lower()`), counted: tests
# of error paths check that the error came before anything was compiled.
_LOWERINGS = [0]


def _count_lowering(event: str, duration: float, **kwargs: object) -> None:
    if event == "/jax/core/compile/jaxpr_to_mlir_module_duration":
        _LOWERINGS[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count_lowering)


def lowerings() -> int:
    """JAX programs lowered in this process so far."""
    return _LOWERINGS[0]


class Background:
    """A `python train.py ARGS` process started now and waited for later (its output goes to files, so a full pipe
    never stalls it)."""

    def __init__(self, args: tuple[str, ...], out_dir: pathlib.Path, env: dict[str, str]) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        self.stdout, self.stderr = out_dir / "stdout.txt", out_dir / "stderr.txt"
        self.meta: dict[str, str] = {}  # what a fixture noted at the start (e.g. a hash of the run's input)
        with open(self.stdout, "w") as out, open(self.stderr, "w") as err:
            self.proc = subprocess.Popen(
                [sys.executable, str(TRAIN_PY), *args],
                stdout=out,
                stderr=err,
                text=True,
                env={**os.environ, "JAX_PLATFORMS": "cpu", **env},
            )

    def result(self, timeout: int) -> subprocess.CompletedProcess:
        try:
            returncode = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        return subprocess.CompletedProcess(self.proc.args, returncode, self.stdout.read_text(), self.stderr.read_text())


def train_cli(*args: str, timeout: int = 900, **env: str) -> subprocess.CompletedProcess:
    """`python train.py ARGS` as a user runs it (on the CPU; `env` adds environment variables)."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="train_cli_") as d:
        return Background(args, pathlib.Path(d), env).result(timeout)


def train_main(*args: str) -> subprocess.CompletedProcess:
    """`train.main(ARGS)` in this process, reported as the interpreter reports `python train.py ARGS`: a
    SystemExit's message on stderr with status 1 (an int is the status), any other exception's traceback. For
    the tests of error paths, which end before anything compiles: a subprocess would spend ~5.5 s importing."""
    import contextlib
    import io
    import traceback

    import train

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            train.main(list(args))
            status = 0
        except SystemExit as e:
            if isinstance(e.code, int | None):
                status = e.code or 0
            else:
                print(e.code, file=sys.stderr)
                status = 1
        except Exception:
            traceback.print_exc()
            status = 1
    return subprocess.CompletedProcess(["train.py", *args], status, out.getvalue(), err.getvalue())


def smoke_config() -> envs.EnvConfig:
    """Small maps and short episodes; pushes every 0.5-1 s so a 2 s episode sees one."""
    cfg = envs.smoke()
    return dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, push_interval_s=(0.5, 1.0)))


def all_types(level: int) -> tuple[jax.Array, jax.Array]:
    """Terrain type and level arrays that put the NUM_ENVS envs on different types."""
    return jnp.arange(NUM_ENVS, dtype=jnp.int32) * 2 % len(envs.TERRAIN_NAMES), jnp.full(NUM_ENVS, level, jnp.int32)


# DAgger on the CPU: one configuration for the DAgger and resume tests --------------------------------------------
# `train.py student --smoke` with the dummy teacher below. The `distilled` fixture runs it through the CLI; the
# in-process runs of the resume test then load its compiled programs from JAX's cache instead of compiling their
# own (each distinct configuration costs ~80 s on 2 cores).
DISTILL_ITERATIONS = 3
DISTILL = {"iterations": DISTILL_ITERATIONS, "beta_schedule": "exponential", "beta_p": 0.3}  # DaggerConfig fields
DISTILL_FLAGS = tuple(x for k, v in DISTILL.items() for x in (f"--dagger.{k.replace('_', '-')}", str(v)))


def distill_run(
    teacher: pathlib.Path, run_dir: pathlib.Path, iterations: int = DISTILL_ITERATIONS, resume: bool = False
) -> StudentRun:
    """The StudentRun that `train.py student --smoke --teacher T --run-dir D` with DISTILL_FLAGS parses to (but
    for the iteration count)."""
    from student.config import DaggerConfig

    d = DaggerConfig(**{**DISTILL, "iterations": iterations})
    return StudentRun(teacher=str(teacher), dagger=d, smoke=True, run_dir=str(run_dir), resume=resume)


def twin_observations(teacher: Any, steps: int = 60, num_envs: int = 4) -> dict[str, np.ndarray]:
    """Observations of `teacher` walking (0.6 m/s, turning at 0.3 rad/s) on flat ground in the C MuJoCo twin,
    nominal robot, noise as in training: {"proprio": [steps, envs, p], "privileged": [steps, envs, q]}."""
    from envs import randomize
    from envs.twin import MujocoTwin

    cfg = teacher.run.env
    twin = MujocoTwin(cfg, num_envs)
    t = cfg.terrain
    nominal = jax.tree.map(np.asarray, randomize.nominal())
    home = np.asarray(twin.models[0].key("home").qpos, np.float64)
    command = np.tile([0.6, 0.0, 0.3], (num_envs, 1))
    flat = np.zeros((num_envs, t.cells, t.cells))
    obs = twin.reset(flat, [nominal] * num_envs, np.tile(home, (num_envs, 1)), command)
    recorded: dict[str, list[np.ndarray]] = {"proprio": [], "privileged": []}
    for _ in range(steps):
        for k in recorded:
            recorded[k].append(obs[k])
        obs, _ = twin.step(np.asarray(teacher.policy(jnp.asarray(obs["privileged"]))))
    return {k: np.stack(v) for k, v in recorded.items()}
