"""Student (DAgger or BC) checkpoints, same layout and guarantees as the teacher's (teacher/checkpoint.py):

    config.json        format version, kind ("student" or "bc"), the StudentRun and the teacher's TeacherRun
    obs_layout.json    the observation layout of the env it was distilled in
    params.msgpack     network weights and the frozen proprio statistics
    metrics.json       this iterate's metrics

A run directory holds one per iterate (`iterate_<j>/`), and copies of the best and the final one.
"""

from __future__ import annotations

import copy
import functools
import pathlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from common import checkpoint as io
from common import configio
from common.errors import CheckpointError, ConfigError
from envs import observations, robot
from student import networks
from student.config import StudentRun
from teacher.checkpoint import upgrade_run as upgrade_teacher_run
from teacher.config import TeacherRun

KINDS = ("student", "bc")
FILES = ("config.json", "obs_layout.json", "params.msgpack")


def describe() -> str:
    return "a student checkpoint is a directory with " + ", ".join(FILES) + " written by `train.py student`"


def upgrade_run(run: dict[str, Any], version: int) -> dict[str, Any]:
    """A StudentRun dict as written by checkpoint format `version`, in the current format (version 1 kept the env
    count in `dagger.num_envs`, now `num_envs`)."""
    run = copy.deepcopy(run)
    if version < 2:
        run["num_envs"] = run.get("dagger", {}).pop("num_envs", StudentRun().num_envs)
    return run


def save(
    path: pathlib.Path,
    run: StudentRun,
    teacher_run: TeacherRun,
    params: networks.StudentParams,
    metrics: dict,
    extra: dict[str, bytes] | None = None,
) -> pathlib.Path:
    """Write the checkpoint directory atomically, with `extra` files (e.g. a fine-tuning run's resume state) in it."""
    config = {
        **io.header("bc" if run.dagger.mode == "bc" else "student"),
        "run": configio.to_dict(run),
        "teacher_run": configio.to_dict(teacher_run),
    }
    files = {
        "config.json": io.json_bytes(config),
        "obs_layout.json": observations.layout_json(teacher_run.env),
        "params.msgpack": io.to_msgpack(params),
        "metrics.json": io.json_bytes(metrics),
        **(extra or {}),
    }
    return io.write_dir(path, files)


def read_config(path: pathlib.Path) -> tuple[StudentRun, TeacherRun, str, observations.Layout]:
    """(student run, teacher run, kind, layout) of a student checkpoint, with one-line errors."""
    path = pathlib.Path(path)
    files = io.read_json_files(path, FILES, describe())
    config = files["config.json"]
    io.check_header(path, config, KINDS, describe())
    version = config["format_version"]
    try:
        run = configio.from_dict(StudentRun, upgrade_run(config["run"], version), "run")
        teacher_run = configio.from_dict(TeacherRun, upgrade_teacher_run(config["teacher_run"], version), "teacher_run")
    except (ConfigError, TypeError, KeyError) as e:
        raise CheckpointError(f"checkpoint {path} has a config this code cannot read: {e}") from e
    return run, teacher_run, config["kind"], observations.parse_layout(files["obs_layout.json"])


def template(run: StudentRun, teacher_run: TeacherRun) -> tuple[networks.Student, networks.StudentParams]:
    """The network and the shapes and dtypes of its params (nothing is initialised: for deserialization)."""
    proprio = observations.sizes(teacher_run.env)["proprio"]
    net = networks.make_network(run.network, teacher_run.network, robot.NUM_JOINTS, teacher_run.env)

    def init() -> networks.StudentParams:
        weights = net.init(jax.random.PRNGKey(0), jnp.zeros((1, run.network.history_len, proprio)))
        return networks.StudentParams(network=weights, obs_mean=jnp.zeros(proprio), obs_std=jnp.ones(proprio))

    return net, jax.eval_shape(init)


@dataclass(frozen=True)
class Student:
    """A loaded student: `policy(params, history) -> (action, z_hat)` and what it was trained on."""

    run: StudentRun
    teacher_run: TeacherRun
    kind: str
    layout: observations.Layout
    params: networks.StudentParams
    apply: Callable[[networks.StudentParams, jax.Array], tuple[jax.Array, jax.Array]]


def load_student(path: str | pathlib.Path) -> Student:
    path = pathlib.Path(path)
    run, teacher_run, kind, layout = read_config(path)
    net, tmpl = template(run, teacher_run)
    params = io.restore_checked(tmpl, path)
    return Student(run, teacher_run, kind, layout, jax.device_put(params), jax.jit(networks.make_apply(net)))


# Iterates of a run directory -------------------------------------------------------------------------------------


def iterate_dir(run_dir: pathlib.Path, j: int) -> pathlib.Path:
    return pathlib.Path(run_dir) / f"iterate_{j:03d}"


def save_iterate(
    run_dir: pathlib.Path,
    j: int,
    run: StudentRun,
    teacher_run: TeacherRun,
    params: networks.StudentParams | None,
    metrics: dict[str, Any],
) -> None:
    """Write iterate j (params None: only rewrite its metrics.json, once its score is in)."""
    path = iterate_dir(run_dir, j)
    if params is None:
        io.atomic_write(path / "metrics.json", io.json_bytes(metrics))
    elif not path.exists():
        save(path, run, teacher_run, params, metrics)


def load_iterates(
    run_dir: pathlib.Path, run: StudentRun, teacher_run: TeacherRun, iterates: Iterable[int]
) -> list[networks.StudentParams]:
    """The saved params of these iterates (one template for all of them)."""
    _, tmpl = template(run, teacher_run)
    return [io.restore_checked(tmpl, iterate_dir(run_dir, int(j))) for j in iterates]


@functools.lru_cache(maxsize=8)
def _shared(path: str) -> Student:
    """One loaded student per path and process (see teacher/checkpoint.py _shared)."""
    return load_student(path)


class StudentEvalPolicy:
    """A student as an evaluation policy (evaluation.Policy): keeps each episode's proprio history."""

    def __init__(self, path: str | pathlib.Path) -> None:
        self.student = _shared(str(pathlib.Path(path).resolve()))
        self.history: np.ndarray | None = None

    def __call__(self, obs: dict[str, Any], first: Any) -> Any:
        frame = np.asarray(obs["proprio"], np.float32)
        h = self.student.run.network.history_len
        if self.history is None or self.history.shape[0] != frame.shape[0]:
            self.history = np.repeat(frame[:, None], h, axis=1)
        push_in_place(self.history, frame, np.asarray(first, bool))  # (the call below returns before the next)
        action, _ = self.student.apply(self.student.params, self.history)
        return np.asarray(action)


def push_in_place(history: np.ndarray, frame: np.ndarray, first: np.ndarray) -> None:
    """networks.push_frame's rule on host arrays, without a new window each step: histories [B, H, P] shift by
    one frame [B, P]; where `first` [B], the window becomes the frame repeated."""
    history[:, :-1] = history[:, 1:]
    history[:, -1] = frame
    history[first] = frame[first, None]
