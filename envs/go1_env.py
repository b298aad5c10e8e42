"""The MJX environment: a Go1-class robot on its own procedural terrain map, one pure function per env.

`Go1Env.reset(key)` and `Go1Env.step(state, action)` act on one env and are meant to be `jax.vmap`-ed (and
jitted) by the caller, as brax's `Env` interface expects. `step` auto-resets: when an episode ends, the returned
state already holds the next episode (new terrain map at the curriculum's new level, new randomization, new
command), while `info["terminal_obs"]` keeps the last observation of the old one and `info["truncation"]`
says whether it ended by a time/edge limit (bootstrap) rather than a fall.

A reset needs no forward pass: observations are functions of qpos/qvel (envs/observations.py), and the next
`mjx.step` recomputes every derived quantity, so a reset only writes the generalized state.
"""

from __future__ import annotations

import math
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx  # (its notice silenced: envs/_quiet_mjx.py)

from envs import commands as commands_lib
from envs import curriculum, geometry, observations, randomize, rewards, robot
from envs import terrain as terrain_lib
from envs.config import EnvConfig, validate


@flax.struct.dataclass
class State:
    """brax-compatible env state (brax calls `data` `pipeline_state`; Playground calls it `data`)."""

    data: mjx.Data
    obs: dict[str, jax.Array]
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array]
    info: dict[str, Any]


# What the `command` curriculum rule judges an episode by, summed over it (envs/commands.py step_sums' keys)
COMMAND_SUMS = ("progress", "yaw_turned", "yaw_commanded")
EPISODE_METRICS = ("episode/return", "episode/length_s", "episode/distance", "episode/fell", "episode/level")


