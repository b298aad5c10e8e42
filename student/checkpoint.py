"""Student (DAgger or BC) checkpoints, same layout and guarantees as the teacher's (teacher/checkpoint.py):

config.json        format version, kind ("student" or "bc"), the StudentRun and the teacher's TeacherRun
obs_layout.json    the observation layout of the env it was distilled in
params.msgpack     network weights and the frozen proprio statistics
metrics.json       this iterate's metrics
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from envs import configio, observations, robot
from envs.config import ConfigError
from student import networks
from student.config import StudentRun
from teacher import checkpoint as teacher_ckpt
from teacher.checkpoint import CheckpointError
from teacher.config import TeacherRun

KINDS = ("student", "bc")
FILES = ("config.json", "obs_layout.json", "params.msgpack")


def describe() -> str:
    return "a student checkpoint is a directory with " + ", ".join(FILES) + " written by `train.py student`"


def save(
    path: pathlib.Path, run: StudentRun, teacher_run: TeacherRun, params: networks.StudentParams, metrics: dict
) -> pathlib.Path:
    kind = "bc" if run.dagger.mode == "bc" else "student"
    config = {
        "format_version": teacher_ckpt.FORMAT_VERSION,
        "kind": kind,
        "run": configio.to_dict(run),
        "teacher_run": configio.to_dict(teacher_run),
    }
    files = {
        "config.json": json.dumps(config, indent=1).encode(),
        "obs_layout.json": teacher_ckpt.layout_json(teacher_run.env),
        "params.msgpack": flax.serialization.to_bytes(jax.device_get(params)),
        "metrics.json": json.dumps(metrics, indent=1, default=float).encode(),
    }
    return teacher_ckpt.write_dir(path, files)


def read_config(path: pathlib.Path) -> tuple[StudentRun, TeacherRun, str, dict[str, list[tuple[str, int]]]]:
    """(student run, teacher run, kind, layout) of a student checkpoint, with one-line errors."""
    path = pathlib.Path(path)
    files = teacher_ckpt.read_json_files(path, FILES, describe())
    config, layout = files["config.json"], files["obs_layout.json"]
    teacher_ckpt.check_header(path, config, KINDS, describe())
    try:
        run = configio.from_dict(StudentRun, config["run"], "run")
        teacher_run = configio.from_dict(TeacherRun, config["teacher_run"], "teacher_run")
    except (ConfigError, TypeError, KeyError) as e:
        raise CheckpointError(f"checkpoint {path} has a config this code cannot read: {e}") from e
    return run, teacher_run, config["kind"], {k: [(n, int(s)) for n, s in v] for k, v in layout.items()}


def template(run: StudentRun, teacher_run: TeacherRun) -> tuple[networks.Student, networks.StudentParams]:
    """The network and the shapes and dtypes of its params (nothing is initialised: for deserialization)."""
    proprio = observations.sizes(teacher_run.env)["proprio"]
    net = networks.make_network(run.network, teacher_run.network, robot.NUM_JOINTS)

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
    layout: dict[str, list[tuple[str, int]]]
    params: networks.StudentParams
    apply: Callable[[networks.StudentParams, jax.Array], tuple[jax.Array, jax.Array]]


def load_student(path: str | pathlib.Path) -> Student:
    path = pathlib.Path(path)
    run, teacher_run, kind, layout = read_config(path)
    net, tmpl = template(run, teacher_run)
    params = teacher_ckpt.restore_checked(tmpl, path)
    return Student(run, teacher_run, kind, layout, jax.tree.map(jnp.asarray, params), jax.jit(networks.make_apply(net)))


class StudentEvalPolicy:
    """A student as an evaluation policy (envs.evaluation.Policy): keeps each episode's proprio history."""

    def __init__(self, path: str | pathlib.Path) -> None:
        self.student = load_student(path)
        self.history: np.ndarray | None = None

    def __call__(self, obs: dict[str, Any], first: Any) -> Any:
        frame = np.asarray(obs["proprio"], np.float32)
        h = self.student.run.network.history_len
        if self.history is None or self.history.shape[0] != frame.shape[0]:
            self.history = np.repeat(frame[:, None], h, axis=1)
        self.history = np.asarray(
            networks.push_frame(jnp.asarray(self.history), jnp.asarray(frame), jnp.asarray(first))
        )
        action, _ = self.student.apply(self.student.params, jnp.asarray(self.history))
        return np.asarray(action)
