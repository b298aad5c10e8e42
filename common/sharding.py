"""Data parallelism with JAX's own sharding: a one-axis `jax.sharding.Mesh` over the devices, every array indexed by
env (the env batch, the rollouts, the DAgger frame buffer) split along its leading axis, parameters and optimizer
state replicated. The trainers jit their unchanged pure functions with these shardings and XLA's SPMD partitioner
(GSPMD) splits the work, inserting the all-reduce of the gradients (a mean over the global minibatch) and the
gathers a global shuffle needs. Random draws are made over global shapes and keyed by global index (JAX's
partitionable threefry), so 1 and N devices compute the same global batch; only the order of float sums differs.

Several hosts: one process per host, `initialize(Distributed(coordinator, num_processes, process_id))` first
(`jax.distributed.initialize`), then the same code: the mesh spans every process's devices, `host()` gathers what
a checkpoint or a log line needs and only process 0 writes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from common.errors import ConfigError

AXIS = "envs"  # the mesh axis the env batch is split along


@dataclass(frozen=True)
class Distributed:
    """A run over several hosts: start one process per host with the same flags but its own process_id."""

    coordinator: str = ""
    """host:port of process 0, which every process connects to ('': one host, nothing to join)."""
    num_processes: int = 1
    """Processes (hosts) in the run."""
    process_id: int = 0
    """This process's index, 0..num_processes - 1 (process 0 writes checkpoints and logs)."""


def initialize(cfg: Distributed) -> None:
    """Join a multi-host run through `jax.distributed.initialize` (no coordinator: nothing to do)."""
    if not cfg.coordinator:
        return
    if not 0 <= cfg.process_id < cfg.num_processes:
        raise ConfigError(f"distributed.process_id: must be in 0..{cfg.num_processes - 1}, got {cfg.process_id}")
    jax.distributed.initialize(cfg.coordinator, num_processes=cfg.num_processes, process_id=cfg.process_id)


def device_count(devices: int, num_envs: int) -> int:
    """The number of devices `--devices` asks for (0: all of them), checked against what exists and the env count."""
    available = jax.device_count()
    n = available if devices == 0 else devices
    if devices < 0 or n > available:
        kind = jax.devices()[0].platform.upper()
        raise ConfigError(
            f"devices: {devices} asked for, {available} {kind} device(s) here; use 1..{available} or 0 (all)"
        )
    if num_envs % n:
        raise ConfigError(f"devices: {n} devices do not divide num_envs {num_envs}; use a multiple of {n} envs")
    return n


def make_mesh(n: int) -> Mesh:
    """A mesh over the first n devices (of every process), one axis: AXIS."""
    if not jax.config.jax_threefry_partitionable:  # JAX's default; without it a draw depends on the layout
        raise ConfigError("devices: needs jax_threefry_partitionable (JAX's default); unset JAX_THREEFRY_PARTITIONABLE")
    return Mesh(np.asarray(jax.devices()[:n]), (AXIS,))


def replicated(mesh: Mesh, tree: Any) -> Any:
    """A replicated sharding for every leaf of `tree` (arrays or shapes)."""
    return jax.tree.map(lambda _: NamedSharding(mesh, PartitionSpec()), tree)


def by_env(mesh: Mesh, tree: Any, num_envs: int | None) -> Any:
    """Shardings for `tree`: leaves whose leading axis is `num_envs` (None: any length, as a frame buffer's
    capacity; 0: none, everything replicated) and a multiple of the device count split along AXIS; the rest
    (scalars, shared tables) replicated."""

    def spec(x: Any) -> NamedSharding:
        shape = getattr(x, "shape", ())
        split = len(shape) > 0 and shape[0] % mesh.size == 0 and num_envs in (None, shape[0])
        return NamedSharding(mesh, PartitionSpec(AXIS) if split else PartitionSpec())

    return jax.tree.map(spec, tree)


def constrain(mesh: Mesh | None, tree: Any, num_envs: int | None) -> Any:
    """Inside a jitted function: `tree` laid out as `by_env` says (mesh None: unchanged). Its shapes are known at
    trace time, so one rule serves buffers of any capacity."""
    return tree if mesh is None else jax.lax.with_sharding_constraint(tree, by_env(mesh, tree, num_envs))


def place(mesh: Mesh | None, tree: Any, num_envs: int | None) -> Any:
    """`tree` put on the mesh's devices as `by_env` says (mesh None: unchanged)."""
    return tree if mesh is None else jax.device_put(tree, by_env(mesh, tree, num_envs))


def host(tree: Any) -> Any:
    """Every leaf as a NumPy array holding its whole global value, on every process (a leaf split over other
    hosts' devices is gathered; all processes must call this together)."""

    def get(x: Any) -> Any:
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return np.asarray(jax.device_get(x))
        if x.sharding.is_fully_replicated:
            return np.asarray(x.addressable_data(0))
        return np.asarray(multihost_utils.process_allgather(x, tiled=True))

    return jax.tree.map(get, tree)


def is_writer() -> bool:
    """Whether this process writes checkpoints and logs (process 0)."""
    return jax.process_index() == 0
