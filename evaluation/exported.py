"""Exported policies (`train.py export`: .onnx, or .npz weights) as evaluation policies, through the deployment
path: onnxruntime for ONNX, a pure-NumPy forward pass for .npz, each fed by its deploy contract (envs/contract.py),
the student's history kept as the contract says.

The NumPy forward pass is the reference a robot computer without onnxruntime can copy: for a teacher
`policy(MLP on [x_proprio, encoder(x_rest)])` with `x = clip((obs - mean) / std, -5, 5)`; for a student
`head([x_last, latent(elu(hidden(flatten(convs(elu(embed(x)))))))])` over the history's frames, each conv a causal
dilated convolution (dilation d > 0: left padding (k - 1) d) or a stride-2 pair convolution (d = 0), ELU after
every layer but each network's last.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import numpy as np

from common.errors import CheckpointError

CONTRACT_KEYS = ("contract_version", "joints", "action", "control_dt_s", "observation", "inputs")


def elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _mlp(w: dict[str, np.ndarray], prefix: str, x: np.ndarray) -> np.ndarray:
    n = sum(1 for k in w if k.startswith(f"{prefix}/") and k.endswith("/w"))
    for i in range(n):
        x = x @ w[f"{prefix}/{i}/w"] + w[f"{prefix}/{i}/b"]
        x = elu(x) if i < n - 1 else x
    return x


def _conv(x: np.ndarray, kernel: np.ndarray, bias: np.ndarray, dilation: int) -> np.ndarray:
    """x [B, T, C] -> [B, T', F]: causal dilated (T' = T) or, dilation 0, stride-2 pairs (T' = T // 2)."""
    if dilation == 0:
        pairs = x.shape[1] // 2
        return x[:, : 2 * pairs].reshape(x.shape[0], pairs, -1) @ kernel.reshape(-1, kernel.shape[-1]) + bias
    reach, t = (kernel.shape[0] - 1) * dilation, x.shape[1]
    padded = np.pad(x, ((0, 0), (reach, 0), (0, 0)))
    return sum(padded[:, j * dilation : j * dilation + t] @ kernel[j] for j in range(kernel.shape[0])) + bias


def numpy_forward(w: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """Actions [B, 12] of .npz weights `w` for raw inputs: obs [B, obs] (teacher) or history [B, H, P] (student)."""
    x = np.clip((x - w["obs_mean"]) / w["obs_std"], -5.0, 5.0).astype(np.float32)
    if "encoder/0/w" in w:  # a teacher
        p = int(w["proprio_size"])
        return _mlp(w, "policy", np.concatenate([x[:, :p], _mlp(w, "encoder", x[:, p:])], axis=-1))
    y = elu(x @ w["embed/w"] + w["embed/b"])
    for i, d in enumerate(w["conv_dilations"]):
        y = elu(_conv(y, w[f"conv/{i}/w"], w[f"conv/{i}/b"], int(d)))
    z = elu(y.reshape(y.shape[0], -1) @ w["hidden/w"] + w["hidden/b"]) @ w["latent/w"] + w["latent/b"]
    return _mlp(w, "head", np.concatenate([x[:, -1], z], axis=-1))


def read_contract(path: str | pathlib.Path) -> dict[str, Any]:
    """The deploy contract of an exported file: its metadata (ONNX) or its `contract` entry (.npz), else the
    `<file>.contract.json` beside it; a one-line CheckpointError naming what is wrong."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CheckpointError(f"no exported policy at {path} (write one with `train.py export`)")
    text = None
    try:
        if path.suffix == ".onnx":
            import onnx

            model = onnx.load(str(path), load_external_data=False)
            text = {p.key: p.value for p in model.metadata_props}.get("lbc_contract")
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as f:
                text = str(f["contract"]) if "contract" in f.files else None
        else:
            raise CheckpointError(f"{path}: an exported policy ends in .onnx or .npz")
    except CheckpointError:
        raise
    except Exception as e:  # onnx and numpy raise many types for a file that is not theirs
        raise CheckpointError(f"{path} is not a readable {path.suffix[1:]} file ({type(e).__name__}: {e})") from e
    side = path.with_name(path.name + ".contract.json")
    if text is None and side.is_file():
        text = side.read_text()
    if text is None:
        raise CheckpointError(f"{path} carries no deploy contract and has no {side.name} beside it")
    try:
        contract = json.loads(text)
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: its deploy contract is not JSON ({e})") from e
    missing = [k for k in CONTRACT_KEYS if k not in contract]
    if missing or contract["inputs"] not in ("privileged", "proprio_history"):
        raise CheckpointError(f"{path}: deploy contract missing {missing or 'a known `inputs`'}; re-export it")
    return contract


class ExportedPolicy:
    """An exported file as an evaluation policy: ONNX through onnxruntime (one thread), .npz through
    numpy_forward; a student's history built per episode as its contract says."""

    def __init__(self, path: str | pathlib.Path) -> None:
        path = pathlib.Path(path)
        self.contract = contract = read_contract(path)
        self.frames = int(contract["history"]["frames"]) if contract["inputs"] == "proprio_history" else 0
        sizes = {k: sum(s["size"] for s in v) for k, v in contract["observation"].items()}
        want = (self.frames, sizes["proprio"]) if self.frames else (sizes["privileged"],)
        if path.suffix == ".onnx":
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = options.inter_op_num_threads = 1
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            (inp,) = self.session.get_inputs()
            self.input = inp.name
            if tuple(inp.shape[1:]) != want:
                raise CheckpointError(f"{path}: model input {inp.name} {inp.shape} does not match its contract {want}")
            self._run = lambda x: self.session.run(None, {self.input: x})[0]
        else:
            with np.load(path, allow_pickle=False) as f:
                w = {k: f[k] for k in f.files if k != "contract"}
            if w.get("obs_mean") is None or tuple(w["obs_mean"].shape) != want[-1:]:
                raise CheckpointError(f"{path}: weights do not match its contract's input size {want}")
            self._run = lambda x: numpy_forward(w, x)
        self.history: np.ndarray | None = None

    def __call__(self, obs: dict[str, Any], first: Any) -> np.ndarray:
        if not self.frames:
            return np.asarray(self._run(np.asarray(obs["privileged"], np.float32)), np.float32)
        frame = np.asarray(obs["proprio"], np.float32)
        first = np.asarray(first, bool)
        if self.history is None or self.history.shape[0] != frame.shape[0]:
            self.history = np.repeat(frame[:, None], self.frames, axis=1)
        rolled = np.concatenate([self.history[:, 1:], frame[:, None]], axis=1)
        self.history = np.where(first[:, None, None], frame[:, None], rolled)  # the contract's reset rule
        return np.asarray(self._run(self.history), np.float32)
