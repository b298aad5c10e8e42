"""Shared fixtures. MJX compiles slowly on CPU, so the env, its jitted functions and a short rollout are built
once per test run (pytest's session scope) and shared by every test that needs them."""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import subprocess
from collections.abc import Iterator

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# JAX's persistent compilation cache, shared with the CLI subprocesses the tests start (they inherit the
# environment): the same smoke teacher compiled in a fixture then costs ~8 s instead of ~40 s in a subprocess.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
# XLA:CPU's classic emitters compile MJX programs in a third to a half less time, and without LLVM's optimisations
# in half again, at a run-time price that the tests' short runs never pay back (common/xla_cpu.py); subprocesses
# inherit the flags.
from common import xla_cpu  # noqa: E402

xla_cpu.use_classic_cpu_emitters()
xla_cpu.use_unoptimised_codegen()


import jax  # noqa: E402
import pytest  # noqa: E402

import envs  # noqa: E402
from tests.helpers import DISTILL_FLAGS, NUM_ENVS, Background, smoke_config  # noqa: E402

# Fixtures that compile the MJX env or wait for a background CLI run: a test that uses one is `slow` (pyproject.toml
# defines the marker; `pytest -m "not slow"` is the fast tier). Tests that compile the env themselves carry the mark.
# Under pytest-xdist (the README's test command runs two workers, pyproject.toml's addopts): the tests of the
# background runs form one group, those of the in-process MJX env another, each run by one worker (the runs start
# once, the env compiles once), and both groups are scheduled first: the background runs and the env compile at
# the start, beside the other worker's tests.
GROUPS = {"background": {"teacher_run_dir", "distilled", "demo_run"}, "mjx_env": {"env", "batched", "rollout"}}
HEAVY_FIXTURES = set().union(*GROUPS.values())


def under_xdist() -> bool:
    return "PYTEST_XDIST_WORKER" in os.environ


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if HEAVY_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    if not (under_xdist() or config.getoption("numprocesses", None)):
        return
    rank = {}
    for item in items:
        used = set(getattr(item, "fixturenames", ()))
        group = next((name for name, fixtures in GROUPS.items() if fixtures & used), None)
        if group:
            item.add_marker(pytest.mark.xdist_group(group))
        rank[item.nodeid] = list(GROUPS).index(group) if group else len(GROUPS)
    items.sort(key=lambda item: rank[item.nodeid])  # (stable: collection order within a rank)


@pytest.fixture(scope="session")
def env() -> envs.Go1Env:
    """The smoke env with commands resampled every second: each 2 s episode of the rollout sees a new command."""
    cfg = smoke_config()
    return envs.Go1Env(dataclasses.replace(cfg, commands=dataclasses.replace(cfg.commands, resample_s=1.0)))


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


# CLI runs in the background --------------------------------------------------------------------------------------
# Most of the suite's time is XLA compiling MJX programs in the pytest process, on one of CI's two cores at a time.
# The `train.py` runs that run-wide fixtures need (the smoke teacher, the DAgger smoke run, the demo) are processes of
# their own: the first test's setup starts those the collected tests use, they compile on the other core while the
# in-process tests run, and each fixture waits for its run's result.
Started = tuple[Background, pathlib.Path]  # a BACKGROUND run and its directory
BACKGROUND_TIMEOUT = 1800  # s, from the fixture's wait: a run shares the two cores with the rest of the suite


def _start_teacher(request: pytest.FixtureRequest, factory: pytest.TempPathFactory) -> Started:
    d = factory.mktemp("teacher_run")
    return Background(("teacher", "--smoke", "--run-dir", str(d)), factory.mktemp("teacher_run_log"), {}), d


def _start_distilled(request: pytest.FixtureRequest, factory: pytest.TempPathFactory) -> Started:
    import hashlib

    teacher = request.getfixturevalue("dummy_teacher")
    before = hashlib.sha256((teacher / "params.msgpack").read_bytes()).hexdigest()
    d = factory.mktemp("student")
    argv = ("student", "--smoke", "--teacher", str(teacher), "--run-dir", str(d), *DISTILL_FLAGS)
    run = Background(argv, factory.mktemp("student_log"), {"JAX_LOG_COMPILES": "1"})
    run.meta["teacher_hash"] = before
    return run, d


