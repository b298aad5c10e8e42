"""Checkpoint and run-directory IO shared by every kind of checkpoint (teacher, student, BC).

A checkpoint is a directory written atomically: every file under a temporary name, fsynced, then one rename, so
an interrupted save leaves the previous checkpoint untouched. Single files (a run's `LATEST` pointer, resume
state, metrics) are replaced atomically the same way. Readers turn every problem into a one-line
CheckpointError that names the file and the fix.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
from typing import Any

import flax.serialization
import jax
import jax.numpy as jnp

from common.errors import CheckpointError

# Version of the checkpoint format written now. Version 1 (the first release) is still read: each kind's
# reader converts its config (teacher/checkpoint.py, student/checkpoint.py).
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)


def _fsync_write(path: pathlib.Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def atomic_write(path: pathlib.Path, data: bytes) -> None:
    """Write a file via a temporary name and rename (atomic on POSIX)."""
    path = pathlib.Path(path)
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


def replace_dir(src: pathlib.Path, dest: pathlib.Path) -> None:
    """Make `dest` a copy of directory `src`, replacing what is there (copied under a temporary name first)."""
    tmp = dest.with_name(f".{dest.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.replace(dest)


def make_run_dir(run_dir: str | pathlib.Path) -> pathlib.Path:
    """Create a run directory (and its parents); one that cannot be created or written is a one-line error."""
    path = pathlib.Path(run_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise SystemExit(
            f"--run-dir {run_dir}: cannot create or write it ({e.strerror or type(e).__name__}); choose a writable "
            "directory"
        ) from None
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


def point_latest(run_dir: pathlib.Path, name: str) -> None:
    """Make run_dir/LATEST name the checkpoint `name` (atomically)."""
    atomic_write(pathlib.Path(run_dir) / "LATEST", name.encode())


def latest(run_dir: pathlib.Path) -> pathlib.Path | None:
    """The checkpoint the run's LATEST file points to, if any."""
    pointer = pathlib.Path(run_dir) / "LATEST"
    if not pointer.is_file():
        return None
    target = pathlib.Path(run_dir) / pointer.read_text().strip()
    return target if target.is_dir() else None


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
    if config.get("format_version") not in READABLE_VERSIONS:
        raise CheckpointError(
            f"{path} has checkpoint format version {config.get('format_version')}; this code reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}. Retrain, or use the lbc-quadruped release that wrote it"
        )


def header(kind: str) -> dict[str, Any]:
    """The first keys of every config.json written now."""
    return {"format_version": FORMAT_VERSION, "kind": kind}


def to_msgpack(tree: Any) -> bytes:
    """A pytree's arrays as flax msgpack bytes (fetched from the device first)."""
    return flax.serialization.to_bytes(jax.device_get(tree))


def json_bytes(data: Any) -> bytes:
    """Indented JSON of `data` (numbers that are not Python floats, e.g. numpy scalars, written as floats)."""
    return json.dumps(data, indent=1, default=float).encode()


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


def read_msgpack(path: pathlib.Path, target: Any, what: str) -> Any:
    """Deserialize a state file (e.g. resume.msgpack) against a template pytree; `what` says how to recover."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path} does not exist ({what})")
    try:
        return flax.serialization.from_bytes(target, path.read_bytes())
    except Exception as e:
        raise CheckpointError(
            f"{path} is corrupt, or was written by another version of lbc-quadruped whose saved state differs "
            f"({what}) ({type(e).__name__}: {e})"
        ) from e
