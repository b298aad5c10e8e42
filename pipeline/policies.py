"""Evaluation policies from checkpoint paths, whatever their kind (teacher, DAgger student, BC student, or a
student trained by a peer: rsl_rl's Distillation, brax's bc)."""

from __future__ import annotations

import functools
import json
import pathlib

import envs
from common import configio
from common.errors import CheckpointError, ConfigError
from envs import observations
from envs.config import EnvConfig
from evaluation import exported
from evaluation.policy import zero_policy
from peers import students as peer_students
from student import checkpoint as student_ckpt
from teacher import checkpoint as teacher_ckpt


def exported_env(path: str) -> tuple[EnvConfig, observations.Layout]:
    """The env an exported policy was trained in (its contract's env_config, else the default env) and the
    observation layout its contract declares."""
    contract = exported.read_contract(path)
    try:
        env = configio.from_dict(EnvConfig, contract["env_config"], "env_config") if "env_config" in contract else None
    except (ConfigError, TypeError) as e:
        raise CheckpointError(f"{path}: its contract's env_config is unreadable ({e})") from e
    layout = {k: [(s["name"], int(s["size"])) for s in v] for k, v in contract["observation"].items()}
    return env or envs.rough(), layout


def policy_factories(paths: tuple[str, ...]) -> tuple[object, dict]:
    """(env config, {name: picklable policy factory}) for `train.py eval`; the kind (teacher, student, bc) is
    read from each checkpoint, and every observation layout must match the evaluation env's."""
    if not paths:
        raise SystemExit("eval: give at least one --policy (a checkpoint directory, or `zero` for standing still)")
    env_cfg, factories = None, {}
    for path in paths:
        if path == "zero":
            factories["zero"] = zero_policy
            continue
        config = pathlib.Path(path) / "config.json"
        try:
            kind = json.loads(config.read_text()).get("kind") if config.is_file() else "teacher"
            if pathlib.Path(path).suffix in (".onnx", ".npz"):  # an exported policy, run as a robot would run it
                run_env, layout = exported_env(path)
                policy_cls = exported.ExportedPolicy
                policy_cls(path)  # opens the model now: a bad file is an error here, not in a worker
            elif kind in peer_students.KINDS:  # a student trained by rsl_rl or brax on this env
                _, _, peer_teacher_run, layout = peer_students.read_config(path)
                run_env, policy_cls = peer_teacher_run.env, peer_students.POLICIES[kind]
                policy_cls(path)  # loads its weights now: a bad file is an error here, not in a worker
            elif kind in student_ckpt.KINDS:
                loaded = student_ckpt.load_student(path)  # reads every file now: errors here, not in a worker
                run_env, layout, policy_cls = loaded.teacher_run.env, loaded.layout, student_ckpt.StudentEvalPolicy
            else:
                loaded = teacher_ckpt.load_teacher(path)
                run_env, layout, policy_cls = loaded.run.env, loaded.layout, teacher_ckpt.TeacherEvalPolicy
        except (CheckpointError, json.JSONDecodeError) as e:
            raise SystemExit(f"eval: {e}") from None
        if env_cfg is None:
            env_cfg, first = run_env, path
        elif differ := configio.differences(env_cfg, run_env, ignore=("rewards", "curriculum")):
            print(
                f"eval: note: every policy runs in the env config of {first}; {path} was trained with other "
                f"{', '.join(differ)} (evaluate it alone to see it in its own)"
            )
        expected = observations.layout_record(env_cfg)
        if layout != expected:
            raise SystemExit(
                f"eval: {path} was trained on observation layout {layout['privileged']}, but the evaluation env "
                f"has {expected['privileged']}; evaluate policies of one env config together"
            )
        name = pathlib.Path(path).name or path
        factories[name if name not in factories else path] = functools.partial(policy_cls, path)
    return env_cfg or envs.rough(), factories
