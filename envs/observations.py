"""Observations, written once for any array namespace (`xp` = jax.numpy in MJX, numpy in the CPU twin).

Everything here is a function of the generalized state (qpos, qvel) and of quantities the env passes in (foot
forces, the last action, the command, the terrain map, the randomization parameters), never of MuJoCo's derived
kinematics, so an observation can be built right after a reset without a forward pass.

`layout(cfg)` is the contract: the ordered (name, size) slices of "proprio" and "privileged". The README's table
is checked against it by tests/envs/test_contract.py.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs import terrain as terrain_lib
from envs.config import EnvConfig

PROPRIO_SLICES: tuple[tuple[str, int], ...] = (
    ("gravity", 3),  # gravity direction in the base frame (unit vector), noisy
    ("gyro", 3),  # base angular velocity, base frame [rad/s], noisy
    ("joint_pos", 12),  # measured joint angle - default pose [rad], noisy (includes calibration offset)
    ("joint_vel", 12),  # joint velocity [rad/s], noisy
    ("last_action", 12),  # previous policy action (clipped, unscaled)
    ("command", 3),  # vx [m/s], vy [m/s], yaw rate [rad/s]
)


def layout(cfg: EnvConfig) -> dict[str, tuple[tuple[str, int], ...]]:
    """Ordered (name, size) slices of each observation key."""
    nx, ny = cfg.height_scan_x[2], cfg.height_scan_y[2]
    privileged = PROPRIO_SLICES + (
        ("base_lin_vel", 3),  # true base linear velocity, base frame [m/s]
        ("height_scan", nx * ny),  # base height above terrain - nominal [m], grid in the yaw frame, clip +-1
        ("foot_contact", 4),  # 1 if the foot's normal force > 1 N (FR, FL, RR, RL)
        ("foot_force", 4),  # foot normal force [N]
        ("friction", 1),  # foot-terrain friction coefficient
        ("push_force", 3),  # external force on the trunk, base frame [N]
        ("added_mass", 1),  # [kg]
        ("com_offset", 3),  # trunk CoM shift [m]
        ("motor_strength", 1),  # servo gain and torque-limit scale
        ("kp_scale", 1),  # PD stiffness scale
        ("kd_scale", 1),  # PD damping scale
        ("joint_offset", 12),  # encoder calibration error [rad]
    )
    return {"proprio": PROPRIO_SLICES, "privileged": privileged}


def sizes(cfg: EnvConfig) -> dict[str, int]:
    """Total size of each observation key."""
    return {k: sum(n for _, n in v) for k, v in layout(cfg).items()}


def slice_of(cfg: EnvConfig, key: str, name: str) -> slice:
    """Where the named slice sits in obs[key]."""
    start = 0
    for n, size in layout(cfg)[key]:
        if n == name:
            return slice(start, start + size)
        start += size
    raise KeyError(f"no slice {name!r} in obs[{key!r}]; slices: {[n for n, _ in layout(cfg)[key]]}")


# ---------------------------------------------------------------------------------------------------------
# Rotations (quaternions are MuJoCo's w, x, y, z)


def quat_rotate(xp: Any, q: Any, v: Any) -> Any:
    """Rotate v [..., 3] by unit quaternion q [4] (body -> world)."""
    w, u = q[0], q[1:4]
    t = 2.0 * xp.cross(u, v)
    return v + w * t + xp.cross(u, t)


def quat_rotate_inverse(xp: Any, q: Any, v: Any) -> Any:
    """Rotate v [..., 3] by the inverse of q (world -> body)."""
    w, u = q[0], q[1:4]
    t = 2.0 * xp.cross(u, v)
    return v - w * t + xp.cross(u, t)


def yaw_of(xp: Any, q: Any) -> Any:
    """Heading angle of the body x axis about world z [rad]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return xp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def base_quantities(xp: Any, qpos: Any, qvel: Any) -> dict[str, Any]:
    """Base-frame kinematics from the free joint (MuJoCo: linear velocity in world, angular in body frame)."""
    quat = qpos[3:7]
    return {
        "pos": qpos[0:3],
        "quat": quat,
        "gravity": quat_rotate_inverse(xp, quat, xp.asarray([0.0, 0.0, -1.0], dtype=qpos.dtype)),
        "lin_vel": quat_rotate_inverse(xp, quat, qvel[0:3]),
        "ang_vel": qvel[3:6],
        "yaw": yaw_of(xp, quat),
    }