class Go1Env:
    """Go1 joystick locomotion over graded terrain, with privileged observations for a teacher."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = validate(cfg)
        t = cfg.terrain
        self.mj_model = robot.build_model(cfg.physics, t.cells, t.half_extent, t.max_height)
        self.mjx_model = robot.to_mjx(self.mj_model)  # (sensors off: no observation reads them)
        if self.mj_model.opt.cone != mujoco.mjtCone.mjCONE_PYRAMIDAL:
            raise ValueError("foot forces are decoded for pyramidal friction cones; set cone='pyramidal'")
        self.fields = randomize.ModelFields(self.mj_model)
        self.default_pose = robot.default_pose(self.mj_model)
        self.home_qpos = np.array(self.mj_model.key("home").qpos, np.float32)
        self.foot_geoms = robot.ids(self.mj_model, mujoco.mjtObj.mjOBJ_GEOM, robot.FEET)
        self.foot_radius = self.mj_model.geom_size[self.foot_geoms, 0].astype(np.float32)
        self.calf_bodies = robot.ids(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, robot.CALVES)
        self.trunk_body = self.mj_model.body(robot.TRUNK).id
        lo, hi = self.mj_model.jnt_range[1:, 0], self.mj_model.jnt_range[1:, 1]
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * cfg.rewards.soft_joint_limit
        self.soft_limits = np.stack([mid - half, mid + half]).astype(np.float32)  # [2, 12]
        self.rewards = rewards.active_terms(cfg.rewards)
        self.obs_sizes = observations.sizes(cfg)
        lat = cfg.randomization.latency_s
        # Delay range in physics steps, or None: without latency the step keeps its plain substep loop.
        self._delays = tuple(int(round(x / cfg.physics.timestep)) for x in lat) if lat[1] > 0 else None
        data0 = mjx.make_data(self.mjx_model, impl="jax")
        ground = self.mj_model.geom(robot.TERRAIN)
        if ground.condim[0] != 3 or np.any(self.mj_model.geom_priority[self.foot_geoms] >= ground.priority[0]):
            raise ValueError("foot contacts must take the terrain's condim 3 (terrain priority above the feet's)")
        # A pyramidal condim-3 contact owns 4 consecutive constraint rows whose forces sum to its normal force.
        # Knee contacts may own 1 row (physics.knee_condim = 1): their 4 rows overlap the next contact's, but
        # foot_forces keeps only foot contacts. (A slot's rows are static; which geoms fill it is known only at
        # run time, after the first collision pass and, with physics.max_contact_points, anew every step, as the
        # deepest contacts win the slots: so foot_forces reads it from the data.)
        rows = np.asarray(data0._impl.contact.efc_address)[:, None] + np.arange(4)[None]
        self._contact_rows = np.minimum(rows, data0._impl.efc_J.shape[0] - 1)
        self._data0 = data0
        p = np.asarray(t.proportions, np.float64)
        self._type_probs = p / p.sum()
        # With a bank an env's state names its map by a row of this table (info["map_row"]) instead of carrying
        # the map itself (info["hfield"], 100 KB per env at the default 161 x 161): the auto-reset's select then
        # moves an int, not every env's whole map, every step.
        self._bank = terrain_lib.bank(t).reshape(-1, t.cells**2) if t.bank_size > 0 else None

    # ------------------------------------------------------------------------------------------------
    # brax Env interface

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        """Shape of each observation key."""
        return {k: (n,) for k, n in self.obs_sizes.items()}

    @property
    def action_size(self) -> int:
        """Number of joint targets."""
        return robot.NUM_JOINTS

    @property
    def backend(self) -> str:
        """Physics backend name."""
        return "mjx"

    @property
    def unwrapped(self) -> Go1Env:
        """This env (there are no wrappers)."""
        return self

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.cfg.ctrl_dt

    # ------------------------------------------------------------------------------------------------
    # Reset

    def reset(self, key: jax.Array) -> State:
        """A fresh env: terrain type drawn by the configured proportions, level in 0..max_init_level."""
        k_type, k_level, k_ep = jax.random.split(key, 3)
        ttype = jax.random.choice(k_type, len(self._type_probs), p=jnp.asarray(self._type_probs))
        level = jax.random.randint(k_level, (), 0, self.cfg.terrain.max_init_level + 1)
        return self.reset_to(k_ep, ttype.astype(jnp.int32), level.astype(jnp.int32))

    def reset_to(self, key: jax.Array, terrain_type: jax.Array, level: jax.Array) -> State:
        """A fresh env on a given terrain type and level (for evaluation suites)."""
        k_ep, k_next = jax.random.split(key)
        return self._first_state(k_next, *self._new_episode(k_ep, terrain_type, level))

    def reset_explicit(
        self,
        key: jax.Array,
        heights: jax.Array,
        dr: randomize.DRParams,
        command: commands_lib.Command,
        qpos: jax.Array,
        terrain_type: jax.Array,
        level: jax.Array,
    ) -> State:
        """An episode given in full instead of sampled (the CPU evaluation's episodes, rolled out in MJX): its
        height map [cells, cells] [m], parameters, command and initial qpos. `key` drives noise and pushes;
        `terrain_type`/`level` only shape the episode that auto-reset starts after this one ends. Needs an env
        that carries its maps (terrain.bank_size = 0): a bank env's state can only name a bank map."""
        if self._bank is not None:
            raise ValueError(
                "reset_explicit needs an env built with terrain.bank_size = 0 (a bank env's state names a map of "
                "its bank; it cannot hold a given one)"
            )
        k_ep, k_next = jax.random.split(key)
        k_map, _, _, _, k_push, k_noise = jax.random.split(k_ep, 6)
        terrain = {"hfield": terrain_lib.to_elevation(heights, self.cfg.terrain.max_height).reshape(-1)}
        episode = self._episode(heights, terrain, dr, command, qpos, terrain_type, level, k_map, k_push, k_noise)
        return self._first_state(k_next, *episode)

    def _first_state(
        self, key: jax.Array, qpos: jax.Array, qvel: jax.Array, info: dict[str, Any], obs: dict[str, jax.Array]
    ) -> State:
        info["key"] = key
        data = self._data0.replace(qpos=qpos, qvel=qvel, ctrl=jnp.asarray(self.default_pose))
        zero = jnp.float32(0.0)
        metrics = {name: zero for name in self._metric_names()}
        info["truncation"] = zero
        info["terminal_obs"] = obs
        return State(data=data, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

    def _metric_names(self) -> list[str]:
        return [f"reward/{n}" for n in self.rewards] + ["terrain_level", *EPISODE_METRICS]

    def _new_episode(
        self, key: jax.Array, terrain_type: jax.Array, level: jax.Array
    ) -> tuple[jax.Array, jax.Array, dict[str, Any], dict[str, jax.Array]]:
        """qpos, qvel, per-episode info and first observation of a new episode (no physics needed)."""
        cfg = self.cfg
        k_map, k_dr, k_cmd, k_yaw, k_push, k_noise = jax.random.split(key, 6)
        terrain = self._new_map(k_map, terrain_type, level)
        heights = self._heights(terrain)
        dr = randomize.sample(cfg.randomization, k_dr)
        yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
        quat = jnp.array([jnp.cos(0.5 * yaw), 0.0, 0.0, jnp.sin(0.5 * yaw)])
        z0 = self.home_qpos[2] + terrain_lib.height_at(
            jnp, heights, jnp.zeros(()), jnp.zeros(()), cfg.terrain.half_extent, cfg.terrain.cell
        )
        qpos = jnp.concatenate([jnp.stack([0.0, 0.0, z0]), quat, jnp.asarray(self.default_pose)])
        cmd = commands_lib.steer(cfg.commands, commands_lib.sample(cfg.commands, k_cmd), yaw)
        delay = None
        if self._delays is not None:
            lo, hi = self._delays
            delay = jax.random.randint(jax.random.fold_in(k_dr, 1), (), lo, hi + 1)
        return self._episode(heights, terrain, dr, cmd, qpos, terrain_type, level, k_map, k_push, k_noise, delay)

    def _episode(
        self,
        heights: jax.Array,
        terrain: dict[str, jax.Array],
        dr: randomize.DRParams,
        cmd: commands_lib.Command,
        qpos: jax.Array,
        terrain_type: jax.Array,
        level: jax.Array,
        k_map: jax.Array,
        k_push: jax.Array,
        k_noise: jax.Array,
        delay: jax.Array | None = None,
    ) -> tuple[jax.Array, jax.Array, dict[str, Any], dict[str, jax.Array]]:
        """qpos, qvel, info and first observation of an episode whose map (as `heights` [m] and as the info entry
        `terrain` that names it, see `_new_map`), parameters, command and delay [physics steps] (None: the
        range's lowest, where there is one) are given."""
        qvel = jnp.zeros(self.mj_model.nv)
        zeros4, zeros12 = jnp.zeros(4), jnp.zeros(robot.NUM_JOINTS)
        info: dict[str, Any] = {
            "step": jnp.int32(0),
            "terrain_type": terrain_type,
            "terrain_level": level,
            **terrain,
            "map_key": k_map,  # a generated map is a pure function of (map_key, type, level): checkpoints store it
            "dr": dr,
            "command": cmd,
            "last_action": zeros12,
            "last_joint_vel": zeros12,
            "feet_air_time": zeros4,
            "swing_peak": zeros4,
            "last_contact": jnp.zeros(4, bool),
            "push_force": jnp.zeros(3),
            "push_end": jnp.int32(0),
            "next_push": self._push_interval(k_push),
            "start_xy": qpos[0:2],
            "cmd_speed_sum": jnp.float32(0.0),
            **{k: jnp.float32(0.0) for k in COMMAND_SUMS},  # (the `command` curriculum rule's)
            "episode_return": jnp.float32(0.0),
        }
        if self._delays is not None:
            info["delay"] = jnp.int32(self._delays[0] if delay is None else delay)  # [physics steps]
        obs = self._observe(
            k_noise, qpos, qvel, heights, dr, zeros12, cmd.value, zeros4, jnp.zeros(3), info.get("delay")
        )
        return qpos, qvel, info, obs

    def _push_interval(self, key: jax.Array) -> jax.Array:
        lo, hi = self.cfg.randomization.push_interval_s
        return jnp.int32(jax.random.uniform(key, (), minval=lo, maxval=hi) / self.cfg.ctrl_dt)

    # ------------------------------------------------------------------------------------------------
    # Step

    def step(self, state: State, action: jax.Array) -> State:
        """Advance one control step (ctrl_dt) and auto-reset if the episode ended."""
        cfg, info = self.cfg, state.info
        key, k_push, k_cmd, k_noise, k_reset, k_level = jax.random.split(info["key"], 6)
        action = jnp.clip(action, -cfg.action_clip, cfg.action_clip)
        dr: randomize.DRParams = info["dr"]
        heights = self._heights(info)

        # APPLY ACTION AND PUSH, SIMULATE
        push, push_end, next_push = self._push(k_push, info)
        target = jnp.asarray(self.default_pose) + cfg.action_scale * action - dr.joint_offset
        xfrc = state.data.xfrc_applied.at[self.trunk_body, :3].set(push)
        data = state.data.replace(ctrl=target, xfrc_applied=xfrc)
        model = self._model(info)
        if self._delays is None:
            data = jax.lax.fori_loop(0, cfg.substeps, lambda _, d: mjx.step(model, d), data)
            foot_force = self.foot_forces(data)
            seen = (data.qpos, data.qvel, foot_force)
        else:
            start_force = jnp.where(info["step"] > 0, self.foot_forces(state.data), 0.0)  # (0 after a reset)
            data, foot_force, seen = self._delayed_substeps(model, state.data, data, start_force, info["delay"])

        # MEASURE
        qpos, qvel = data.qpos, data.qvel
        base = observations.base_quantities(jnp, qpos, qvel)
        contact = foot_force > 1.0
        contact_filt = contact | info["last_contact"]
        touchdown = (info["feet_air_time"] > 0.0) & contact_filt
        air_time = info["feet_air_time"] + cfg.ctrl_dt
        # (geom_xpos is from the last substep's forward pass: one substep old)
        clearance = geometry.foot_clearance(jnp, cfg, heights, data.geom_xpos[self.foot_geoms], self.foot_radius)
        swing_peak = jnp.maximum(info["swing_peak"], clearance)
        shank = geometry.shank_depth(jnp, cfg, heights, data.xpos[self.calf_bodies], data.xmat[self.calf_bodies])
        body = geometry.body_depth(jnp, cfg, heights, qpos)
        joint_pos = qpos[7:] - jnp.asarray(self.default_pose)

        # TERMINATION AND TRUNCATION
        up_z = 1.0 - 2.0 * (qpos[4] ** 2 + qpos[5] ** 2)  # world z of the trunk's z axis
        finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
        fell = (up_z < cfg.fall_tilt_cos) | jnp.any(body > 0.0) | jnp.any(shank > cfg.shank_fall_depth) | ~finite
        steps = info["step"] + 1
        edge = jnp.max(jnp.abs(qpos[0:2])) > cfg.terrain.half_extent - cfg.edge_margin
        truncated = ((steps >= cfg.episode_steps) | edge) & ~fell
        done = fell | truncated

        # REWARD
        cmd: commands_lib.Command = info["command"]
        quantities = rewards.StepQuantities(
            command=cmd.value,
            lin_vel=base["lin_vel"],
            ang_vel=base["ang_vel"],
            gravity=base["gravity"],
            joint_pos=joint_pos,
            joint_vel=qvel[6:],
            joint_acc=(qvel[6:] - info["last_joint_vel"]) / cfg.ctrl_dt,
            torques=data.actuator_force,
            action=action,
            last_action=info["last_action"],
            air_time_on_touchdown=air_time * touchdown,
            touchdown=touchdown.astype(jnp.float32),
            swing_peak_on_touchdown=swing_peak * touchdown,
            shank_collisions=jnp.sum(shank > 0.0).astype(jnp.float32),
            joint_limit_excess=jnp.maximum(self.soft_limits[0] - qpos[7:], 0.0)
            + jnp.maximum(qpos[7:] - self.soft_limits[1], 0.0),
            fell=fell.astype(jnp.float32),
        )
        reward, terms = rewards.compute(quantities, cfg.rewards, cfg.ctrl_dt)
        # A state that blew up (non-finite: a fall, so it resets next) gives no reward and logs zeros: a NaN in the
        # logged metrics would stop a training run that the env itself recovers from.
        reward = jnp.where(jnp.isfinite(reward), reward, 0.0)
        terms = {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in terms.items()}
        tracked = commands_lib.step_sums(
            jnp, base["lin_vel"], base["ang_vel"][2], base["yaw"], qvel[0:2], cmd.value, cmd.heading_mode,
            cmd.heading, 1.0, cfg.ctrl_dt,
        )  # fmt: skip
        sums = {k: info[k] + tracked[k] for k in COMMAND_SUMS}  # the episode's, as the CPU suite scores it
        cmd_speed_sum = info["cmd_speed_sum"] + jnp.linalg.norm(cmd.value[:2])  # (this step's command, not the next)

        # NEXT COMMAND (resampled on schedule, steered to its heading)
        resample = steps % int(round(cfg.commands.resample_s / cfg.ctrl_dt)) == 0
        new_cmd = commands_lib.sample(cfg.commands, k_cmd)
        cmd = jax.tree.map(lambda a, b: jnp.where(resample, a, b), new_cmd, cmd)
        cmd = commands_lib.steer(cfg.commands, cmd, base["yaw"])

        obs = self._observe(k_noise, seen[0], seen[1], heights, dr, action, cmd.value, seen[2], push, info.get("delay"))
        obs = jax.tree.map(lambda x: jnp.nan_to_num(x, posinf=0.0, neginf=0.0), obs)
        distance = jnp.where(finite, jnp.linalg.norm(qpos[0:2] - info["start_xy"]), 0.0)
        episode_return = info["episode_return"] + reward
        stepped_info = {
            **{k: v for k, v in info.items() if k not in ("key", "truncation", "terminal_obs")},
            "step": steps,
            "command": cmd,
            "last_action": action,
            "last_joint_vel": qvel[6:],
            "feet_air_time": air_time * ~contact_filt,
            "swing_peak": swing_peak * ~contact_filt,
            "last_contact": contact,
            "push_force": push,
            "push_end": push_end,
            "next_push": next_push,
            "cmd_speed_sum": cmd_speed_sum,
            **sums,
            "episode_return": episode_return,
        }

        # CURRICULUM AND AUTO-RESET
        level = curriculum.next_level(
            cfg.curriculum,
            k_level,
            info["terrain_level"],
            cfg.terrain.num_levels,
            distance,
            cmd_speed_sum / steps,
            cfg.episode_s,
            fell,
            progress=sums["progress"],
            turned=sums["yaw_turned"],
            asked=sums["yaw_commanded"],
        )
        qpos0, qvel0, fresh_info, fresh_obs = self._new_episode(k_reset, info["terrain_type"], level)
        select = lambda new, old: jnp.where(done, new, old)  # noqa: E731
        next_info = jax.tree.map(select, fresh_info, stepped_info)
        next_info["key"] = key
        next_info["truncation"] = truncated.astype(jnp.float32)
        next_info["terminal_obs"] = obs
        data = data.replace(
            qpos=select(qpos0, qpos),
            ctrl=select(jnp.asarray(self.default_pose), data.ctrl),  # the servos' targets of a fresh episode
            qvel=select(qvel0, qvel),
            qacc_warmstart=select(jnp.zeros_like(data.qacc_warmstart), data.qacc_warmstart),
            xfrc_applied=select(jnp.zeros_like(data.xfrc_applied), data.xfrc_applied),
            time=select(jnp.zeros_like(data.time), data.time),
        )
        next_obs = jax.tree.map(select, fresh_obs, obs)

        done_f = done.astype(jnp.float32)
        metrics = {
            **terms,
            "terrain_level": info["terrain_level"].astype(jnp.float32),
            "episode/return": episode_return * done_f,
            "episode/length_s": steps * cfg.ctrl_dt * done_f,
            "episode/distance": distance * done_f,
            "episode/fell": fell.astype(jnp.float32),
            "episode/level": info["terrain_level"].astype(jnp.float32) * done_f,
        }
        return State(data=data, obs=next_obs, reward=reward, done=done_f, metrics=metrics, info=next_info)

    # ------------------------------------------------------------------------------------------------
    # Checkpointing: a batch of env states without the parts that can be recomputed

    # mjx.Data fields that carry state from one step to the next; everything else is recomputed by mjx.step
    # (xfrc_applied too: `step` writes the trunk's push from info["push_force"] and nothing else pushes).
    _DATA_STATE = ("qpos", "qvel", "ctrl", "act", "qacc_warmstart", "time")

    def essential_state(self, state: State) -> dict[str, Any]:
        """What `restore_state` needs to continue a (batched) state exactly: no height maps, no derived data.

        Carried height maps (terrain.bank_size = 0) are recomputed from (map_key, terrain_type, terrain_level);
        bank maps are named by their row anyway; of mjx.Data only the fields the next step reads are kept. About
        1 KB per env instead of ~100 KB. One exception to "exactly": the contact forces are not kept, so an env
        whose latency is a whole control step (randomization.latency_s at ctrl_dt) observes zero foot forces in
        the first step after a restore (it observes the forces at the step's start).
        """
        # terminal_obs is an output of step, never read by the next one.
        info = {k: v for k, v in state.info.items() if k not in ("hfield", "terminal_obs")}
        data = {k: getattr(state.data, k) for k in self._DATA_STATE}
        return {"data": data, "obs": state.obs, "reward": state.reward, "done": state.done, "info": info}

    def restore_state(self, saved: dict[str, Any]) -> State:
        """Inverse of `essential_state` (batched; jit it)."""
        info = dict(saved["info"])
        if self._bank is None:
            info.update(jax.vmap(self._new_map)(info["map_key"], info["terrain_type"], info["terrain_level"]))
        info["terminal_obs"] = saved["obs"]
        n = saved["reward"].shape[0]
        data0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (n, *jnp.shape(x))), self._data0)
        data = data0.replace(**saved["data"])
        metrics = {name: jnp.zeros(n) for name in self._metric_names()}
        return State(
            data=data, obs=saved["obs"], reward=saved["reward"], done=saved["done"], metrics=metrics, info=info
        )

    # ------------------------------------------------------------------------------------------------
    # Pieces

    def _new_map(self, key: jax.Array, terrain_type: jax.Array, level: jax.Array) -> dict[str, jax.Array]:
        """A new episode's map, as the info entry that names it: a pure function of (key, type, level).

        With a bank, {"map_row": row of the bank} (a uniform draw among the bank_size maps of (type, level));
        with terrain.bank_size = 0, {"hfield": a freshly generated map's elevations [cells * cells]}.
        """
        t = self.cfg.terrain
        if self._bank is None:
            heights = terrain_lib.generate(t, key, terrain_type, level)
            return {"hfield": terrain_lib.to_elevation(heights, t.max_height).reshape(-1)}
        index = jax.random.randint(key, (), 0, t.bank_size)
        return {"map_row": ((terrain_type * t.num_levels + level) * t.bank_size + index).astype(jnp.int32)}

    def _elevation(self, info: dict[str, Any]) -> jax.Array:
        """The env's MuJoCo hfield elevations [cells * cells] (from its bank row or the map it carries)."""
        return info["hfield"] if self._bank is None else self._bank[info["map_row"]]

    def _heights(self, info: dict[str, Any]) -> jax.Array:
        """The env's terrain heights [m], [cells, cells]."""
        t = self.cfg.terrain
        return terrain_lib.from_elevation(self._elevation(info).reshape(t.cells, t.cells), t.max_height)

    def state_target(self, name: str, state: State) -> jax.Array:
        """observations.STATE_TARGETS[name] of a batch of states, [batch, size]. `terrain_under_feet` places the feet
        by forward kinematics of the state's qpos (a reset state's geom positions are not computed yet)."""
        if name != "terrain_under_feet":
            raise KeyError(f"no state target {name!r}; known: {sorted(observations.STATE_TARGETS)}")
        kinematics = lambda info, d: mjx.kinematics(self._model(info), d).geom_xpos[self.foot_geoms]  # noqa: E731
        feet = jax.vmap(kinematics)(state.info, state.data)  # [batch, 4, 3]
        heights = jax.vmap(self._heights)(state.info)
        return observations.base_above(jnp, self.cfg, heights, state.data.qpos[:, 0:3], feet[..., 0], feet[..., 1])

    def terrain_heights(self, state: State) -> jax.Array:
        """Terrain heights [m] of a batch of states, [batch, cells, cells] (for tests, plots and the CPU twin)."""
        return jax.vmap(self._heights)(state.info)

    def _model(self, info: dict[str, Any]) -> mjx.Model:
        """The env's own model: its terrain map and randomized physical parameters."""
        fields = self.fields.randomized(jnp, info["dr"])
        return self.mjx_model.replace(hfield_data=self._elevation(info), **fields)

    def _delayed_substeps(
        self, model: mjx.Model, before: mjx.Data, data: mjx.Data, start_force: jax.Array, delay: jax.Array
    ) -> tuple[mjx.Data, jax.Array, tuple[jax.Array, jax.Array, jax.Array]]:
        """A control step's substeps with `delay` physics steps of latency (as the twin's `_delayed_step`): the
        previous targets (`before.ctrl`) act for the first `delay` substeps, the new ones (`data.ctrl`) after,
        and the observed (qpos, qvel, foot forces) are taken `delay` substeps before the end. Returns the
        data, its foot forces and the observed triple."""
        n = self.cfg.substeps
        new, old = data.ctrl, before.ctrl

        def substep(s: jax.Array, carry: tuple) -> tuple:
            d, force, seen = carry
            seen = jax.tree.map(lambda a, b: jnp.where(s == n - delay, a, b), (d.qpos, d.qvel, force), seen)
            d = mjx.step(model, d.replace(ctrl=jnp.where(s >= delay, new, old)))
            return d, self.foot_forces(d), seen

        seen0 = (data.qpos, data.qvel, start_force)
        data, force, seen = jax.lax.fori_loop(0, n, substep, (data, start_force, seen0))
        seen = jax.tree.map(lambda a, b: jnp.where(delay == 0, a, b), (data.qpos, data.qvel, force), seen)
        return data.replace(ctrl=new), force, seen

    def _push(self, key: jax.Array, info: dict[str, Any]) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Force on the trunk this step (world frame) and the updated push schedule."""
        r = self.cfg.randomization
        t = info["step"]
        start = (t >= info["next_push"]) & (r.push_force > 0.0)
        k_dir, k_mag, k_next = jax.random.split(key, 3)
        angle = jax.random.uniform(k_dir, (), minval=-jnp.pi, maxval=jnp.pi)
        magnitude = jax.random.uniform(k_mag, (), minval=0.0, maxval=r.push_force)
        new_force = jnp.stack([jnp.cos(angle), jnp.sin(angle), 0.0]) * magnitude
        ongoing = t < info["push_end"]
        force = jnp.where(start, new_force, jnp.where(ongoing, info["push_force"], 0.0))
        duration = jnp.int32(math.ceil(r.push_duration_s / self.cfg.ctrl_dt))
        push_end = jnp.where(start, t + duration, info["push_end"])
        next_push = jnp.where(start, t + self._push_interval(k_next), info["next_push"])
        return force, push_end, next_push

    def foot_forces(self, data: mjx.Data) -> jax.Array:
        """Normal contact force on each foot [4] [N] (FR, FL, RR, RL) from the last substep's solution."""
        impl = data._impl  # MJX-JAX keeps contacts and constraint forces here
        normal = impl.efc_force[self._contact_rows].sum(axis=-1)  # [ncon] (meaningful for condim-3 contacts)
        geom = impl.contact.geom  # [ncon, 2]
        on_foot = (geom[:, :, None] == jnp.asarray(self.foot_geoms)[None, None]).any(axis=1)  # [ncon, 4]
        return normal @ on_foot.astype(normal.dtype)

    def _observe(
        self,
        key: jax.Array,
        qpos: jax.Array,
        qvel: jax.Array,
        heights: jax.Array,
        dr: randomize.DRParams,
        last_action: jax.Array,
        command: jax.Array,
        foot_force: jax.Array,
        push_world: jax.Array,
        delay: jax.Array | None,
    ) -> dict[str, jax.Array]:
        noise = jax.random.uniform(key, (self.obs_sizes["proprio"],), minval=-1.0, maxval=1.0)
        latency = jnp.float32(0.0) if delay is None else delay * jnp.float32(self.cfg.physics.timestep)
        return observations.observe(
            jnp,
            self.cfg,
            qpos=qpos,
            qvel=qvel,
            heights=heights,
            default_pose=jnp.asarray(self.default_pose),
            dr_parts={**randomize.privileged_parts(dr), "latency": latency},
            last_action=last_action,
            command=command,
            foot_force=foot_force,
            push_world=push_world,
            noise=noise,
        )
