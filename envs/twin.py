"""The CPU twin: the same robot, terrain arrays, PD/decimation and observation code, in plain C MuJoCo.

Policies are trained in MJX (float32, few solver iterations); evaluating them here (float64, MuJoCo's own
collision pipeline) is the stricter test. What is shared, not re-implemented: the compiled model
(`robot.build_model`), the randomized model fields (`randomize.ModelFields`), the observation function and
the fall/collision geometry (written once for numpy and jax.numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from envs import geometry, observations, randomize, robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig, validate


@dataclass
class TwinStep:
    """What one control step of the twin reports besides the observation."""

    fell: bool
    edge: bool
    foot_force: np.ndarray  # [4] [N]
    torques: np.ndarray  # [12] [N*m]
    shank_collisions: int


class MujocoTwin:
    """One env in C MuJoCo. `reset` takes the episode's terrain, randomization and command explicitly."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = validate(cfg)
        t = cfg.terrain
        self.model = robot.build_model(cfg.physics, t.cells, t.half_extent, t.max_height)
        self.data = mujoco.MjData(self.model)
        self.fields = randomize.ModelFields(self.model)
        self.default_pose = robot.default_pose(self.model)
        self.foot_geoms = robot.ids(self.model, mujoco.mjtObj.mjOBJ_GEOM, robot.FEET)
        self.calf_bodies = robot.ids(self.model, mujoco.mjtObj.mjOBJ_BODY, robot.CALVES)
        self.trunk_body = self.model.body(robot.TRUNK).id
        self.obs_size = observations.sizes(cfg)["proprio"]
        self._force6 = np.zeros(6)
        self.heights = np.zeros((t.cells, t.cells), np.float32)
        self.dr = randomize.to_numpy(randomize.nominal())
        self.command = np.zeros(3, np.float32)
        self.last_action = np.zeros(robot.NUM_JOINTS, np.float32)
        self.push_world = np.zeros(3)
        self.rng = np.random.default_rng(0)

    def reset(
        self,
        heights: np.ndarray,
        dr: randomize.DRParams,
        qpos: np.ndarray,
        command: np.ndarray,
        seed: int = 0,
    ) -> dict[str, np.ndarray]:
        """Start an episode at `qpos` on `heights` [cells, cells] [m] with parameters `dr` (numpy leaves).

        `seed` drives the observation noise. Returns the first observation.
        """
        t = self.cfg.terrain
        if heights.shape != (t.cells, t.cells):
            raise ValueError(f"height map must be {t.cells} x {t.cells} for this config, got {heights.shape}")
        self.heights = np.asarray(heights, np.float32)
        self.model.hfield_data[:] = terrain_lib.to_elevation(self.heights, t.max_height).ravel()
        self.dr = randomize.to_numpy(dr)
        for name, value in self.fields.randomized(np, self.dr).items():
            getattr(self.model, name)[:] = value
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.ctrl[:] = self.default_pose
        self.command = np.asarray(command, np.float32)
        self.last_action = np.zeros(robot.NUM_JOINTS, np.float32)
        self.push_world = np.zeros(3)
        self.rng = np.random.default_rng(seed)
        return self._observe(np.zeros(4))

    def set_push(self, force_world: np.ndarray) -> None:
        """External force on the trunk [N] (world frame) applied from the next step on."""
        self.push_world = np.asarray(force_world, np.float64)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], TwinStep]:
        """One control step: PD targets from `action`, `substeps` physics steps, then observe."""
        cfg, m, d = self.cfg, self.model, self.data
        action = np.clip(np.asarray(action, np.float32), -cfg.action_clip, cfg.action_clip)
        d.ctrl[:] = self.default_pose + cfg.action_scale * action - self.dr.joint_offset
        d.xfrc_applied[self.trunk_body, :3] = self.push_world
        mujoco.mj_step(m, d, nstep=cfg.substeps)
        self.last_action = action
        foot_force = self.foot_forces()
        shank = geometry.shank_depth(
            np, cfg, self.heights, d.xpos[self.calf_bodies], d.xmat[self.calf_bodies].reshape(-1, 3, 3)
        )
        body = geometry.body_depth(np, cfg, self.heights, d.qpos)
        q = d.qpos
        up_z = 1.0 - 2.0 * (q[4] ** 2 + q[5] ** 2)
        finite = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
        fell = bool(up_z < cfg.fall_tilt_cos or np.any(body > 0) or np.any(shank > cfg.shank_fall_depth)) or not finite
        edge = bool(np.max(np.abs(q[0:2])) > cfg.terrain.half_extent - cfg.edge_margin)
        info = TwinStep(
            fell=fell,
            edge=edge,
            foot_force=foot_force,
            torques=np.array(d.actuator_force),
            shank_collisions=int(np.sum(shank > 0)),
        )
        return self._observe(foot_force), info

    def steer_heading(self, heading: float) -> None:
        """Set the yaw-rate command from a heading target, as the MJX env's heading mode does."""
        yaw = float(observations.yaw_of(np, self.data.qpos[3:7]))
        err = math.atan2(math.sin(heading - yaw), math.cos(heading - yaw))
        lo, hi = self.cfg.commands.yaw_rate
        self.command[2] = np.clip(0.5 * err, lo, hi)

    def foot_forces(self) -> np.ndarray:
        """Normal contact force per foot [4] [N] (FR, FL, RR, RL)."""
        m, d = self.model, self.data
        out = np.zeros(4)
        for i in range(d.ncon):
            c = d.contact[i]
            for f, g in enumerate(self.foot_geoms):
                if g in (c.geom1, c.geom2):
                    mujoco.mj_contactForce(m, d, i, self._force6)
                    out[f] += self._force6[0]
        return out

    def _observe(self, foot_force: np.ndarray) -> dict[str, np.ndarray]:
        return observations.observe(
            np,
            self.cfg,
            qpos=self.data.qpos.astype(np.float32),
            qvel=self.data.qvel.astype(np.float32),
            heights=self.heights,
            default_pose=self.default_pose,
            dr_parts=randomize.privileged_parts(self.dr),
            last_action=self.last_action,
            command=self.command,
            foot_force=foot_force.astype(np.float32),
            push_world=self.push_world.astype(np.float32),
            noise=self.rng.uniform(-1.0, 1.0, self.obs_size).astype(np.float32),
        )
