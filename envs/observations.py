"""Observations, written once for any array namespace (`xp` = jax.numpy in MJX, numpy in the CPU twin).

Everything here is a function of the generalized state (qpos, qvel) and of quantities the env passes in (foot
forces, the last action, the command, the terrain map, the randomization parameters), never of MuJoCo's derived
kinematics, so an observation can be built right after a reset without a forward pass.

`layout(cfg)` is the contract: the ordered (name, size) slices of "proprio" and "privileged". The README's table
is checked against it by tests/envs/test_contract.py.
"""

from __future__ import annotations

import functools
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
    if cfg.randomization.observe_latency:
        privileged += (("latency", 1),)  # the episode's action and observation delay [s]
    return {"proprio": PROPRIO_SLICES, "privileged": privileged}


def sizes(cfg: EnvConfig) -> dict[str, int]:
    """Total size of each observation key."""
    return {k: sum(n for _, n in v) for k, v in layout(cfg).items()}


Layout = dict[str, list[tuple[str, int]]]  # as stored in a checkpoint's obs_layout.json


def layout_record(cfg: EnvConfig) -> Layout:
    """The layout of an env config in the form checkpoints store and compare (lists, not tuples)."""
    return {k: [(n, s) for n, s in v] for k, v in layout(cfg).items()}


def layout_json(cfg: EnvConfig) -> bytes:
    """The observation layout of an env config, as written to a checkpoint's obs_layout.json."""
    import json

    return json.dumps({k: [[n, s] for n, s in v] for k, v in layout(cfg).items()}, indent=1).encode()


def parse_layout(data: dict[str, list[list[Any]]]) -> Layout:
    """obs_layout.json's content as a Layout."""
    return {k: [(n, int(s)) for n, s in v] for k, v in data.items()}


def slice_of(cfg: EnvConfig, key: str, name: str) -> slice:
    """Where the named slice sits in obs[key]."""
    start = 0
    for n, size in layout(cfg)[key]:
        if n == name:
            return slice(start, start + size)
        start += size
    raise KeyError(f"no slice {name!r} in obs[{key!r}]; slices: {[n for n, _ in layout(cfg)[key]]}")


# ---------------------------------------------------------------------------------------------------------
# Everything below accepts any leading batch shape [*B] (the CPU twin evaluates many episodes at once; the MJX
# env calls it per env under vmap). Quaternions are MuJoCo's (w, x, y, z).


def quat_to_matrix(xp: Any, q: Any) -> Any:
    """Rotation matrices [*B, 3, 3] (body -> world) of unit quaternions [*B, 4]."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return xp.stack(
        [
            xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            xp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def yaw_of(xp: Any, q: Any) -> Any:
    """Yaw [rad] of unit quaternions [*B, 4]: base_quantities' "yaw" (the same two matrix entries, the same
    arithmetic) without the rest of the matrix."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return xp.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def to_body(xp: Any, rot: Any, v: Any) -> Any:
    """World vectors [*B, 3] in the body frame: R^T v."""
    return xp.sum(rot * v[..., :, None], axis=-2)


def to_world(xp: Any, rot: Any, v: Any) -> Any:
    """Body vectors [*B, 3] in the world frame: R v."""
    return xp.sum(rot * v[..., None, :], axis=-1)


def base_quantities(xp: Any, qpos: Any, qvel: Any) -> dict[str, Any]:
    """Base-frame kinematics from the free joint (MuJoCo: linear velocity in world, angular in body frame)."""
    rot = quat_to_matrix(xp, qpos[..., 3:7])
    return {
        "pos": qpos[..., 0:3],
        "rot": rot,
        "gravity": -rot[..., 2, :],  # R^T (0, 0, -1)
        "lin_vel": to_body(xp, rot, qvel[..., 0:3]),
        "ang_vel": qvel[..., 3:6],
        "yaw": xp.arctan2(rot[..., 1, 0], rot[..., 0, 0]),
    }


def scan_points(cfg: EnvConfig) -> np.ndarray:
    """Height-scan sample offsets in the yaw-aligned base frame [n, 2] (x-major); read-only, shared."""
    return _scan_grid(tuple(cfg.height_scan_x), tuple(cfg.height_scan_y))