def _start_demo(request: pytest.FixtureRequest, factory: pytest.TempPathFactory) -> Started:
    import shutil

    root = factory.mktemp("demo")
    shutil.copytree(request.getfixturevalue("dummy_teacher"), root / "ckpts" / "teacher")
    argv = ("demo", "--checkpoints", str(root / "ckpts"), "--out-dir", str(root / "demo"))
    return Background((*argv, *DEMO_FLAGS), root / "log", {}), root


BACKGROUND = {"teacher_run_dir": _start_teacher, "distilled": _start_distilled, "demo_run": _start_demo}
assert set(BACKGROUND) == GROUPS["background"]


class BackgroundRuns:
    """The BACKGROUND runs whose fixtures the collected tests use, all started together: before the first test,
    or under pytest-xdist when the worker that has their tests (one group) sets up the first of them."""

    def __init__(self, wanted: set[str], factory: pytest.TempPathFactory) -> None:
        self.wanted, self.factory = wanted, factory
        self.runs: dict[str, Started] = {}

    def start(self, request: pytest.FixtureRequest) -> None:
        if not self.runs:
            self.runs = {n: start(request, self.factory) for n, start in BACKGROUND.items() if n in self.wanted}

    def get(self, request: pytest.FixtureRequest, name: str) -> Started:
        self.start(request)
        return self.runs[name]


@pytest.fixture(scope="session", autouse=True)
def background(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[BackgroundRuns]:
    """The BACKGROUND runs (see BackgroundRuns); killed at the end of the test run if one is still going (the run
    stopped before a test waited for it)."""
    wanted = {name for item in request.session.items for name in getattr(item, "fixturenames", ())}
    runs = BackgroundRuns(wanted, tmp_path_factory)
    if not under_xdist():
        runs.start(request)
    yield runs
    for run, _ in runs.runs.values():
        if run.proc.poll() is None:
            run.proc.kill()
            run.proc.wait()


def finished(
    background: BackgroundRuns, request: pytest.FixtureRequest, name: str
) -> tuple[subprocess.CompletedProcess, pathlib.Path]:
    """The output and directory of a BACKGROUND run, once it has ended (it must have succeeded)."""
    run, path = background.get(request, name)
    out = run.result(BACKGROUND_TIMEOUT)
    assert out.returncode == 0, out.stderr[-3000:]
    return out, path


@pytest.fixture(scope="session")
def teacher_run_dir(background: BackgroundRuns, request: pytest.FixtureRequest) -> pathlib.Path:
    """`train.py teacher --smoke`, run as a user runs it: a finished 2-update run (checkpoints 1 and 2). Tests
    that change it work on a copy."""
    return finished(background, request, "teacher_run_dir")[1]


# The flags of the demo test's run (tests/test_cli.py): the demo's own DAgger config, 1 iteration of 4 envs, one level.
DEMO_FLAGS = ("--iterations", "1", "--num-envs", "4", "--levels", "0")


@pytest.fixture(scope="session")
def demo_run(
    background: BackgroundRuns, request: pytest.FixtureRequest
) -> tuple[subprocess.CompletedProcess, pathlib.Path]:
    """`train.py demo` with DEMO_FLAGS and the dummy teacher as the shipped one: its output and directory (the
    checkpoints in ckpts/, the demo's in demo/)."""
    return finished(background, request, "demo_run")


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
def distilled(background: BackgroundRuns, request: pytest.FixtureRequest) -> dict:
    """`train.py student --smoke` from the dummy teacher, run as a user runs it, with JAX logging every compile
    (`teacher_hash`: the teacher's params before the run)."""
    import collections
    import csv
    import re

    out, run_dir = finished(background, request, "distilled")
    before = background.runs["distilled"][0].meta["teacher_hash"]
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    compiled = collections.Counter(re.findall(r"Finished XLA compilation of jit\((\w+)\)", out.stderr))
    summary = json.loads((run_dir / "summary.json").read_text())
    return {"dir": run_dir, "rows": rows, "summary": summary, "teacher_hash": before, "compiled": compiled}
