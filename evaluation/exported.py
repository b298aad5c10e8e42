"""Policies known by their deploy contract (envs/contract.py) as evaluation policies: exported files
(`train.py export`, or another framework's ONNX with a contract beside it) through the deployment path
(onnxruntime for ONNX, a pure-NumPy forward pass for .npz), and a user's Python policy factory.

Each is adapted to this env by its contract (`Adapter`): the observation slices it names are gathered from
this env's (any order, any subset), its action is mapped through its own default pose, scale and clip to this
env's joint targets, and a student's history is kept as its contract says.

The NumPy forward pass is the reference a robot computer without onnxruntime can copy: for a teacher
`policy(MLP on [x_proprio, encoder(x_rest)])` with `x = clip((obs - mean) / std, -5, 5)`; for a student
`head([x_last, latent(elu(hidden(flatten(convs(elu(embed(x)))))))])` over the history's frames, each conv a causal
dilated convolution (dilation d > 0: left padding (k - 1) d) or a stride-2 pair convolution (d = 0), ELU after
every layer but each network's last; a GRU student runs `gru` (flax's GRUCell, from a zero state) over the
embedded frames, oldest first, in place of `flatten(convs(...))`.
"""

from __future__ import annotations

import functools
import importlib
import json
import pathlib
import sys
from typing import Any

import numpy as np

from common.errors import CheckpointError
from envs import contract as contract_lib

CONTRACT_KEYS = ("joints", "default_pose_rad", "action", "control_dt_s", "observation", "inputs")
INPUTS = {  # what a model reads: its contract's `inputs` -> the observation group its slices come from
    "privileged": "privileged",  # the privileged observation of this step (a teacher)
    "proprio": "proprio",  # this step's proprioception (a memoryless or self-recurrent student)
    "proprio_history": "proprio",  # the last `history.frames` proprio frames, oldest first (a TCN or GRU student)
}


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


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (np.tanh(0.5 * x) + 1.0)


