"""The privileged teacher: PPO on obs["privileged"] in vectorised MJX envs, shipped as a checkpoint.

Imports envs only (envs <- teacher <- student <- train.py).
"""

from teacher.checkpoint import CheckpointError, Teacher, load_teacher
from teacher.config import NetworkConfig, PPOConfig, TeacherRun

__all__ = ["CheckpointError", "NetworkConfig", "PPOConfig", "Teacher", "TeacherRun", "load_teacher"]
