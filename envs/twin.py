"""The CPU twin: the same robot, terrain arrays, PD/decimation and observation code, in plain C MuJoCo.

Policies are trained in MJX (float32, few solver iterations); evaluating them here (float64, MuJoCo's own
collision pipeline) is the stricter test. What is shared, not re-implemented: the compiled model
(`robot.build_model`), the randomized model fields (`randomize.ModelFields`), the observation function and
the fall/collision geometry (written once for numpy and jax.numpy, batch-capable).

One `MujocoTwin` holds a batch of envs, each with its own MjModel copy (its own height field and physical
parameters) and MjData; physics steps env by env, observations are computed for the whole batch at once so
their numpy overhead is paid once per control step, not once per env.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from envs import commands, geometry, observations, randomize, robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig, validate


@dataclass
class TwinStep:
    """What one control step reports besides the observation, per env [E, ...]."""

    qpos: np.ndarray  # [E, nq] the state after the step (not the observed one, which latency may delay)
    qvel: np.ndarray  # [E, nv]
    fell: np.ndarray  # bool
    edge: np.ndarray  # bool
    foot_force: np.ndarray  # [E, 4] [N]
    torques: np.ndarray  # [E, 12] [N*m]
    shank_collisions: np.ndarray  # int


def latency_steps(cfg: EnvConfig, latency_s: float) -> int:
    """A latency [s] in physics steps; ValueError unless it is a whole number of them, at most one control step."""
    delay = latency_s / cfg.physics.timestep
    if latency_s < 0 or abs(delay - round(delay)) > 1e-6 or round(delay) > cfg.substeps:
        raise ValueError(
            f"latency {latency_s * 1e3:g} ms must be a whole number of {cfg.physics.timestep * 1e3:g} ms physics "
            f"steps from 0 to the control step's {cfg.ctrl_dt * 1e3:g} ms"
        )
    return int(round(delay))


class MujocoTwin:
    """`num_envs` envs in C MuJoCo. `reset` takes each episode's terrain, randomization and command explicitly.

    `latency_s` (a whole number of physics steps, at most one control step) delays what the robot does and what
    it reports, as a real robot's computer and bus do: an action reaches the servos `latency_s` after the control
    step starts (the previous targets hold until then), and the observation a step returns is the state
    `latency_s` before its end. 0 is MJX's timing."""

    def __init__(self, cfg: EnvConfig, num_envs: int = 1, latency_s: float = 0.0) -> None:
        self.cfg = validate(cfg)
        self.delay = latency_steps(cfg, latency_s)  # physics steps
        self.latency_obs = np.float32(self.delay) * np.float32(cfg.physics.timestep)  # [s] as MJX computes it
        t = cfg.terrain
        base = robot.build_model(cfg.physics, t.cells, t.half_extent, t.max_height)
        # Sensors off, as in MJX (robot.to_mjx): nothing here reads sensordata, and they are outputs only (the
        # trajectory is bit-identical), but the accelerometer costs an extra RNE pass every physics step.
        base.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        self.models = [copy.deepcopy(base) for _ in range(num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.fields = randomize.ModelFields(base)
        self.default_pose = robot.default_pose(base)
        self.home_qpos = np.array(base.key("home").qpos, np.float64)
        self.foot_geoms = robot.ids(base, mujoco.mjtObj.mjOBJ_GEOM, robot.FEET)
        self.foot_of_geom = np.full(base.ngeom, -1)  # geom id -> foot index 0..3 (FR, FL, RR, RL), else -1
        self.foot_of_geom[self.foot_geoms] = np.arange(len(self.foot_geoms))
        self.foot_of_geom_list = self.foot_of_geom.tolist()  # (read per contact: a list is faster to index)
        self.calf_bodies = robot.ids(base, mujoco.mjtObj.mjOBJ_BODY, robot.CALVES)
        self.trunk_body = base.body(robot.TRUNK).id
        self.mass = float(base.body_subtreemass[1])
        self.num_envs = num_envs
        self.obs_size = observations.sizes(cfg)["proprio"]
        self.heights = np.zeros((num_envs, t.cells, t.cells), np.float32)
        nominal = randomize.to_numpy(randomize.nominal())
        self.dr = [nominal] * num_envs
        # the privileged observation's parameter slices (the delay's among them), fixed per episode
        self.dr_parts = _stacked_parts(self.dr, self.latency_obs)
        self.joint_offset = np.stack([p.joint_offset for p in self.dr])  # [E, 12] the encoders' offsets [rad]
        self.command = np.zeros((num_envs, 3), np.float32)
        self.heading = np.full(num_envs, np.nan)  # held yaw per env [rad], NaN: none (see reset)
        self.last_action = np.zeros((num_envs, robot.NUM_JOINTS), np.float32)
        self.push_world = np.zeros((num_envs, 3))
        self.foot_force = np.zeros((num_envs, 4))
        self.rngs = [np.random.default_rng(i) for i in range(num_envs)]
        self.targets = np.zeros((num_envs, robot.NUM_JOINTS))  # the servos' current targets [rad]
        self.seen = {"qpos": self.qpos, "qvel": self.qvel, "foot_force": self.foot_force.copy()}  # what is observed

    # --------------------------------------------------------------------------------------------

    @property
    def qpos(self) -> np.ndarray:
        """[E, nq]"""
        return np.stack([d.qpos for d in self.datas])

    @property
    def qvel(self) -> np.ndarray:
        """[E, nv]"""
        return np.stack([d.qvel for d in self.datas])

    def reset(
        self,
        heights: np.ndarray,
        dr: list[randomize.DRParams],
        qpos: np.ndarray,
        command: np.ndarray,
        seeds: list[int] | None = None,
        heading: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """Start every env's episode: maps [E, cells, cells] [m], parameters (numpy leaves), qpos [E, nq],
        commands [E, 3]; `seeds` drive each env's observation noise; `heading` [E] holds env i's yaw at
        heading[i] [rad] (NaN: the command's own yaw rate), as the MJX env's heading mode does. Returns the first
        observations."""
        t = self.cfg.terrain
        heights = np.asarray(heights, np.float32).reshape(self.num_envs, *np.shape(heights)[-2:])
        if heights.shape[1:] != (t.cells, t.cells):
            raise ValueError(f"height maps must be {t.cells} x {t.cells} for this config, got {heights.shape[1:]}")
        self.heights = heights
        self.dr = [randomize.to_numpy(p) for p in dr]
        self.dr_parts = _stacked_parts(self.dr, self.latency_obs)
        self.joint_offset = np.stack([p.joint_offset for p in self.dr])
        for m, d, h, p, q in zip(self.models, self.datas, heights, self.dr, np.reshape(qpos, (self.num_envs, -1))):
            m.hfield_data[:] = terrain_lib.to_elevation(h, t.max_height).ravel()
            for name, value in self.fields.randomized(np, p).items():
                getattr(m, name)[:] = value
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            d.ctrl[:] = self.default_pose
        self.targets[:] = self.default_pose
        self.command = np.array(command, np.float32).reshape(self.num_envs, 3)
        self.heading = np.full(self.num_envs, np.nan) if heading is None else np.asarray(heading, float)
        self._steer(self.qpos)
        self.last_action[:] = 0.0
        self.push_world[:] = 0.0
        self.foot_force[:] = 0.0
        self.rngs = [np.random.default_rng(s) for s in (seeds if seeds is not None else range(self.num_envs))]
        self.seen = {"qpos": self.qpos, "qvel": self.qvel, "foot_force": self.foot_force.copy()}
        return self.observe()

    def set_command(self, i: int, command: np.ndarray, heading: float) -> None:
        """Give env i a new command [3], in the observation the next `step` returns (the physics never reads
        it); `heading` [rad] is held as at reset (NaN: none)."""
        self.command[i] = command
        self.heading[i] = heading
        if np.isfinite(heading):
            yaw = observations.yaw_of(np, self.datas[i].qpos[None, 3:7])
            self.command[i, 2] = commands.yaw_rate_to_heading(np, self.cfg.commands, heading, yaw)[0]

    def set_push(self, i: int, force_world: np.ndarray) -> None:
        """External force on env i's trunk [N] (world frame), applied from the next step on."""
        self.push_world[i] = force_world

    def _steer(self, qpos: np.ndarray) -> None:
        """Yaw-rate commands of the heading-holding envs from their yaw now (qpos [E, nq]; as `commands.steer`).
        Called where the MJX env calls it, at reset and after the physics of a step, before observing, so a
        policy sees the command computed from the pose it observes."""
        hold = np.isfinite(self.heading)
        if hold.any():
            yaw = observations.yaw_of(np, qpos[:, 3:7])
            wz = commands.yaw_rate_to_heading(np, self.cfg.commands, self.heading, yaw)
            self.command[hold, 2] = wz[hold]

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], TwinStep]:
        """One control step of the `active` envs (default all): PD targets from actions [E, 12], substeps, observe."""
        cfg = self.cfg
        active = np.ones(self.num_envs, bool) if active is None else active
        actions = np.clip(np.asarray(actions, np.float32), -cfg.action_clip, cfg.action_clip)
        seen_qpos, seen_qvel, seen_force = self.seen["qpos"].copy(), self.seen["qvel"].copy(), self.seen["foot_force"]
        seen_force = seen_force.copy()
        targets = self.default_pose + cfg.action_scale * actions - self.joint_offset  # [E, 12]
        active_envs = np.flatnonzero(active)
        substeps = cfg.substeps
        for i in active_envs:
            m, d = self.models[i], self.datas[i]
            d.xfrc_applied[self.trunk_body, :3] = self.push_world[i]
            if self.delay == 0:
                d.ctrl[:] = targets[i]
                mujoco.mj_step(m, d, nstep=substeps)
                self.foot_force[i] = self._foot_forces(d)
                seen_qpos[i], seen_qvel[i], seen_force[i] = d.qpos, d.qvel, self.foot_force[i]
            else:
                self._delayed_step(i, targets[i], seen_qpos, seen_qvel, seen_force)
        self.targets[active_envs] = targets[active_envs]
        self.last_action[active_envs] = actions[active_envs]
        self.seen = {"qpos": seen_qpos, "qvel": seen_qvel, "foot_force": seen_force}
        qpos, qvel = self.qpos, self.qvel
        calf_pos = np.stack([d.xpos for d in self.datas])[:, self.calf_bodies]
        calf_mat = np.stack([d.xmat for d in self.datas])[:, self.calf_bodies].reshape(self.num_envs, 4, 3, 3)
        shank = geometry.shank_depth(np, cfg, self.heights, calf_pos, calf_mat)
        body = geometry.body_depth(np, cfg, self.heights, qpos)
        up_z = 1.0 - 2.0 * (qpos[:, 4] ** 2 + qpos[:, 5] ** 2)
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        fell = (
            (up_z < cfg.fall_tilt_cos) | (body > 0).any(axis=1) | (shank > cfg.shank_fall_depth).any(axis=1) | ~finite
        )
        edge = np.abs(qpos[:, 0:2]).max(axis=1) > cfg.terrain.half_extent - cfg.edge_margin
        info = TwinStep(
            qpos=qpos,
            qvel=qvel,
            fell=fell,
            edge=edge,
            foot_force=self.foot_force.copy(),
            torques=np.stack([d.actuator_force for d in self.datas]),
            shank_collisions=(shank > 0).sum(axis=1),
        )
        self._steer(qpos)
        return self.observe(), info

    def _delayed_step(
        self, i: int, target: np.ndarray, seen_qpos: np.ndarray, seen_qvel: np.ndarray, seen_force: np.ndarray
    ) -> None:
        """Env i's substeps with the latency: the previous targets for the first `delay` substeps (at a whole
        control step of latency, all of them: the new ones act from the next step on), and its observed state
        taken `delay` substeps before the end."""
        m, d, n = self.models[i], self.datas[i], self.cfg.substeps
        for s in range(n):
            if s == n - self.delay:  # the state the robot reports, `delay` substeps before the step ends
                seen_qpos[i], seen_qvel[i], seen_force[i] = d.qpos, d.qvel, self.foot_force[i]
            d.ctrl[:] = target if s >= self.delay else self.targets[i]
            mujoco.mj_step(m, d)
            self.foot_force[i] = self._foot_forces(d)

    def _foot_forces(self, d: mujoco.MjData) -> list[float]:
        """Normal contact force per foot [4] [N]: pyramidal condim-3 contacts own 4 constraint rows whose
        forces sum to the normal force (what mj_contactForce decodes). A loop over Python floats: a step has a
        handful of contacts, for which numpy's per-call overhead costs several times the arithmetic (the rows
        are summed in order, as numpy sums them)."""
        force = [0.0, 0.0, 0.0, 0.0]
        n = d.ncon
        if n == 0:
            return force
        contact, efc, foot_of = d.contact, d.efc_force, self.foot_of_geom_list
        for (g1, g2), a in zip(contact.geom[:n].tolist(), contact.efc_address[:n].tolist()):
            foot = max(foot_of[g1], foot_of[g2])  # -1: no foot in the pair
            if foot >= 0 and a >= 0:  # knee contacts may have condim 1 (one row): leave them out
                rows = efc[a : a + 4].tolist()
                force[foot] += ((rows[0] + rows[1]) + rows[2]) + rows[3]
        return force

    def observe(self) -> dict[str, np.ndarray]:
        """Observations of every env [E, ...]."""
        noise = np.stack([r.uniform(-1.0, 1.0, self.obs_size) for r in self.rngs]).astype(np.float32)
        return observations.observe(
            np,
            self.cfg,
            qpos=self.seen["qpos"].astype(np.float32),
            qvel=self.seen["qvel"].astype(np.float32),
            heights=self.heights,
            default_pose=self.default_pose,
            dr_parts=self.dr_parts,
            last_action=self.last_action,
            command=self.command,
            foot_force=self.seen["foot_force"].astype(np.float32),
            push_world=self.push_world.astype(np.float32),
            noise=noise,
        )


def _stacked_parts(params: list[randomize.DRParams], latency_s: np.float32) -> dict[str, np.ndarray]:
    """[DRParams] and the twin's delay [s] -> {slice name: [E, ...] float32}: each env's parameters as the
    privileged observation holds them."""
    parts = [randomize.privileged_parts(p) for p in params]
    stacked = {k: np.stack([np.asarray(p[k], np.float32) for p in parts]) for k in parts[0]}
    return {**stacked, "latency": np.full(len(params), latency_s, np.float32)}
