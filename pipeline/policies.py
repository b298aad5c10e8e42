"""Evaluation policies from what `train.py eval --policy` names: checkpoint directories whatever their kind
(teacher, DAgger student, BC student, or a student trained by a peer: rsl_rl's Distillation, brax's bc), exported
files (.onnx, .npz) and users' `module:function` policy factories, the last two through their deploy contracts."""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import re

import envs
from common import configio
from common.errors import CheckpointError, ConfigError
from envs import contract as contract_lib
from envs import observations
from envs.config import EnvConfig
from evaluation import exported
from evaluation.policy import zero_policy
from peers import students as peer_students
from student import checkpoint as student_ckpt
from teacher import checkpoint as teacher_ckpt


def contract_env(contract: dict, where: str) -> EnvConfig:
    """The env a policy known by its deploy contract runs in: its contract's env_config (our own exports carry
    it), else the default env with the contract's PD gains where it states them."""
    if "env_config" in contract:
        try:
            return configio.from_dict(EnvConfig, contract["env_config"], "env_config")
        except (ConfigError, TypeError) as e:
            raise CheckpointError(f"{where}: its contract's env_config is unreadable ({e})") from e
    cfg = envs.rough()
    gains = {k: float(contract[c]) for k, c in (("kp", "kp_nm_per_rad"), ("kd", "kd_nms_per_rad")) if c in contract}
    return dataclasses.replace(cfg, physics=dataclasses.replace(cfg.physics, **gains)) if gains else cfg


def is_factory(path: str) -> bool:
    """`module.sub:function`, a user's policy factory (not a file or directory)."""
    return re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*", path) is not None and not pathlib.Path(path).exists()


def _load(path: str) -> tuple[EnvConfig, observations.Layout | None, object]:
    """(env config, the layout of the observation groups it reads or None for a contract policy, policy class) of
    one --policy; the policy's files are read now, so a bad one is an error here, not in a worker. A student
    reads only the proprioception: its teacher's privileged layout does not bind the evaluation env."""
    if is_factory(path):
        return contract_env(exported.load_factory(path)[0], path), None, exported.FactoryPolicy
    if pathlib.Path(path).suffix in (".onnx", ".npz"):
        return contract_env(exported.read_contract(path), path), None, exported.ExportedPolicy
    config = pathlib.Path(path) / "config.json"
    kind = json.loads(config.read_text()).get("kind") if config.is_file() else "teacher"
    if kind in peer_students.KINDS:  # a student trained by rsl_rl or brax on this env
        _, _, peer_teacher_run, layout = peer_students.read_config(path)
        peer_students.POLICIES[kind](path)  # loads its weights now
        return peer_teacher_run.env, {"proprio": layout["proprio"]}, peer_students.POLICIES[kind]
    if kind in student_ckpt.KINDS:
        loaded = student_ckpt.load_student(path)
        return loaded.teacher_run.env, {"proprio": loaded.layout["proprio"]}, student_ckpt.StudentEvalPolicy
    loaded = teacher_ckpt.load_teacher(path)
    return loaded.run.env, loaded.layout, teacher_ckpt.TeacherEvalPolicy


def warm_up() -> None:
    """An evaluation worker's start (evaluation.runner.worker_pool): import what stepping the twin and building the
    policies needs (this module's own imports came with unpickling this function) before the first group arrives."""
    import envs.twin  # noqa: F401
    import evaluation.runner  # noqa: F401


def _report_name(path: str, paths: tuple[str, ...]) -> str:
    """A policy's name in the reports: its directory's name, or the path as given where two policies share that
    name (`a/best` and `b/best`), so that no row hides which run it came from."""
    base = pathlib.Path(path).name or path
    return base if sum((pathlib.Path(p).name or p) == base for p in dict.fromkeys(paths)) == 1 else path


def policy_factories(paths: tuple[str, ...]) -> tuple[object, dict]:
    """(env config, {name: picklable policy factory}) for `train.py eval`: each --policy is a checkpoint
    directory (its kind read from it), an exported .onnx/.npz, a user's `module:function` factory, or `zero`.
    Checkpoints must share the evaluation env's layout of the observations they read (a student: the
    proprioception); contract policies are adapted to it."""
    if not paths:
        raise SystemExit("eval: give at least one --policy (a checkpoint directory, or `zero` for standing still)")
    env_cfg, loaded = None, {}
    for path in paths:
        if path == "zero":
            loaded["zero"] = (path, None, None)
            continue
        try:
            run_env, layout, policy_cls = _load(path)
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
        group = next((g for g in layout or {} if layout[g] != expected[g]), None)
        if group is not None:
            raise SystemExit(
                f"eval: {path} was trained on {group} observation layout {layout[group]}, but the evaluation env "
                f"has {expected[group]}; evaluate policies of one env config together"
            )
        loaded[path] = (path, layout, policy_cls)
    loaded = {_report_name(path, paths): v for path, v in loaded.items()}
    env_cfg = env_cfg or envs.rough()
    ours = contract_lib.contract(env_cfg, "privileged")
    factories = {}
    for name, (path, layout, policy_cls) in loaded.items():
        if policy_cls is None:
            factories[name] = zero_policy
        elif layout is None:  # a contract policy: adapted to the evaluation env, checked once here
            try:
                policy_cls(path, ours).check()
            except CheckpointError as e:
                raise SystemExit(f"eval: {e}") from None
            factories[name] = functools.partial(policy_cls, path, ours)
        else:
            factories[name] = functools.partial(policy_cls, path)
    return env_cfg, factories
