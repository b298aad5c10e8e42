"""Export a teacher, student or BC checkpoint for a robot computer: ONNX (through torch's exporter) or plain NumPy
weights (`.npz`, run by evaluation/exported.py's pure-NumPy forward pass), each with its deploy contract
(envs/contract.py) in the file's metadata and beside it as `<file>.contract.json`.

The torch modules here mirror the flax networks layer for layer (the student's causal dilated convolutions as
Conv1d with left padding, its stride-2 pair convolutions as Conv1d of stride 2, a GRU encoder as flax's GRUCell
unrolled over the window); a test checks that the exported files give the JAX policy's actions to 1e-5. Inputs
are raw observations: normalization is inside.
"""

from __future__ import annotations

import json
import logging
import pathlib
import warnings
from typing import Any

import numpy as np

from common import checkpoint as io
from common.errors import CheckpointError
from envs import contract as contract_lib

ONNX_OPSET = 18


def _dense(layer: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(layer["kernel"], np.float32), np.asarray(layer["bias"], np.float32)


def _mlp_layers(params: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    return [_dense(params[f"Dense_{i}"]) for i in range(len(params))]


def weights(path: str | pathlib.Path) -> tuple[str, dict[str, np.ndarray], dict[str, Any]]:
    """(kind, named float32 arrays, contract) of a checkpoint: the arrays are the whole policy, in the layout the
    NumPy forward pass of evaluation/exported.py reads."""
    path = pathlib.Path(path)
    if not (path / "config.json").is_file():
        raise CheckpointError(f"no checkpoint at {path} (a directory with config.json written by train.py)")
    kind = json.loads((path / "config.json").read_text()).get("kind")
    arrays: dict[str, np.ndarray] = {}
    if kind == "teacher":
        from teacher.checkpoint import load_teacher

        t = load_teacher(path)
        p = t.params.network["params"]
        arrays["obs_mean"] = np.asarray(t.params.normalizer.mean, np.float32)
        arrays["obs_std"] = np.asarray(t.params.normalizer.std, np.float32)
        for part in ("encoder", "policy"):
            for i, (w, b) in enumerate(_mlp_layers(p[part])):
                arrays[f"{part}/{i}/w"], arrays[f"{part}/{i}/b"] = w, b
        arrays["proprio_size"] = np.array(arrays["obs_mean"].shape[0] - _privileged_part(t.run.env), np.int32)
        return kind, arrays, contract_lib.contract(t.run.env, "privileged")
    if kind in ("student", "bc"):
        from student.checkpoint import load_student

        s = load_student(path)
        if s.run.network.encoder not in ("tcn", "gru"):
            raise CheckpointError(f"{path} has a {s.run.network.encoder} encoder; export writes TCN and GRU students")
        p = s.params.network["params"]
        arrays["obs_mean"] = np.asarray(s.params.obs_mean, np.float32)
        arrays["obs_std"] = np.asarray(s.params.obs_std, np.float32)
        enc = p["encoder"]
        arrays["embed/w"], arrays["embed/b"] = _dense(enc["Dense_0"])
        if s.run.network.encoder == "gru":  # flax's GRUCell: gates ir, iz, in, hn with biases, hr, hz without
            cell = enc["GRUCell_0"]
            for gate in ("ir", "iz", "in", "hn"):
                arrays[f"gru/{gate}/w"], arrays[f"gru/{gate}/b"] = _dense(cell[gate])
            for gate in ("hr", "hz"):
                arrays[f"gru/{gate}/w"] = np.asarray(cell[gate]["kernel"], np.float32)
        else:
            convs = sorted((k for k in enc if k.startswith("Conv_")), key=lambda k: int(k.split("_")[1]))
            for i, name in enumerate(convs):
                arrays[f"conv/{i}/w"] = np.asarray(enc[name]["kernel"], np.float32)  # [kernel, in, out]
                arrays[f"conv/{i}/b"] = np.asarray(enc[name]["bias"], np.float32)
            arrays["conv_dilations"] = np.array(_conv_dilations(s.run.network, len(convs)), np.int32)  # 0: pair
        # `nn.Dense(latent)(nn.elu(nn.Dense(128)(x)))` creates the outer layer first: Dense_1 is the latent's.
        arrays["hidden/w"], arrays["hidden/b"] = _dense(enc["Dense_2"])
        w, b = _dense(enc["Dense_1"])  # the latent's estimate, then the auxiliary targets' (not exported)
        z = s.teacher_run.network.latent_size
        arrays["latent/w"], arrays["latent/b"] = w[..., :z], b[:z]
        for i, (w, b) in enumerate(_mlp_layers(p["head"])):
            arrays[f"head/{i}/w"], arrays[f"head/{i}/b"] = w, b
        h = s.run.network.history_len
        return kind, arrays, contract_lib.contract(s.teacher_run.env, "proprio_history", h)
    raise CheckpointError(f"{path} is not a teacher, student or BC checkpoint directory (config.json kind: {kind})")


def _privileged_part(env: Any) -> int:
    from envs import observations

    sizes = observations.sizes(env)
    return sizes["privileged"] - sizes["proprio"]


def _conv_dilations(net: Any, n: int) -> list[int]:
    """Each conv layer's dilation in order, 0 for a stride-2 pair conv (TCNEncoder's sequence)."""
    out, frames = [], net.history_len
    for d in net.dilations:
        out.append(d)
        if frames >= 2:
            out.append(0)
            frames //= 2
    if len(out) != n:
        raise CheckpointError(f"student network has {n} conv layers, its config implies {len(out)}")
    return out


def torch_module(kind: str, arrays: dict[str, np.ndarray]) -> Any:
    """The policy as a torch module: (raw obs [B, obs]) -> action for a teacher, (raw history [B, H, P]) ->
    action for a student or BC."""
    import torch
    from torch import nn

    def linear(prefix: str) -> nn.Linear:
        w = arrays[f"{prefix}/w"]
        layer = nn.Linear(w.shape[0], w.shape[1])
        layer.weight.data = torch.tensor(w.T)
        layer.bias.data = torch.tensor(arrays[f"{prefix}/b"])
        return layer

    def mlp(prefix: str) -> nn.Sequential:
        n = sum(1 for k in arrays if k.startswith(f"{prefix}/") and k.endswith("/w"))
        layers: list[nn.Module] = []
        for i in range(n):
            layers.append(linear(f"{prefix}/{i}"))
            if i < n - 1:
                layers.append(nn.ELU())
        return nn.Sequential(*layers)

    class Normalize(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("mean", torch.tensor(arrays["obs_mean"]))
            self.register_buffer("std", torch.tensor(arrays["obs_std"]))

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.clamp((x - self.mean) / self.std, -5.0, 5.0)

    if kind == "teacher":
        proprio = int(arrays["proprio_size"])

        class TeacherPolicy(nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.normalize, self.encoder, self.policy = Normalize(), mlp("encoder"), mlp("policy")

            def forward(self, obs: torch.Tensor) -> torch.Tensor:
                x = self.normalize(obs)
                return self.policy(torch.cat([x[:, :proprio], self.encoder(x[:, proprio:])], dim=-1))

        return TeacherPolicy().eval()

    class Conv(nn.Module):
        def __init__(self, i: int) -> None:
            super().__init__()
            w = arrays[f"conv/{i}/w"]  # [kernel, in, out]
            d = int(arrays["conv_dilations"][i])
            self.left = 0 if d == 0 else (w.shape[0] - 1) * d  # causal: pad the past only
            self.conv = nn.Conv1d(w.shape[1], w.shape[2], w.shape[0], stride=2 if d == 0 else 1, dilation=max(d, 1))
            self.conv.weight.data = torch.tensor(np.transpose(w, (2, 1, 0)).copy())
            self.conv.bias.data = torch.tensor(arrays[f"conv/{i}/b"])

        def forward(self, x: torch.Tensor) -> torch.Tensor:  # [B, C, T]
            return self.conv(nn.functional.pad(x, (self.left, 0)) if self.left else x)

    class TCN(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.convs = nn.ModuleList(Conv(i) for i in range(len(arrays["conv_dilations"])))

        def forward(self, y: torch.Tensor) -> torch.Tensor:  # [B, H, C] -> [B, features]
            y = y.transpose(1, 2)  # [B, C, H]
            for conv in self.convs:
                y = nn.functional.elu(conv(y))
            return y.transpose(1, 2).flatten(1)  # time-major flatten

    def no_bias(prefix: str) -> nn.Linear:
        w = arrays[f"{prefix}/w"]
        layer = nn.Linear(w.shape[0], w.shape[1], bias=False)
        layer.weight.data = torch.tensor(w.T.copy())
        return layer

    class GRU(nn.Module):
        """flax's GRUCell from a zero state over the frames, oldest first, unrolled (torch's nn.GRU exports with a
        fixed batch size in the output's shape)."""

        def __init__(self) -> None:
            super().__init__()
            # (module names other than flax's: "in" is a Python keyword, which torch's exporter writes as code)
            gates = {f"{g}_gate": linear(f"gru/{g}") for g in ("ir", "iz", "in", "hn")}
            self.gate = nn.ModuleDict(gates | {f"{g}_gate": no_bias(f"gru/{g}") for g in ("hr", "hz")})

        def forward(self, y: torch.Tensor) -> torch.Tensor:  # [B, H, C] -> the last state [B, hidden]
            g = self.gate
            h = torch.zeros(y.shape[0], g["hr_gate"].in_features)
            for t in range(y.shape[1]):
                x = y[:, t]
                r = torch.sigmoid(g["ir_gate"](x) + g["hr_gate"](h))
                u = torch.sigmoid(g["iz_gate"](x) + g["hz_gate"](h))
                n = torch.tanh(g["in_gate"](x) + r * g["hn_gate"](h))
                h = (1.0 - u) * n + u * h
            return h

    class StudentPolicy(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.normalize, self.embed = Normalize(), linear("embed")
            self.sequence = GRU() if "gru/ir/w" in arrays else TCN()
            self.hidden, self.latent, self.head = linear("hidden"), linear("latent"), mlp("head")

        def forward(self, history: torch.Tensor) -> torch.Tensor:
            x = self.normalize(history)  # [B, H, P]
            y = self.sequence(nn.functional.elu(self.embed(x)))
            z = self.latent(nn.functional.elu(self.hidden(y)))
            return self.head(torch.cat([x[:, -1], z], dim=-1))

    return StudentPolicy().eval()


def export(policy: str | pathlib.Path, out: str | pathlib.Path) -> pathlib.Path:
    """Write `policy` (a checkpoint directory) to `out` (.onnx or .npz) and its contract beside it."""
    out = pathlib.Path(out)
    if out.suffix not in (".onnx", ".npz"):
        raise SystemExit(f"export: --out must end in .onnx or .npz, got {out.name}")
    try:
        kind, arrays, contract = weights(policy)
    except CheckpointError as e:
        raise SystemExit(f"export: {e}") from None
    contract = {**contract, "kind": kind, "source": str(policy)}
    out.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(contract, indent=1)
    if out.suffix == ".npz":
        import io as bytes_io

        buffer = bytes_io.BytesIO()
        np.savez(buffer, contract=np.array(text), **arrays)
        io.atomic_write(out, buffer.getvalue())
    else:
        io.atomic_write(out, _onnx_bytes(kind, arrays, text))
    io.atomic_write(contract_lib.beside(out), text.encode())
    return out


def _onnx_bytes(kind: str, arrays: dict[str, np.ndarray], contract_text: str) -> bytes:
    import io as bytes_io

    import onnx
    import torch

    module = torch_module(kind, arrays)
    c = json.loads(contract_text)
    if kind == "teacher":
        size = sum(s["size"] for s in c["observation"]["privileged"])
        example, name = torch.zeros(1, size), "obs"
    else:
        size = sum(s["size"] for s in c["observation"]["proprio"])
        example, name = torch.zeros(1, c["history"]["frames"], size), "history"
    buffer = bytes_io.BytesIO()
    # The exporter's notes (no torchvision, deprecations inside torch) are not the user's to act on.
    logging.getLogger("torch.onnx").setLevel(logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (example,),
            buffer,
            input_names=[name],
            output_names=["action"],
            dynamic_axes={name: {0: "batch"}, "action": {0: "batch"}},
            opset_version=ONNX_OPSET,
            dynamo=True,  # torch's current exporter (the TorchScript one is deprecated)
            verbose=False,
        )
    model = onnx.load_from_string(buffer.getvalue())
    entry = model.metadata_props.add()
    entry.key, entry.value = "lbc_contract", contract_text
    return model.SerializeToString()
