"""rsl_rl runner configs (plain dicts, rsl_rl >= 6) for this env: PPO with legged_gym's rough-terrain settings, and
Distillation from the project's teacher into rsl_rl's MLP or recurrent student at its published defaults (Isaac
Lab's ANYmal-D distillation config: 120 steps per env, 2 epochs, lr 1e-3, gradient length 15, student std 0.1); and
a policy exported by rsl_rl's own ONNX exporter with this env's deploy contract beside it, for `train.py eval`."""

from __future__ import annotations

import json
import pathlib
from typing import Any, Literal

from common import checkpoint as io
from envs import contract as contract_lib
from envs.config import EnvConfig
from peers import rsl_teacher
from teacher.checkpoint import Teacher

Student = Literal["mlp", "rnn"]


def ppo(num_steps_per_env: int = 24) -> dict[str, Any]:
    """A privileged PPO teacher: legged_gym's rough-terrain runner (actor and critic [512, 256, 128] ELU, init std 1,
    5 epochs x 4 minibatches, lr 1e-3 adaptive to KL 0.01, clip 0.2, entropy 0.01, gamma 0.99, lambda 0.95).
    Observations are normalized by rsl_rl's empirical normalizer: legged_gym scales them by hand, this env
    reports raw SI units (joint velocities of ~20 rad/s beside unit gravity vectors)."""
    mlp = {"class_name": "MLPModel", "hidden_dims": [512, 256, 128], "activation": "elu", "obs_normalization": True}
    return {
        "num_steps_per_env": num_steps_per_env,
        "save_interval": 50,
        "obs_groups": {"actor": ["privileged"], "critic": ["critic"]},
        "actor": {**mlp, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0}},
        "critic": dict(mlp),
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": 5,
            "num_mini_batches": 4,
            "clip_param": 0.2,
            "gamma": 0.99,
            "lam": 0.95,
            "value_loss_coef": 1.0,
            "entropy_coef": 0.01,
            "learning_rate": 1e-3,
            "max_grad_norm": 1.0,
            "use_clipped_value_loss": True,
            "schedule": "adaptive",
            "desired_kl": 0.01,
        },
        "logger": "tensorboard",
    }


def distillation(
    teacher: Teacher,
    student: Student = "mlp",
    num_steps_per_env: int = 120,
    num_learning_epochs: int = 2,
    obs_normalization: bool = False,
) -> dict[str, Any]:
    """rsl_rl's Distillation of `teacher` (the project's, as peers.rsl_teacher.TeacherModel) into a blind student
    on the "policy" group (proprioception only; the recurrent student carries its own memory). The defaults are
    Isaac Lab's; `obs_normalization` turns on rsl_rl's empirical normalizer of the student's input (Isaac Lab's
    envs scale some observations by hand, this one reports raw SI units)."""
    model: dict[str, Any] = {
        "class_name": "MLPModel" if student == "mlp" else "RNNModel",
        "hidden_dims": [128, 128, 128],
        "activation": "elu",
        "obs_normalization": obs_normalization,
        "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.1},
    }
    if student == "rnn":
        model.update(rnn_type="lstm", rnn_hidden_dim=256, rnn_num_layers=1)
    return {
        "num_steps_per_env": num_steps_per_env,
        "save_interval": 50,
        "obs_groups": {"student": ["policy"], "teacher": ["privileged"]},
        "student": model,
        "teacher": rsl_teacher.model_config(teacher),
        "algorithm": {
            "class_name": "Distillation",
            "num_learning_epochs": num_learning_epochs,
            "learning_rate": 1e-3,
            "gradient_length": 15,
        },
        "logger": "tensorboard",
    }


def iteration_times(runner: Any) -> list[tuple[float, float]]:
    """A list that fills with each iteration's (rollout, learning) seconds as an rsl_rl runner learns: the
    `collect_time` and `learn_time` its loop measures and hands to its logger (rsl_rl keeps no record of them: its
    logger only prints and plots them)."""
    times: list[tuple[float, float]] = []
    log = runner.logger.log

    def record(**kw: Any) -> None:
        times.append((kw["collect_time"], kw["learn_time"]))
        return log(**kw)

    runner.logger.log = record
    return times


INPUTS = {"privileged": "privileged", "policy": "proprio"}  # an rsl_rl actor's group -> the contract's inputs


def export_onnx(runner: Any, cfg: EnvConfig, out: str | pathlib.Path) -> pathlib.Path:
    """Export an rsl_rl runner's policy with rsl_rl's own exporter (`export_policy_to_onnx`) to `out` and write
    the deploy contract of env `cfg` beside it (`<out>.contract.json`), so `train.py eval --policy out` scores it.
    The policy must read one of this env's groups ("privileged" for a PPO teacher, "policy" for an MLP student)."""
    out = pathlib.Path(out)
    groups = runner.cfg["obs_groups"]["actor" if "actor" in runner.cfg["obs_groups"] else "student"]
    if len(groups) != 1 or groups[0] not in INPUTS:
        raise ValueError(f"export_onnx: the policy reads groups {groups}; one of {list(INPUTS)} is exportable")
    runner.export_policy_to_onnx(str(out.parent), out.name)
    contract = {**contract_lib.contract(cfg, INPUTS[groups[0]]), "kind": "rsl_rl", "source": "rsl_rl OnPolicyRunner"}
    io.atomic_write(contract_lib.beside(out), json.dumps(contract, indent=1).encode())
    return out