@functools.cache  # (the CPU twin asks every control step)
def _scan_grid(x: tuple[float, float, int], y: tuple[float, float, int]) -> np.ndarray:
    gx, gy = np.meshgrid(np.linspace(x[0], x[1], x[2]), np.linspace(y[0], y[1], y[2]), indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], axis=-1).astype(np.float32)
    grid.flags.writeable = False
    return grid


def height_scan(xp: Any, cfg: EnvConfig, heights: Any, pos: Any, yaw: Any) -> Any:
    """Base height above the terrain at the scan points minus the nominal height [m], clipped to [-1, 1]."""
    pts = scan_points(cfg)
    c, s = xp.cos(yaw)[..., None], xp.sin(yaw)[..., None]
    x = pos[..., 0:1] + c * pts[:, 0] - s * pts[:, 1]
    y = pos[..., 1:2] + s * pts[:, 0] + c * pts[:, 1]
    return base_above(xp, cfg, heights, pos, x, y)


def base_above(xp: Any, cfg: EnvConfig, heights: Any, pos: Any, x: Any, y: Any) -> Any:
    """Base height pos [*B, 3] above the terrain at world points (x, y) [*B, n] minus the nominal height [m],
    clipped to [-1, 1]: the height scan's value, at any points."""
    t = cfg.terrain
    h = terrain_lib.height_at(xp, heights, x, y, t.half_extent, t.cell)
    return xp.clip(pos[..., 2:3] - h - cfg.nominal_height, -1.0, 1.0)


# Quantities of the state that no observation holds, with their sizes: auxiliary targets a student may learn to
# estimate from its history (Go1Env.state_target computes them).
STATE_TARGETS: dict[str, int] = {
    "terrain_under_feet": 4,  # base_above at each foot (FR, FL, RR, RL): the ground its legs stand on [m]
}


def noise_scales(cfg: EnvConfig) -> np.ndarray:
    """Per-element uniform noise half-width of the proprio vector (one helper, not one line per slice)."""
    n = cfg.noise
    per_slice = {"gravity": n.gravity, "gyro": n.gyro, "joint_pos": n.joint_pos, "joint_vel": n.joint_vel}
    return np.concatenate(
        [np.full(size, per_slice.get(name, 0.0) * n.level, np.float32) for name, size in PROPRIO_SLICES]
    )


def assemble(xp: Any, cfg: EnvConfig, parts: dict[str, Any], key: str, batch: tuple[int, ...] = ()) -> Any:
    """Concatenate named parts [*B, size] (or [*B] for size 1) in the layout's order; sizes are checked."""
    out = []
    for name, size in layout(cfg)[key]:
        v = xp.reshape(xp.asarray(parts[name], dtype=xp.float32), (*batch, -1))
        if v.shape[-1] != size:
            raise ValueError(f"obs[{key!r}] slice {name!r} has size {v.shape[-1]}, layout says {size}")
        out.append(v)
    return xp.concatenate(out, axis=-1)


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
    """Both observation vectors, for one env or a batch [*B] of them.

    Args:
      dr_parts: randomization parameters by slice name (randomize.privileged_parts), including joint_offset,
        and "latency" [s] where the layout has it.
      foot_force: normal force per foot [*B, 4] [N] (FR, FL, RR, RL).
      push_world: external force on the trunk in the world frame [*B, 3] [N].
      noise: U(-1, 1) draws [*B, proprio size], scaled here by the noise config (the caller owns the RNG).
    """
    batch = tuple(qpos.shape[:-1])
    base = base_quantities(xp, qpos, qvel)
    clean = {
        "gravity": base["gravity"],
        "gyro": base["ang_vel"],
        "joint_pos": qpos[..., 7:] - default_pose + dr_parts["joint_offset"],
        "joint_vel": qvel[..., 6:],
        "last_action": last_action,
        "command": command,
    }
    proprio = assemble(xp, cfg, clean, "proprio", batch)
    privileged = assemble(
        xp,
        cfg,
        {
            **clean,
            "base_lin_vel": base["lin_vel"],
            "height_scan": height_scan(xp, cfg, heights, base["pos"], base["yaw"]),
            "foot_contact": (foot_force > 1.0).astype(xp.float32),
            "foot_force": foot_force,
            "push_force": to_body(xp, base["rot"], push_world),
            **dr_parts,
        },
        "privileged",
        batch,
    )
    return {"proprio": proprio + noise * noise_scales(cfg), "privileged": privileged}
