"""Per-episode domain randomization: an explicit parameter pytree, sampled at reset, applied to the model.

Every sampled quantity is paired with its privileged observation (walk-these-ways' randomize_X /
priv_observe_X): `privileged_parts` returns them under the observation layout's slice names.
"""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs import robot
from envs.config import RandomizationConfig


@flax.struct.dataclass
class DRParams:
    """One episode's physical parameters (scalars unless noted)."""

    friction: jax.Array  # foot-terrain friction coefficient
    added_mass: jax.Array  # [kg] added to the trunk
    com_offset: jax.Array  # [3] trunk CoM shift [m]
    motor_strength: jax.Array  # scale on gains and torque limits
    kp_scale: jax.Array
    kd_scale: jax.Array
    joint_offset: jax.Array  # [12] encoder calibration error [rad]


def nominal() -> DRParams:
    """The unrandomized robot on friction 1.0."""
    one = jnp.float32(1.0)
    return DRParams(
        friction=one,
        added_mass=jnp.float32(0.0),
        com_offset=jnp.zeros(3, jnp.float32),
        motor_strength=one,
        kp_scale=one,
        kd_scale=one,
        joint_offset=jnp.zeros(robot.NUM_JOINTS, jnp.float32),
    )


def sample(cfg: RandomizationConfig, key: jax.Array) -> DRParams:
    """Draw one episode's parameters; the distribution of each is in RandomizationConfig's docstrings."""
    if not cfg.enabled:
        return nominal()
    k = jax.random.split(key, 7)

    def u(k: jax.Array, lo_hi: tuple[float, float]) -> jax.Array:
        return jax.random.uniform(k, (), minval=lo_hi[0], maxval=lo_hi[1])

    return DRParams(
        friction=u(k[0], cfg.friction),
        added_mass=u(k[1], cfg.added_mass),
        com_offset=jax.random.uniform(k[2], (3,), minval=-cfg.com_offset, maxval=cfg.com_offset),
        motor_strength=u(k[3], cfg.motor_strength),
        kp_scale=u(k[4], cfg.kp_scale),
        kd_scale=u(k[5], cfg.kd_scale),
        joint_offset=jax.random.uniform(k[6], (robot.NUM_JOINTS,), minval=-cfg.joint_offset, maxval=cfg.joint_offset),
    )


class ModelFields:
    """Nominal values and ids of the model fields that randomization changes, read once from an MjModel."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.terrain_geom = model.geom(robot.TERRAIN).id
        self.trunk_body = model.body(robot.TRUNK).id
        self.geom_friction = np.array(model.geom_friction, np.float32)
        self.body_mass = np.array(model.body_mass, np.float32)
        self.body_ipos = np.array(model.body_ipos, np.float32)
        self.actuator_gainprm = np.array(model.actuator_gainprm, np.float32)
        self.actuator_biasprm = np.array(model.actuator_biasprm, np.float32)
        self.actuator_forcerange = np.array(model.actuator_forcerange, np.float32)

    def randomized(self, xp: Any, p: DRParams) -> dict[str, Any]:
        """The randomized model fields by MjModel/mjx.Model attribute name (xp = jax.numpy or numpy).

        Written with masks instead of in-place updates so that one expression serves numpy and jax.
        """
        kp = self.actuator_gainprm[:, 0] * p.kp_scale * p.motor_strength  # [12]
        kd = -self.actuator_biasprm[:, 2] * p.kd_scale * p.motor_strength  # [12]
        friction_mask = np.zeros_like(self.geom_friction)
        friction_mask[self.terrain_geom, 0] = 1.0
        trunk = np.zeros(len(self.body_mass), np.float32)
        trunk[self.trunk_body] = 1.0
        col = np.eye(self.actuator_gainprm.shape[1], dtype=np.float32)  # col[i]: one-hot of parameter i
        return {
            "geom_friction": self.geom_friction * (1.0 - friction_mask) + friction_mask * p.friction,
            "body_mass": self.body_mass + trunk * p.added_mass,
            "body_ipos": self.body_ipos + trunk[:, None] * xp.reshape(p.com_offset, (1, 3)),
            "actuator_gainprm": self.actuator_gainprm * (1.0 - col[0]) + kp[:, None] * col[0],
            "actuator_biasprm": self.actuator_biasprm * (1.0 - col[1] - col[2])
            - kp[:, None] * col[1]
            - kd[:, None] * col[2],
            "actuator_forcerange": self.actuator_forcerange * p.motor_strength,
        }


def privileged_parts(p: DRParams) -> dict[str, Any]:
    """The parameters under their privileged-observation slice names."""
    return {
        "friction": p.friction,
        "added_mass": p.added_mass,
        "com_offset": p.com_offset,
        "motor_strength": p.motor_strength,
        "kp_scale": p.kp_scale,
        "kd_scale": p.kd_scale,
        "joint_offset": p.joint_offset,
    }


def to_numpy(p: DRParams) -> DRParams:
    """Host copy (for the CPU twin)."""
    return jax.tree.map(lambda x: np.asarray(x, np.float32), p)
