"""The privileged teacher: PPO on obs["privileged"] in vectorised MJX envs, shipped as a checkpoint.

    config      TeacherRun, PPOConfig, NetworkConfig (frozen dataclasses, presets, validation)
    networks    privileged encoder -> latent z -> policy; critic; observation normalizer
    losses      GAE and the clipped PPO loss
    ppo         make_train(env, run): the pure, jittable init and update
    train       run(cfg): the impure loop (logging, checkpoints, resume)
    checkpoint  save / load_teacher: a directory that rebuilds the policy from its path alone

Imports common and envs only.
"""

from common.errors import CheckpointError
from teacher.checkpoint import Teacher, load_teacher
from teacher.config import NetworkConfig, PPOConfig, TeacherRun

__all__ = ["CheckpointError", "NetworkConfig", "PPOConfig", "Teacher", "TeacherRun", "load_teacher"]
