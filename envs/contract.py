"""The deploy contract of a policy trained in this env: what a robot loop (or another framework) must do to run
it, as one JSON-ready dict. Written beside every export; the evaluation of an exported policy reads it back.

Joint order and default pose, PD gains and torque limits, how an action becomes a joint target, the control and
physics rates, the observation layout with units (raw values: the exported model normalizes inside), and for a
student the history it reads.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from common import configio
from envs import observations, robot
from envs.config import EnvConfig

VERSION = 1

UNITS = {
    "gravity": "unit vector, base frame",
    "gyro": "rad/s, base frame",
    "joint_pos": "rad, measured angle - default pose (joint order)",
    "joint_vel": "rad/s (joint order)",
    "last_action": "previous action, clipped, unscaled",
    "command": "vx m/s, vy m/s, yaw rate rad/s (base frame)",
    "base_lin_vel": "m/s, base frame",
    "height_scan": "m, base height above terrain - nominal height, clipped to +-1, x-major grid in the yaw frame",
    "foot_contact": "1 if the foot normal force > 1 N (FR, FL, RR, RL)",
    "foot_force": "N (FR, FL, RR, RL)",
    "friction": "foot-terrain friction coefficient",
    "push_force": "N, base frame",
    "added_mass": "kg",
    "com_offset": "m",
    "motor_strength": "scale",
    "kp_scale": "scale",
    "kd_scale": "scale",
    "joint_offset": "rad",
    "latency": "s, the episode's action and observation delay (with randomization.observe_latency)",
}


def beside(path: str | pathlib.Path) -> pathlib.Path:
    """Where the contract of an exported file lies beside it: `<file>.contract.json` (written by every export,
    read when the file itself carries none, e.g. an ONNX file another framework exported)."""
    path = pathlib.Path(path)
    return path.with_name(path.name + ".contract.json")


def contract(cfg: EnvConfig, inputs: str, history_len: int = 0) -> dict[str, Any]:
    """The contract of a policy reading `inputs` ("privileged": one privileged observation per step, the teacher;
    "proprio_history": the last `history_len` proprio frames, a student) in env `cfg`."""
    model = robot.build_model(cfg.physics, cfg.terrain.cells, cfg.terrain.half_extent, cfg.terrain.max_height)
    layout = observations.layout(cfg)
    out: dict[str, Any] = {
        "contract_version": VERSION,
        "joints": list(robot.JOINTS),
        "default_pose_rad": [float(x) for x in robot.default_pose(model)],
        "kp_nm_per_rad": cfg.physics.kp,
        "kd_nms_per_rad": cfg.physics.kd,
        "torque_limit_nm": [float(x) for x in np.abs(model.actuator_forcerange[:, 1])],
        "action": {
            "joint_target_rad": "default_pose_rad + scale * clip(action, -clip, clip)",
            "scale": cfg.action_scale,
            "clip": cfg.action_clip,
        },
        "control_dt_s": cfg.ctrl_dt,
        "physics_dt_s": cfg.physics.timestep,
        "observation": {
            key: [{"name": n, "size": s, "unit": UNITS[n]} for n, s in slices] for key, slices in layout.items()
        },
        "normalization": "none needed: the model takes raw observations and normalizes them itself",
        "inputs": inputs,
        "env_config": configio.to_dict(cfg),
    }
    if inputs == "proprio_history":
        out["history"] = {
            "frames": history_len,
            "frame": "observation.proprio",
            "order": "oldest first, the current frame last",
            "reset": "at an episode's first step every frame is that step's observation",
        }
    return out
