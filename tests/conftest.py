"""Shared fixtures. MJX compiles slowly on CPU, so the env, its jitted functions and a short rollout are built
once per session and shared by every test that needs them."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# JAX's persistent compilation cache, shared with the CLI subprocesses the tests start (they inherit the
# environment): the same smoke teacher compiled in a fixture then costs ~8 s instead of ~40 s in a subprocess.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
# XLA:CPU's classic emitters compile MJX programs in a third to a half less time (envs/xla_cpu.py); subprocesses
# inherit the flag.
from envs import xla_cpu  # noqa: E402

xla_cpu.use_classic_cpu_emitters()

import dataclasses  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import pytest  # noqa: E402

import envs  # noqa: E402
from student.config import StudentRun  # noqa: E402

NUM_ENVS = 4
TRAIN_PY = pathlib.Path(__file__).parents[1] / "train.py"


def train_cli(*args: str, timeout: int = 900, **env: str) -> subprocess.CompletedProcess:
    """`python train.py ARGS` as a user runs it (on the CPU; `env` adds environment variables)."""
    return subprocess.run(
        [sys.executable, str(TRAIN_PY), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, "JAX_PLATFORMS": "cpu", **env},
    )


def smoke_config() -> envs.EnvConfig:
    """Small maps and short episodes; pushes every 0.5-1 s so a 2 s episode sees one."""
    cfg = envs.smoke()
    return dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, push_interval_s=(0.5, 1.0)))


@pytest.fixture(scope="session")
def env() -> envs.Go1Env:
    return envs.Go1Env(smoke_config())


@pytest.fixture(scope="session")
def batched(env: envs.Go1Env) -> dict:
    """jit(vmap(...)) of reset, reset_to and step for NUM_ENVS envs, compiled once."""
    return {
        "reset": jax.jit(jax.vmap(env.reset)),
        "reset_to": jax.jit(jax.vmap(env.reset_to)),
        "step": jax.jit(jax.vmap(env.step)),
    }


@pytest.fixture(scope="session")
def keys() -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(0), NUM_ENVS)


@pytest.fixture(scope="session")
def rollout(env: envs.Go1Env, batched: dict, keys: jax.Array) -> dict:
    """150 steps (longer than one 2 s episode) of random actions from a reset, every state kept on the host."""
    state = batched["reset"](keys)
    states = [state]
    key = jax.random.PRNGKey(1)
    for i in range(150):
        action = jax.random.uniform(jax.random.fold_in(key, i), (NUM_ENVS, env.action_size), minval=-1, maxval=1)
        state = batched["step"](state, action)
        states.append(jax.device_get(state))
    return {"states": states, "first": states[0]}


def all_types(level: int) -> tuple[jax.Array, jax.Array]:
    """Terrain type and level arrays that put the NUM_ENVS envs on different types."""
    return jnp.arange(NUM_ENVS, dtype=jnp.int32) * 2 % len(envs.TERRAIN_NAMES), jnp.full(NUM_ENVS, level, jnp.int32)


@pytest.fixture(scope="session")
def teacher_run_dir(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """`train.py teacher --smoke`, run as a user runs it: a finished 2-update run (checkpoints 1 and 2). Tests
    that change it work on a copy."""
    d = tmp_path_factory.mktemp("teacher_run")
    out = train_cli("teacher", "--smoke", "--run-dir", str(d))
    assert out.returncode == 0, out.stderr[-3000:]
    return d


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


@pytest.fixture(scope="session")
def dummy_teacher(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """A teacher checkpoint for the smoke env with random weights (its action layer scaled up, so the robot falls
    and episodes end inside a rollout) and unit normalizer statistics."""
    from teacher import checkpoint as teacher_ckpt
    from teacher.config import NetworkConfig, TeacherRun

    run = TeacherRun(
        env=smoke_config(),
        network=NetworkConfig(encoder_hidden=(32,), latent_size=8, policy_hidden=(32, 32), critic_hidden=(32,)),
    )
    _, params = teacher_ckpt.template(run)
    weights = jax.tree.map(lambda x: x * 30.0 if x.ndim == 2 and x.shape[-1] == 12 else x, params.network)
    path = tmp_path_factory.mktemp("teacher") / "teacher"
    return teacher_ckpt.save(path, run, params.replace(network=weights), {"env_steps": 1000})


@pytest.fixture(scope="session")
def distilled(dummy_teacher: pathlib.Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """`train.py student --smoke` from the dummy teacher, run as a user runs it, with JAX logging every compile."""
    import collections
    import csv
    import hashlib
    import re

    before = hashlib.sha256((dummy_teacher / "params.msgpack").read_bytes()).hexdigest()
    run_dir = tmp_path_factory.mktemp("student")
    argv = ["student", "--smoke", "--teacher", str(dummy_teacher), "--run-dir", str(run_dir), *DISTILL_FLAGS]
    out = train_cli(*argv, JAX_LOG_COMPILES="1")
    assert out.returncode == 0, out.stderr[-3000:]
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    compiled = collections.Counter(re.findall(r"Finished XLA compilation of jit\((\w+)\)", out.stderr))
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"dir": run_dir, "rows": rows, "summary": summary, "teacher_hash": before, "compiled": compiled}
