"""The simulated task: a Go1-class quadruped on graded procedural terrain, in MJX (training) and C MuJoCo (the
twin the evaluation suite runs).

Imports the shared layer (common) only; nothing here imports evaluation, teacher or student.

The MJX env (`Go1Env`, `State`) is imported on first use, not with the package: `mujoco.mjx` takes most of a
second to import, and the CPU evaluation suite, which imports this package in its main process and in every
worker, runs C MuJoCo and never needs it.
"""

from typing import TYPE_CHECKING

from envs import _quiet_mjx  # noqa: F401  (installs the silencer before anything can import mujoco.mjx)
from envs.config import EnvConfig, flat, rough, smoke, validate
from envs.terrain import TERRAIN_NAMES, TerrainConfig, TerrainType

if TYPE_CHECKING:
    from envs.go1_env import Go1Env, State

_LAZY = {"Go1Env": "envs.go1_env", "State": "envs.go1_env"}  # name -> the module that defines it


def __getattr__(name: str) -> object:
    """`envs.Go1Env` and `from envs import Go1Env` import envs.go1_env (and mujoco.mjx) at that point (PEP 562)."""
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "TERRAIN_NAMES",
    "EnvConfig",
    "Go1Env",
    "State",
    "TerrainConfig",
    "TerrainType",
    "flat",
    "rough",
    "smoke",
    "validate",
]
