"""Saving and restoring a DAgger run between iterations (`train.py student --resume`).

After iteration i the run directory holds `resume_<i>.msgpack` (the fit and rollout state, the key, the regret
sets and, when smaller than `save_buffer_mb`, the aggregation buffers) and `resume.json` (the pointer, the
metrics rows so far and the config), each replaced atomically; the iterate directories are the checkpoints.
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Any

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

import envs
from common import checkpoint as io
from common import configio
from student import buffer as buffer_lib
from student.checkpoint import upgrade_run
from student.config import StudentRun
from student.dagger import FitState, RolloutState

# Fields a resumed run may change besides its directory and the buffer-size limit. The run may be extended,
# except under the linear beta schedule, whose slope the iteration count sets.
EXTENDABLE = ("dagger.score_batch", "dagger.iterations")
IGNORED = ("resume", "run_dir", "save_buffer_mb", "devices", "distributed")  # (layout only: the same computation)


@dataclass
class Resumed:
    """The state of a run after its last finished iteration."""

    iteration: int
    fit: FitState
    rollout: RolloutState
    data: buffer_lib.Buffer
    holdout: buffer_lib.Buffer
    key: jax.Array
    rows: list[dict[str, Any]]
    regret_sets: list[buffer_lib.Buffer]


def _payload(
    fs: FitState,
    rs: RolloutState,
    data: buffer_lib.Buffer,
    holdout: buffer_lib.Buffer,
    key: jax.Array,
    env: envs.Go1Env,
    include_buffer: bool,
) -> dict[str, Any]:
    payload = {
        "fit": fs,
        "rollout": {"env": env.essential_state(rs.env), "history": rs.history, "episode_step": rs.episode_step},
        "key": key,
    }
    if include_buffer:
        payload["buffer"], payload["holdout"] = data, holdout
    return payload


def save(run_dir: pathlib.Path, i: int, cfg: StudentRun, state: Resumed, env: envs.Go1Env) -> None:
    """resume_<i>.msgpack + resume.json (the pointer), atomically; the buffer only if small enough."""
    size_mb = (buffer_lib.nbytes(state.data) + buffer_lib.nbytes(state.holdout)) / 2**20
    include = size_mb <= cfg.save_buffer_mb
    payload = _payload(state.fit, state.rollout, state.data, state.holdout, state.key, env, include)
    payload["regret"] = state.regret_sets
    name = f"resume_{i:03d}.msgpack"
    io.atomic_write(run_dir / name, io.to_msgpack(payload))
    meta = {
        "iteration": i,
        "file": name,
        "buffer_saved": include,
        "buffer_mb": size_mb,
        "buffer_segments": int(state.data.size),
        "buffer_seen": int(state.data.seen),
        "rows": state.rows,
        "config": configio.to_dict(cfg),
        "format_version": io.FORMAT_VERSION,
    }
    io.atomic_write(run_dir / "resume.json", io.json_bytes(meta))
    for old in run_dir.glob("resume_*.msgpack"):
        if old.name != name:
            old.unlink()


def check_config(cfg: StudentRun, saved: StudentRun, run_dir: pathlib.Path) -> None:
    """A resumed run must compute what the saved one did: only EXTENDABLE and IGNORED fields may differ."""
    linear = cfg.dagger.mode == "dagger" and cfg.dagger.beta_schedule == "linear"
    extendable = tuple(k for k in EXTENDABLE if not (linear and k == "dagger.iterations"))
    differ = [k for k in configio.differences(saved, cfg, ignore=IGNORED) if k not in extendable]
    if differ:
        may = ", ".join("--" + k.replace("_", "-") for k in extendable)
        raise SystemExit(
            f"--resume: {', '.join(differ)} differ from the config saved in {run_dir}; resume with the "
            f"same values (only {may}, the directory and save_buffer_mb may change"
            + (": the linear beta schedule fixes --dagger.iterations)" if linear else ")")
        )


def with_priorities(saved: dict[str, Any]) -> dict[str, Any]:
    """A saved state whose buffers predate the frames' disagreement field (student.buffer.Segments.priority) gets
    zeros there, so such a run resumes: a uniform fit never reads it (dagger.priority did not exist then)."""
    buffers = [saved[k]["data"] for k in ("buffer", "holdout") if k in saved]
    buffers += [r["data"] for r in saved.get("regret", {}).values()]
    for data in buffers:
        data.setdefault("priority", np.zeros(np.shape(data["episode_step"]), np.float32))
    return saved


def read_meta(cfg: StudentRun, run_dir: pathlib.Path) -> dict[str, Any]:
    """run_dir's resume.json, its saved config checked against `cfg` (check_config): what a resumed run reads
    before it compiles anything, so that a wrong flag is an error at once."""
    meta_path = run_dir / "resume.json"
    if not meta_path.is_file():
        raise SystemExit(f"--resume: no resume.json in {run_dir}; start without --resume")
    meta = json.loads(meta_path.read_text())
    saved_run = upgrade_run(meta["config"], meta.get("format_version", 1))
    check_config(cfg, configio.from_dict(StudentRun, saved_run, "resume.json config"), run_dir)
    return meta


def fit_dtype_note(meta: dict[str, Any], fit_bfloat16: bool, backend: str) -> str | None:
    """What to tell the user when this run's fits (`fit_bfloat16`: DaggerFns.fit_bfloat16, `dagger.fit_dtype auto`
    resolved on JAX backend `backend`) compute in another dtype than the saved run's did (metrics.csv row 0's
    fit/bfloat16; only `auto` can differ, check_config holds an explicit dtype): its later fits compute in the new
    one (the two make students alike: benchmarks/RESULTS.md). None when nothing changes, or the saved run predates
    that record."""
    saved = meta["rows"][0].get("fit/bfloat16") if meta["rows"] else None
    if saved is None or bool(saved) == fit_bfloat16:
        return None
    name = {True: "bfloat16", False: "float32"}
    return (
        f"--resume: dagger.fit_dtype auto is {name[fit_bfloat16]} on this {backend} backend; the run's fits so far "
        f"were {name[bool(saved)]}, its next ones will be {name[fit_bfloat16]}"
    )


def load(run_dir: pathlib.Path, meta: dict[str, Any], env: envs.Go1Env, fresh: Resumed) -> Resumed:
    """The state saved in run_dir (`meta`: its read_meta), read against the shapes of a fresh run's state
    (`fresh`)."""
    template = _payload(
        fresh.fit, fresh.rollout, fresh.data, fresh.holdout, jax.random.PRNGKey(0), env, meta["buffer_saved"]
    )
    saved = with_priorities(flax.serialization.msgpack_restore((run_dir / meta["file"]).read_bytes()))
    # The regret sets are a list of buffers of one shape each; rebuild them from their state dicts.
    regret = [
        buffer_lib.Buffer(
            data=buffer_lib.Segments(**r["data"]), size=jnp.asarray(r["size"]), seen=jnp.asarray(r["seen"])
        )
        for _, r in sorted(saved.pop("regret").items(), key=lambda kv: int(kv[0]))
    ]
    payload = flax.serialization.from_state_dict(template, saved)
    r = payload["rollout"]
    rs = RolloutState(env=jax.jit(env.restore_state)(r["env"]), history=r["history"], episode_step=r["episode_step"])
    data, holdout = fresh.data, fresh.holdout
    if meta["buffer_saved"]:
        data, holdout = payload["buffer"], payload["holdout"]
    else:
        print(f"--resume: the buffer ({meta['buffer_mb']:.0f} MB) was not saved; aggregation restarts from here")
    print(f"resumed from {run_dir} after iteration {meta['iteration']}")
    return Resumed(meta["iteration"], payload["fit"], rs, data, holdout, payload["key"], meta["rows"], regret)
