"""The project's flax teacher as a torch module in rsl_rl's model interface, so rsl_rl's `Distillation` (and
`DistillationRunner.load`) take it as the teacher it distils from.

The torch graph is the flax one layer for layer: the frozen observation statistics (clip +-5 std), the encoder MLP on
the privileged part, the policy MLP on [proprio, latent], ELU between layers. `convert` writes the weights as an
rsl_rl checkpoint (`{"actor_state_dict": ...}`, as an RL run leaves its policy); tests/peers/test_rsl.py checks
that both give the same actions.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn

from teacher.checkpoint import Teacher, load_teacher

CLASS_NAME = "peers.rsl_teacher:TeacherModel"


def _mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers of these widths with ELU between them (the flax MLP of teacher/networks.py)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


class TeacherModel(nn.Module):
    """Deterministic teacher policy over the concatenated observation groups of `obs_set` (the privileged
    observation, proprio slices first). Implements the part of rsl_rl's model interface that Distillation calls
    (forward, reset, hidden-state and normalization hooks) with rsl_rl's constructor signature."""

    is_recurrent = False
    distribution = None

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        proprio_size: int,
        encoder_hidden: Sequence[int],
        latent_size: int,
        policy_hidden: Sequence[int],
    ) -> None:
        super().__init__()
        self.obs_groups = list(obs_groups[obs_set])
        obs_dim = sum(int(obs[g].shape[-1]) for g in self.obs_groups)
        self.proprio_size = proprio_size
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.encoder = _mlp([obs_dim - proprio_size, *encoder_hidden, latent_size])
        self.policy = _mlp([proprio_size + latent_size, *policy_hidden, output_dim])

    def act(self, x: torch.Tensor) -> torch.Tensor:
        """Action from a raw concatenated observation [..., obs_dim]."""
        x = torch.clamp((x - self.obs_mean) / self.obs_std, -5.0, 5.0)
        z = self.encoder(x[..., self.proprio_size :])
        return self.policy(torch.cat([x[..., : self.proprio_size], z], dim=-1))

    def forward(self, obs: TensorDict, masks: Any = None, hidden_state: Any = None, stochastic_output: bool = False):
        return self.act(torch.cat([obs[g] for g in self.obs_groups], dim=-1))

    def reset(self, dones: torch.Tensor | None = None, hidden_state: Any = None) -> None:
        pass

    def get_hidden_state(self) -> None:
        return None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        pass

    def update_normalization(self, obs: TensorDict) -> None:
        pass  # the teacher's statistics are frozen


def model_config(teacher: Teacher, obs_group: str = "teacher") -> dict[str, Any]:
    """The `cfg["teacher"]` entry of an rsl_rl runner config that builds this teacher's TeacherModel."""
    from envs import observations

    net = teacher.run.network
    return {
        "class_name": CLASS_NAME,
        "proprio_size": observations.sizes(teacher.run.env)["proprio"],
        "encoder_hidden": list(net.encoder_hidden),
        "latent_size": net.latent_size,
        "policy_hidden": list(net.policy_hidden),
    }


def state_dict(teacher: Teacher) -> dict[str, torch.Tensor]:
    """The teacher's flax weights and statistics as TeacherModel's state dict (Dense kernels [in, out] become
    Linear weights [out, in])."""
    params = teacher.params.network["params"]
    out: dict[str, torch.Tensor] = {
        "obs_mean": torch.tensor(np.asarray(teacher.params.normalizer.mean, np.float32)),
        "obs_std": torch.tensor(np.asarray(teacher.params.normalizer.std, np.float32)),
    }
    for part in ("encoder", "policy"):
        dense = params[part]
        for i in range(len(dense)):
            layer = dense[f"Dense_{i}"]
            out[f"{part}.{2 * i}.weight"] = torch.tensor(np.asarray(layer["kernel"], np.float32).T)
            out[f"{part}.{2 * i}.bias"] = torch.tensor(np.asarray(layer["bias"], np.float32))
    return out


def convert(teacher_dir: str | pathlib.Path, out: str | pathlib.Path) -> pathlib.Path:
    """Write a teacher checkpoint as an rsl_rl checkpoint file that `DistillationRunner.load(out)` reads into a
    runner whose `cfg["teacher"]` is `model_config(...)`."""
    teacher = load_teacher(teacher_dir)
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Under rsl_rl's key for an RL checkpoint's policy: Distillation.load then takes it as the teacher by default.
    torch.save({"actor_state_dict": state_dict(teacher), "iter": 0, "infos": {"source": str(teacher_dir)}}, out)
    return out