def scan_points(cfg: EnvConfig) -> np.ndarray:
    """Height-scan sample offsets in the yaw-aligned base frame [n, 2] (x-major)."""
    xs = np.linspace(*cfg.height_scan_x[:2], cfg.height_scan_x[2])
    ys = np.linspace(*cfg.height_scan_y[:2], cfg.height_scan_y[2])
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1).astype(np.float32)


def height_scan(xp: Any, cfg: EnvConfig, heights: Any, pos: Any, yaw: Any) -> Any:
    """Base height above the terrain at the scan points minus the nominal height [m], clipped to [-1, 1]."""
    pts = xp.asarray(scan_points(cfg))
    c, s = xp.cos(yaw), xp.sin(yaw)
    x = pos[0] + c * pts[:, 0] - s * pts[:, 1]
    y = pos[1] + s * pts[:, 0] + c * pts[:, 1]
    t = cfg.terrain
    h = terrain_lib.height_at(xp, heights, x, y, t.half_extent, t.cell)
    return xp.clip(pos[2] - h - cfg.nominal_height, -1.0, 1.0)


def proprio_clean(
    xp: Any, qpos: Any, qvel: Any, default_pose: Any, joint_offset: Any, last_action: Any, command: Any
) -> dict[str, Any]:
    """The proprioceptive slices without noise, by name."""
    base = base_quantities(xp, qpos, qvel)
    return {
        "gravity": base["gravity"],
        "gyro": base["ang_vel"],
        "joint_pos": qpos[7:] - default_pose + joint_offset,
        "joint_vel": qvel[6:],
        "last_action": last_action,
        "command": command,
    }


def noise_scales(cfg: EnvConfig) -> np.ndarray:
    """Per-element uniform noise half-width of the proprio vector (one helper, not one line per slice)."""
    n = cfg.noise
    per_slice = {"gravity": n.gravity, "gyro": n.gyro, "joint_pos": n.joint_pos, "joint_vel": n.joint_vel}
    return np.concatenate(
        [np.full(size, per_slice.get(name, 0.0) * n.level, np.float32) for name, size in PROPRIO_SLICES]
    )


def assemble(xp: Any, cfg: EnvConfig, parts: dict[str, Any], key: str) -> Any:
    """Concatenate named parts in the layout's order; a missing or mis-sized part is an error."""
    out = []
    for name, size in layout(cfg)[key]:
        v = xp.reshape(xp.asarray(parts[name], dtype=xp.float32), (-1,))
        if v.shape[0] != size:
            raise ValueError(f"obs[{key!r}] slice {name!r} has size {v.shape[0]}, layout says {size}")
        out.append(v)
    return xp.concatenate(out)


def observe(
    xp: Any,
    cfg: EnvConfig,
    *,
    qpos: Any,
    qvel: Any,
    heights: Any,
    default_pose: Any,
    dr_parts: dict[str, Any],
    last_action: Any,
    command: Any,
    foot_force: Any,
    push_world: Any,
    noise: Any,
) -> dict[str, Any]:
    """Both observation vectors of one env.

    Args:
      dr_parts: randomization parameters by slice name (randomize.privileged_parts), including joint_offset.
      foot_force: normal force per foot [4] [N] (FR, FL, RR, RL).
      push_world: external force on the trunk in the world frame [3] [N].
      noise: U(-1, 1) draws [proprio size], scaled here by the noise config (the caller owns the RNG).
    """
    clean = proprio_clean(xp, qpos, qvel, default_pose, dr_parts["joint_offset"], last_action, command)
    proprio = assemble(xp, cfg, clean, "proprio")
    base = base_quantities(xp, qpos, qvel)
    privileged = assemble(
        xp,
        cfg,
        {
            **clean,
            "base_lin_vel": base["lin_vel"],
            "height_scan": height_scan(xp, cfg, heights, base["pos"], base["yaw"]),
            "foot_contact": (foot_force > 1.0).astype(xp.float32),
            "foot_force": foot_force,
            "push_force": quat_rotate_inverse(xp, base["quat"], push_world),
            **dr_parts,
        },
        "privileged",
    )
    return {"proprio": proprio + noise * xp.asarray(noise_scales(cfg)), "privileged": privileged}
