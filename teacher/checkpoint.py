"""Teacher checkpoints: a directory that rebuilds a pure, deterministic policy from its path alone.

    config.json        format version, kind, the resolved TeacherRun (env, PPO and network configs)
    obs_layout.json    names and sizes of every observation slice the teacher was trained on
    params.msgpack     network weights and observation-normalizer statistics (flax serialization)
    metrics.json       training summary at the time of the checkpoint
    resume.msgpack     optimizer and env state for --resume (absent from exported checkpoints)

Written atomically (common/checkpoint.py): an interrupted save leaves the previous checkpoint untouched.
"""

from __future__ import annotations

import copy
import functools
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax

from common import checkpoint as io
from common import configio
from common.errors import CheckpointError, ConfigError
from envs import observations, robot
from teacher import networks
from teacher.config import TeacherRun

KIND = "teacher"
FILES = ("config.json", "obs_layout.json", "params.msgpack")


def describe() -> str:
    return "a teacher checkpoint is a directory with " + ", ".join(FILES) + " written by `train.py teacher`"


def upgrade_run(run: dict[str, Any], version: int) -> dict[str, Any]:
    """A TeacherRun dict as written by checkpoint format `version`, in the current format.

    Version 1 kept the env count in `ppo.num_envs` (now `num_envs`, one spelling for every subcommand) and an
    unused `eval_envs`."""
    run = copy.deepcopy(run)
    if version < 2:
        run["num_envs"] = run.get("ppo", {}).pop("num_envs", TeacherRun().num_envs)
        run.pop("eval_envs", None)
    return run


def save(
    path: pathlib.Path,
    run: TeacherRun,
    params: networks.TeacherParams,
    metrics: dict[str, Any],
    resume: dict[str, Any] | None = None,
) -> pathlib.Path:
    """Write a teacher checkpoint directory atomically (it must not exist yet)."""
    files = {
        "config.json": io.json_bytes({**io.header(KIND), "run": configio.to_dict(run)}),
        "obs_layout.json": observations.layout_json(run.env),
        "params.msgpack": io.to_msgpack(params),
        "metrics.json": io.json_bytes(metrics),
    }
    if resume is not None:
        files["resume.msgpack"] = io.to_msgpack(resume)
    return io.write_dir(path, files)


def read_config(path: pathlib.Path) -> tuple[TeacherRun, observations.Layout]:
    """The run config and the observation layout stored in a teacher checkpoint, with clear errors."""
    path = pathlib.Path(path)
    files = io.read_json_files(path, FILES, describe())
    config = files["config.json"]
    io.check_header(path, config, (KIND,), describe())
    try:
        run = configio.from_dict(TeacherRun, upgrade_run(config["run"], config["format_version"]), "run")
    except (ConfigError, TypeError, KeyError) as e:
        raise CheckpointError(f"checkpoint {path} has a config this code cannot read: {e}") from e
    return run, observations.parse_layout(files["obs_layout.json"])


def template(run: TeacherRun, shapes_only: bool = False) -> tuple[networks.ActorCritic, networks.TeacherParams]:
    """The network and a params pytree of the right structure for `run`; `shapes_only` gives the leaves' shapes
    and dtypes without initialising anything (all deserialization needs: running the init op by op takes ~2 s
    on a CPU, tracing it 0.1 s)."""
    sizes = observations.sizes(run.env)
    net = networks.make_network(run.network, sizes["proprio"], robot.NUM_JOINTS)
    init = lambda: networks.init_params(net, jax.random.PRNGKey(0), sizes["privileged"])  # noqa: E731
    return net, (jax.eval_shape(init) if shapes_only else init())


def read_params(path: pathlib.Path, run: TeacherRun) -> networks.TeacherParams:
    """Deserialize params.msgpack against the config's network shape."""
    return io.restore_checked(template(run, shapes_only=True)[1], path)


@dataclass(frozen=True)
class Teacher:
    """A loaded teacher: pure functions of a raw `obs["privileged"]` batch [..., obs] (normalization inside)."""

    run: TeacherRun
    layout: observations.Layout
    params: networks.TeacherParams
    policy: Callable[[jax.Array], jax.Array]  # deterministic action (the Gaussian's mean)
    latent: Callable[[jax.Array], jax.Array]  # z
    policy_params: Callable[[networks.TeacherParams, jax.Array], tuple[jax.Array, jax.Array]]  # (action, z)


def make_inference(
    net: networks.ActorCritic,
) -> Callable[[networks.TeacherParams, jax.Array], tuple[jax.Array, jax.Array]]:
    """(params, raw privileged obs) -> (deterministic action, latent)."""

    def infer(params: networks.TeacherParams, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = networks.normalize(params, obs)
        mean, _ = net.apply(params.network, x, method=networks.ActorCritic.act)
        z = net.apply(params.network, x, method=networks.ActorCritic.latent)
        return mean, z

    return infer


def load_teacher(path: str | pathlib.Path) -> Teacher:
    """Rebuild the teacher from its checkpoint directory alone."""
    path = pathlib.Path(path)
    run, layout = read_config(path)
    net, tmpl = template(run, shapes_only=True)
    params = jax.device_put(io.restore_checked(tmpl, path))  # (jnp.asarray would compile a copy per leaf)
    infer = make_inference(net)
    # Params are an argument, not a closed-over constant: XLA may fold constants into a different (last-bit)
    # result, and the same compiled function then serves every caller.
    infer_jit = jax.jit(infer)
    return Teacher(
        run=run,
        layout=layout,
        params=params,
        policy=lambda obs: infer_jit(params, obs)[0],
        latent=lambda obs: infer_jit(params, obs)[1],
        policy_params=infer,
    )


def read_resume(path: pathlib.Path, target: dict[str, Any]) -> dict[str, Any]:
    """Deserialize resume.msgpack against a template pytree."""
    f = pathlib.Path(path) / "resume.msgpack"
    if not f.is_file():
        raise CheckpointError(f"checkpoint {path} has no resume.msgpack (an exported checkpoint cannot be resumed)")
    return io.read_msgpack(f, target, "resume with that version, or start a new run")


@functools.lru_cache(maxsize=8)
def _shared(path: str) -> Teacher:
    """One loaded teacher per path and process: the evaluation's policy instances (one per group of episodes)
    share its compiled function instead of compiling their own."""
    return load_teacher(path)


class TeacherEvalPolicy:
    """The teacher as an evaluation policy (evaluation.Policy): deterministic, reads obs["privileged"]."""

    def __init__(self, path: str | pathlib.Path) -> None:
        self.teacher = _shared(str(pathlib.Path(path).resolve()))

    def __call__(self, obs: dict[str, Any], first: Any) -> Any:
        import numpy as np

        # (a NumPy array straight into the jitted function: jnp.asarray first dispatched an op of its own, 0.23 of
        # the 0.63 ms a 16-row call took in the twin's loop, cProfile on the 2-core CPU)
        return np.asarray(self.teacher.policy(np.asarray(obs["privileged"], np.float32)))
