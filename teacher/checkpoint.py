"""Teacher checkpoints: a directory that rebuilds a pure, deterministic policy from its path alone.

    config.json        format version, kind, the resolved TeacherRun (env, PPO and network configs)
    obs_layout.json    names and sizes of every observation slice the teacher was trained on
    params.msgpack     network weights and observation-normalizer statistics (flax serialization)
    metrics.json       training summary at the time of the checkpoint
    resume.msgpack     optimizer and env state for --resume (absent from exported checkpoints)

Writes are atomic: the directory is written under a temporary name and renamed into place, and the run's
`LATEST` pointer is replaced atomically, so an interrupted save leaves the previous checkpoint untouched.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.serialization
import jax
import jax.numpy as jnp

from envs import configio, observations, robot
from envs.config import ConfigError
from teacher import networks
from teacher.config import TeacherRun

FORMAT_VERSION = 1
KIND = "teacher"
FILES = ("config.json", "obs_layout.json", "params.msgpack")


class CheckpointError(RuntimeError):
    """A checkpoint path is missing, incomplete, corrupt or of another kind/version; the message says which."""


def describe() -> str:
    return "a teacher checkpoint is a directory with " + ", ".join(FILES) + " written by `train.py teacher`"


def _fsync_write(path: pathlib.Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def atomic_write(path: pathlib.Path, data: bytes) -> None:
    """Write a file via a temporary name and rename (atomic on POSIX)."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    _fsync_write(tmp, data)
    os.replace(tmp, path)


def write_dir(path: pathlib.Path, files: dict[str, bytes]) -> pathlib.Path:
    """Write a checkpoint directory atomically: every file under a temporary name, then one rename.

    The directory must not exist yet (checkpoints are never overwritten in place)."""
    path = pathlib.Path(path)
    if path.exists():
        raise CheckpointError(f"{path} already exists; checkpoints are never overwritten")
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        tmp.mkdir(parents=True)
        for name, data in files.items():
            _fsync_write(tmp / name, data)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def require_new_run(run_dir: pathlib.Path, patterns: tuple[str, ...]) -> None:
    """Refuse to start a new run (one without --resume) in a directory where an earlier run left checkpoints:
    checkpoints are never overwritten, so the new run would keep the old weights under its own names."""
    found = sorted({p.name for pattern in patterns for p in pathlib.Path(run_dir).glob(pattern)})
    if found:
        shown = ", ".join(found[:3]) + (", ..." if len(found) > 3 else "")
        raise SystemExit(
            f"{run_dir} holds an earlier run ({shown}); continue it with --resume, or start this one in a new "
            "--run-dir (or delete that directory)"
        )


def set_aside_after(run_dir: pathlib.Path, prefix: str, last: int) -> list[pathlib.Path]:
    """Move the directories run_dir/<prefix><n> with n > last into run_dir/stale/ and return their new paths.

    On resume from `last` these are not part of the run (LATEST or the resume state names an earlier point):
    the tail of a run that stopped after writing them but before moving its resume point past them, or a
    future the user stepped back from. The resumed run writes those names again; moving, not deleting, keeps
    the old weights for whoever wants them."""
    moved = []
    for path in sorted(pathlib.Path(run_dir).glob(f"{prefix}*")):
        suffix = path.name[len(prefix) :]
        if path.is_dir() and suffix.isdigit() and int(suffix) > last:
            dest = pathlib.Path(run_dir) / "stale" / path.name
            k = 1
            while dest.exists():
                dest, k = dest.with_name(f"{path.name}.{k}"), k + 1
            dest.parent.mkdir(exist_ok=True)
            os.replace(path, dest)
            moved.append(dest)
    return moved


def layout_json(env: Any) -> bytes:
    """The observation layout of an env config, as stored in obs_layout.json."""
    return json.dumps({k: [[n, s] for n, s in v] for k, v in observations.layout(env).items()}, indent=1).encode()


def save(
    path: pathlib.Path,
    run: TeacherRun,
    params: networks.TeacherParams,
    metrics: dict[str, Any],
    resume: dict[str, Any] | None = None,
) -> pathlib.Path:
    """Write a teacher checkpoint directory atomically (it must not exist yet)."""
    config = {"format_version": FORMAT_VERSION, "kind": KIND, "run": configio.to_dict(run)}
    files = {
        "config.json": json.dumps(config, indent=1).encode(),
        "obs_layout.json": layout_json(run.env),
        "params.msgpack": flax.serialization.to_bytes(jax.device_get(params)),
        "metrics.json": json.dumps(metrics, indent=1, default=float).encode(),
    }
    if resume is not None:
        files["resume.msgpack"] = flax.serialization.to_bytes(jax.device_get(resume))
    return write_dir(path, files)


