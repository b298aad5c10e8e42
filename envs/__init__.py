"""Environments: a Go1-class quadruped on graded procedural terrain, in MJX (training) and C MuJoCo (evaluation).

Nothing here imports the teacher or student packages (envs <- teacher <- student <- train.py).
"""

from envs.config import ConfigError, EnvConfig, flat, rough, smoke, validate
from envs.go1_env import Go1Env, State
from envs.terrain import TERRAIN_NAMES, TerrainConfig, TerrainType

__all__ = [
    "TERRAIN_NAMES",
    "ConfigError",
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