def _gru(w: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """x [B, T, C] -> the last state [B, H] of flax's GRUCell run from zeros: r = s(x W_ir + b_ir + h W_hr),
    u = s(x W_iz + b_iz + h W_hz), n = tanh(x W_in + b_in + r (h W_hn + b_hn)), h <- (1 - u) n + u h."""
    h = np.zeros((x.shape[0], w["gru/hr/w"].shape[0]), np.float32)
    for t in range(x.shape[1]):
        xt = x[:, t]
        r = sigmoid(xt @ w["gru/ir/w"] + w["gru/ir/b"] + h @ w["gru/hr/w"])
        u = sigmoid(xt @ w["gru/iz/w"] + w["gru/iz/b"] + h @ w["gru/hz/w"])
        n = np.tanh(xt @ w["gru/in/w"] + w["gru/in/b"] + r * (h @ w["gru/hn/w"] + w["gru/hn/b"]))
        h = (1.0 - u) * n + u * h
    return h


def numpy_forward(w: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """Actions [B, 12] of .npz weights `w` for raw inputs: obs [B, obs] (teacher) or history [B, H, P] (student)."""
    x = np.clip((x - w["obs_mean"]) / w["obs_std"], -5.0, 5.0).astype(np.float32)
    if "encoder/0/w" in w:  # a teacher
        p = int(w["proprio_size"])
        return _mlp(w, "policy", np.concatenate([x[:, :p], _mlp(w, "encoder", x[:, p:])], axis=-1))
    y = elu(x @ w["embed/w"] + w["embed/b"])
    if "gru/ir/w" in w:
        y = _gru(w, y)
    else:
        for i, d in enumerate(w["conv_dilations"]):
            y = elu(_conv(y, w[f"conv/{i}/w"], w[f"conv/{i}/b"], int(d)))
    z = elu(y.reshape(y.shape[0], -1) @ w["hidden/w"] + w["hidden/b"]) @ w["latent/w"] + w["latent/b"]
    return _mlp(w, "head", np.concatenate([x[:, -1], z], axis=-1))


def check_contract(contract: Any, where: str) -> dict[str, Any]:
    """`contract` if it has the fields a policy needs here, else a one-line CheckpointError naming `where`."""
    if not isinstance(contract, dict):
        raise CheckpointError(f"{where}: a deploy contract is a dict (JSON object), not {type(contract).__name__}")
    missing = [k for k in CONTRACT_KEYS if k not in contract]
    if contract.get("inputs") == "proprio_history" and "frames" not in contract.get("history", {}):
        missing.append("history.frames")
    if missing:
        raise CheckpointError(f"{where}: deploy contract missing {', '.join(missing)} (see envs/contract.py)")
    if contract["inputs"] not in INPUTS:
        raise CheckpointError(f"{where}: deploy contract inputs {contract['inputs']!r}: expected one of {list(INPUTS)}")
    return contract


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
    side = contract_lib.beside(path)
    if text is None and side.is_file():
        text = side.read_text()
    if text is None:
        raise CheckpointError(f"{path} carries no deploy contract and has no {side.name} beside it")
    try:
        contract = json.loads(text)
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: its deploy contract is not JSON ({e})") from e
    return check_contract(contract, str(path))


class Adapter:
    """How a policy with deploy contract `theirs` runs in this env, whose own contract is `ours`: which of
    this env's observation entries make its input, and the affine maps between its actions and this env's.
    Every mismatch this cannot bridge (joints, control rate, an unknown or resized slice) is a CheckpointError."""

    def __init__(self, theirs: dict[str, Any], ours: dict[str, Any], where: str) -> None:
        if list(theirs["joints"]) != list(ours["joints"]):
            raise CheckpointError(f"{where}: joint order {theirs['joints']} is not this env's {ours['joints']}")
        if abs(float(theirs["control_dt_s"]) - float(ours["control_dt_s"])) > 1e-9:
            raise CheckpointError(
                f"{where}: control period {theirs['control_dt_s']} s; this env steps every {ours['control_dt_s']} s"
            )
        group = INPUTS[theirs["inputs"]]
        offsets, at = {}, 0
        for s in ours["observation"][group]:
            offsets[s["name"]] = (at, int(s["size"]))
            at += int(s["size"])
        index, at_theirs = [], {}
        for s in theirs["observation"].get(group, []):
            name, size = s["name"], int(s["size"])
            if name not in offsets or offsets[name][1] != size:
                have = {k: v[1] for k, v in offsets.items()}
                raise CheckpointError(f"{where}: observation {group}.{name} [{size}] is not in this env's {have}")
            at_theirs[name] = np.arange(len(index), len(index) + size)
            index.extend(range(offsets[name][0], offsets[name][0] + size))
        if not index:
            raise CheckpointError(f"{where}: its contract's observation lists no {group!r} slices")
        self.group, self.index = group, np.asarray(index)
        self.identity_input = np.array_equal(self.index, np.arange(at))
        self.joint_pos = at_theirs.get("joint_pos", np.zeros(0, int))
        self.last_action = at_theirs.get("last_action", np.zeros(0, int))
        self.frames = int(theirs["history"]["frames"]) if theirs["inputs"] == "proprio_history" else 0
        # joint target = pose + scale * clip(action, -clip, clip), for them and for this env: their action maps
        # to this env's action a = (pose_t - pose_o + scale_t * clip_t(a_t)) / scale_o, and back (last_action);
        # joint_pos is measured from the default pose, so theirs is this env's + pose_o - pose_t.
        self.their_pose = np.asarray(theirs["default_pose_rad"], np.float32)
        self.our_pose = np.asarray(ours["default_pose_rad"], np.float32)
        self.their_scale, self.our_scale = float(theirs["action"]["scale"]), float(ours["action"]["scale"])
        self.their_clip = float(theirs["action"]["clip"])
        self.same_action = (
            np.allclose(self.their_pose, self.our_pose, atol=1e-6)
            and self.their_scale == self.our_scale
            and self.their_clip >= float(ours["action"]["clip"])
        )
        self.input_shape = (self.frames, len(index)) if self.frames else (len(index),)

    def inputs(self, obs: dict[str, Any]) -> np.ndarray:
        """Their input frame [B, n] from this env's observation."""
        x = np.asarray(obs[self.group], np.float32)
        x = x if self.identity_input else x[:, self.index]
        if not self.same_action:  # joint angles and this env's previous action, in their terms
            x = x.copy()
            x[:, self.joint_pos] += self.our_pose - self.their_pose
            ours = x[:, self.last_action]
            x[:, self.last_action] = (self.our_pose + self.our_scale * ours - self.their_pose) / self.their_scale
        return x

    def actions(self, theirs: np.ndarray) -> np.ndarray:
        """This env's actions [B, 12] for their actions [B, 12]."""
        theirs = np.asarray(theirs, np.float32)
        if self.same_action:
            return theirs
        target = self.their_pose + self.their_scale * np.clip(theirs, -self.their_clip, self.their_clip)
        return ((target - self.our_pose) / self.our_scale).astype(np.float32)


class ContractPolicy:
    """`act(inputs [B, *input_shape], first [B]) -> actions [B, 12]` of a model with deploy contract `contract`,
    as an evaluation policy of the env whose contract is `ours`; a student's history is built per episode."""

    def __init__(self, contract: dict[str, Any], act: Any, ours: dict[str, Any], where: str) -> None:
        self.adapter, self.act, self.where = Adapter(contract, ours, where), act, where
        self.frames = self.adapter.frames
        self.history: np.ndarray | None = None

    def check(self) -> None:
        """Run the model once on a batch of 2 zero inputs: a wrong output is a one-line error up front."""
        try:
            out = np.asarray(self.act(np.zeros((2, *self.adapter.input_shape), np.float32), np.ones(2, bool)))
        except Exception as e:  # a user's model can raise anything on a wrong input
            raise CheckpointError(
                f"{self.where}: the model failed on inputs of shape {(2, *self.adapter.input_shape)} "
                f"({type(e).__name__}: {e})"
            ) from e
        if out.shape != (2, 12) or not np.all(np.isfinite(out)):
            raise CheckpointError(f"{self.where}: the model returned {out.shape} (finite?), expected (2, 12) actions")

    def __call__(self, obs: dict[str, Any], first: Any) -> np.ndarray:
        frame, first = self.adapter.inputs(obs), np.asarray(first, bool)
        if self.frames:
            if self.history is None or self.history.shape[0] != frame.shape[0]:
                self.history = np.repeat(frame[:, None], self.frames, axis=1)
            rolled = np.concatenate([self.history[:, 1:], frame[:, None]], axis=1)
            self.history = np.where(first[:, None, None], frame[:, None], rolled)  # the contract's reset rule
            frame = self.history
        return self.adapter.actions(self.act(frame, first))


def _file_model(path: pathlib.Path, contract: dict[str, Any]) -> Any:
    """act(inputs, first) of an exported file: onnxruntime (one thread) or the NumPy forward pass."""
    frames = int(contract["history"]["frames"]) if contract["inputs"] == "proprio_history" else 0
    group = INPUTS[contract["inputs"]]
    size = sum(int(s["size"]) for s in contract["observation"][group])
    want = (frames, size) if frames else (size,)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as f:
            w = {k: f[k] for k in f.files if k != "contract"}
        if w.get("obs_mean") is None or tuple(w["obs_mean"].shape) != want[-1:]:
            raise CheckpointError(f"{path}: weights do not match its contract's input size {want}")
        return lambda x, first: numpy_forward(w, x)
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    runtime = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    inputs = runtime.get_inputs()
    if len(inputs) != 1:
        names = [i.name for i in inputs]
        raise CheckpointError(f"{path}: the model takes inputs {names}; models of one input are supported")
    name, shape = inputs[0].name, inputs[0].shape
    if tuple(shape[1:]) != want:
        raise CheckpointError(f"{path}: model input {name} {shape} does not match its contract {want}")
    if shape[0] == 1:  # exported with a fixed batch of one (rsl_rl's exporter does): run row by row
        return lambda x, first: np.concatenate([runtime.run(None, {name: row[None]})[0] for row in x])
    return lambda x, first: runtime.run(None, {name: x})[0]


class ExportedPolicy(ContractPolicy):
    """An exported file (.onnx or .npz with its contract) as an evaluation policy of the env with contract `ours`."""

    def __init__(self, path: str | pathlib.Path, ours: dict[str, Any]) -> None:
        path = pathlib.Path(path)
        contract = read_contract(path)
        super().__init__(contract, _file_model(path, contract), ours, str(path))


@functools.lru_cache(maxsize=8)
def load_factory(spec: str) -> tuple[dict[str, Any], Any]:
    """(contract, act) from a user's `module:function` (module importable from the working directory): the
    function takes no arguments and returns its policy's deploy contract and `act(inputs, first) -> actions`.
    Called once per spec and process (as the project's checkpoints are loaded once): the checks of `train.py
    eval` and every group of episodes a worker runs share what it built."""
    module_name, _, function_name = spec.partition(":")
    if str(pathlib.Path.cwd()) not in sys.path:
        sys.path.insert(0, str(pathlib.Path.cwd()))
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as e:
        raise CheckpointError(f"{spec}: cannot load {function_name} from module {module_name} ({e})") from e
    try:
        made = function()
    except Exception as e:  # a user's code can raise anything
        raise CheckpointError(f"{spec}: {function_name}() raised {type(e).__name__}: {e}") from e
    if not (isinstance(made, tuple) and len(made) == 2 and callable(made[1])):
        raise CheckpointError(f"{spec}: {function_name}() must return (contract, act), got {type(made).__name__}")
    return check_contract(made[0], spec), made[1]


class FactoryPolicy(ContractPolicy):
    """A user's policy factory `module:function` (see load_factory) as an evaluation policy."""

    def __init__(self, spec: str, ours: dict[str, Any]) -> None:
        contract, act = load_factory(spec)
        super().__init__(contract, act, ours, spec)
