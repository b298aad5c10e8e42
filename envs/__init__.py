"""The simulated task: a Go1-class quadruped on graded procedural terrain, in MJX (training) and C MuJoCo (the
twin the evaluation suite runs).

Imports the shared layer (common) only; nothing here imports evaluation, teacher or student.
"""

import contextlib as _contextlib
import io as _io

# Without the warp-lang wheel (not a dependency: this project runs MJX's JAX implementation) `mujoco.mjx`, and brax,
# which imports it, print "Failed to import warp" / "mujoco_warp" on stdout at their first import. Every module of
# the project that reaches MuJoCo imports this package first, so the first import happens here, silenced.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

from envs.config import EnvConfig, flat, rough, smoke, validate  # noqa: E402
from envs.go1_env import Go1Env, State  # noqa: E402
from envs.terrain import TERRAIN_NAMES, TerrainConfig, TerrainType  # noqa: E402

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
