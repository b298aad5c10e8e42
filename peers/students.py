"""Students trained by the peers (rsl_rl's Distillation, brax's bc) as checkpoint directories the evaluation
suite scores like the project's own, each written atomically beside the teacher's run config and obs layout:

    config.json        format version, kind ("rsl_student" or "brax_bc"), how to rebuild the network, the
                       teacher's TeacherRun (its env is the one the student was distilled in)
    obs_layout.json    the observation layout of that env
    student.pt         (rsl_student) the rsl_rl student model's state dict
    params.msgpack     (brax_bc) brax's (normalizer, policy) params
"""

from __future__ import annotations

import functools
import io as bytes_io
import pathlib
from typing import Any

import numpy as np

from common import checkpoint as io
from common import configio
from common.errors import CheckpointError, ConfigError
from envs import observations, robot
from teacher.checkpoint import upgrade_run
from teacher.config import TeacherRun

KINDS = ("rsl_student", "brax_bc")


def describe() -> str:
    return "a peer student checkpoint is a directory with config.json, obs_layout.json and its weights"


def _save(path: pathlib.Path, kind: str, teacher_run: TeacherRun, network: dict, weights: dict[str, bytes]) -> Any:
    config = {**io.header(kind), "network": network, "teacher_run": configio.to_dict(teacher_run)}
    files = {"config.json": io.json_bytes(config), "obs_layout.json": observations.layout_json(teacher_run.env)}
    return io.write_dir(pathlib.Path(path), {**files, **weights})


def read_config(path: str | pathlib.Path) -> tuple[str, dict, TeacherRun, observations.Layout]:
    """(kind, network config, teacher run, layout) of a peer student checkpoint, with one-line errors."""
    path = pathlib.Path(path)
    files = io.read_json_files(path, ("config.json", "obs_layout.json"), describe())
    config = files["config.json"]
    io.check_header(path, config, KINDS, describe())
    try:
        run = configio.from_dict(
            TeacherRun, upgrade_run(config["teacher_run"], config["format_version"]), "teacher_run"
        )
    except (ConfigError, TypeError, KeyError) as e:
        raise CheckpointError(f"checkpoint {path} has a config this code cannot read: {e}") from e
    return config["kind"], config["network"], run, observations.parse_layout(files["obs_layout.json"])


# rsl_rl ------------------------------------------------------------------------------------------------------------


def save_rsl_student(path: str | pathlib.Path, student_cfg: dict, model: Any, teacher_run: TeacherRun) -> Any:
    """An rsl_rl student model (MLPModel or RNNModel over the "policy" group) and the cfg["student"] it was built
    from."""
    import torch

    buffer = bytes_io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()}, buffer)
    return _save(pathlib.Path(path), "rsl_student", teacher_run, student_cfg, {"student.pt": buffer.getvalue()})


def _rsl_model(student_cfg: dict, proprio_size: int) -> Any:
    import torch
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    cls, kwargs = resolve_class(dict(student_cfg))
    obs = TensorDict({"policy": torch.zeros(1, proprio_size)}, batch_size=[1])
    return cls(obs, {"student": ["policy"]}, "student", robot.NUM_JOINTS, **kwargs)


class RslStudentPolicy:
    """An rsl_rl student as an evaluation policy (deterministic output; a recurrent one resets its memory where an
    episode starts)."""

    def __init__(self, path: str | pathlib.Path) -> None:
        import torch

        # One intra-op thread, as the ONNX policy has (evaluation/exported.py): a call is 16 rows, and torch's
        # default of one thread per core made two evaluation workers oversubscribe two cores (the default suite
        # of two rsl_rl students on two workers: 40.7 s with the default, 16.8 s with one thread). It also keeps
        # the arithmetic the same whatever the core count.
        torch.set_num_threads(1)
        _, network, run, _ = read_config(path)
        self.model = _rsl_model(network, observations.sizes(run.env)["proprio"])
        try:
            state = torch.load(pathlib.Path(path) / "student.pt", map_location="cpu", weights_only=True)
            self.model.load_state_dict(state)
        except Exception as e:  # torch raises OSError, UnpicklingError, RuntimeError (shapes), KeyError ...
            reason = str(e).splitlines()[0][:200]
            raise CheckpointError(
                f"checkpoint {path}: student.pt is missing, corrupt or unlike its config.json ({type(e).__name__}: "
                f"{reason}); retrain or re-save it"
            ) from e
        self.model.eval()
        self.batch: int | None = None

    def __call__(self, obs: dict[str, Any], first: Any) -> np.ndarray:
        import torch
        from tensordict import TensorDict

        x = torch.as_tensor(np.asarray(obs["proprio"], np.float32))
        with torch.inference_mode():
            if self.batch != x.shape[0]:  # a new batch of episodes: a fresh memory for every row
                self.model.reset()
                self.batch = x.shape[0]
            elif np.any(first):
                self.model.reset(torch.as_tensor(np.asarray(first, bool)))
            action = self.model(TensorDict({"policy": x}, batch_size=[x.shape[0]]))
        return action.numpy()


# brax bc -----------------------------------------------------------------------------------------------------------


def brax_bc_network(network: dict, run: TeacherRun) -> tuple[Any, Any]:
    """brax's bc networks for a saved network config, and a params template (normalizer, policy)."""
    import jax
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.bc import networks as bc_networks

    sizes = observations.sizes(run.env)
    net = bc_networks.make_bc_networks(
        {k: (n,) for k, n in sizes.items()},
        robot.NUM_JOINTS,
        preprocess_observations_fn=running_statistics.normalize,
        policy_hidden_layer_sizes=tuple(network["hidden_layer_sizes"]),
        policy_obs_key=network["obs_key"],
    )
    normalizer = running_statistics.init_state({k: specs.Array((n,), np.float32) for k, n in sizes.items()})
    return net, (normalizer, jax.eval_shape(net.policy_network.init, jax.random.PRNGKey(0)))


def save_brax_student(path: str | pathlib.Path, network: dict, params: Any, teacher_run: TeacherRun) -> Any:
    """brax bc's returned (normalizer, policy) params and the network config they were built with:
    {"hidden_layer_sizes": [...], "obs_key": "proprio", "tanh_squash": bool}."""
    return _save(pathlib.Path(path), "brax_bc", teacher_run, network, {"params.msgpack": io.to_msgpack(params)})


class BraxBCPolicy:
    """A brax bc student as an evaluation policy (its deterministic action; an MLP, so nothing to reset)."""

    def __init__(self, path: str | pathlib.Path) -> None:
        import jax
        from brax.training.agents.bc import networks as bc_networks

        _, network, run, _ = read_config(path)
        net, tmpl = brax_bc_network(network, run)
        params = jax.device_put(io.restore_checked(tmpl, pathlib.Path(path)))
        make_policy = functools.partial(
            bc_networks.make_inference_fn(net), deterministic=True, tanh_squash=bool(network["tanh_squash"])
        )
        self._act = jax.jit(lambda p, obs: make_policy(p)(obs, None)[0])
        self.params = params

    def __call__(self, obs: dict[str, Any], first: Any) -> np.ndarray:
        return np.asarray(self._act(self.params, {k: np.asarray(v, np.float32) for k, v in obs.items()}))


POLICIES = {"rsl_student": RslStudentPolicy, "brax_bc": BraxBCPolicy}