def read_json_files(path: pathlib.Path, required: tuple[str, ...], what: str) -> dict[str, Any]:
    """Parse the JSON files of a checkpoint directory with one-line errors (`what` describes a valid one)."""
    path = pathlib.Path(path)
    if not path.is_dir():
        raise CheckpointError(f"no checkpoint at {path}: {what}")
    missing = [f for f in required if not (path / f).is_file()]
    if missing:
        raise CheckpointError(f"checkpoint {path} is incomplete (missing {', '.join(missing)}): {what}")
    out = {}
    for name in required:
        if name.endswith(".json"):
            try:
                out[name] = json.loads((path / name).read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise CheckpointError(f"checkpoint {path}: {name} is unreadable ({e}); re-export or retrain it") from e
    return out


def check_header(path: pathlib.Path, config: dict[str, Any], kinds: tuple[str, ...], what: str) -> None:
    """The kind and format version of a checkpoint's config.json."""
    if config.get("kind") not in kinds:
        raise CheckpointError(f"{path} holds a {config.get('kind')!r} checkpoint, not {' or '.join(kinds)}: {what}")
    if config.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format version {config.get('format_version')}; this code reads version "
            f"{FORMAT_VERSION}. Retrain, or use the lbc-quadruped release that wrote it"
        )


def read_config(path: pathlib.Path) -> tuple[TeacherRun, dict[str, list[tuple[str, int]]]]:
    """The run config and the observation layout stored in a teacher checkpoint, with clear errors."""
    path = pathlib.Path(path)
    files = read_json_files(path, FILES, describe())
    config, layout = files["config.json"], files["obs_layout.json"]
    check_header(path, config, (KIND,), describe())
    try:
        run = configio.from_dict(TeacherRun, config["run"], "run")
    except (ConfigError, TypeError, KeyError) as e:
        raise CheckpointError(f"checkpoint {path} has a config this code cannot read: {e}") from e
    return run, {k: [(n, int(s)) for n, s in v] for k, v in layout.items()}


def template(run: TeacherRun, shapes_only: bool = False) -> tuple[networks.ActorCritic, networks.TeacherParams]:
    """The network and a params pytree of the right structure for `run`; `shapes_only` gives the leaves' shapes
    and dtypes without initialising anything (all deserialization needs: running the init op by op takes ~2 s
    on a CPU, tracing it 0.1 s)."""
    sizes = observations.sizes(run.env)
    net = networks.make_network(run.network, sizes["proprio"], robot.NUM_JOINTS)
    init = lambda: networks.init_params(net, jax.random.PRNGKey(0), sizes["privileged"])  # noqa: E731
    return net, (jax.eval_shape(init) if shapes_only else init())


def restore_checked(tmpl: Any, path: pathlib.Path, name: str = "params.msgpack") -> Any:
    """Deserialize `name` against a template pytree; a corrupt file or any shape that differs from the
    template's (flax does not check shapes) is a CheckpointError naming the array and both shapes."""
    try:
        restored = flax.serialization.from_bytes(tmpl, (pathlib.Path(path) / name).read_bytes())
    except Exception as e:  # msgpack/flax raise many types for truncated or foreign files
        raise CheckpointError(
            f"checkpoint {path}: {name} is corrupt or does not match its config.json ({type(e).__name__}: {e}); "
            f"re-export or retrain it"
        ) from e
    for (where, want), got in zip(jax.tree_util.tree_flatten_with_path(tmpl)[0], jax.tree.leaves(restored)):
        if jnp.shape(want) != jnp.shape(got):
            raise CheckpointError(
                f"checkpoint {path}: {name} does not match its config.json: {jax.tree_util.keystr(where)} has shape "
                f"{jnp.shape(got)}, the config implies {jnp.shape(want)}"
            )
    return restored


def read_params(path: pathlib.Path, run: TeacherRun) -> networks.TeacherParams:
    """Deserialize params.msgpack against the config's network shape."""
    return restore_checked(template(run, shapes_only=True)[1], path)


@dataclass(frozen=True)
class Teacher:
    """A loaded teacher: pure functions of a raw `obs["privileged"]` batch [..., obs] (normalization inside)."""

    run: TeacherRun
    layout: dict[str, list[tuple[str, int]]]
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
    params = jax.tree.map(jnp.asarray, restore_checked(tmpl, path))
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


def latest(run_dir: pathlib.Path) -> pathlib.Path | None:
    """The checkpoint the run's LATEST file points to, if any."""
    pointer = pathlib.Path(run_dir) / "LATEST"
    if not pointer.is_file():
        return None
    target = pathlib.Path(run_dir) / pointer.read_text().strip()
    return target if target.is_dir() else None


def read_resume(path: pathlib.Path, target: dict[str, Any]) -> dict[str, Any]:
    """Deserialize resume.msgpack against a template pytree."""
    f = pathlib.Path(path) / "resume.msgpack"
    if not f.is_file():
        raise CheckpointError(f"checkpoint {path} has no resume.msgpack (an exported checkpoint cannot be resumed)")
    try:
        return flax.serialization.from_bytes(target, f.read_bytes())
    except Exception as e:
        raise CheckpointError(
            f"checkpoint {path}: resume.msgpack is corrupt, or was written by another version of lbc-quadruped "
            f"whose saved state differs (resume with that version, or start a new run) ({type(e).__name__}: {e})"
        ) from e


class TeacherEvalPolicy:
    """The teacher as an evaluation policy (envs.evaluation.Policy): deterministic, reads obs["privileged"]."""

    def __init__(self, path: str | pathlib.Path) -> None:
        self.teacher = load_teacher(path)

    def __call__(self, obs: dict[str, Any], first: Any) -> Any:
        import numpy as np

        return np.asarray(self.teacher.policy(jnp.asarray(obs["privileged"])))
